// The live map: blocks arrive over the viewer's WebSocket as a 4-byte header length, a JSON
// header (block index, map version, level of detail) and Draco bytes (empty: the block is gone).
// Each block is one mesh; its colours are the fused colour, a colour per class, or the
// highlighted class in colour with the rest grey. Query: ?bare hides the panel (screenshots).
import * as THREE from 'three';
import { OrbitControls } from 'three/addons/controls/OrbitControls.js';
import { DRACOLoader } from 'three/addons/loaders/DRACOLoader.js';

const params = new URLSearchParams(location.search);
if (params.has('bare')) document.body.classList.add('bare');

const renderer = new THREE.WebGLRenderer({ antialias: false, preserveDrawingBuffer: true });
renderer.setPixelRatio(1);
// Vertex colours are shown as the map fused them (no colour-space conversion on output).
renderer.outputColorSpace = THREE.LinearSRGBColorSpace;
renderer.setSize(innerWidth, innerHeight);
document.body.appendChild(renderer.domElement);
const scene = new THREE.Scene();
scene.background = new THREE.Color(0x000000);
const camera = new THREE.PerspectiveCamera(60, innerWidth / innerHeight, 0.05, 500);
camera.up.set(0, 0, 1);  // the map's z is up
camera.position.set(-5, -5, 5);
const controls = new OrbitControls(camera, renderer.domElement);

const loader = new DRACOLoader();
loader.setDecoderPath('/three/examples/jsm/libs/draco/');
// Unique attribute ids as the server's encoder assigns them: position, colour, class.
const kAttributes = { position: 0, color: 1, classId: 2 };
const kTypes = { position: 'Float32Array', color: 'Float32Array', classId: 'Float32Array' };

const blocks = new Map();  // "x,y,z" -> { mesh, version }
let refused = 0;
let shading = 'colour';

function classColour(id) {
  if (id === 0) return [0.45, 0.45, 0.45];
  const hue = (id * 0.618034) % 1;
  const c = new THREE.Color().setHSL(hue, 0.75, 0.5);
  return [c.r, c.g, c.b];
}

// The colours shown for one block's geometry under the current shading.
function applyShading(geometry) {
  const fused = geometry.userData.fused;
  const scale = geometry.userData.colourScale;
  const classes = geometry.attributes.classId.array;
  const out = geometry.attributes.color.array;
  const highlight = Number(document.getElementById('highlight').value);
  for (let i = 0; i < classes.length; ++i) {
    let rgb = [fused[3 * i] * scale, fused[3 * i + 1] * scale, fused[3 * i + 2] * scale];
    if (shading === 'classes') rgb = classColour(classes[i]);
    if (shading === 'highlight' && classes[i] !== highlight) {
      const g = (rgb[0] + rgb[1] + rgb[2]) / 3;
      rgb = [g, g, g];
    }
    out.set(rgb, 3 * i);
  }
  geometry.attributes.color.needsUpdate = true;
}

function report(socket) {
  document.getElementById('blocks').textContent = String(blocks.size);
  document.title = `paintbrush map: ${blocks.size} blocks`;
  if (socket.readyState === WebSocket.OPEN) {
    socket.send(`{"type":"report","blocks":${blocks.size}}`);
  }
}

function removeBlock(key) {
  const old = blocks.get(key);
  if (!old) return;
  scene.remove(old.mesh);
  old.mesh.geometry.dispose();
  blocks.delete(key);
}

async function onBlock(buffer, socket) {
  const view = new DataView(buffer);
  const headerLength = view.getUint32(0, true);
  const header = JSON.parse(new TextDecoder().decode(new Uint8Array(buffer, 4, headerLength)));
  const key = `${header.bx},${header.by},${header.bz}`;
  const draco = buffer.slice(4 + headerLength);
  if (draco.byteLength === 0) {
    removeBlock(key);
    report(socket);
    return;
  }
  const geometry = await new Promise((resolve, reject) =>
    loader.decodeDracoFile(draco, resolve, kAttributes, kTypes, THREE.LinearSRGBColorSpace, reject));
  geometry.userData.fused = Float32Array.from(geometry.attributes.color.array);
  // Draco gives normalised bytes as 0..1 or 0..255 depending on the decoder build.
  geometry.userData.colourScale = geometry.userData.fused.some((c) => c > 1.001) ? 1 / 255 : 1;
  applyShading(geometry);
  const material = new THREE.MeshBasicMaterial({ vertexColors: true, side: THREE.DoubleSide });
  const mesh = new THREE.Mesh(geometry, material);
  removeBlock(key);
  blocks.set(key, { mesh, version: header.v });
  scene.add(mesh);
  report(socket);
}

function onText(message) {
  if (message.type === 'camera' && !params.has('free')) {
    camera.fov = message.fov_y_deg;
    camera.position.set(...message.eye);
    controls.target.set(...message.target);
    camera.updateProjectionMatrix();
    controls.update();
  } else if (message.type === 'refused') {
    refused = message.count;
    document.getElementById('refused').textContent = String(refused);
  }
}

function showError(error) {
  document.getElementById('error').textContent = `error: ${error}`;
  console.error(error);
}
addEventListener('error', (event) => showError(event.message));

function connect() {
  const socket = new WebSocket(`ws://${location.host}/ws`);
  socket.binaryType = 'arraybuffer';
  let queue = Promise.resolve();  // blocks are applied in the order they came
  socket.onmessage = (event) => {
    if (typeof event.data === 'string') {
      onText(JSON.parse(event.data));
    } else {
      queue = queue.then(() => onBlock(event.data, socket)).catch(showError);
    }
  };
  socket.onclose = () => setTimeout(connect, 1000);
  window.paintbrushSocket = socket;
}

for (const input of document.querySelectorAll('input[name=shade]')) {
  input.addEventListener('change', () => {
    shading = input.value;
    for (const { mesh } of blocks.values()) applyShading(mesh.geometry);
  });
}
document.getElementById('highlight').addEventListener('change', () => {
  for (const { mesh } of blocks.values()) applyShading(mesh.geometry);
});
document.getElementById('orbit').addEventListener('change', (e) => {
  controls.enabled = e.target.checked;
});
addEventListener('resize', () => {
  camera.aspect = innerWidth / innerHeight;
  camera.updateProjectionMatrix();
  renderer.setSize(innerWidth, innerHeight);
});

connect();
renderer.setAnimationLoop(() => {
  controls.update();
  renderer.render(scene, camera);
});
