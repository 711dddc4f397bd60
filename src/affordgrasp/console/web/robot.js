// The robot's model in the console's 3D view: ARMAR-6's URDF as the server makes it from the
// armar package (/robot/armar6.urdf, its meshes under /robot/mesh/: console/_robot_model.py),
// built by urdf-loader and posed by each `robot` message (the platform's odometry, every body
// joint by its URDF name). Every file is fetched with the token, through a LoadingManager.
import * as THREE from 'three';
import URDFLoader from 'urdf-loader';
import { OBJLoader } from 'three/addons/loaders/OBJLoader.js';
import { STLLoader } from 'three/addons/loaders/STLLoader.js';

export const ROBOT_COLOUR = 0x7c6f9b; // a muted violet-grey: not the cloud's colours, nor a hand's
const ROBOT_OPACITY = 0.75; // the cloud behind an arm stays in sight
const URDF_URL = '/robot/armar6.urdf';

/** ARMAR-6 drawn in the robot (odometry) frame: add `group` to it, call `show(m)` with each
 * robot message (it stays hidden until the first). `loaded` turns true once every mesh is in;
 * `error` says why it is not. Each link is drawn in one neutral colour (the server's meshes are
 * the thin collision ones, untextured). */
export class RobotView {
  /** `token`: percent-encoded, for every fetch; `onError(text)`: told when the model fails. */
  constructor(token, onError = () => {}) {
    this.group = new THREE.Group();
    this.group.name = 'robot';
    this.group.visible = false; // until the first robot message: no pose is better than a made-up one
    this.model = null;
    this.loaded = false;
    this.error = null;
    this.latest = null; // the last message shown (or to show once loaded)
    this.material = new THREE.MeshLambertMaterial({
      color: ROBOT_COLOUR, transparent: true, opacity: ROBOT_OPACITY,
    });
    const manager = new THREE.LoadingManager();
    // A module's fetches drop the page's query: the token goes onto every URL.
    manager.setURLModifier((url) => `${url}${url.includes('?') ? '&' : '?'}token=${token}`);
    manager.onLoad = () => { if (this.model) this.loaded = true; };
    const fail = (text) => {
      text = text.replace(/token=[^&\s'"]*/g, 'token=…'); // the log is no place for the token
      if (this.error !== null) return; // the first failure says it
      this.error = text;
      onError(text);
    };
    manager.onError = (url) => fail(`the robot's model: could not load ${url.split('?')[0]}`);
    const loader = new URDFLoader(manager);
    loader.loadMeshCb = (path, mgr, _material, done) => this._mesh(path, mgr, done);
    loader.load(URDF_URL, (model) => {
      // The view shows what the encoders read: never clamped to the URDF's limits.
      for (const joint of Object.values(model.joints)) joint.ignoreLimits = true;
      this.model = model;
      this.group.add(model);
      if (this.latest) this.show(this.latest);
    }, undefined, (e) => fail(`the robot's model did not load: ${e}`));
  }

  /** One mesh of the URDF: the server's STLs, and OBJs for the rigid hands. */
  _mesh(path, manager, done) {
    const fail = (err) => done(null, err);
    if (/\.stl$/i.test(path)) {
      new STLLoader(manager).load(path, (g) => done(new THREE.Mesh(g, this.material)), undefined, fail);
    } else if (/\.obj$/i.test(path)) {
      new OBJLoader(manager).load(path, (obj) => {
        obj.traverse((o) => { if (o.isMesh) o.material = this.material; });
        done(obj);
      }, undefined, fail);
    } else {
      fail(new Error(`no loader for ${path}`));
    }
  }

  /** Pose the model as the robot message says: its root (the URDF's robot frame) at the
   * platform's odometry, each joint at its measured value. */
  show(m) {
    this.latest = m;
    if (!this.model) return;
    this.group.visible = true;
    const [x, y, yaw] = m.base;
    this.model.position.set(x, y, 0);
    this.model.rotation.set(0, 0, yaw);
    for (const [name, value] of Object.entries(m.joints)) this.model.setJointValue(name, value);
  }

  /** Where `point` (m, in link `link`'s frame) is in the frame `this.group` hangs in
   * (the robot frame), as [x, y, z]; null before the model is in or for an unknown link. */
  pointOf(link, point = [0, 0, 0]) {
    const l = this.model && this.model.links[link];
    if (!l) return null;
    this.group.updateWorldMatrix(true, true);
    const p = l.localToWorld(new THREE.Vector3(...point));
    this.group.parent.worldToLocal(p);
    return [p.x, p.y, p.z];
  }
}
