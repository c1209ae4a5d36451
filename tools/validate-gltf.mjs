// Prints the Khronos glTF validator's report of a .glb or .gltf file as JSON.
// Usage: node tools/validate-gltf.mjs FILE   (after `npm ci --prefix tools`)
import { readFileSync } from "node:fs";
import validator from "gltf-validator";

const path = process.argv[2];
if (!path) {
  console.error("usage: node validate-gltf.mjs FILE");
  process.exit(2);
}
const report = await validator.validateBytes(new Uint8Array(readFileSync(path)), {
  uri: path,
  maxIssues: 100,
});
console.log(JSON.stringify(report, null, 1));
