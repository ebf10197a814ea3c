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

// Members: a sphere where each camera is and its view frustum (to 2 m), in a colour per role.
const members = new Map();  // id -> { group, message }
const kRoleColour = { mapper: 0xff8c00, 'pose-only': 0x00c8ff, viewer: 0xc0c0c0 };

function frustumLines(m) {
  const eye = new THREE.Vector3(...m.eye);
  const forward = new THREE.Vector3(...m.forward);
  const down = new THREE.Vector3(...m.down);
  const right = new THREE.Vector3().crossVectors(down, forward);
  const depth = 2;
  const half = (deg) => Math.tan((deg * Math.PI) / 360) * depth;
  const corners = [[-1, -1], [1, -1], [1, 1], [-1, 1]].map(([x, y]) =>
    eye.clone().addScaledVector(forward, depth).addScaledVector(right, x * half(m.fov_x_deg))
      .addScaledVector(down, y * half(m.fov_y_deg)));
  const points = [];
  for (let i = 0; i < 4; ++i) points.push(eye, corners[i], corners[i], corners[(i + 1) % 4]);
  return new THREE.BufferGeometry().setFromPoints(points);
}

function onMembers(list) {
  const select = document.getElementById('follow');
  const seen = new Set();
  for (const m of list) {
    seen.add(m.id);
    let entry = members.get(m.id);
    if (!entry) {
      const colour = kRoleColour[m.role] ?? 0xffffff;
      const group = new THREE.Group();
      group.add(new THREE.Mesh(new THREE.SphereGeometry(0.15, 12, 8),
                               new THREE.MeshBasicMaterial({ color: colour })));
      group.add(new THREE.LineSegments(new THREE.BufferGeometry(),
                                       new THREE.LineBasicMaterial({ color: colour })));
      scene.add(group);
      entry = { group };
      members.set(m.id, entry);
      const option = document.createElement('option');
      option.value = m.id;
      option.textContent = `${m.id} (${m.role})`;
      select.appendChild(option);
    }
    entry.message = m;
    entry.group.children[0].position.set(...m.eye);
    entry.group.children[1].geometry.dispose();
    entry.group.children[1].geometry = frustumLines(m);
  }
  for (const [id, entry] of members) {
    if (seen.has(id)) continue;
    scene.remove(entry.group);
    members.delete(id);
    select.querySelector(`option[value="${CSS.escape(id)}"]`)?.remove();
  }
  followMember();
}

// Follow: the camera sits a little behind and above the followed member, looking where it looks.
function followMember() {
  const id = document.getElementById('follow').value;
  const entry = members.get(id);
  if (!entry) return;
  const m = entry.message;
  const eye = new THREE.Vector3(...m.eye);
  const forward = new THREE.Vector3(...m.forward);
  camera.position.copy(eye).addScaledVector(forward, -1.5).add(new THREE.Vector3(0, 0, 0.8));
  controls.target.copy(eye).addScaledVector(forward, 3);
  controls.update();
}

function onText(message) {
  const following = document.getElementById('follow').value !== '';
  if (message.type === 'camera' && !params.has('free') && !following) {
    camera.fov = message.fov_y_deg;
    camera.position.set(...message.eye);
    controls.target.set(...message.target);
    camera.updateProjectionMatrix();
    controls.update();
  } else if (message.type === 'members') {
    onMembers(message.members);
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
document.getElementById('follow').addEventListener('change', followMember);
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
