// window.T: load a glTF with the toonprep plugin, pose it, frame it, render it in one of two looks:
//   'tears'  surface unlit white, hull black, background pure green, no antialiasing: the Python side counts
//            background pixels touching the surface (tests/test_three_outline.py)
//   'toon'   applyToonShading + hull, white background (comparisons with toonprep preview)
import * as THREE from 'three';
import { GLTFLoader } from 'three/addons/loaders/GLTFLoader.js';
import { ToonprepLoaderPlugin, addOutlineHull, applyToonShading } from 'toonprep-three';

const canvas = document.getElementById('view');
const params = new URLSearchParams(location.search);
const width = Number(params.get('w') || 512);
const height = Number(params.get('h') || 512);
const renderer = new THREE.WebGLRenderer({ canvas, antialias: false, preserveDrawingBuffer: true });
renderer.setPixelRatio(1);
renderer.setSize(width, height);
const scene = new THREE.Scene();
const camera = new THREE.PerspectiveCamera(35, width / height, 0.01, 100);
let state = null;

function loader(plugin) {
  const l = new GLTFLoader();
  if (plugin) l.register((parser) => new ToonprepLoaderPlugin(parser));
  return l;
}

function meshesOf(root) {
  const list = [];
  root.traverse((o) => { if (o.isMesh && !o.userData.toonprepHull) list.push(o); });
  return list;
}

window.T = {
  async load(url, opts = {}) {
    if (state) { scene.remove(state.root); state = null; }
    const gltf = await loader(opts.plugin !== false).loadAsync(url);
    const root = gltf.scene;
    scene.add(root);
    const look = opts.look || 'tears';
    let toon = null;
    if (look === 'tears') {
      scene.background = new THREE.Color(0x00ff00);
      // Flat white: the module's toon surface with diffuse max(I, 1) = 1 and no colour, texture or ramp.
      toon = applyToonShading(root, { bands: 0, ambient: 1, embeddedRamps: false });
      for (const material of toon.materials) {
        material.uniforms.baseColorFactor.value.set(1, 1, 1, 1);
        material.uniforms.hasBaseColorTexture.value = false;
        material.vertexColors = false;
      }
    } else {
      scene.background = new THREE.Color(opts.background || '#ffffff');
      toon = applyToonShading(root, opts.toon || {});
    }
    const outline = opts.outline === false ? null : addOutlineHull(root, {
      width: opts.width ?? 4, units: opts.units || 'pixels', color: look === 'tears' ? '#000000' : '#120e17',
      source: opts.source || 'auto',
    });
    const mixer = new THREE.AnimationMixer(root);
    const rest = [];  // the file's node transforms: the pose without an animation (as the previewer draws it)
    root.traverse((o) => rest.push([o, o.position.clone(), o.quaternion.clone(), o.scale.clone()]));
    state = { root, gltf, toon, outline, mixer, rest };
    const loaded = meshesOf(root).map((m) => (m.morphTargetInfluences ? [...m.morphTargetInfluences] : []));
    this.pose({});
    this.frame(opts.view || {});
    return {
      meshes: meshesOf(root).map((m) => ({ name: m.name, skinned: Boolean(m.isSkinnedMesh),
        morphs: m.morphTargetInfluences ? m.morphTargetInfluences.length : 0,
        morphChannels: Object.keys(m.geometry.morphAttributes),
        attributes: Object.keys(m.geometry.attributes),
        morphNames: m.morphTargetDictionary ? Object.keys(m.morphTargetDictionary) : [],
        morphWeights: loaded.shift() })),
      hulls: outline ? outline.hulls.length : 0,
      sources: outline ? outline.sources : [],
      animations: gltf.animations.map((a) => ({ name: a.name, duration: a.duration })),
    };
  },
  pose({ animation = null, time = 0, morph = null }) {
    const { mixer, gltf, root } = state;
    mixer.stopAllAction();
    for (const [o, position, quaternion, scale] of state.rest) {
      o.position.copy(position); o.quaternion.copy(quaternion); o.scale.copy(scale);
    }
    if (animation !== null) {
      const clip = typeof animation === 'number' ? gltf.animations[animation] : THREE.AnimationClip.findByName(gltf.animations, animation);
      const action = mixer.clipAction(clip);
      action.play();
      mixer.setTime(time);
    }
    if (morph) {
      for (const mesh of meshesOf(root)) {
        if (mesh.morphTargetInfluences) morph.forEach((w, i) => { mesh.morphTargetInfluences[i] = w; });
      }
    }
    root.updateMatrixWorld(true);
  },
  // The previewer's orbit camera (toonprep.preview.camera.orbit_camera), or an explicit eye/target.
  frame({ az = 30, el = 20, eye = null, target = null, fov = 35, near = null, far = null }) {
    camera.fov = fov;
    if (eye) {
      camera.position.set(...eye);
      camera.up.set(0, 1, 0);
      camera.lookAt(new THREE.Vector3(...target));
      camera.near = near; camera.far = far;
    } else {
      const sphere = new THREE.Box3().setFromObject(state.root, true).getBoundingSphere(new THREE.Sphere());
      const half = THREE.MathUtils.degToRad(fov) / 2;
      const halfX = Math.atan(Math.tan(half) * camera.aspect);
      const distance = 1.08 * sphere.radius / Math.sin(Math.min(half, halfX));
      const a = THREE.MathUtils.degToRad(az), e = THREE.MathUtils.degToRad(el);
      camera.position.copy(sphere.center).add(new THREE.Vector3(Math.cos(e) * Math.sin(a), Math.sin(e), Math.cos(e) * Math.cos(a)).multiplyScalar(distance));
      camera.up.set(0, 1, 0);
      camera.lookAt(sphere.center);
      camera.near = Math.max(distance - 2 * sphere.radius, distance * 0.01);
      camera.far = distance + 2 * sphere.radius;
    }
    camera.updateProjectionMatrix();
  },
  // The old snippet's bug on purpose: every skinned hull replaced by a plain Mesh (bind pose, no skeleton).
  unskinHulls() {
    let count = 0;
    for (const hull of [...state.outline.hulls]) {
      if (!hull.isSkinnedMesh) continue;
      const plain = new THREE.Mesh(hull.geometry, hull.material);
      plain.userData.toonprepHull = true;
      hull.parent.add(plain);
      hull.removeFromParent();
      count += 1;
    }
    return count;
  },
  // Every hull drawn with a hand-made ShaderMaterial from the snippet at `url` (shaders/engines/*.vert) on the
  // mesh's own geometry, as the snippet's header says to set it up.
  async snippetHulls(url, { width = 4, pixels = true } = {}) {
    const vertexShader = await (await fetch(url)).text();
    const uniforms = { outlineWidth: { value: width }, outlinePixels: { value: pixels },
      outlineViewportHeight: { value: height } };
    const material = new THREE.ShaderMaterial({ vertexShader, uniforms, side: THREE.BackSide,
      fragmentShader: 'void main() { gl_FragColor = vec4(0.0, 0.0, 0.0, 1.0); }' });
    for (const hull of state.outline.hulls) {
      hull.geometry = hull.parent.geometry;
      hull.material = material;
    }
    return state.outline.hulls.length;
  },
  outline(changes) { state.outline.set(changes); },
  toon(changes) { state.toon.set(changes); },
  render() {
    renderer.render(scene, camera);
    const gl = renderer.getContext();
    return { programs: renderer.info.programs.length, calls: renderer.info.render.calls, error: gl.getError() };
  },
  // An InstancedMesh beside a Mesh: { hulls, toonMaterials } (the instanced one gets neither).
  instancedCheck() {
    const group = new THREE.Group();
    group.add(new THREE.Mesh(new THREE.BoxGeometry(), new THREE.MeshStandardMaterial()));
    group.add(new THREE.InstancedMesh(new THREE.BoxGeometry(), new THREE.MeshStandardMaterial(), 3));
    const toon = applyToonShading(group);
    const outline = addOutlineHull(group, { source: 'normal' });
    return { hulls: outline.hulls.length, toonMaterials: toon.materials.length,
             instancedMaterial: group.children[1].material.type };
  },
  // A deliberately broken shader: proves a compile error reaches the console (and so fails a test).
  broken() {
    const mesh = new THREE.Mesh(new THREE.BoxGeometry(), new THREE.ShaderMaterial({
      vertexShader: 'void main() { gl_Position = vec4(position, 1.0) }', fragmentShader: 'void main() {}' }));
    const s = new THREE.Scene(); s.add(mesh);
    renderer.render(s, camera);
  },
};
window.ready = true;
