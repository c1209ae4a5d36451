// The 3D view of skelevo's report.html: plays the run's glb exports with three.js.
//
// `make tools` bundles this file with three.js into src/skelevo/data/view3d.js (esbuild,
// one classic script: no ES module is loaded, so the page works from file:// in Chromium
// and Firefox), and report.py inlines that bundle and the data into the page. The data,
// a JSON <script id="skelevo-3d-data">, holds one choice per shown iteration (its
// population-<i>.glb) and one for best.glb: the glb gzipped and base64-coded, the colour
// of each skeleton (Fig. 3: red best, green cloned, blue elite) and the boxes B1-B3 of each
// (Y-up metres, as the glb). Nothing is fetched: the page works offline.
//
// For tests and scripts the view is window.skelevo3d: ready (a promise), choose(index),
// setTime(seconds), heads() (each skeleton's Head bone world position, Y-up metres).
import {
  AmbientLight,
  AnimationMixer,
  Box3,
  BoxGeometry,
  CanvasTexture,
  Color,
  DirectionalLight,
  EdgesGeometry,
  Fog,
  GridHelper,
  HemisphereLight,
  LineBasicMaterial,
  LineSegments,
  LoopOnce,
  Mesh,
  MeshStandardMaterial,
  PerspectiveCamera,
  PlaneGeometry,
  Scene,
  Sprite,
  SpriteMaterial,
  Vector3,
  WebGLRenderer,
} from "three";
import { OrbitControls } from "three/addons/controls/OrbitControls.js";
import { GLTFLoader } from "three/addons/loaders/GLTFLoader.js";

const SKY = 0xdbe0e6; // the video's backdrop (render.SKY_RGBA)
const FLOOR = 0x9e9e99; // render.FLOOR_RGBA
const BOX = 0xf2f2e6; // render.BOX_RGBA, pale so that a skeleton keeps its hue
const HOLD = 1.0; // s the last pose is held before the motion plays again

const data = JSON.parse(document.getElementById("skelevo-3d-data").textContent);
const root = document.getElementById("view3d");
const ui = {
  play: root.querySelector(".v3d-play"),
  time: root.querySelector(".v3d-time"),
  clock: root.querySelector(".v3d-clock"),
  speed: root.querySelector(".v3d-speed"),
  choice: root.querySelector(".v3d-choice"),
  stage: root.querySelector(".v3d-stage"),
};

// A browser without WebGL (or with it switched off) gets one line instead of the view.
let renderer = null;
try {
  renderer = new WebGLRenderer({ antialias: true });
} catch (error) {
  const line = document.createElement("p");
  line.className = "missing";
  line.textContent = `This browser gives the page no WebGL, so the 3D view cannot draw (${error.message.replace(/\.$/, "")}).`;
  ui.stage.replaceWith(line);
  root.querySelector(".v3d-controls").style.display = "none";
}
if (renderer) start(renderer);

function start(renderer) {
  renderer.setPixelRatio(window.devicePixelRatio || 1);
  renderer.shadowMap.enabled = true;
  ui.stage.appendChild(renderer.domElement);

  const scene = new Scene();
  scene.background = new Color(SKY);
  scene.fog = new Fog(SKY, 30, 80);
  scene.add(new HemisphereLight(0xffffff, 0x888877, 1.6));
  scene.add(new AmbientLight(0xffffff, 0.4));
  const sun = new DirectionalLight(0xffffff, 2.0);
  sun.castShadow = true;
  sun.shadow.mapSize.set(2048, 2048);
  scene.add(sun, sun.target);
  const floor = new Mesh(new PlaneGeometry(200, 200), new MeshStandardMaterial({ color: FLOOR, roughness: 0.95 }));
  floor.rotation.x = -Math.PI / 2;
  floor.receiveShadow = true;
  scene.add(floor);
  const grid = new GridHelper(200, 200, 0x7d7d78, 0x8a8a85); // 1 m squares: scale and depth at a glance
  grid.position.y = 0.001;
  scene.add(grid);

  const camera = new PerspectiveCamera(35, 2, 0.05, 200);
  const controls = new OrbitControls(camera, renderer.domElement);
  controls.enableDamping = true;

  function colourMaterial(rgb) {
    return new MeshStandardMaterial({ color: new Color(...rgb), roughness: 0.6 });
  }

  function boxOf({ min, max }) {
    const size = new Vector3(...max).sub(new Vector3(...min));
    const geometry = new BoxGeometry(size.x, size.y, size.z);
    const centre = new Vector3(...min).add(new Vector3(...max)).multiplyScalar(0.5);
    const box = new Mesh(
      geometry,
      new MeshStandardMaterial({ color: BOX, transparent: true, opacity: 0.22, depthWrite: false }),
    );
    const edges = new LineSegments(new EdgesGeometry(geometry), new LineBasicMaterial({ color: 0x8c8c80 }));
    box.add(edges);
    box.position.copy(centre);
    box.renderOrder = 1; // after the bodies: they show through
    return box;
  }

  function label(text, x, z) {
    const canvas = document.createElement("canvas");
    canvas.width = 128;
    canvas.height = 64;
    const g = canvas.getContext("2d");
    g.font = "bold 44px system-ui, sans-serif";
    g.textAlign = "center";
    g.textBaseline = "middle";
    g.fillStyle = "#333";
    g.fillText(text, 64, 34);
    const sprite = new Sprite(new SpriteMaterial({ map: new CanvasTexture(canvas), depthWrite: false }));
    sprite.scale.set(0.5, 0.25, 1);
    sprite.position.set(x, 0.14, z);
    return sprite;
  }

  async function gunzip(base64) {
    const bytes = Uint8Array.from(atob(base64), (c) => c.charCodeAt(0));
    const stream = new Blob([bytes]).stream().pipeThrough(new DecompressionStream("gzip"));
    return new Response(stream).arrayBuffer();
  }

  const loaded = new Map(); // choice index -> {group, mixer, duration, heads}
  let current = null;
  let time = 0;
  let playing = true;
  let speed = 1;

  async function load(index) {
    if (loaded.has(index)) return loaded.get(index);
    const choice = data.choices[index];
    const gltf = await new GLTFLoader().parseAsync(await gunzip(choice.glb), "");
    const group = gltf.scene;
    const meshes = [];
    group.traverse((o) => {
      if (o.isSkinnedMesh) meshes.push(o);
    });
    meshes.forEach((mesh, k) => {
      mesh.material = colourMaterial(choice.colours[k]);
      mesh.castShadow = true;
      mesh.frustumCulled = false; // the bind-pose bounds do not follow the animation
    });
    for (const box of choice.boxes) group.add(boxOf(box));
    choice.labels.forEach((text, k) => group.add(label(text, choice.slots[k], 0.75)));
    const mixer = new AnimationMixer(group);
    const clip = gltf.animations[0];
    mixer.clipAction(clip).setLoop(LoopOnce).clampWhenFinished = true;
    mixer.clipAction(clip).play();
    const heads = meshes.map((mesh) => mesh.skeleton.bones.find((b) => b.name.replace(/^\d+/, "") === "Head"));
    const view = { group, mixer, duration: clip.duration, heads };
    loaded.set(index, view);
    return view;
  }

  function frame() {
    // The camera sees the whole row (its boxes) from the front (+Z), a little from above.
    const bounds = new Box3();
    for (const box of data.choices[ui.choice.value].boxes) {
      bounds.expandByPoint(new Vector3(...box.min));
      bounds.expandByPoint(new Vector3(...box.max));
    }
    const centre = bounds.getCenter(new Vector3());
    const size = bounds.getSize(new Vector3());
    const halfWidth = Math.max(size.x, 1.0) / 2 + 0.15;
    const halfHeight = size.y / 2 + 0.25;
    const tanV = Math.tan((camera.fov * Math.PI) / 360);
    const distance = Math.max(halfHeight / tanV, halfWidth / (tanV * camera.aspect)) + bounds.max.z;
    controls.target.set(centre.x, centre.y * 0.85, centre.z);
    camera.position.set(centre.x, centre.y * 0.85 + 0.2 * distance, centre.z + distance);
    sun.position.set(centre.x + 3, 8, centre.z + 6);
    sun.target.position.copy(centre);
    const reach = Math.max(halfWidth, 2) + 1;
    Object.assign(sun.shadow.camera, { left: -reach, right: reach, top: reach, bottom: -reach, far: 30 });
    sun.shadow.camera.updateProjectionMatrix();
    controls.update();
  }

  function pose(t) {
    time = t;
    if (!current) return;
    current.mixer.setTime(Math.min(time, current.duration));
    current.group.updateMatrixWorld(true);
    ui.time.value = String(Math.min(time, current.duration));
    ui.clock.textContent = `${Math.min(time, current.duration).toFixed(2)} / ${current.duration.toFixed(2)} s`;
  }

  async function choose(index) {
    ui.choice.value = String(index);
    const view = await load(index);
    if (current) scene.remove(current.group);
    current = view;
    scene.add(view.group);
    ui.time.max = String(view.duration);
    frame();
    pose(Math.min(time, view.duration));
  }

  function resize() {
    const width = ui.stage.clientWidth;
    const height = Math.round(width / 2); // wide: a row of skeletons
    renderer.setSize(width, height);
    camera.aspect = width / height;
    camera.updateProjectionMatrix();
  }

  data.choices.forEach((choice, index) => ui.choice.add(new Option(choice.name, String(index))));
  for (const s of [0.25, 0.5, 1, 1.5, 2]) ui.speed.add(new Option(`${s}×`, String(s), s === 1, s === 1));
  ui.time.step = String(1 / data.fps);
  ui.play.addEventListener("click", () => {
    playing = !playing;
    ui.play.textContent = playing ? "Pause" : "Play";
  });
  ui.time.addEventListener("input", () => {
    playing = false;
    ui.play.textContent = "Play";
    pose(Number(ui.time.value));
  });
  ui.speed.addEventListener("change", () => {
    speed = Number(ui.speed.value);
  });
  ui.choice.addEventListener("change", () => choose(Number(ui.choice.value)));
  window.addEventListener("resize", resize);
  resize();

  let last = performance.now();
  renderer.setAnimationLoop((now) => {
    const dt = Math.min((now - last) / 1000, 0.1);
    last = now;
    if (current && playing) pose(time + dt * speed > current.duration + HOLD ? 0 : time + dt * speed);
    controls.update();
    renderer.render(scene, camera);
  });

  window.skelevo3d = {
    ready: choose(data.initial),
    choose,
    setTime: pose,
    pause() {
      playing = false;
      ui.play.textContent = "Play";
    },
    heads: () => (current ? current.heads.map((b) => b.getWorldPosition(new Vector3()).toArray()) : []),
    get time() {
      return time;
    },
    get duration() {
      return current ? current.duration : 0;
    },
  };
}
