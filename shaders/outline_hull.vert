#version 330 core
// toonprep inverted-hull outline, vertex stage (fragment stage: solid_color.frag). Draw the mesh a second
// time after the surface, FRONT faces culled, depth testing on: each vertex moves along its outline normal n,
// p' = p + n * w, and the back faces that show around the silhouette form the outline.
//
//   n  object-space outline direction decoded by outline_direction() (outline_normal.glsl); moved to world
//      space with the normal matrix, keeping its length (a baked, scaled n stays scaled)
//   w  u_outline_width * mask * k
//      u_outline_width: world units, or pixels when u_outline_screen_space (one pixel at the vertex's depth is
//      2 * clip.w / (P[1][1] * viewport height) world units, so the outline keeps its width on screen)
//      mask: outline_width_mask(), a vertex-colour alpha (0 removes the outline, e.g. on the inner mouth),
//      times the bake-masks width in_mask.y (1 when absent)
//      k: distance scaling clamp(distance(camera, p) / d_ref, k_min, k_max) from u_distance_scaling =
//      (d_ref, k_min, k_max), or 1 when d_ref <= 0 (lets world-width outlines keep some width far away)
// Seams are safe only when every copy of a split vertex carries the same n: that is what the bake step writes.
// Switches: a uniform inside #ifndef NAME may be fixed when compiling (#define NAME VALUE), as in toon.frag.

#include "outline_normal.glsl"

uniform mat4 u_model;
uniform mat3 u_normal_matrix;
uniform mat4 u_view;
uniform mat4 u_projection;
uniform vec3 u_camera_position;
uniform float u_viewport_height;    // pixels

#ifndef u_outline_encoding
uniform int u_outline_encoding;     // OUTLINE_* in outline_normal.glsl
#endif
#ifndef u_outline_tangent_space
uniform bool u_outline_tangent_space; // n is in the TANGENT frame (else object space)
#endif
#ifndef u_outline_unorm
uniform bool u_outline_unorm;       // octahedral TEXCOORD stored as unorm ([0,1] -> [-1,1])
#endif
uniform float u_outline_width;
#ifndef u_outline_screen_space
uniform bool u_outline_screen_space;
#endif
#ifndef u_distance_scaling
uniform vec3 u_distance_scaling;
#endif

in vec3 in_position;
in vec3 in_normal;
in vec4 in_tangent;     // TANGENT (xyz, w = bitangent sign), for the tangent-space encodings
in vec4 in_outline;     // the channel holding the outline normal, as decoded from its accessor
in vec4 in_color;       // COLOR_0; its alpha is the width mask unless the outline lives in a COLOR channel
in vec2 in_mask;        // bake-masks (shadow offset, outline width); (0.5, 1) when absent

void main()
{
    vec3 n_object = outline_direction(u_outline_encoding, u_outline_tangent_space, u_outline_unorm, in_outline,
                                      in_normal, in_tangent);
    float len = length(n_object);
    vec3 n_world = len > 0.0 ? normalize(u_normal_matrix * n_object) * len : vec3(0.0);

    vec4 world = u_model * vec4(in_position, 1.0);
    float width = u_outline_width * outline_width_mask(u_outline_encoding, in_outline, in_color) * in_mask.y;
    if (u_outline_screen_space) {
        float clip_w = (u_projection * (u_view * world)).w;
        width *= 2.0 * clip_w / (u_projection[1][1] * u_viewport_height);
    }
    if (u_distance_scaling.x > 0.0) {
        float k = distance(u_camera_position, world.xyz) / u_distance_scaling.x;
        width *= clamp(k, u_distance_scaling.y, u_distance_scaling.z);
    }
    world.xyz += n_world * width;
    gl_Position = u_projection * (u_view * world);  // two matrix-vector products, not a matrix product a vertex
}
