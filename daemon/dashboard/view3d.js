// The live 3-D view: the rig's URDF (GET /v1/urdf, links as the simple shapes motiond urdf
// writes) drawn with three.js and urdf-loader, posed by the joint values it is given.

import * as THREE from 'three';
import { OrbitControls } from 'three/examples/jsm/controls/OrbitControls.js';
import URDFLoader from './vendor/urdf-loader/src/URDFLoader.js';

/** Whether this browser can draw WebGL at all (headless without a GPU may not). */
function webglAvailable() {
  try {
    const canvas = document.createElement('canvas');
    return !!(canvas.getContext('webgl2') || canvas.getContext('webgl'));
  } catch {
    return false;
  }
}

const LINK_COLOURS = [0x546e7a, 0x1e88e5, 0xfb8c00, 0x43a047, 0x8e24aa, 0xe53935, 0x00897b, 0x6d4c41];

export class RigView {
  /**
   * @param {HTMLElement} container where the canvas goes (#view3d)
   * @param {(ms: number) => void} onFrame called after each frame drawn with performance.now()
   */
  constructor(container, onFrame) {
    this.container = container;
    this.onFrame = onFrame;
    this.robot = null;
    this.dirty = true;
    this.available = webglAvailable();
    if (!this.available) return;
    this.renderer = new THREE.WebGLRenderer({ antialias: true, preserveDrawingBuffer: true });
    this.renderer.setPixelRatio(Math.min(2, window.devicePixelRatio || 1));
    container.appendChild(this.renderer.domElement);
    this.scene = new THREE.Scene();
    this.scene.background = new THREE.Color(0xf2f4f7);
    this.camera = new THREE.PerspectiveCamera(40, 1, 0.005, 50);
    this.camera.up.set(0, 0, 1); // URDF is z-up
    this.camera.position.set(0.6, -0.6, 0.45);
    this.scene.add(new THREE.HemisphereLight(0xffffff, 0x8899aa, 2.2));
    const sun = new THREE.DirectionalLight(0xffffff, 2.0);
    sun.position.set(1, -2, 3);
    this.scene.add(sun);
    const grid = new THREE.GridHelper(2, 40, 0x99a3ad, 0xd0d5db);
    grid.rotation.x = Math.PI / 2; // the floor is the URDF's x-y plane
    this.scene.add(grid);
    this.scene.add(new THREE.AxesHelper(0.1));
    this.controls = new OrbitControls(this.camera, this.renderer.domElement);
    this.controls.addEventListener('change', () => {
      this.dirty = true;
    });
    this.controls.addEventListener('start', () => {
      this.aimed = true; // the user's view from now on
    });
    new ResizeObserver(() => this.resize()).observe(container);
    this.resize();
    const loop = () => {
      if (this.dirty) {
        this.dirty = false;
        this.renderer.render(this.scene, this.camera);
        this.onFrame(performance.now());
      }
      requestAnimationFrame(loop);
    };
    requestAnimationFrame(loop);
  }

  resize() {
    const w = Math.max(100, this.container.clientWidth);
    const h = Math.max(160, Math.round(Math.min(w * 0.75, 480)));
    this.renderer.setSize(w, h);
    this.camera.aspect = w / h;
    this.camera.updateProjectionMatrix();
    if (!this.aimed) this.aim(); // until the user turns the view, follow the page's width
    this.dirty = true;
  }

  /** Build the rig from URDF text; returns the URDF's joint names. */
  load(urdfText) {
    if (!this.available) return [];
    // Meshes only from the daemon (GET /v1/urdf names them /v1/urdf/meshes/…, for a rig whose
    // own URDF file has them); any other name stays undrawn. Each mesh that arrives redraws.
    const manager = new THREE.LoadingManager();
    manager.onLoad = () => { this.frame(); this.dirty = true; };
    const loader = new URDFLoader(manager);
    loader.parseCollision = false;
    const fallback = loader.defaultMeshLoader.bind(loader);
    loader.loadMeshCb = (path, mgr, material, done) => {
      if (path.startsWith('/v1/urdf/meshes/')) fallback(path, mgr, material, done);
      else done(null, new Error(`mesh not served by motiond: ${path}`));
    };
    const robot = loader.parse(urdfText);
    // One colour per link, in the order of the chain, so that the links read apart.
    let k = 0;
    robot.traverse((o) => {
      if (o.isURDFLink) k += 1;
      if (o.isMesh) {
        o.material = new THREE.MeshStandardMaterial({ color: LINK_COLOURS[k % LINK_COLOURS.length], metalness: 0.1, roughness: 0.55 });
      }
    });
    if (this.robot) this.scene.remove(this.robot);
    this.robot = robot;
    this.scene.add(robot);
    this.frame();
    this.dirty = true;
    return Object.keys(robot.joints);
  }

  /**
   * Aim the camera at the whole reach of the rig: a sphere about its base as wide as the rig
   * stretched out (its size at the zero pose, when it is loaded), so every pose stays in view.
   */
  frame() {
    const box = new THREE.Box3().setFromObject(this.robot);
    if (box.isEmpty()) return;
    const reach = Math.max(0.05, box.getSize(new THREE.Vector3()).length());
    this.reach = reach;
    this.aim();
  }

  aim() {
    if (!this.reach) return;
    const radius = this.reach * 0.9;
    const vfov = (this.camera.fov * Math.PI) / 180;
    const hfov = 2 * Math.atan(Math.tan(vfov / 2) * this.camera.aspect);
    const distance = radius / Math.sin(Math.min(vfov, hfov) / 2);
    const centre = new THREE.Vector3(0, 0, this.reach * 0.1);
    this.controls.target.copy(centre);
    const direction = new THREE.Vector3(0.6, -0.75, 0.45).normalize();
    this.camera.position.copy(centre).addScaledVector(direction, distance);
    this.camera.near = distance / 100;
    this.camera.far = distance * 100;
    this.camera.updateProjectionMatrix();
    this.controls.update();
    this.dirty = true;
  }

  /** Pose the rig: `values` joint → position [rad | m]; joints it lacks are left alone. */
  pose(values) {
    if (!this.robot) return;
    for (const [name, value] of Object.entries(values)) {
      const joint = this.robot.joints[name];
      // Redraw only for a visible change (1e-4 rad or m): a still rig costs no frames.
      if (joint && Number.isFinite(value) && Math.abs((joint.angle ?? 0) - value) > 1e-4) {
        joint.setJointValue(value);
        this.dirty = true;
      }
    }
  }
}

/** Linear interpolation of a sampled trajectory (GET /v1/clips/{name}/trajectory) at `t` [s]. */
export function sampleAt(trajectory, t) {
  const times = trajectory.times;
  const n = times.length;
  const out = {};
  if (n === 0) return out;
  let i = 0;
  if (t <= times[0]) i = 0;
  else if (t >= times[n - 1]) i = n - 2;
  else {
    let lo = 0;
    let hi = n - 1;
    while (hi - lo > 1) {
      const mid = (lo + hi) >> 1;
      if (times[mid] <= t) lo = mid;
      else hi = mid;
    }
    i = lo;
  }
  const j = Math.min(n - 1, i + 1);
  const span = times[j] - times[i];
  const a = span > 0 ? Math.min(1, Math.max(0, (t - times[i]) / span)) : 0;
  trajectory.joints.forEach((name, k) => {
    out[name] = trajectory.positions[i][k] * (1 - a) + trajectory.positions[j][k] * a;
  });
  return out;
}
