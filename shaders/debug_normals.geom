#version 330 core
// toonprep normal inspection: a point in, the line p -> p + u_length * n out (world units). Fragment stage:
// solid_color.frag.

layout(points) in;
layout(line_strip, max_vertices = 2) out;

uniform mat4 u_view_projection;
uniform float u_length;

in vec3 v_world_direction[];

void main()
{
    vec4 p = gl_in[0].gl_Position;
    gl_Position = u_view_projection * p;
    EmitVertex();
    gl_Position = u_view_projection * vec4(p.xyz + v_world_direction[0] * u_length, 1.0);
    EmitVertex();
    EndPrimitive();
}
