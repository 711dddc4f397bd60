// The operator console's page: the robot's point cloud, the robot itself (robot.js) and the
// offered grasps in a three.js view, the operator's commands over the websocket (/ws). Messages
// are those of console/_messages.py (their JSON schema is /schema.json); poses are in the robot
// frame (z up), metres, wxyz.
import * as THREE from 'three';
import { OrbitControls } from 'three/addons/controls/OrbitControls.js';
import { cameraPanel } from './manual.js';
import { RobotView } from './robot.js';
import { installXR } from './xr.js';

const TOKEN = document.querySelector('meta[name="console-token"]').content; // percent-encoded
const BACKGROUND = 0x16181d;
const COLOURS = { green: 0x22c55e, red: 0xef4444, unlabelled: 0xfacc15, pull: 0xf97316 };
const FINGER = { thick: 0.012, deep: 0.02, long: 0.05 }; // m: a simple parallel hand
const CLICK_SLOP_PX = 5; // a pointer that moved more than this dragged the view, did not click

const $ = (id) => document.getElementById(id);
const view = $('view');

// --- the 3D view ----------------------------------------------------------------------------

THREE.Object3D.DEFAULT_UP.set(0, 0, 1);
// preserveDrawingBuffer: what is drawn can be read back (the page's tests count its pixels).
const renderer = new THREE.WebGLRenderer({ antialias: true, preserveDrawingBuffer: true });
renderer.setPixelRatio(window.devicePixelRatio);
renderer.setClearColor(BACKGROUND);
view.appendChild(renderer.domElement);
const scene = new THREE.Scene();
// Everything drawn in the robot (odometry) frame hangs from `world`: the scene's frame outside
// VR. A VR session (y up) turns it to stand upright around the operator.
const world = new THREE.Group();
scene.add(world);
const camera = new THREE.PerspectiveCamera(50, 1, 0.01, 50);
// Behind the robot's right shoulder and above it, looking ahead and down past its head.
camera.position.set(-1.0, -1.7, 2.4);
const controls = new OrbitControls(camera, renderer.domElement);
controls.target.set(0.8, 0, 0.8);
controls.update();
scene.add(new THREE.AmbientLight(0xffffff, 1.5));
const sun = new THREE.DirectionalLight(0xffffff, 1.5);
sun.position.set(1, -1, 3);
scene.add(sun);
world.add(new THREE.AxesHelper(0.2)); // the robot frame's origin
const floor = new THREE.GridHelper(4, 40, 0x4b5563, 0x2e333b); // the floor, 10 cm cells
floor.rotation.x = Math.PI / 2; // into the robot frame's xy plane
world.add(floor);

const cloudMaterial = new THREE.PointsMaterial({ size: 0.012, vertexColors: true });
const cloud = new THREE.Points(new THREE.BufferGeometry(), cloudMaterial);
cloud.frustumCulled = false;
world.add(cloud);
const hands = new THREE.Group();
world.add(hands);
// The source box the robot knows (the offer's), outlined: the cloud shows what the camera sees
// of it, this where it is.
const boxOutline = new THREE.LineSegments(
  new THREE.EdgesGeometry(new THREE.BoxGeometry(1, 1, 1)),
  new THREE.LineBasicMaterial({ color: 0x93c5fd, transparent: true, opacity: 0.6 }),
);
boxOutline.visible = false;
world.add(boxOutline);

function showBox(b) {
  boxOutline.position.set(...b.center);
  boxOutline.scale.set(...b.size);
  boxOutline.rotation.set(0, 0, b.yaw);
  boxOutline.visible = true;
}
// ARMAR-6 in its measured pose; a model that cannot load (no armar package) is said in the log.
const robot = new RobotView(TOKEN, (text) => logLine('refused', text));
world.add(robot.group);

function resize() {
  const w = view.clientWidth, h = view.clientHeight;
  renderer.setSize(w, h, false);
  camera.aspect = w / Math.max(h, 1);
  camera.updateProjectionMatrix();
}
new ResizeObserver(resize).observe(view);
resize();
// In VR the headset drives the camera (renderer.xr); xr.update polls the controllers' buttons.
const xr = installXR({
  renderer, scene, camera, controls, world, hands, describe, choose, clear, abort, log: logLine,
  box: () => offer?.box ?? null,
});
let frames = 0; // drawn so far
// The frame count when the view was pointed at the first cloud (once: the operator moves it
// after), null before.
let framedAt = null;
renderer.setAnimationLoop(() => {
  if (!renderer.xr.isPresenting) controls.update();
  xr.update();
  renderer.render(scene, camera);
  frames++;
});

/** The binary cloud that follows a `cloud` message: n int16 mm xyz, then n uint8 RGB. */
function showCloud(announced, buffer) {
  const n = announced.points;
  if (buffer.byteLength !== 9 * n) {
    logLine('refused', `a cloud of ${n} points should be ${9 * n} bytes, got ${buffer.byteLength}`);
    return;
  }
  const mm = new Int16Array(buffer, 0, 3 * n);
  const xyz = new Float32Array(3 * n);
  for (let i = 0; i < 3 * n; i++) xyz[i] = mm[i] / 1000;
  const rgb = new Uint8Array(buffer.slice(6 * n));
  const g = new THREE.BufferGeometry();
  g.setAttribute('position', new THREE.BufferAttribute(xyz, 3));
  g.setAttribute('color', new THREE.BufferAttribute(rgb, 3, true));
  g.computeBoundingSphere();
  cloud.geometry.dispose();
  cloud.geometry = g;
  cloudMaterial.size = 1.2 * announced.voxel;
  if (framedAt === null && n > 0) {
    framedAt = frames;
    const c = g.boundingSphere.center;
    controls.target.copy(c);
    camera.position.set(c.x + 0.2, c.y - 1.2, c.z + 1.0); // from the robot's right, clear of it
    controls.update();
  }
}

/** A hand at the affordance: palm behind the grasp centre, two fingers opened to its width
 * (approach along its z, closing along x), and an unseen box around it that takes the clicks. */
function handOf(a) {
  const colour = a.green === true ? COLOURS.green : a.green === false ? COLOURS.red : COLOURS.unlabelled;
  // A red hand is see-through: the objects and the green hands stay in sight behind it.
  const red = a.green === false;
  const material = new THREE.MeshLambertMaterial({
    color: colour, transparent: red, opacity: red ? 0.35 : 1, depthWrite: !red,
  });
  const hand = new THREE.Group();
  const { thick, deep, long } = FINGER;
  for (const side of [-1, 1]) {
    const finger = new THREE.Mesh(new THREE.BoxGeometry(thick, deep, long), material);
    finger.position.set(side * (a.width / 2 + thick / 2), 0, -long / 2 + 0.01);
    hand.add(finger);
  }
  const palm = new THREE.Mesh(new THREE.BoxGeometry(a.width + 2 * thick, deep * 1.5, thick), material);
  palm.position.set(0, 0, -long + 0.01 - thick / 2);
  hand.add(palm);
  const pick = new THREE.Mesh(
    new THREE.BoxGeometry(a.width + 2 * thick, deep * 1.5, long + thick),
    new THREE.MeshBasicMaterial({ transparent: true, opacity: 0, depthWrite: false }),
  );
  pick.position.set(0, 0, -long / 2 + 0.01 - thick / 2);
  hand.add(pick);
  hand.position.set(...a.position);
  const [w, x, y, z] = a.quaternion;
  hand.quaternion.set(x, y, z, w);
  hand.userData = { id: a.id, kind: 'hand', affordance: a, pick };
  hand.visible = handVisible(hand);
  return hand;
}

/** Whether a hand is shown: none in the manual mode (its grasp is the operator's line), red
 * ones only when asked for. Pulls always. */
function handVisible(h) {
  if (h.userData.kind !== 'hand') return true;
  return mode !== 'manual' && (h.userData.affordance.green !== false || $('show-red').checked);
}

function refreshVisibility() {
  for (const h of hands.children) h.visible = handVisible(h);
}

/** What the operator is told of the hand or pull with id `id`, pointing at it. */
function describe(id) {
  const h = hands.children.find((c) => c.userData.id === id);
  if (!h) return '';
  if (h.userData.kind === 'pull') {
    const p = h.userData.pull;
    return `pull ${p.id}: the ${p.arm} arm's ${p.tool} drags it ${(100 * p.distance).toFixed(0)} cm`;
  }
  const a = h.userData.affordance;
  const wide = `${(100 * a.width).toFixed(1)} cm wide`;
  if (a.green === true) return `affordance ${a.id}: ${a.arm} arm, ${wide}`;
  if (a.green === false) return `affordance ${a.id} (red): ${a.reason}`;
  return `affordance ${a.id}: ${wide}, not labelled`;
}

/** A pull the robot offers (beyond the paper): a pad where the open hand presses on the
 * object, an arrow as far as it drags it, and an unseen ball around the pad for the clicks. */
function pullOf(p) {
  const g = new THREE.Group();
  const from = new THREE.Vector3(...p.contact);
  const dir = new THREE.Vector3(...p.direction).normalize();
  g.add(new THREE.ArrowHelper(dir, from, Math.max(p.distance, 0.04), COLOURS.pull, 0.03, 0.02));
  const pad = new THREE.Mesh(
    new THREE.CylinderGeometry(0.025, 0.025, 0.008, 20),
    new THREE.MeshLambertMaterial({ color: COLOURS.pull }),
  );
  pad.rotation.x = Math.PI / 2; // its axis up, the robot frame's z
  pad.position.copy(from);
  g.add(pad);
  const pick = new THREE.Mesh(
    new THREE.SphereGeometry(0.04, 12, 8),
    new THREE.MeshBasicMaterial({ transparent: true, opacity: 0, depthWrite: false }),
  );
  pick.position.copy(from);
  g.add(pick);
  g.userData = { id: p.id, kind: 'pull', pull: p, pick };
  return g;
}

/** The offer's hands and pulls (only `keep`'s, while it is executed); none for null. */
function showHands(o, keep = null) {
  for (const h of [...hands.children]) {
    hands.remove(h);
    h.traverse((c) => c.geometry && c.geometry.dispose());
  }
  if (o === null) return;
  for (const a of o.affordances) if (keep === null || a.id === keep) hands.add(handOf(a));
  for (const p of o.pulls) if (keep === null || p.id === keep) hands.add(pullOf(p));
}

const raycaster = new THREE.Raycaster();
/** The id of the hand under the client pixel (x, y), or null. */
function pickAt(x, y) {
  const r = renderer.domElement.getBoundingClientRect();
  const ndc = new THREE.Vector2(((x - r.left) / r.width) * 2 - 1, -((y - r.top) / r.height) * 2 + 1);
  raycaster.setFromCamera(ndc, camera);
  const picks = hands.children.filter((h) => h.visible).map((h) => h.userData.pick);
  const hit = raycaster.intersectObjects(picks, false)[0];
  return hit ? hit.object.parent.userData.id : null;
}

let down = null;
renderer.domElement.addEventListener('pointerdown', (e) => { down = [e.clientX, e.clientY]; });
// Pointing at a hand or pull says what it is (a red one: why it is red).
renderer.domElement.addEventListener('pointermove', (e) => {
  const tip = $('tip');
  const id = down ? null : pickAt(e.clientX, e.clientY);
  tip.hidden = id === null;
  if (id === null) return;
  const r = view.getBoundingClientRect();
  tip.textContent = describe(id);
  tip.style.left = `${e.clientX - r.left + 14}px`;
  tip.style.top = `${e.clientY - r.top + 14}px`;
});
renderer.domElement.addEventListener('pointerleave', () => { $('tip').hidden = true; });
renderer.domElement.addEventListener('pointerup', (e) => {
  if (!down) return;
  const moved = Math.hypot(e.clientX - down[0], e.clientY - down[1]);
  down = null;
  if (moved > CLICK_SLOP_PX) return;
  const id = pickAt(e.clientX, e.clientY);
  if (id !== null) choose(id);
});

// --- the operator's commands (the buttons, a click, and in VR the controllers) --------------

function choose(id) {
  chosen = id;
  send({ type: 'choose', id });
}
function clear() { showHands(null); send({ type: 'clear' }); }
function abort() { send({ type: 'abort' }); }

// --- the link -------------------------------------------------------------------------------

let ws = null;
let lastMessage = null; // performance.now() of the last message received
// The server's clock (time.time(), s) as of a local instant: the ages shown are in its time,
// whatever this machine's clock says.
let serverWall = null; // [wall, performance.now()]
const QUIET_S = 5; // the server's heartbeat comes every 2 s: a link this quiet is in trouble
let pendingCloud = null; // the `cloud` announcement whose binary message comes next
let offer = null;
let mode = null;
// Every execution phase the page was told of: a phase may come and go within one task when the
// page is slow (a VR frame in software), so its tests ask this rather than poll the status.
const executionPhasesSeen = new Set();
let chosen = null;
let retry = 500;

function connect() {
  const scheme = location.protocol === 'https:' ? 'wss' : 'ws';
  ws = new WebSocket(`${scheme}://${location.host}/ws?token=${TOKEN}`);
  ws.binaryType = 'arraybuffer';
  ws.onopen = () => { retry = 500; linkOpen = true; lastMessage = performance.now(); };
  ws.onmessage = (e) => {
    lastMessage = performance.now();
    if (e.data instanceof ArrayBuffer) {
      if (pendingCloud) showCloud(pendingCloud, e.data);
      pendingCloud = null;
      return;
    }
    receive(JSON.parse(e.data));
  };
  ws.onclose = () => {
    linkOpen = false;
    setLink('reconnecting', false);
    setTimeout(connect, retry);
    retry = Math.min(retry * 2, 5000);
  };
}

function send(message) {
  if (ws && ws.readyState === WebSocket.OPEN) ws.send(JSON.stringify(message));
  else logLine('refused', `not connected: ${message.type} not sent`);
}

function receive(m) {
  switch (m.type) {
    case 'hello': break;
    case 'offer':
      offer = m;
      showBox(m.box);
      camera2d.showOffer(m);
      chosen = m.chosen;
      showHands(m);
      $('st-offer').textContent = `look ${m.look}: ${m.affordances.length} hands` +
        (m.pulls.length ? `, ${m.pulls.length} pull${m.pulls.length === 1 ? '' : 's'}` : '') +
        (m.awaiting ? ', waiting for your choice' : '');
      break;
    case 'state':
      serverWall = [m.link.wall, performance.now()];
      if (m.execution_phase) executionPhasesSeen.add(m.execution_phase);
      $('st-mode').textContent = m.mode;
      $('mode').value = m.mode;
      camera2d.setMode(m.mode);
      mode = m.mode;
      refreshVisibility();
      $('st-phase').textContent = m.execution_phase ? `${m.phase} (${m.execution_phase})` : m.phase;
      $('st-pending').textContent = m.pending ? `${m.pending} at the next decision` : '';
      if (m.phase === 'executing' && offer) showHands(offer, chosen);
      if (m.phase === 'finished') showHands(null);
      break;
    case 'log':
      if (m.replay) { // the log so far, on (re)connecting: it replaces what is listed
        $('log').replaceChildren();
        figures = { grasps: 0, placed: 0, failed: 0, aborted: 0, pulls: 0 };
      }
      for (const e of m.entries) {
        // Each says its kind and outcome once: "look 3: ...", "execution failed: why".
        const text = e.detail.startsWith(`${e.kind} `) ? e.detail
          : e.outcome && e.detail.startsWith(e.outcome) ? `${e.kind} ${e.detail}`
            : `${e.kind}${e.outcome ? ` ${e.outcome}` : ''}: ${e.detail}`;
        logLine(e.outcome ?? e.kind, text, e.t);
        count(e);
        if (!m.replay && (e.kind === 'execution' || e.kind === 'pull')) showHands(null);
      }
      if (m.replay && robot.error) logLine('refused', robot.error); // the page's own, kept
      showFigures();
      break;
    case 'refused': logLine('refused', `refused${m.of ? ` ${m.of}` : ''}: ${m.reason}`); break;
    case 'cloud': pendingCloud = m; break;
    case 'robot': robot.show(m); break;
    default: logLine('refused', `unknown message ${m.type}`);
  }
}

// The episode's figures so far, from the log: grasp executions by outcome, and pulls.
let figures = { grasps: 0, placed: 0, failed: 0, aborted: 0, pulls: 0 };

function count(e) {
  if (e.kind === 'pull') figures.pulls++;
  if (e.kind !== 'execution') return;
  figures.grasps++;
  if (e.outcome in figures) figures[e.outcome]++;
}

function showFigures() {
  const f = figures;
  $('figures').textContent = `${f.grasps} grasp${f.grasps === 1 ? '' : 's'}: ${f.placed} placed, ` +
    `${f.failed} failed, ${f.aborted} aborted; ${f.pulls} pull${f.pulls === 1 ? '' : 's'}`;
}

function logLine(cls, text, t = null) {
  const li = document.createElement('li');
  li.className = cls;
  if (t !== null) {
    const span = document.createElement('span');
    span.className = 't';
    span.textContent = `${t.toFixed(1)} s`;
    li.appendChild(span);
  }
  li.appendChild(document.createTextNode(text));
  const log = $('log');
  log.appendChild(li);
  log.scrollTop = log.scrollHeight;
}

let linkOpen = false;

function setLink(text, good) {
  const el = $('st-link');
  el.textContent = text;
  el.className = good ? 'good' : 'bad';
}

/** The server's clock now, s, or null before it said. */
function serverNow() {
  return serverWall === null ? null : serverWall[0] + (performance.now() - serverWall[1]) / 1000;
}

// The link's state, and the age of the look shown (its cloud and hands), in the server's time.
setInterval(() => {
  if (linkOpen) {
    const quiet = lastMessage === null ? 0 : (performance.now() - lastMessage) / 1000;
    if (quiet > QUIET_S) setLink(`quiet ${quiet.toFixed(0)} s`, false);
    else setLink('connected', true);
  }
  const now = serverNow();
  $('st-age').textContent = offer === null || now === null
    ? '-' : `look ${offer.look}, ${Math.max(0, now - offer.wall).toFixed(1)} s old`;
}, 250);

const camera2d = cameraPanel({ root: $('camera'), token: TOKEN, send, log: logLine });

$('clear').onclick = clear;
$('stop').onclick = () => send({ type: 'stop' });
$('abort').onclick = abort;
// Escape aborts from anywhere on the page, as the red button does: an operator watching the
// arm should not have to find the button first.
document.addEventListener('keydown', (e) => {
  if (e.key === 'Escape' && !e.repeat) abort();
});
$('show-red').onchange = refreshVisibility;
$('mode').onchange = (e) => send({ type: 'mode', mode: e.target.value });

/** The client pixel (x, y) a scene point projects to. */
function clientPixel(p) {
  p.project(camera);
  const r = renderer.domElement.getBoundingClientRect();
  return { x: r.left + ((p.x + 1) / 2) * r.width, y: r.top + ((1 - p.y) / 2) * r.height };
}

// For the page's tests (and a curious operator's devtools): where things are on the screen.
window.console_debug = {
  scene, world, boxOutline, camera, renderer, cloud, hands, robot, pickAt,
  hands_shown: () => hands.children.filter((h) => h.userData.kind === 'hand' && h.visible)
    .map((h) => h.userData.affordance),
  pulls_shown: () => hands.children.filter((h) => h.userData.kind === 'pull').map((h) => h.userData.pull),
  /** The client pixel (x, y) of hand `id`'s grasp centre, or null when it is not shown. */
  screenOf(id) {
    const h = hands.children.find((c) => c.userData.id === id);
    if (!h) return null;
    const p = new THREE.Vector3();
    h.userData.pick.getWorldPosition(p);
    return clientPixel(p);
  },
  /** The client pixel (x, y) of the robot's link `link` (its URDF name), or null. */
  robotScreenOf(link) {
    const at = robot.pointOf(link);
    return at && clientPixel(world.localToWorld(new THREE.Vector3(...at)));
  },
  render: () => renderer.render(scene, camera),
  offer: () => offer,
  /** Whether the view has been pointed at the first cloud and drawn since: screen positions
   * taken from now on stay where they are until the operator moves the view. */
  framed: () => framedAt !== null && frames > framedAt,
  executionPhasesSeen: () => [...executionPhasesSeen],
  figures: () => ({ ...figures }),
  camera2d: camera2d.debug,
  link: () => ws,
  xr: xr.debug,
};

connect();
