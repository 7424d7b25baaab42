#version 330 core
// toonprep toon surface, vertex stage. Passes world-space position and normal to toon.frag.
// Matrices are column-vector convention (p_world = u_model * p); u_normal_matrix is the inverse transpose of
// u_model's upper 3x3, so normals stay perpendicular to surfaces under non-uniform scale.

uniform mat4 u_model;
uniform mat3 u_normal_matrix;
uniform mat4 u_view_projection;

in vec3 in_position;   // POSITION, object space
in vec3 in_normal;     // NORMAL, object space (ignored when toon.frag derives flat normals)
in vec2 in_uv;         // TEXCOORD of the base-colour texture
in vec4 in_color;      // COLOR_0 (linear), multiplies the base colour; (1,1,1,1) when absent
in vec2 in_mask;       // bake-masks: (shadow-threshold offset, outline width); (0.5, 1) when absent

out vec3 v_world_position;
out vec3 v_world_normal;
out vec2 v_uv;
out vec4 v_color;
out float v_shadow_offset;

void main()
{
    vec4 world = u_model * vec4(in_position, 1.0);
    v_world_position = world.xyz;
    v_world_normal = u_normal_matrix * in_normal;
    v_uv = in_uv;
    v_color = in_color;
    v_shadow_offset = in_mask.x;
    gl_Position = u_view_projection * world;
}
