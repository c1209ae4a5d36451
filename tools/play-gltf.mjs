// Plays a .glb's first animation in three.js (no browser needed: nothing is drawn) and
// prints, as JSON, every bone's world position at the given times (seconds).
// Usage: node tools/play-gltf.mjs FILE.glb T1 T2 ...   (after `npm ci --prefix tools`)
import { readFileSync } from "node:fs";
import { AnimationMixer, LoopOnce, Vector3 } from "three";
import { GLTFLoader } from "three/addons/loaders/GLTFLoader.js";

const bytes = readFileSync(process.argv[2]);
const buffer = bytes.buffer.slice(bytes.byteOffset, bytes.byteOffset + bytes.byteLength);
new GLTFLoader().parse(buffer, "", (gltf) => {
  const clip = gltf.animations[0];
  const mixer = new AnimationMixer(gltf.scene);
  const action = mixer.clipAction(clip);
  action.setLoop(LoopOnce).clampWhenFinished = true; // hold the standing pose at the end
  action.play();
  const report = { clip: clip.name, duration: clip.duration, tracks: clip.tracks.length, bones: [], at: [] };
  gltf.scene.traverse((o) => { if (o.isBone) report.bones.push(o.name); });
  const times = process.argv.slice(3).map(Number);
  let previous = 0;
  for (const t of times) {
    mixer.update(t - previous);
    previous = t;
    gltf.scene.updateMatrixWorld(true);
    const positions = {};
    gltf.scene.traverse((o) => {
      if (o.isBone) positions[o.name] = o.getWorldPosition(new Vector3()).toArray();
    });
    report.at.push(positions);
  }
  console.log(JSON.stringify(report));
}, (error) => { console.error(String(error)); process.exit(1); });
