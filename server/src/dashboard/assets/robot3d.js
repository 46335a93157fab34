// The 3D view: the robot built from its URDF (boxes, cylinders and spheres as the URDF's
// primitive geometry; meshes as small boxes), moved by the live joint values.
import {
  Scene, PerspectiveCamera, WebGLRenderer, Group, Mesh, BoxGeometry, CylinderGeometry, SphereGeometry,
  MeshStandardMaterial, AmbientLight, DirectionalLight, GridHelper, Vector3, Quaternion, Euler,
} from './vendor/three.min.js';

const nums = (text, fallback) => (text ? text.trim().split(/\s+/).map(Number) : fallback);

function applyOrigin(object, origin) {
  const xyz = nums(origin?.getAttribute('xyz'), [0, 0, 0]);
  const rpy = nums(origin?.getAttribute('rpy'), [0, 0, 0]);
  object.position.set(xyz[0], xyz[1], xyz[2]);
  // URDF rpy: fixed axes X, then Y, then Z, i.e. R = Rz(yaw) Ry(pitch) Rx(roll).
  object.quaternion.setFromEuler(new Euler(rpy[0], rpy[1], rpy[2], 'ZYX'));
}

function geometryOf(node) {
  const box = node.querySelector('box');
  if (box) { const [x, y, z] = nums(box.getAttribute('size'), [0.05, 0.05, 0.05]); return new BoxGeometry(x, y, z); }
  const cylinder = node.querySelector('cylinder');
  if (cylinder) {
    const r = Number(cylinder.getAttribute('radius')), l = Number(cylinder.getAttribute('length'));
    const geometry = new CylinderGeometry(r, r, l, 20);
    geometry.rotateX(Math.PI / 2); // URDF cylinders lie along z, three.js's along y.
    return geometry;
  }
  const sphere = node.querySelector('sphere');
  if (sphere) return new SphereGeometry(Number(sphere.getAttribute('radius')), 20, 14);
  return new BoxGeometry(0.02, 0.02, 0.02);
}

export class RobotView {
  constructor(canvas, urdfText) {
    this.canvas = canvas;
    this.renderer = new WebGLRenderer({ canvas, antialias: true, preserveDrawingBuffer: true });
    this.renderer.setClearColor(0x0d1014);
    this.scene = new Scene();
    this.camera = new PerspectiveCamera(40, canvas.width / canvas.height, 0.01, 20);
    this.camera.up.set(0, 0, 1);
    this.camera.position.set(1.6, 1.0, 1.55);
    this.camera.lookAt(new Vector3(0, 0, 1.05));
    this.scene.add(new AmbientLight(0xffffff, 0.7));
    const light = new DirectionalLight(0xffffff, 1.6);
    light.position.set(2, 1, 3);
    this.scene.add(light);
    const grid = new GridHelper(2, 20, 0x3a4350, 0x222a33);
    grid.position.z = 0;
    grid.rotation.x = Math.PI / 2;
    this.scene.add(grid);
    this.joints = new Map(); // name -> {motion, axis, type}
    this.build(new DOMParser().parseFromString(urdfText, 'application/xml'));
    this.render();
  }

  build(doc) {
    const materials = new Map();
    const material = (name) => {
      if (!materials.has(name)) {
        const color = doc.querySelector(`robot > material[name="${name}"] > color`);
        const rgba = nums(color?.getAttribute('rgba'), [0.7, 0.72, 0.76, 1]);
        materials.set(name, new MeshStandardMaterial({ color: (Math.round(rgba[0] * 255) << 16) | (Math.round(rgba[1] * 255) << 8) | Math.round(rgba[2] * 255), roughness: 0.6, metalness: 0.1 }));
      }
      return materials.get(name);
    };
    const links = new Map();
    for (const link of doc.querySelectorAll('robot > link')) {
      const group = new Group();
      group.name = link.getAttribute('name');
      for (const visual of link.querySelectorAll(':scope > visual')) {
        const mesh = new Mesh(geometryOf(visual.querySelector('geometry')), material(visual.querySelector('material')?.getAttribute('name') ?? 'grey'));
        applyOrigin(mesh, visual.querySelector('origin'));
        group.add(mesh);
      }
      links.set(group.name, group);
    }
    const children = new Set();
    for (const joint of doc.querySelectorAll('robot > joint')) {
      const parent = links.get(joint.querySelector('parent')?.getAttribute('link'));
      const child = links.get(joint.querySelector('child')?.getAttribute('link'));
      if (!parent || !child) continue;
      const frame = new Group();
      applyOrigin(frame, joint.querySelector('origin'));
      const motion = new Group();
      frame.add(motion);
      motion.add(child);
      parent.add(frame);
      children.add(child.name);
      const axis = new Vector3(...nums(joint.querySelector('axis')?.getAttribute('xyz'), [1, 0, 0])).normalize();
      this.joints.set(joint.getAttribute('name'), { motion, axis, type: joint.getAttribute('type') });
    }
    for (const [name, group] of links) if (!children.has(name)) this.scene.add(group);
  }

  setJoints(samples) {
    const q = new Quaternion();
    for (const sample of samples) {
      const joint = this.joints.get(sample.name);
      if (!joint || !isFinite(sample.position)) continue;
      if (joint.type === 'prismatic') joint.motion.position.copy(joint.axis).multiplyScalar(sample.position);
      else if (joint.type !== 'fixed') joint.motion.quaternion.copy(q.setFromAxisAngle(joint.axis, sample.position));
    }
    this.render();
  }

  render() {
    this.renderer.render(this.scene, this.camera);
  }
}
