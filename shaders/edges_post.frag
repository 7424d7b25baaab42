#version 330 core
// toonprep screen-space edges (stages: fullscreen.vert, this): a post-process on the depth buffer and the
// view-normal buffer (toon.frag output 1). Draw over the colour buffer with alpha blending, depth testing off.
//
//   gradient   Sobel 3x3 (u_operator = 0; divided by 4, so a step of height h reads h) or
//              Roberts cross 2x2 (u_operator = 1) of two signals:
//   depth      linear view depth z: edge when |grad z| / z > u_depth_threshold (relative, so it does not
//              depend on the model's size or distance)
//   normal     view-space normal n (0 on the background): edge when |grad n| > u_normal_threshold
//              (|grad n| of a crease between faces at angle a is 2 sin(a / 2))
// The background sits at the far plane, so silhouettes trip the depth test, creases the normal test.

uniform sampler2D u_depth;          // window depth in [0,1], single sample
uniform sampler2D u_view_normal;    // xyz = view-space normal, single sample
uniform int u_operator;
uniform vec2 u_depth_range;         // (near, far) of the perspective projection
uniform float u_depth_threshold;
uniform float u_normal_threshold;
uniform vec4 u_edge_color;

out vec4 f_color;

// xyz: view normal, w: linear depth at pixel p (clamped to the image).
vec4 sample_signals(ivec2 p)
{
    ivec2 q = clamp(p, ivec2(0), textureSize(u_depth, 0) - 1);
    float d = texelFetch(u_depth, q, 0).r * 2.0 - 1.0;
    float n = u_depth_range.x, f = u_depth_range.y;
    float z = 2.0 * n * f / (f + n - d * (f - n));
    return vec4(texelFetch(u_view_normal, q, 0).xyz, z);
}

void main()
{
    ivec2 p = ivec2(gl_FragCoord.xy);
    vec4 gx, gy;
    if (u_operator == 0) {
        vec4 s00 = sample_signals(p + ivec2(-1, -1)), s10 = sample_signals(p + ivec2(0, -1));
        vec4 s20 = sample_signals(p + ivec2(1, -1)), s01 = sample_signals(p + ivec2(-1, 0));
        vec4 s21 = sample_signals(p + ivec2(1, 0)), s02 = sample_signals(p + ivec2(-1, 1));
        vec4 s12 = sample_signals(p + ivec2(0, 1)), s22 = sample_signals(p + ivec2(1, 1));
        gx = 0.25 * ((s20 + 2.0 * s21 + s22) - (s00 + 2.0 * s01 + s02));
        gy = 0.25 * ((s02 + 2.0 * s12 + s22) - (s00 + 2.0 * s10 + s20));
    } else {
        vec4 s00 = sample_signals(p), s11 = sample_signals(p + ivec2(1, 1));
        vec4 s10 = sample_signals(p + ivec2(1, 0)), s01 = sample_signals(p + ivec2(0, 1));
        gx = s00 - s11;
        gy = s10 - s01;
    }
    float depth_edge = length(vec2(gx.w, gy.w)) / sample_signals(p).w;
    float normal_edge = sqrt(dot(gx.xyz, gx.xyz) + dot(gy.xyz, gy.xyz));
    if (depth_edge <= u_depth_threshold && normal_edge <= u_normal_threshold)
        discard;
    f_color = u_edge_color;
}
