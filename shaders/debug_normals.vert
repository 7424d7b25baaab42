#version 330 core
// toonprep normal inspection, vertex stage: each vertex (drawn as a point) hands its world position and the
// world-space direction to show (the lighting normal with OUTLINE_LIGHTING_NORMAL, else the decoded outline
// normal, length kept) to debug_normals.geom, which draws it as a short line.

#include "outline_normal.glsl"

uniform mat4 u_model;
uniform mat3 u_normal_matrix;
uniform int u_outline_encoding;
uniform bool u_outline_tangent_space;
uniform bool u_outline_unorm;

in vec3 in_position;
in vec3 in_normal;
in vec4 in_tangent;
in vec4 in_outline;

out vec3 v_world_direction;

void main()
{
    vec3 n_object = outline_direction(u_outline_encoding, u_outline_tangent_space, u_outline_unorm, in_outline,
                                      in_normal, in_tangent);
    float len = length(n_object);
    v_world_direction = len > 0.0 ? normalize(u_normal_matrix * n_object) * len : vec3(0.0);
    gl_Position = u_model * vec4(in_position, 1.0);    // world space; the geometry stage projects
}
