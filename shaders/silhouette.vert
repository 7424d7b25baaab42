#version 330 core
// toonprep geometry-shader silhouettes, vertex stage: clip and view positions for silhouette.geom.

uniform mat4 u_model;
uniform mat4 u_view;
uniform mat4 u_projection;

in vec3 in_position;

out vec3 v_view_position;

void main()
{
    vec4 view = u_view * (u_model * vec4(in_position, 1.0));
    v_view_position = view.xyz;
    gl_Position = u_projection * view;
}
