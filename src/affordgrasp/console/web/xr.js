// The console in VR, through WebXR: an Enter VR button (shown only where immersive-vr is
// supported), the robot-frame `world` stood upright around the operator while presenting, and
// two controllers whose rays pick hands. The trigger on a hand chooses it (as a click does);
// A or X clears the hands (the Clear button), B or Y aborts (the Abort button): the xr-standard
// mapping of Meta's Touch controllers, buttons 4 and 5. The left controller carries the status
// (xr_panel.js). With `xr=emulate` in the page's URL, Meta's emulator IWER stands in for a
// headset (for an operator without one, and for the page's tests).
import * as THREE from 'three';
import { statusPanel } from './xr_panel.js';

// Where the operator stands in VR: beside the known source box on the robot's left (the box's
// +y side), facing it, the box's near half within arm's reach, the robot to the right and the
// target box beyond it; floor height. Before the first look (no box known yet), where that is
// for the simulated cell's box.
const STANDOFF_M = 0.47; // from the box's side wall to the operator's feet
const NO_BOX_STANCE = { at: new THREE.Vector3(0.66, 0.85, 0), facing: new THREE.Vector3(0, -1, 0) };

/** The stance beside `box` (a BoxRecord: centre, size, yaw, robot frame), or the default. */
export function stanceOf(box) {
  if (!box) return NO_BOX_STANCE;
  const [cx, cy] = box.center;
  const side = box.size[1] / 2 + STANDOFF_M;
  const c = Math.cos(box.yaw), s = Math.sin(box.yaw);
  // The box's own +y axis in the robot frame is (-sin yaw, cos yaw).
  return {
    at: new THREE.Vector3(cx - s * side, cy + c * side, 0),
    facing: new THREE.Vector3(s, -c, 0),
  };
}
const BUTTON = { clear: 4, abort: 5 }; // xr-standard indices on Touch: A/X = 4, B/Y = 5
const RAY_M = 3; // length of a controller's ray that hits nothing
const EMULATED_PITCH = -0.6; // rad: the emulated headset looks down at the box, as one at a table
const RAY_COLOUR = 0xe5e7eb; // on a hand, the ray takes the hand's colour

/** The rotation (robot frame -> local-floor, y up) and offset that put the operator at
 * `stance`: their right is scene +x, up +y, forward -z. */
function worldPoseInFloor(stance) {
  const up = new THREE.Vector3(0, 0, 1);
  const forward = stance.facing.clone().setZ(0).normalize();
  const right = new THREE.Vector3().crossVectors(forward, up);
  const m = new THREE.Matrix4().set(
    right.x, right.y, right.z, 0,
    up.x, up.y, up.z, 0,
    -forward.x, -forward.y, -forward.z, 0,
    0, 0, 0, 1,
  );
  const quaternion = new THREE.Quaternion().setFromRotationMatrix(m);
  const position = stance.at.clone().applyQuaternion(quaternion).negate();
  return { position, quaternion };
}

/** A controller's visible ray: a line along its -z, cut where it meets a hand. */
function rayOf() {
  const g = new THREE.BufferGeometry().setFromPoints([new THREE.Vector3(), new THREE.Vector3(0, 0, -1)]);
  const line = new THREE.Line(g, new THREE.LineBasicMaterial({ color: RAY_COLOUR }));
  line.scale.z = RAY_M;
  line.frustumCulled = false;
  return line;
}

/** Meta's WebXR emulator (IWER, a Quest 3 with Touch controllers) over navigator.xr, or null
 * unless the page's URL asks for it with `xr=emulate`. Installed before anything asks
 * navigator.xr what it supports. */
async function emulatorIfAsked(log) {
  if (new URLSearchParams(location.search).get('xr') !== 'emulate') return null;
  try {
    const { XRDevice, metaQuest3 } = await import('iwer');
    const device = new XRDevice(metaQuest3);
    device.quaternion.set(Math.sin(EMULATED_PITCH / 2), 0, 0, Math.cos(EMULATED_PITCH / 2));
    device.installRuntime({ forceInstall: true });
    // The emulator draws the session over the whole window: the status line and the side
    // panel (log, buttons, Exit VR) stay above it.
    document.body.classList.add('xr-emulated');
    return device;
  } catch (e) {
    log('refused', `the WebXR emulator did not load: ${e}`);
    return null;
  }
}

/**
 * VR for the page. `page` gives what it shares: renderer, scene, camera, controls (the
 * OrbitControls, whose camera is put back after a session), world (the robot-frame group),
 * box() (the known source box of the latest offer, or null), hands (the group of offered hands and pulls; each one's userData has its id and its pick
 * box, which takes the clicks and the rays), describe(id) (what the operator is told of one,
 * pointing at it), and the operator's commands choose(id), clear() and abort(), and
 * log(cls, text). Returns `update()`, to call in the animation loop before
 * rendering (it polls the controllers' buttons), and `debug`, for the page's tests.
 */
export function installXR(page) {
  const { renderer, scene, camera, controls, world, hands } = page;
  renderer.xr.enabled = true;
  const button = document.getElementById('xr');
  const raycaster = new THREE.Raycaster();
  const panel = statusPanel();
  // For the page's tests: the emulated device (with xr=emulate), whether immersive-vr is
  // supported once known, which hand each controller's ray is on (by handedness), and what the
  // left controller's status panel shows (null when it is on no controller).
  const debug = {
    xrDevice: null,
    supported: null,
    aimedAt: () => Object.fromEntries(controllers.filter((c) => c.userData.source)
      .map((c) => [c.userData.source.handedness, c.userData.hovered])),
    panelText: () => (panel.mesh.parent ? panel.text() : null),
  };

  /** The hand (or pull) the controller's ray meets first (its pick box), and how far, or null.
   * Only those shown: the manual mode hides the hands, as a click cannot reach them there. */
  function aimed(controller) {
    raycaster.setFromXRController(controller);
    const picks = hands.children.filter((h) => h.visible).map((h) => h.userData.pick);
    const hit = raycaster.intersectObjects(picks, false)[0];
    return hit ? { hand: hit.object.parent, distance: hit.distance } : null;
  }

  const controllers = [0, 1].map((i) => {
    const controller = renderer.xr.getController(i);
    // source: the XRInputSource while connected; pressed: its buttons at the last frame.
    controller.userData = { source: null, hovered: null, pressed: [] };
    controller.add(rayOf()); // children[0]
    controller.add(new THREE.Mesh( // where the controller is: a small grey stick along the ray
      new THREE.BoxGeometry(0.025, 0.025, 0.1).translate(0, 0, 0.05),
      new THREE.MeshLambertMaterial({ color: 0x9ca3af }),
    ));
    controller.addEventListener('connected', (e) => {
      controller.userData.source = e.data;
      if (e.data.handedness === 'left') controller.add(panel.mesh);
    });
    controller.addEventListener('disconnected', () => {
      controller.userData.source = null;
      controller.remove(panel.mesh);
    });
    controller.addEventListener('select', () => {
      const hit = aimed(controller);
      if (hit === null) return;
      page.choose(hit.hand.userData.id);
      pulse(controller.userData.source);
    });
    scene.add(controller);
    return controller;
  });

  /** A short buzz of the controller that chose, where it has a vibration motor. */
  function pulse(source) {
    try {
      source?.gamepad?.hapticActuators?.[0]?.pulse?.(0.6, 60)?.catch?.(() => {});
    } catch { /* no buzz, no harm */ }
  }

  /** Each frame while presenting: the rays cut at the hand they meet (said on the panel), and
   * the buttons' presses (a button acts once as it goes down, not for as long as it is held). */
  function update() {
    if (!renderer.xr.isPresenting) return;
    const pointing = [];
    for (const c of controllers) {
      const hit = c.userData.source === null ? null : aimed(c);
      const ray = c.children[0];
      c.userData.hovered = hit ? hit.hand.userData.id : null;
      if (hit) pointing.push(page.describe(hit.hand.userData.id));
      ray.scale.z = hit ? hit.distance : RAY_M;
      // The target's colour: that of its first mesh (a hand's finger, a pull's arrow head).
      ray.material.color.set(hit ? hit.hand.getObjectByProperty('isMesh', true).material.color : RAY_COLOUR);
      const gamepad = c.userData.source?.gamepad;
      if (!gamepad) continue;
      const now = gamepad.buttons.map((b) => b.pressed);
      const went = (i) => now[i] && !c.userData.pressed[i];
      if (went(BUTTON.clear)) page.clear();
      if (went(BUTTON.abort)) page.abort();
      c.userData.pressed = now;
    }
    panel.update(pointing.join('; '));
  }

  // While presenting, the robot frame stands upright (z up -> y up) around the operator; the
  // desktop view (world and camera) comes back as it was after the session.
  let saved = null;
  renderer.xr.addEventListener('sessionstart', () => {
    saved = {
      world: [world.position.clone(), world.quaternion.clone()],
      camera: [camera.position.clone(), camera.quaternion.clone()],
    };
    const pose = worldPoseInFloor(stanceOf(page.box()));
    world.position.copy(pose.position);
    world.quaternion.copy(pose.quaternion);
    controls.enabled = false;
    button.textContent = 'Exit VR';
    page.log('vr', 'entered VR: trigger on a hand chooses it, A/X clears, B/Y aborts');
  });
  renderer.xr.addEventListener('sessionend', () => {
    if (saved) {
      world.position.copy(saved.world[0]);
      world.quaternion.copy(saved.world[1]);
      camera.position.copy(saved.camera[0]);
      camera.quaternion.copy(saved.camera[1]);
      saved = null;
    }
    controls.enabled = true;
    controls.update();
    button.textContent = 'Enter VR';
    page.log('vr', 'left VR');
  });

  async function toggle() {
    const session = renderer.xr.getSession();
    if (session) { await session.end(); return; }
    try {
      const s = await navigator.xr.requestSession('immersive-vr', { optionalFeatures: ['local-floor'] });
      await renderer.xr.setSession(s);
    } catch (e) {
      page.log('refused', `VR did not start: ${e.message ?? e}`);
    }
  }

  (async () => {
    debug.xrDevice = await emulatorIfAsked(page.log);
    const supported = navigator.xr ? await navigator.xr.isSessionSupported('immersive-vr').catch(() => false) : false;
    button.hidden = !supported;
    button.onclick = toggle;
    debug.supported = supported;
  })();

  return { update, debug };
}
