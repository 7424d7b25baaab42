// three.js, preset `threejs` (the default): _OUTLINE_NORMAL, float VEC3, object space. The vertex stage of an
// inverted hull for a hand-made THREE.ShaderMaterial; shaders/engines/three/toonprep-three.js (addOutlineHull) does
// all of this for every preset, plus the mesh set-up and morph deltas of the channel.
//
//   new THREE.ShaderMaterial({ vertexShader: <this file>, fragmentShader: <solid colour>, side: THREE.BackSide,
//     uniforms: { outlineWidth: {value: 0.01}, outlinePixels: {value: false}, outlineViewportHeight: {value: 1} } })
//
// on a second Mesh sharing the geometry (a SkinnedMesh bound to the same skeleton and bind matrix for skinned
// meshes; the same morphTargetInfluences array for morphing ones). GLTFLoader lower-cases custom attribute names.
// Width: world units (the push happens in world space, so node scale does not change it), or pixels when
// outlinePixels (one pixel at the vertex's depth = 2 * clip.w / (P[1][1] * viewport height)).
#include <common>
#include <morphtarget_pars_vertex>
#include <skinning_pars_vertex>
attribute vec3 _outline_normal;
uniform float outlineWidth;
uniform bool outlinePixels;
uniform float outlineViewportHeight;     // pixels: renderer.getCurrentViewport(v).w in onBeforeRender

void main() {
    #include <skinbase_vertex>
    #include <begin_vertex>
    #include <morphtarget_vertex>
    #include <skinning_vertex>
    vec3 n = _outline_normal;            // length kept: bake-outline-normals --compensate stores the width factor
    #ifdef USE_SKINNING
        mat4 skinMatrix = bindMatrixInverse * (skinWeight.x * boneMatX + skinWeight.y * boneMatY +
                                               skinWeight.z * boneMatZ + skinWeight.w * boneMatW) * bindMatrix;
        n = (skinMatrix * vec4(n, 0.0)).xyz;
    #endif
    float len = length(n);
    vec3 nWorld = len > 0.0 ? normalize(transpose(inverse(mat3(modelMatrix))) * n) * len : vec3(0.0);
    vec4 world = modelMatrix * vec4(transformed, 1.0);
    float width = outlineWidth;
    if (outlinePixels)
        width *= 2.0 * (projectionMatrix * viewMatrix * world).w / (projectionMatrix[1][1] * outlineViewportHeight);
    world.xyz += nWorld * width;
    gl_Position = projectionMatrix * viewMatrix * world;
}
