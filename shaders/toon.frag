#version 330 core
// toonprep toon surface, fragment stage. All colours are linear; the render target does the sRGB encoding.
//
//   diffuse   I = max(N.L, 0), banded  D = max(ceil(I * B) / B, a)            (B = u_bands, a = u_ambient)
//             N.L is shifted by the bake-masks shadow offset o first: N.L + (2o - 1) (o = 0.5: no shift)
//             or with a ramp texture   D = k * ramp(u, v), u = 0.5 * N.L + 0.5 (half-Lambert) or max(N.L, 0)
//             (k = u_ramp_scale: 2 for a TF2-style lightwarp; v = u_ramp_v, the row)
//             (B <= 0 gives smooth Lambert max(I, a); with a = 0.12, bands k/B below a merge into the floor)
//   specular  S = step(t, pow(max(N.H, 0), p))                                 (hard on/off highlight)
//   rim       R = smoothstep(r0, r1, 1 - max(N.V, 0))                          (Fresnel rim, 0.55..1.0)
//   colour    base = factor * texture(base_color, uv) * COLOR_0
//             c = base.rgb * D * light + S * specular_color * light + R * rim_color
// Output 1 (optional for engines) is the view-space normal, read by edges_post.frag.
//
// Switches: a uniform declared inside #ifndef NAME may be fixed when compiling, by a line #define NAME VALUE
// after #version; the compiler then drops the code it turns off. The previewer fixes every switch it can (a
// CPU rasteriser runs both sides of a branch, even a uniform one); engines may keep them uniforms.

uniform vec3 u_light_direction;     // world space, unit, from the surface toward the light
uniform vec3 u_light_color;
uniform vec3 u_camera_position;     // world space
uniform mat3 u_view_rotation;       // world -> view rotation, for the normal output

uniform int u_bands;
uniform float u_ambient;
#ifndef u_use_ramp
uniform bool u_use_ramp;
#endif
uniform bool u_ramp_half_lambert;
uniform float u_ramp_scale;
uniform float u_ramp_v;
uniform sampler2D u_ramp;           // nearest filter, clamp to edge, no mipmaps (texel i covers [i/W, (i+1)/W])

uniform vec4 u_base_color_factor;
#ifndef u_has_base_color_texture
uniform bool u_has_base_color_texture;
#endif
uniform sampler2D u_base_color_texture;  // sRGB texture: sampling returns linear values
#ifndef u_alpha_cutoff
uniform float u_alpha_cutoff;       // glTF alphaMode MASK: discard below it; < 0 keeps every fragment
#endif

#ifndef u_specular
uniform bool u_specular;
#endif
uniform float u_specular_threshold; // t
uniform float u_specular_power;     // p
uniform vec3 u_specular_color;

#ifndef u_rim
uniform bool u_rim;
#endif
uniform vec2 u_rim_range;           // (r0, r1)
uniform vec3 u_rim_color;

#ifndef u_flat_normals
uniform bool u_flat_normals;        // primitive without NORMAL: face normals from screen derivatives (glTF rule)
#endif

// Styles past the bands (shaders/hatching.glsl, shaders/dither.glsl): 0 toon, 1 hatching, 2 1-bit dither.
#ifndef u_style
uniform int u_style;
#endif
#include "hatching.glsl"
#include "dither.glsl"

in vec3 v_world_position;
in vec3 v_world_normal;
in vec2 v_uv;
in vec4 v_color;
in float v_shadow_offset;   // bake-masks R (Guilty Gear): below 0.5 falls into shadow sooner

layout(location = 0) out vec4 f_color;
layout(location = 1) out vec4 f_view_normal;

void main()
{
    vec4 base = u_base_color_factor * v_color;
    if (u_has_base_color_texture)
        base *= texture(u_base_color_texture, v_uv);
    if (u_alpha_cutoff >= 0.0 && base.a < u_alpha_cutoff)
        discard;

    vec3 N = u_flat_normals ? cross(dFdx(v_world_position), dFdy(v_world_position)) : v_world_normal;
    N = normalize(N);
    if (!u_flat_normals && !gl_FrontFacing)
        N = -N;                     // double-sided materials light their back faces with the flipped normal
    vec3 L = u_light_direction;
    vec3 V = normalize(u_camera_position - v_world_position);
    float n_dot_l = dot(N, L) + 2.0 * v_shadow_offset - 1.0;

    vec3 diffuse;
    if (u_use_ramp) {
        float u = clamp(u_ramp_half_lambert ? 0.5 * n_dot_l + 0.5 : n_dot_l, 0.0, 1.0);
        diffuse = u_ramp_scale * texture(u_ramp, vec2(u, u_ramp_v)).rgb;
    } else {
        float I = clamp(n_dot_l, 0.0, 1.0);  // the shadow offset may push N.L past 1
        if (u_bands > 0)
            I = ceil(I * float(u_bands)) / float(u_bands);
        diffuse = vec3(max(I, u_ambient));
    }
    vec3 c = base.rgb * diffuse * u_light_color;

    if (u_specular) {
        vec3 H = normalize(L + V);
        float S = step(u_specular_threshold, pow(max(dot(N, H), 0.0), u_specular_power));
        c += S * u_specular_color * u_light_color;
    }
    if (u_rim) {
        float R = smoothstep(u_rim_range.x, u_rim_range.y, 1.0 - max(dot(N, V), 0.0));
        c += R * u_rim_color;
    }

    if (u_style == 1)
        c = toonprep_hatching(base.rgb * u_light_color, diffuse, v_uv);
    else if (u_style == 2)
        c = toonprep_dither(c);
    f_color = vec4(c, 1.0);         // opaque (alphaMode BLEND is drawn opaque too)
    f_view_normal = vec4(u_view_rotation * N, 1.0);
}
