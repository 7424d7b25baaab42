// toonprep for three.js (r151+, WebGL2): inverted-hull outlines from toonprep's baked outline normals, a GLTFLoader
// plugin for the channels' morph-target deltas and embedded ramps, and a toon material matching shaders/toon.frag.
//
//   import { ToonprepLoaderPlugin, addOutlineHull, applyToonShading } from 'toonprep-three';
//   loader.register((parser) => new ToonprepLoaderPlugin(parser));
//   const gltf = await loader.loadAsync('hero.toon.glb');
//   const toon = applyToonShading(gltf.scene, { bands: 3, rim: true });
//   const outline = addOutlineHull(gltf.scene, { width: 2, units: 'pixels' });
//   outline.set({ width: 3 }); toon.set({ lightDirection: [0.4, 0.75, 0.55] });
//   toon.set({ style: 'hatching', tam: await loadTam('tam.json') });   // toonprep bake-ramp --hatching -o tam.png
//   toon.set({ style: 'dither', dither: 'bayer' });                      // 1-bit, Return of the Obra Dinn
//
// Everything here reads what `toonprep bake-outline-normals` and `toonprep bake-ramp --embed` write, the way
// shaders/outline_normal.glsl, shaders/outline_hull.vert and shaders/toon.frag define it (README.md beside this file).

import {
  BackSide,
  BufferAttribute,
  BufferGeometry,
  Color,
  DataTexture,
  Float32BufferAttribute,
  Mesh,
  NearestFilter,
  RedFormat,
  RGBAFormat,
  ShaderMaterial,
  SkinnedMesh,
  SRGBColorSpace,
  TextureLoader,
  UnsignedByteType,
  Vector2,
  Vector3,
  Vector4,
} from 'three';

// ------------------------------------------------------------------------------------------ channels and presets

/** glTF attribute name -> the name GLTFLoader gives it (its table, else lower case). */
export function threeAttributeName(gltfName) {
  const table = {
    POSITION: 'position', NORMAL: 'normal', TANGENT: 'tangent', TEXCOORD_0: 'uv', TEXCOORD_1: 'uv1',
    TEXCOORD_2: 'uv2', TEXCOORD_3: 'uv3', COLOR_0: 'color', WEIGHTS_0: 'skinWeight', JOINTS_0: 'skinIndex',
  };
  return table[gltfName] || gltfName.toLowerCase();
}

/** Where each `bake-outline-normals --preset` stores the outline normal (glTF names). */
export const OUTLINE_PRESETS = {
  threejs: { channel: '_OUTLINE_NORMAL', space: 'object' },
  tangent: { channel: 'TANGENT', space: 'object' },
  liltoon: { channel: 'COLOR_0', space: 'tangent' },
  'unity-uv': { channel: 'TEXCOORD_3', space: 'tangent' },
};

/** How a glTF channel decodes: COLOR_n as colour (rgb * 2 - 1), TEXCOORD_n octahedral, anything else a vector. */
export function channelEncoding(gltfName) {
  if (gltfName.startsWith('COLOR_')) return 'color';
  if (gltfName.startsWith('TEXCOORD_')) return 'octahedral';
  return 'vector';
}

/**
 * The outline source of a geometry loaded by GLTFLoader, as toonprep's previewer picks it
 * (toonprep.preview.scene.outline_source):
 *   'auto'   what bake-outline-normals recorded in the primitive (geometry.userData.toonprep.outline_normals:
 *            the last of `channels`, and `space`), else an `_outline_normal` attribute, else the lighting normal;
 *   'normal' the lighting normal;
 *   a preset name (`threejs`, `tangent`, `liltoon`, `unity-uv`) or { channel: 'COLOR_1', space: 'tangent' }.
 * Returns { channel (glTF name) | null, attribute (three name) | null, encoding, tangentSpace, unorm }; a channel the
 * geometry lacks, or tangent space without normal and tangent, gives the lighting normal (channel null).
 */
export function outlineSourceOf(geometry, requested = 'auto') {
  const lighting = { channel: null, attribute: null, encoding: 'normal', tangentSpace: false, unorm: false };
  if (requested === 'normal') return lighting;
  let wanted = null;
  if (requested === 'auto') {
    const record = geometry.userData && geometry.userData.toonprep && geometry.userData.toonprep.outline_normals;
    const channels = record && Array.isArray(record.channels) ? record.channels : [];
    if (channels.length && typeof channels[channels.length - 1] === 'string') {
      wanted = { channel: channels[channels.length - 1], space: record.space };
    }
    if (!wanted || !geometry.attributes[threeAttributeName(wanted.channel)]) {
      wanted = geometry.attributes._outline_normal ? { channel: '_OUTLINE_NORMAL', space: 'object' } : null;
    }
  } else if (typeof requested === 'string') {
    wanted = OUTLINE_PRESETS[requested];
    if (!wanted) throw new Error(`toonprep: unknown outline source '${requested}'`);
  } else {
    wanted = requested;
  }
  if (!wanted) return lighting;
  const attribute = threeAttributeName(wanted.channel);
  const data = geometry.attributes[attribute];
  if (!data) return lighting;
  const encoding = channelEncoding(wanted.channel);
  const tangentSpace = wanted.space ? wanted.space === 'tangent' : encoding !== 'vector';
  if (tangentSpace && !(geometry.attributes.normal && geometry.attributes.tangent)) return lighting;
  const integer = !(data.array instanceof Float32Array || data.array instanceof Float64Array);
  return { channel: wanted.channel, attribute, encoding, tangentSpace, unorm: encoding === 'octahedral' && integer };
}

// ------------------------------------------------------------------------------------------ GLTFLoader plugin

const RAMPS = new WeakMap();

/** The ramp `toonprep bake-ramp --embed` gave a material: { texture, halfLambert, scale, v }, or undefined. */
/**
 * bake-masks' record (primitive extras -> geometry.userData.toonprep.masks): { channel (glTF name), attribute (three
 * name), offset, width } with offset/width the vec4 component ('x'..'w') of each baked mask, or null; null without a
 * record or when the geometry lacks the set. Shaders read N.L + (2 * offset - 1) and hull width * width.
 */
export function masksOf(geometry) {
  const record = geometry.userData && geometry.userData.toonprep && geometry.userData.toonprep.masks;
  if (!record || typeof record.channel !== 'string') return null;
  const attribute = threeAttributeName(record.channel);
  if (!geometry.attributes[attribute]) return null;
  const xyzw = { r: 'x', g: 'y', b: 'z', a: 'w' };
  return { channel: record.channel, attribute, offset: xyzw[record.offset] || null, width: xyzw[record.width] || null };
}

export function embeddedRamp(material) {
  return RAMPS.get(material);
}

/**
 * What toonprep keeps for its own reruns and removals, no use to a renderer: where a normal layer starts
 * (`_TOONPREP_NORMAL_START_k`) and the channels a bake replaced (`_TOONPREP_OUTLINE_ORIGINAL_*`,
 * `_TOONPREP_MASKS_ORIGINAL_*`, with their morph deltas).
 */
const TOONPREP_KEPT = /^_TOONPREP_[A-Za-z0-9_]+$/;

/**
 * GLTFLoader plugin (`loader.register((parser) => new ToonprepLoaderPlugin(parser))`).
 *
 * GLTFLoader loads morph targets of POSITION, NORMAL and COLOR_0 only. This plugin loads the deltas of every other
 * attribute a primitive's targets carry (`_OUTLINE_NORMAL`, TANGENT, TEXCOORD_n, COLOR_n...) into
 * `geometry.morphAttributes[name]` under the three.js attribute name (`_outline_normal`, `tangent`, `uv3`), one
 * BufferAttribute per target (zeros where a target has none), relative like glTF's. For COLOR_0 it replaces what
 * GLTFLoader puts for a target without COLOR_0 (the base colours themselves) by zeros. It also resolves each
 * material's embedded ramp (`material.userData.toonprep.ramp`) to a texture: `embeddedRamp(material)`. And it deletes
 * the normal-edit layers' start attributes (`_TOONPREP_NORMAL_START_k`, what a rerun of toonprep starts from) and
 * the channels a bake replaced (`_TOONPREP_OUTLINE_ORIGINAL_*`, `_TOONPREP_MASKS_ORIGINAL_*`, what removing the bake
 * puts back) from the geometry, so they are never uploaded to the GPU.
 */
export class ToonprepLoaderPlugin {
  constructor(parser) {
    this.parser = parser;
    this.name = 'toonprep';
  }

  async afterRoot(gltf) {
    const pending = [];
    const geometries = new Set();
    const materials = new Set();
    for (const scene of gltf.scenes || [gltf.scene]) {
      scene.traverse((object) => {
        if (!object.geometry) return;
        const mapping = this.parser.associations.get(object);
        if (mapping && mapping.meshes !== undefined && mapping.primitives !== undefined && !geometries.has(object.geometry)) {
          geometries.add(object.geometry);
          const primitive = this.parser.json.meshes[mapping.meshes].primitives[mapping.primitives];
          for (const name of Object.keys(primitive.attributes || {})) {
            if (TOONPREP_KEPT.test(name)) object.geometry.deleteAttribute(threeAttributeName(name));
          }
          pending.push(this._loadChannelMorphs(object.geometry, primitive));
        }
        for (const material of Array.isArray(object.material) ? object.material : [object.material]) {
          if (material && !materials.has(material)) {
            materials.add(material);
            pending.push(this._loadRamp(material));
          }
        }
      });
    }
    await Promise.all(pending); // the meshes keep GLTFLoader's morph weights and target names
  }

  async _loadChannelMorphs(geometry, primitive) {
    const targets = primitive.targets || [];
    if (!targets.length) return;
    const names = new Set();
    for (const target of targets) for (const name of Object.keys(target)) names.add(name);
    for (const name of names) {
      if (name === 'POSITION' || name === 'NORMAL' || TOONPREP_KEPT.test(name)) continue;
      const attribute = threeAttributeName(name);
      const base = geometry.attributes[attribute];
      if (!base) continue;
      if (name === 'COLOR_0' && targets.every((t) => t.COLOR_0 !== undefined)) continue; // GLTFLoader's are right
      const deltas = await Promise.all(targets.map((target) => (
        target[name] !== undefined
          ? this.parser.getDependency('accessor', target[name])
          : new Float32BufferAttribute(new Float32Array(base.count * base.itemSize), base.itemSize)
      )));
      geometry.morphAttributes[attribute] = deltas;
    }
  }

  async _loadRamp(material) {
    const record = material.userData && material.userData.toonprep && material.userData.toonprep.ramp;
    if (!record || !Number.isInteger(record.texture)) return;
    const texture = (await this.parser.getDependency('texture', record.texture)).clone();
    texture.colorSpace = SRGBColorSpace;
    texture.magFilter = NearestFilter;
    texture.minFilter = NearestFilter;
    texture.generateMipmaps = false;
    texture.needsUpdate = true;
    RAMPS.set(material, {
      texture,
      halfLambert: (record.indexing || 'half-lambert') === 'half-lambert',
      scale: record.scale !== undefined ? Number(record.scale) : 1,
      v: record.v !== undefined ? Number(record.v) : 0.5,
    });
  }
}

// ------------------------------------------------------------------------------------------ the outline hull

// Shared by the hull and the toon material: skinning and morphing through three's own chunks.
const DEFORM_PARS = /* glsl */ `
#include <common>
#include <color_pars_vertex>
#if defined( USE_MORPHCOLORS ) && !defined( USE_COLOR )
vec3 vColor; // three's morphcolor_vertex writes it even when the material takes no vertex colours
#endif
#include <morphtarget_pars_vertex>
#include <skinning_pars_vertex>
#include <logdepthbuf_pars_vertex>
`;
const DEFORM = /* glsl */ `
  #include <color_vertex>
  #include <morphcolor_vertex>
  #include <beginnormal_vertex>
  #include <morphnormal_vertex>
  #include <skinbase_vertex>
  #include <skinnormal_vertex>
  #include <begin_vertex>
  #include <morphtarget_vertex>
  #include <skinning_vertex>
`;

// The outline_direction() of shaders/outline_normal.glsl, for the channel copy in `color` (see hullGeometry).
const HULL_VERTEX = /* glsl */ `
${DEFORM_PARS}
#ifdef TOONPREP_TANGENT_SPACE
#ifndef USE_TANGENT
attribute vec4 tangent;
#endif
#endif
uniform float outlineWidth;
uniform bool outlinePixels;
uniform float outlineViewportHeight;
uniform bool outlineUseNormal;

vec3 toonprepOctahedral(vec2 e) {
  vec3 n = vec3(e, 1.0 - abs(e.x) - abs(e.y));
  float t = max(-n.z, 0.0);
  n.x += n.x >= 0.0 ? -t : t;
  n.y += n.y >= 0.0 ? -t : t;
  return normalize(n);
}

void main() {
${DEFORM}
  vec4 data = vColor;             // the outline channel (morphed), w = the width mask
  vec3 n;
#if TOONPREP_ENCODING == 3
  n = normalize(objectNormal);
#else
  if (outlineUseNormal) {
    n = normalize(objectNormal);  // lighting normal, skinned and morphed by three's chunks
  } else {
  #if TOONPREP_ENCODING == 1
    n = data.rgb * 2.0 - 1.0;
  #elif TOONPREP_ENCODING == 2
    n = toonprepOctahedral(TOONPREP_UNORM ? data.xy * 2.0 - 1.0 : data.xy);
  #else
    n = data.xyz;
  #endif
  #ifdef TOONPREP_TANGENT_SPACE
    vec3 T = tangent.xyz;
    #ifdef USE_SKINNING
      T = (skinMatrix * vec4(T, 0.0)).xyz;
    #endif
    vec3 N = normalize(objectNormal);
    T = normalize(T);
    vec3 B = cross(N, T) * tangent.w;
    n = T * n.x + B * n.y + N * n.z;
  #else
    #ifdef USE_SKINNING
      n = (skinMatrix * vec4(n, 0.0)).xyz;
    #endif
  #endif
  }
#endif
  // To world space with the normal matrix, keeping the length (a scaled bake stays scaled): world-unit widths
  // are then true world units whatever the node's scale.
  float len = length(n);
  vec3 nWorld = len > 0.0 ? normalize(transpose(inverse(mat3(modelMatrix))) * n) * len : vec3(0.0);
  vec4 world = modelMatrix * vec4(transformed, 1.0);
  float width = outlineWidth * data.w;
  if (outlinePixels) {
    float clipW = (projectionMatrix * viewMatrix * world).w;
    width *= 2.0 * clipW / (projectionMatrix[1][1] * outlineViewportHeight);
  }
  world.xyz += nWorld * width;
  gl_Position = projectionMatrix * viewMatrix * world;
  #include <logdepthbuf_vertex>
}
`;

const SOLID_FRAGMENT = /* glsl */ `
uniform vec3 outlineColor;
#include <logdepthbuf_pars_fragment>
void main() {
  #include <logdepthbuf_fragment>
  gl_FragColor = vec4(outlineColor, 1.0);
  #include <colorspace_fragment>
}
`;

const ENCODINGS = { vector: 0, color: 1, octahedral: 2, normal: 3 };

/** A Float32 vec4 copy of `attribute` (integers decoded as normalized), zero-padded; `w` for missing 4th items. */
function vec4Copy(attribute, w) {
  const out = new Float32Array(attribute.count * 4);
  const getters = ['getX', 'getY', 'getZ', 'getW'];
  for (let i = 0; i < attribute.count; i += 1) {
    for (let c = 0; c < 4; c += 1) {
      out[4 * i + c] = c < attribute.itemSize ? attribute[getters[c]](i) : (c === 3 ? w(i) : 0);
    }
  }
  return out;
}

/** InstancedMesh and BatchedMesh (EXT_mesh_gpu_instancing) are left alone: these shaders draw one instance. */
function instanced(object) {
  return Boolean(object.isInstancedMesh || object.isBatchedMesh);
}

const HULL_GEOMETRIES = new WeakMap(); // source geometry -> Map(source key -> hull geometry)

/**
 * The geometry the hull draws: the source's index, position, normal, tangent and skin attributes and their morph
 * targets (shared, not copied), and in `color` a vec4 Float32 copy of the outline channel with the width mask in w
 * (the COLOR channel's alpha, else COLOR_0's alpha, else 1), its morph deltas in morphAttributes.color: three's own
 * morph pipeline then morphs the channel.
 */
function hullGeometry(geometry, source) {
  const key = `${source.attribute}|${source.encoding}|${source.tangentSpace}`;
  let cache = HULL_GEOMETRIES.get(geometry);
  if (!cache) HULL_GEOMETRIES.set(geometry, (cache = new Map()));
  if (cache.has(key)) return cache.get(key);
  const hull = new BufferGeometry();
  hull.setIndex(geometry.index);
  for (const name of ['position', 'normal', 'tangent', 'skinIndex', 'skinWeight']) {
    if (geometry.attributes[name]) hull.setAttribute(name, geometry.attributes[name]);
  }
  for (const name of ['position', 'normal']) {
    if (geometry.morphAttributes[name]) hull.morphAttributes[name] = geometry.morphAttributes[name];
  }
  hull.morphTargetsRelative = geometry.morphTargetsRelative;
  hull.drawRange = { ...geometry.drawRange };
  const found = masksOf(geometry);
  // The outline's own COLOR set (bake-masks and bake-outline-normals share it): its alpha, the width both write,
  // counts once, as the outline's (toonprep.steps.channel_safety).
  const masks = found && found.attribute === source.attribute ? null : found;
  const color0 = found && found.channel === 'COLOR_0' ? null : geometry.attributes.color; // COLOR_0 holding masks
  const alpha = color0 && color0.itemSize === 4 && source.encoding !== 'color' ? (i) => color0.getW(i) : () => 1;
  const baked = masks && masks.width ? geometry.attributes[masks.attribute] : null;
  const component = baked ? 'xyzw'.indexOf(masks.width) : -1;
  const bakedWidth = baked && component < baked.itemSize ? (i) => baked.getComponent(i, component) : () => 1;
  const mask = (i) => alpha(i) * bakedWidth(i); // bake-masks' width times COLOR_0's alpha, as the previewer
  const count = geometry.attributes.position.count;
  if (source.attribute) {
    const channel = geometry.attributes[source.attribute];
    const values = vec4Copy(channel, mask);
    if (source.encoding !== 'color') for (let i = 0; i < count; i += 1) values[4 * i + 3] = mask(i);
    else if (baked) for (let i = 0; i < count; i += 1) values[4 * i + 3] *= bakedWidth(i);
    hull.setAttribute('color', new BufferAttribute(values, 4));
    const deltas = geometry.morphAttributes[source.attribute];
    const targets = (geometry.morphAttributes.position || []).length;
    if (deltas && deltas.length === targets && targets > 0) {
      hull.morphAttributes.color = deltas.map((delta) => {
        const d = vec4Copy(delta, () => 0);
        for (let i = 0; i < count; i += 1) d[4 * i + 3] = 0; // the width does not morph
        return new BufferAttribute(d, 4);
      });
    }
  } else {
    const values = new Float32Array(count * 4);
    for (let i = 0; i < count; i += 1) values[4 * i + 3] = mask(i);
    hull.setAttribute('color', new BufferAttribute(values, 4));
  }
  if (geometry.boundingSphere) hull.boundingSphere = geometry.boundingSphere.clone();
  if (geometry.boundingBox) hull.boundingBox = geometry.boundingBox.clone();
  cache.set(key, hull);
  return hull;
}

/**
 * Adds an inverted hull (front faces culled, pushed along the outline normal) to every Mesh and SkinnedMesh under
 * `object3d` (not InstancedMesh or BatchedMesh): a child of each mesh sharing its skeleton, morph influences and
 * attributes.
 *
 * options
 *   width    outline width: world units (default 0.01) or pixels with units 'pixels'
 *   units    'world' (width honours node scale: the push is done in world space) or 'pixels' (one pixel at the
 *            vertex's depth = 2 * clip.w / (P[1][1] * viewport height), as shaders/outline_hull.vert)
 *   color    outline colour (sRGB, anything THREE.Color takes; default '#120e17')
 *   source   'auto' (the baked channel, see outlineSourceOf), 'normal' (lighting normals), a preset name or
 *            { channel, space }. A mesh without that channel follows its lighting normals; one console warning
 *            names them.
 * Returns { hulls, sources, set({width, units, color, source: 'auto' | 'normal'}), dispose() }.
 */
export function addOutlineHull(object3d, options = {}) {
  const settings = { width: 0.01, units: 'world', color: '#120e17', source: 'auto', ...options };
  const uniforms = {
    outlineWidth: { value: settings.width },
    outlinePixels: { value: settings.units === 'pixels' },
    outlineViewportHeight: { value: 1 },
    outlineUseNormal: { value: settings.source === 'normal' },
    outlineColor: { value: new Color(settings.color) },
  };
  const viewport = new Vector4();
  const meshes = [];
  object3d.traverse((object) => {
    if (object.isMesh && !object.userData.toonprepHull && !instanced(object) && object.geometry.attributes.position) {
      meshes.push(object);
    }
  });
  const materials = new Map();
  const hulls = [];
  const sources = [];
  const unbaked = [];
  for (const mesh of meshes) {
    const requested = settings.source === 'normal' ? 'auto' : settings.source;
    let source = outlineSourceOf(mesh.geometry, requested);
    if (!source.attribute) {
      if (!mesh.geometry.attributes.normal) {
        unbaked.push(`${mesh.name || mesh.uuid} (no normals either: no outline)`);
        continue;
      }
      unbaked.push(mesh.name || mesh.uuid);
      source = outlineSourceOf(mesh.geometry, 'normal');
    }
    const key = `${source.encoding}|${source.tangentSpace}|${source.unorm}`;
    if (!materials.has(key)) {
      const defines = { TOONPREP_ENCODING: ENCODINGS[source.encoding], TOONPREP_UNORM: source.unorm ? 'true' : 'false' };
      if (source.tangentSpace) defines.TOONPREP_TANGENT_SPACE = '';
      materials.set(key, new ShaderMaterial({
        name: 'toonprep outline hull', uniforms, defines, vertexShader: HULL_VERTEX, fragmentShader: SOLID_FRAGMENT,
        side: BackSide, vertexColors: true,
      }));
    }
    const geometry = hullGeometry(mesh.geometry, source);
    const material = materials.get(key);
    let hull;
    if (mesh.isSkinnedMesh) {
      hull = new SkinnedMesh(geometry, material);
      hull.bindMode = mesh.bindMode;
      hull.bind(mesh.skeleton, mesh.bindMatrix);
    } else {
      hull = new Mesh(geometry, material);
    }
    if (mesh.morphTargetInfluences) {
      hull.morphTargetInfluences = mesh.morphTargetInfluences; // the same array: the hull morphs with the mesh
      hull.morphTargetDictionary = mesh.morphTargetDictionary;
    }
    hull.name = `${mesh.name} outline`;
    hull.userData.toonprepHull = true;
    hull.frustumCulled = mesh.frustumCulled;
    hull.castShadow = false;
    hull.receiveShadow = false;
    hull.onBeforeRender = (renderer) => {
      renderer.getCurrentViewport(viewport);
      uniforms.outlineViewportHeight.value = viewport.w;
    };
    mesh.add(hull);
    hulls.push(hull);
    sources.push({ mesh: mesh.name, ...source });
  }
  if (unbaked.length) {
    console.warn(`toonprep: no baked outline normal on ${unbaked.length} mesh(es), the hull follows the lighting ` +
      `normals and tears at hard edges (run toonprep bake-outline-normals): ${unbaked.join(', ')}`);
  }
  return {
    hulls,
    sources,
    uniforms,
    set(changes) {
      Object.assign(settings, changes);
      uniforms.outlineWidth.value = settings.width;
      uniforms.outlinePixels.value = settings.units === 'pixels';
      uniforms.outlineUseNormal.value = settings.source === 'normal';
      uniforms.outlineColor.value.set(settings.color);
    },
    dispose() {
      for (const hull of hulls) hull.removeFromParent();
      for (const material of materials.values()) material.dispose();
    },
  };
}

// ------------------------------------------------------------------------------------------ the toon surface

// shaders/toon.vert + toon.frag, on three's skinning and morph chunks.
const TOON_VERTEX = /* glsl */ `
${DEFORM_PARS}
varying vec3 vWorldPosition;
varying vec3 vWorldNormal;
varying vec2 vToonUv;
#ifdef TOONPREP_SHADOW_OFFSET
attribute vec4 TOONPREP_MASK_ATTRIBUTE;  // bake-masks' COLOR set (masksOf)
varying float vShadowOffset;
#endif
void main() {
${DEFORM}
  vec4 world = modelMatrix * vec4(transformed, 1.0);
#ifdef TOONPREP_SHADOW_OFFSET
  vShadowOffset = TOONPREP_MASK_ATTRIBUTE.TOONPREP_OFFSET_COMPONENT;
#endif
  vWorldPosition = world.xyz;
  vWorldNormal = transpose(inverse(mat3(modelMatrix))) * objectNormal;
  vToonUv = uv;
  gl_Position = projectionMatrix * viewMatrix * world;
  #include <logdepthbuf_vertex>
}
`;

// shaders/hatching.glsl and shaders/dither.glsl, reading the TAM atlas bake-ramp --hatching writes (every level
// and mip in one texture, no GL mips: tamAtlas) instead of a texture whose GL mips are the TAM's.
const STYLE_PARS = /* glsl */ `
uniform int toonStyle;              // 0 toon (bands / ramp), 1 hatching, 2 1-bit dither
uniform sampler2D tam;              // the atlas: level k of mip m at texels (k * tamSize + x, tamMipRows[m] + y)
uniform int tamLevels;              // K, 1..16
uniform float tamTones[16];         // ascending ink coverages of the levels
uniform int tamMips;                // 1..16
uniform float tamSize;              // texels a side of mip 0
uniform float tamMipRows[16];       // the atlas row of each mip's tiles (row 0 = the image's top)
uniform float tamMipSizes[16];      // texels a side of each mip
uniform bool hatchScreenSpace;
uniform float hatchTilePixels;      // screen space: pixels one TAM tile spans
uniform float hatchUvScale;         // mesh UVs: tiles per unit of TEXCOORD_0
uniform vec3 inkColor;              // linear
uniform vec3 paperColor;            // linear
uniform bool ditherBlueNoise;
uniform sampler2D blueNoise;        // R: thresholds, row 0 = the map's top (thresholdTexture)

float toonprepTamTexel(int level, vec2 uv, int mip) {
  int r = int(tamMipSizes[mip]);
  ivec2 t = clamp(ivec2(floor(fract(uv) * float(r))), ivec2(0), ivec2(r - 1));
  return 1.0 - texelFetch(tam, ivec2(level * int(tamSize) + t.x, int(tamMipRows[mip]) + t.y), 0).r;
}

float toonprepTamInk(float tone, vec2 uv, int mip) {
  float lower = 0.0;
  for (int k = 0; k < 16; ++k) {
    if (k >= tamLevels) break;
    float upper = tamTones[k];
    if (tone <= upper || k == tamLevels - 1) {
      float w = clamp((tone - lower) / max(upper - lower, 1e-6), 0.0, 1.0);
      float a = k == 0 ? 0.0 : toonprepTamTexel(k - 1, uv, mip);
      return mix(a, toonprepTamTexel(k, uv, mip), w);
    }
    lower = upper;
  }
  return 0.0;
}

vec3 toonprepHatching(vec3 lit, vec3 diffuse, vec2 meshUv) {
  float shade = clamp(dot(diffuse, vec3(0.2126, 0.7152, 0.0722)), 0.0, 1.0);
  vec2 uv = hatchScreenSpace ? gl_FragCoord.xy / hatchTilePixels : meshUv * hatchUvScale;
  uv.y = -uv.y;  // v grows downward, as the TAM's rows
  vec2 texels = uv * tamSize;
  float footprint = max(length(dFdx(texels)), length(dFdy(texels)));
  int mip = clamp(int(floor(log2(max(footprint, 1e-6)) + 0.5)), 0, tamMips - 1);
  return mix(lit, inkColor, toonprepTamInk(1.0 - shade, uv, mip));
}

float toonprepBayer8(ivec2 p) {
  int x = p.x & 7;
  int y = p.y & 7;
  int xy = x ^ y;
  int index = ((xy & 1) << 5) | ((y & 1) << 4) | ((xy & 2) << 2) | ((y & 2) << 1) | ((xy & 4) >> 1) | ((y & 4) >> 2);
  return (float(index) + 0.5) / 64.0;
}

vec3 toonprepDither(vec3 c) {
  float v = dot(c, vec3(0.2126, 0.7152, 0.0722));
  ivec2 p = ivec2(gl_FragCoord.xy);
  float threshold;
  if (ditherBlueNoise) {
    ivec2 size = textureSize(blueNoise, 0);
    threshold = texelFetch(blueNoise, ivec2(p.x % size.x, p.y % size.y), 0).r;
  } else {
    threshold = toonprepBayer8(ivec2(p.x, 7 - (p.y & 7)));
  }
  return v > threshold ? paperColor : inkColor;
}
`;

const TOON_FRAGMENT = /* glsl */ `
#include <color_pars_fragment>
#include <logdepthbuf_pars_fragment>
uniform vec3 lightDirection;
uniform vec3 lightColor;
uniform int bands;
uniform float ambient;
uniform bool useRamp;
uniform bool rampHalfLambert;
uniform float rampScale;
uniform float rampV;
uniform sampler2D ramp;
uniform vec4 baseColorFactor;
uniform bool hasBaseColorTexture;
uniform sampler2D baseColorTexture;
uniform float alphaCutoff;
uniform bool specular;
uniform float specularThreshold;
uniform float specularPower;
uniform vec3 specularColor;
uniform bool rim;
uniform vec2 rimRange;
uniform vec3 rimColor;
uniform bool flatNormals;
varying vec3 vWorldPosition;
varying vec3 vWorldNormal;
varying vec2 vToonUv;
#ifdef TOONPREP_SHADOW_OFFSET
varying float vShadowOffset;
#endif
${STYLE_PARS}
void main() {
  #include <logdepthbuf_fragment>
  vec4 base = baseColorFactor;
#if defined( USE_COLOR_ALPHA )
  base *= vColor;
#elif defined( USE_COLOR )
  base.rgb *= vColor;
#endif
  if (hasBaseColorTexture) base *= texture2D(baseColorTexture, vToonUv);
  if (base.a < alphaCutoff) discard;

  vec3 N = flatNormals ? cross(dFdx(vWorldPosition), dFdy(vWorldPosition)) : vWorldNormal;
  N = normalize(N);
  if (!flatNormals && !gl_FrontFacing) N = -N;
  vec3 L = normalize(lightDirection);
  vec3 V = normalize(cameraPosition - vWorldPosition);
  float nDotL = dot(N, L);
#ifdef TOONPREP_SHADOW_OFFSET
  nDotL += 2.0 * vShadowOffset - 1.0;  // bake-masks: below 0.5 falls into shadow sooner
#endif

  vec3 diffuse;
  if (useRamp) {
    float u = clamp(rampHalfLambert ? 0.5 * nDotL + 0.5 : nDotL, 0.0, 1.0);
    diffuse = rampScale * texture2D(ramp, vec2(u, rampV)).rgb;
  } else {
    float I = clamp(nDotL, 0.0, 1.0);
    if (bands > 0) I = ceil(I * float(bands)) / float(bands);
    diffuse = vec3(max(I, ambient));
  }
  vec3 c = base.rgb * diffuse * lightColor;
  if (specular) {
    vec3 H = normalize(L + V);
    float S = step(specularThreshold, pow(max(dot(N, H), 0.0), specularPower));
    c += S * specularColor * lightColor;
  }
  if (rim) {
    float R = smoothstep(rimRange.x, rimRange.y, 1.0 - max(dot(N, V), 0.0));
    c += R * rimColor;
  }
  if (toonStyle == 1) c = toonprepHatching(base.rgb * lightColor, diffuse, vToonUv);
  else if (toonStyle == 2) c = toonprepDither(c);
  gl_FragColor = vec4(c, 1.0);
  #include <colorspace_fragment>
}
`;

/** The defaults of toonprep preview (toonprep.preview.renderer.RenderOptions); colours sRGB. */
export const TOON_DEFAULTS = {
  lightDirection: [0.4, 0.75, 0.55],
  lightColor: [1, 1, 1],  // linear, as the previewer's
  bands: 3,
  ambient: 0.12,
  specular: false,
  specularThreshold: 0.5,
  specularPower: 48,
  specularColor: '#ffffff',
  rim: false,
  rimRange: [0.55, 1.0],
  rimColor: [0.45, 0.45, 0.45],
  ramp: null,                // a texture for every material (replaces bands and embedded ramps), or null
  rampHalfLambert: true,
  rampScale: 1,
  rampV: 0.5,
  embeddedRamps: true,       // use the ramp bake-ramp --embed gave a material (ToonprepLoaderPlugin)
  style: 'toon',             // 'toon' (bands / ramp), 'hatching' (needs tam), 'dither' (1-bit)
  tam: null,                 // the tonal art map of bake-ramp --hatching: loadTam('tam.json') or tamAtlas(texture, listing)
  hatchTilePixels: 256,      // hatching in screen space: pixels one TAM tile spans (1:1 at the TAM's size)
  hatchUvScale: null,        // tiles per TEXCOORD_0 unit instead of screen space
  dither: 'bayer',           // 'bayer' (8x8, computed in the shader) or 'blue-noise' (needs blueNoise)
  blueNoise: null,           // a threshold map: thresholdTexture(values, w, h) or prepareThresholdTexture(texture)
  inkColor: '#120e17',       // hatching and dither ink (sRGB)
  paperColor: '#ffffff',     // dither paper (sRGB); hatching's paper is the surface colour
};

const STYLES = ['toon', 'hatching', 'dither'];
const DITHERS = ['bayer', 'blue-noise'];

/**
 * The TAM `toonprep bake-ramp --hatching -o tam.png` writes (the atlas and its listing tam.json) as the toon
 * material's hatching reads it: { texture, tones, size, mips: [{ y, size }] }. The atlas holds level k of mip m at
 * texels (k * size, y_m) .. + size_m (row 0 on top); it is read texel by texel (nearest, no mips of its own, not
 * flipped), so levels never bleed into each other and the strokes stay 1-bit.
 */
export function tamAtlas(texture, listing) {
  const levels = listing && Array.isArray(listing.levels) ? listing.levels : [];
  if (!levels.length || !Array.isArray(levels[0].tiles) || !levels[0].tiles.length) {
    throw new Error('toonprep: not a bake-ramp --hatching listing (no levels with tiles)');
  }
  const tiles = levels[0].tiles;
  const size = tiles[0].size;
  const laidOut = levels.length <= 16 && tiles.length <= 16 && levels.every((level, k) => level.tiles.length === tiles.length
    && level.tiles.every((tile, m) => tile.x === k * size && tile.y === tiles[m].y && tile.size === tiles[m].size));
  if (!laidOut) throw new Error('toonprep: the listing is not an atlas of bake-ramp --hatching (levels side by side, mips top to bottom)');
  texture.magFilter = NearestFilter;
  texture.minFilter = NearestFilter;
  texture.generateMipmaps = false;
  texture.flipY = false;
  texture.needsUpdate = true;
  return { texture, tones: levels.map((level) => level.tone), size, mips: tiles.map((tile) => ({ y: tile.y, size: tile.size })) };
}

/** Fetches a bake-ramp --hatching listing (tam.json) and the atlas it names (or `image`): tamAtlas of them. */
export async function loadTam(url, { image = null } = {}) {
  const base = new URL(url, globalThis.location ? globalThis.location.href : undefined);
  const response = await fetch(base);
  if (!response.ok) throw new Error(`toonprep: ${url}: HTTP ${response.status}`);
  const listing = await response.json();
  const texture = await new TextureLoader().loadAsync(new URL(image || listing.image, base).href);
  return tamAtlas(texture, listing);
}

/** A threshold map for the 'blue-noise' dither from values in [0, 1] (rows top first, as
 * toonprep.ramp.dither.blue_noise), stored 8-bit as the previewer stores it (threshold_bytes): the nearest byte,
 * but 1..254, so that a shade of 1 is paper and 0 ink on every texel. */
export function thresholdTexture(values, width, height) {
  const data = new Uint8Array(width * height);
  for (let i = 0; i < data.length; i += 1) data[i] = Math.min(Math.max(Math.floor(values[i] * 255 + 0.5), 1), 254);
  const texture = new DataTexture(data, width, height, RedFormat, UnsignedByteType);
  texture.unpackAlignment = 1;
  return prepareThresholdTexture(texture);
}

/** A greyscale threshold image (a loaded PNG: red channel) as the dither reads it: nearest, not flipped. */
export function prepareThresholdTexture(texture) {
  texture.magFilter = NearestFilter;
  texture.minFilter = NearestFilter;
  texture.generateMipmaps = false;
  texture.flipY = false;
  texture.needsUpdate = true;
  return texture;
}

function padded(values, length, fill) {
  return Array.from({ length }, (_, i) => (i < values.length ? values[i] : fill));
}

function srgbColor(value) {
  return Array.isArray(value) ? new Color().setRGB(value[0], value[1], value[2], SRGBColorSpace) : new Color(value);
}

/** A ramp texture as the toon shader reads it: nearest filter, clamp to edge, no mipmaps, row 0 on top. */
export function prepareRampTexture(texture, { srgb = true } = {}) {
  texture.magFilter = NearestFilter;
  texture.minFilter = NearestFilter;
  texture.generateMipmaps = false;
  texture.flipY = false;
  if (srgb) texture.colorSpace = SRGBColorSpace;
  texture.needsUpdate = true;
  return texture;
}

const WHITE = new DataTexture(new Uint8Array([255, 255, 255, 255]), 1, 1, RGBAFormat);
WHITE.needsUpdate = true;

/** Throws (one message naming the fix) where the settings' style lacks its input or names no style. */
function checkStyle(settings) {
  const style = STYLES.indexOf(settings.style);
  if (style < 0) throw new Error(`toonprep: style must be one of ${STYLES.join(', ')}, got ${settings.style}`);
  if (!DITHERS.includes(settings.dither)) throw new Error(`toonprep: dither must be one of ${DITHERS.join(', ')}, got ${settings.dither}`);
  if (style === 1 && !settings.tam) {
    throw new Error("toonprep: style 'hatching' needs a tam: loadTam('tam.json') of toonprep bake-ramp --hatching -o tam.png");
  }
  if (style === 2 && settings.dither === 'blue-noise' && !settings.blueNoise) {
    throw new Error("toonprep: dither 'blue-noise' needs blueNoise: thresholdTexture(values, width, height)");
  }
}

/** The style uniforms (shaders/hatching.glsl, shaders/dither.glsl) from checked settings. */
function setStyle(u, settings) {
  u.toonStyle.value = STYLES.indexOf(settings.style);
  const tam = settings.tam;
  if (tam) {
    u.tam.value = tam.texture;
    u.tamLevels.value = tam.tones.length;
    u.tamTones.value = padded(tam.tones, 16, 1);
    u.tamMips.value = tam.mips.length;
    u.tamSize.value = tam.size;
    u.tamMipRows.value = padded(tam.mips.map((m) => m.y), 16, 0);
    u.tamMipSizes.value = padded(tam.mips.map((m) => m.size), 16, 1);
  }
  u.hatchScreenSpace.value = settings.hatchUvScale === null || settings.hatchUvScale === undefined;
  u.hatchTilePixels.value = settings.hatchTilePixels;
  u.hatchUvScale.value = settings.hatchUvScale ?? 1;
  u.inkColor.value.copy(srgbColor(settings.inkColor));
  u.paperColor.value.copy(srgbColor(settings.paperColor));
  u.ditherBlueNoise.value = settings.dither === 'blue-noise';
  u.blueNoise.value = settings.blueNoise || WHITE;
}

/**
 * Replaces the material of every Mesh under `object3d` (hulls, InstancedMesh and BatchedMesh excepted) by the toon
 * surface of shaders/toon.frag:
 * bands with the ambient floor (or a ramp), hard specular, Fresnel rim, base colour = colour factor * map * COLOR_0
 * (COLOR_0 is left out when it holds the outline normal, preset liltoon); or, with style 'hatching' / 'dither',
 * shaders/hatching.glsl / dither.glsl on the same diffuse term (tam: loadTam; blueNoise: thresholdTexture).
 * Settings are TOON_DEFAULTS' keys; colours sRGB except lightColor. A style missing its input throws, before any
 * material is replaced (set: before anything changes). Returns { materials, set(changes), dispose() } (dispose
 * restores the materials).
 */
export function applyToonShading(object3d, options = {}) {
  const settings = { ...TOON_DEFAULTS, ...options };
  checkStyle(settings);  // before any material is replaced
  const shared = {
    lightDirection: { value: new Vector3() },
    lightColor: { value: new Color() },
    bands: { value: 3 },
    ambient: { value: 0.12 },
    specular: { value: false },
    specularThreshold: { value: 0.5 },
    specularPower: { value: 48 },
    specularColor: { value: new Color() },
    rim: { value: false },
    rimRange: { value: new Vector2() },
    rimColor: { value: new Color() },
    toonStyle: { value: 0 },
    tam: { value: WHITE },
    tamLevels: { value: 1 },
    tamTones: { value: padded([], 16, 1) },
    tamMips: { value: 1 },
    tamSize: { value: 1 },
    tamMipRows: { value: padded([], 16, 0) },
    tamMipSizes: { value: padded([], 16, 1) },
    hatchScreenSpace: { value: true },
    hatchTilePixels: { value: 256 },
    hatchUvScale: { value: 1 },
    inkColor: { value: new Color() },
    paperColor: { value: new Color() },
    ditherBlueNoise: { value: false },
    blueNoise: { value: WHITE },
  };
  const replaced = new Map(); // mesh -> original material
  const cache = new Map();    // original material + variant -> toon material
  const toonMaterials = [];
  const toonOf = (original, geometry) => {
    const outline = geometry.userData && geometry.userData.toonprep && geometry.userData.toonprep.outline_normals;
    const masks = masksOf(geometry);
    const colorIsData = Boolean(outline && Array.isArray(outline.channels) && outline.channels.includes('COLOR_0'))
      || Boolean(masks && masks.channel === 'COLOR_0');
    const vertexColors = Boolean(geometry.attributes.color) && !colorIsData && original.vertexColors !== false;
    const flat = !geometry.attributes.normal;
    // bake-outline-normals wrote the masks' set since: its rgb is the outline normal, an offset there is superseded
    const superseded = Boolean(masks && outline && Array.isArray(outline.channels) && outline.channels.includes(masks.channel));
    const offset = masks && masks.offset && !superseded ? `${masks.attribute}.${masks.offset}` : '';
    const key = `${vertexColors}|${flat}|${offset}`;
    let variants = cache.get(original);
    if (!variants) cache.set(original, (variants = new Map()));
    if (variants.has(key)) return variants.get(key);
    const color = original.color ? original.color : new Color(1, 1, 1);
    const material = new ShaderMaterial({
      name: `toon ${original.name || ''}`.trim(),
      vertexShader: TOON_VERTEX,
      fragmentShader: TOON_FRAGMENT,
      vertexColors,
      defines: offset ? { TOONPREP_SHADOW_OFFSET: '', TOONPREP_MASK_ATTRIBUTE: masks.attribute,
        TOONPREP_OFFSET_COMPONENT: masks.offset } : {},
      side: original.side,
      uniforms: {
        ...shared,
        useRamp: { value: false },
        rampHalfLambert: { value: true },
        rampScale: { value: 1 },
        rampV: { value: 0.5 },
        ramp: { value: WHITE },
        baseColorFactor: { value: new Vector4(color.r, color.g, color.b, original.opacity ?? 1) },
        hasBaseColorTexture: { value: Boolean(original.map) },
        baseColorTexture: { value: original.map || WHITE },
        alphaCutoff: { value: original.alphaTest > 0 ? original.alphaTest : -1 },
        flatNormals: { value: flat },
      },
    });
    material.userData.toonprepSource = original;
    variants.set(key, material);
    toonMaterials.push(material);
    return material;
  };
  object3d.traverse((object) => {
    if (!object.isMesh || object.userData.toonprepHull || instanced(object)) return;
    replaced.set(object, object.material);
    object.material = Array.isArray(object.material)
      ? object.material.map((m) => toonOf(m, object.geometry))
      : toonOf(object.material, object.geometry);
  });
  const update = () => {
    const d = settings.lightDirection;
    shared.lightDirection.value.set(d[0], d[1], d[2]).normalize();
    shared.lightColor.value.setRGB(...settings.lightColor);
    shared.bands.value = Math.round(settings.bands);
    shared.ambient.value = settings.ambient;
    shared.specular.value = Boolean(settings.specular);
    shared.specularThreshold.value = settings.specularThreshold;
    shared.specularPower.value = settings.specularPower;
    shared.specularColor.value.copy(srgbColor(settings.specularColor));
    shared.rim.value = Boolean(settings.rim);
    shared.rimRange.value.set(settings.rimRange[0], settings.rimRange[1]);
    shared.rimColor.value.copy(srgbColor(settings.rimColor));
    setStyle(shared, settings);
    for (const material of toonMaterials) {
      const own = settings.embeddedRamps ? embeddedRamp(material.userData.toonprepSource) : undefined;
      const ramp = settings.ramp
        ? { texture: settings.ramp, halfLambert: settings.rampHalfLambert, scale: settings.rampScale, v: settings.rampV }
        : own;
      const u = material.uniforms;
      u.useRamp.value = Boolean(ramp);
      if (ramp) {
        u.ramp.value = ramp.texture;
        u.rampHalfLambert.value = ramp.halfLambert;
        u.rampScale.value = ramp.scale;
        u.rampV.value = ramp.v;
      }
    }
  };
  update();
  return {
    materials: toonMaterials,
    uniforms: shared,
    set(changes) {
      checkStyle({ ...settings, ...changes });  // a refused change changes nothing
      Object.assign(settings, changes);
      update();
    },
    dispose() {
      for (const [mesh, material] of replaced) mesh.material = material;
      for (const material of toonMaterials) material.dispose();
    },
  };
}
