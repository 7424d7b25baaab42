// three.js, preset `threejs` (the default): _OUTLINE_NORMAL, float VEC3, object space.
// Outline material (ShaderMaterial, side: BackSide); GLTFLoader lower-cases custom attribute names.
attribute vec3 _outline_normal;
uniform float outlineWidth;          // model units
void main() {
    vec3 p = position + normalize(_outline_normal) * outlineWidth;
    gl_Position = projectionMatrix * modelViewMatrix * vec4(p, 1.0);
}
