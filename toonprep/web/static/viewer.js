// toonprep view --web: the model of config.json with applyToonShading + addOutlineHull (toonprep-three.js), an orbit
// camera, the controls of index.html, and drag-and-drop of a second .glb to compare side by side.
//
// For automation (the tests, or a script): window.viewer = { ready, models, settings(), renderNow(), frames,
// styleInputs (the TAM and blue-noise map, once a style needed them) }.
import * as THREE from 'three';
import { GLTFLoader } from 'three/addons/loaders/GLTFLoader.js';
import { OrbitControls } from 'three/addons/controls/OrbitControls.js';
import { ToonprepLoaderPlugin, addOutlineHull, applyToonShading, loadTam, thresholdTexture } from 'toonprep-three';

const $ = (id) => document.getElementById(id);
const canvas = $('view');
const renderer = new THREE.WebGLRenderer({ canvas, antialias: true, preserveDrawingBuffer: true });
renderer.setPixelRatio(Math.min(window.devicePixelRatio || 1, 2));
const scene = new THREE.Scene();
scene.background = new THREE.Color('#ffffff');
const camera = new THREE.PerspectiveCamera(35, 1, 0.01, 1000);
const controls = new OrbitControls(camera, canvas);
const models = []; // { name, holder, root, gltf, toon, outline, mixer, radius }
const viewer = { ready: false, models, frames: 0, settings, renderNow, status: '', camera, controls };
window.viewer = viewer;
let dirty = true;
let lastTime = performance.now();

// ------------------------------------------------------------------------------------------ settings

function number(id) { return Number($(id).value); }

/** The hatching and dither inputs (the server's tam.png/tam.json: bake-ramp --hatching's defaults, and
 * blue-noise.json: toonprep.ramp.dither.blue_noise(64)), fetched the first time a style needs them. */
let loadingStyles = null;
function styleInputs() {
  if (!loadingStyles) {
    loadingStyles = Promise.all([loadTam('tam.json'), fetch('blue-noise.json').then((r) => r.json())])
      .then(([tam, noise]) => { viewer.styleInputs = { tam, blueNoise: thresholdTexture(noise, 64, 64) }; apply(); })
      .catch((error) => setStatus(`hatching/dither inputs did not load: ${error.message}`));
  }
  return viewer.styleInputs;
}

/** applyToonShading's style options for the style control (toon until the inputs it needs are loaded). */
function styleOptions() {
  const [style, dither = 'bayer'] = $('style').value.split(/-(.*)/s);
  if (style === 'toon' || (style === 'dither' && dither === 'bayer')) return { style, dither };
  const inputs = styleInputs();
  return inputs ? { style, dither, ...inputs } : { style: 'toon' };
}

/** The controls' values: { toon: applyToonShading options, outline: per-model addOutlineHull options }. */
function settings() {
  const az = THREE.MathUtils.degToRad(number('light-az'));
  const el = THREE.MathUtils.degToRad(number('light-el'));
  const rim = number('rim-strength');
  return {
    toon: {
      bands: number('bands'),
      ambient: number('ambient'),
      specular: $('spec').checked,
      specularThreshold: number('spec-threshold'),
      rim: $('rim').checked,
      rimRange: [number('rim-start'), 1.0],
      rimColor: [rim, rim, rim],
      lightDirection: [Math.cos(el) * Math.sin(az), Math.sin(el), Math.cos(el) * Math.cos(az)],
      ...styleOptions(),
    },
    outline: {
      source: $('outline-source').value,
      units: $('outline-units').value,
      width: number('outline-width'),
      color: $('outline-color').value,
    },
    animation: $('animation').value,
    time: number('time'),
    morphs: Object.fromEntries([...document.querySelectorAll('#morphs input')].map((i) => [i.dataset.morph, Number(i.value)])),
  };
}

/** World widths are given in thousandths of the model's diameter, so one slider suits any model size. */
function outlineOptions(model, s) {
  const width = s.outline.units === 'world' ? s.outline.width * 0.002 * model.radius : s.outline.width;
  return { ...s.outline, width };
}

function apply() {
  const s = settings();
  for (const model of models) {
    model.toon.set(s.toon);
    model.outline.set(outlineOptions(model, s));
  }
  pose(s);
  for (const input of document.querySelectorAll('#panel input[type=range]')) {
    const out = input.nextElementSibling;
    if (out && out.tagName === 'OUTPUT') out.textContent = input.value;
  }
  dirty = true;
}

// ------------------------------------------------------------------------------------------ animation and morphs

function pose(s) {
  for (const model of models) {
    const clip = s.animation === '' ? null : THREE.AnimationClip.findByName(model.gltf.animations, s.animation);
    if (clip) {
      if (model.clip !== clip) {
        model.mixer.stopAllAction();
        restPose(model); // what the new clip does not animate stays as the file has it
        model.mixer.clipAction(clip).play();
        model.clip = clip;
      }
      model.mixer.setTime(Math.min(s.time, clip.duration));
    } else {
      model.mixer.stopAllAction();
      model.clip = null;
      restPose(model);
    }
    model.root.traverse((o) => {
      if (!o.morphTargetDictionary || o.userData.toonprepHull) return;
      for (const [name, index] of Object.entries(o.morphTargetDictionary)) {
        if (name in s.morphs && !(clip && clipMovesMorphs(clip))) o.morphTargetInfluences[index] = s.morphs[name];
      }
    });
  }
}

/** The node transforms as the file has them (what glTF viewers show without an animation). */
function snapshotPose(root) {
  const rest = [];
  root.traverse((o) => rest.push([o, o.position.clone(), o.quaternion.clone(), o.scale.clone()]));
  return rest;
}

function restPose(model) {
  for (const [o, position, quaternion, scale] of model.rest) {
    o.position.copy(position);
    o.quaternion.copy(quaternion);
    o.scale.copy(scale);
  }
}

function clipMovesMorphs(clip) {
  return clip.tracks.some((t) => t.name.endsWith('.morphTargetInfluences'));
}

function fillAnimationControls(model) {
  const select = $('animation');
  for (const clip of model.gltf.animations) {
    const option = document.createElement('option');
    option.value = clip.name;
    option.textContent = `${clip.name || '(unnamed)'} (${clip.duration.toFixed(2)} s)`;
    select.append(option);
  }
  $('animation-set').hidden = model.gltf.animations.length === 0;
  const names = new Set();
  model.root.traverse((o) => {
    if (o.morphTargetDictionary && !o.userData.toonprepHull) Object.keys(o.morphTargetDictionary).forEach((n) => names.add(n));
  });
  for (const name of names) {
    const label = document.createElement('label');
    label.innerHTML = '<span></span><input type="range" min="0" max="1" step="0.01" value="0"><output>0</output>';
    label.firstChild.textContent = name;
    label.querySelector('input').dataset.morph = name;
    $('morphs').append(label);
  }
  $('morph-set').hidden = names.size === 0;
}

function selectedClip() {
  const name = $('animation').value;
  return models.length && name !== '' ? THREE.AnimationClip.findByName(models[0].gltf.animations, name) : null;
}

// ------------------------------------------------------------------------------------------ models

async function addModel(source, name) {
  const loader = new GLTFLoader();
  loader.register((parser) => new ToonprepLoaderPlugin(parser));
  const gltf = typeof source === 'string' ? await loader.loadAsync(source) : await loader.parseAsync(source, '');
  const root = gltf.scene;
  // holder (placed by layout) -> pivot (centres the model's bounds on the holder) -> the file's scene, whose node
  // transforms the rest pose restores.
  const holder = new THREE.Group();
  const pivot = new THREE.Group();
  holder.add(pivot);
  pivot.add(root);
  const rest = snapshotPose(root);
  root.updateMatrixWorld(true); // bones' world matrices, for the skinned bounds below
  const sphere = new THREE.Box3().setFromObject(root, true).getBoundingSphere(new THREE.Sphere());
  const radius = sphere.radius > 0 ? sphere.radius : 1;
  pivot.position.copy(sphere.center).negate();
  const s = settings();
  const model = { name, holder, root, gltf, radius, rest, mixer: new THREE.AnimationMixer(root), clip: null };
  model.toon = applyToonShading(root, s.toon);
  model.outline = addOutlineHull(root, outlineOptions(model, s));
  const baked = model.outline.sources.filter((src) => src.channel).length;
  model.summary = `${name}: ${model.outline.sources.length} mesh(es), baked outline normals on ${baked}` +
    (baked < model.outline.sources.length ? ' (the others follow their lighting normals)' : '');
  return model;
}

function layout() {
  // Side by side along +X, each centred on its bounding sphere; the camera frames them all.
  let x = 0;
  models.forEach((model, i) => {
    if (i > 0) x += models[i - 1].radius * 1.1 + model.radius * 1.1;
    model.holder.position.set(x, 0, 0);
  });
  const sphere = new THREE.Sphere(models[0].holder.position.clone(), models[0].radius);
  for (const model of models.slice(1)) sphere.union(new THREE.Sphere(model.holder.position.clone(), model.radius));
  const distance = 1.08 * sphere.radius / Math.sin(THREE.MathUtils.degToRad(camera.fov) / 2 * Math.min(1, camera.aspect));
  const az = THREE.MathUtils.degToRad(30), el = THREE.MathUtils.degToRad(20);
  camera.position.copy(sphere.center).add(new THREE.Vector3(Math.cos(el) * Math.sin(az), Math.sin(el), Math.cos(el) * Math.cos(az)).multiplyScalar(distance));
  camera.near = distance / 100;
  camera.far = distance * 10;
  camera.updateProjectionMatrix();
  controls.target.copy(sphere.center);
  controls.update();
  dirty = true;
}

function setStatus(text) {
  viewer.status = text;
  $('status').textContent = text;
}

function summary() {
  return models.map((m) => m.summary).join('\n');
}

async function compare(file) {
  if (!/\.glb$/i.test(file.name)) {
    setStatus(`${file.name}: drop a .glb file (a .gltf would need its other files)`);
    return;
  }
  try {
    const model = await addModel(await file.arrayBuffer(), file.name);
    if (models.length > 1) scene.remove(models.pop().holder);
    models.push(model);
    scene.add(model.holder);
    apply();
    layout();
    setStatus(summary());
  } catch (err) {
    setStatus(`${file.name}: cannot load: ${err.message || err}`);
    console.error(`toonprep view: cannot load ${file.name}:`, err);
  }
}

// ------------------------------------------------------------------------------------------ rendering and events

function resize() {
  const width = canvas.clientWidth, height = canvas.clientHeight;
  if (canvas.width !== Math.floor(width * renderer.getPixelRatio()) || canvas.height !== Math.floor(height * renderer.getPixelRatio())) {
    renderer.setSize(width, height, false);
    camera.aspect = width / Math.max(height, 1);
    camera.updateProjectionMatrix();
  }
}

function renderNow() {
  resize();
  renderer.render(scene, camera);
  viewer.frames += 1;
  dirty = false;
}

function tick(now) {
  requestAnimationFrame(tick);
  const clip = selectedClip();
  if ($('play').checked && clip) {
    const time = $('time');
    time.value = String(((Number(time.value) + (now - lastTime) / 1000) % clip.duration).toFixed(3));
    apply();
  }
  lastTime = now;
  if (dirty) renderNow();
}

function bindControls() {
  for (const el of document.querySelectorAll('#panel input, #panel select')) el.addEventListener('input', () => {
    if (el.id === 'animation') {
      const clip = selectedClip();
      $('time').max = clip ? String(clip.duration) : '1';
      $('time').value = '0';
    }
    apply();
  });
  $('morphs').addEventListener('input', apply);
  controls.addEventListener('change', () => { dirty = true; });
  window.addEventListener('resize', () => { dirty = true; });
  const viewport = $('viewport');
  viewport.addEventListener('dragover', (event) => { event.preventDefault(); viewport.classList.add('dragging'); });
  viewport.addEventListener('dragleave', () => viewport.classList.remove('dragging'));
  viewport.addEventListener('drop', (event) => {
    event.preventDefault();
    viewport.classList.remove('dragging');
    const file = event.dataTransfer.files[0];
    if (file) compare(file);
  });
}

async function start() {
  const config = await (await fetch('config.json')).json();
  document.title = `toonprep view: ${config.name}`;
  $('title').textContent = config.name;
  const model = await addModel(config.model, config.name);
  models.push(model);
  scene.add(model.holder);
  fillAnimationControls(model);
  bindControls();
  resize();
  apply();
  layout();
  setStatus(summary());
  viewer.ready = true;
  requestAnimationFrame(tick);
}

start().catch((err) => {
  setStatus(`cannot load the model: ${err.message || err}`);
  console.error('toonprep view:', err);
});
