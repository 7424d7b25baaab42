#version 330 core
// toonprep geometry-shader silhouettes (stages: silhouette.vert, this, solid_color.frag). Input:
// GL_TRIANGLES_ADJACENCY from the index buffer that `toonprep build-adjacency` writes, six indices per triangle:
// 0, 2, 4 are the triangle, and 1, 3, 5 the far vertices of the neighbours across edges 0-2, 2-4 and 4-0.
// A boundary edge has no neighbour: its far vertex repeats a vertex of the triangle (meshoptimizer repeats the
// edge's first vertex), which reads as a degenerate or back-facing neighbour, so boundaries are always drawn.
//
// An edge is a silhouette when its triangle faces the camera and the neighbour does not (facing: the view-space
// triangle normal points to the eye, dot(cross(b - a, c - a), -a) > 0, times u_winding = -1 for mirrored
// transforms). Each silhouette edge becomes a screen-space quad u_width pixels wide on its outer side (away from
// the front-facing triangle, so the surface never covers it), extended by half the width at both ends so that
// consecutive edges join without gaps; its depth is the edge's, pulled toward the camera by u_depth_bias (NDC).

layout(triangles_adjacency) in;
layout(triangle_strip, max_vertices = 12) out;

uniform vec2 u_viewport_size;   // pixels
uniform float u_width;          // pixels
uniform float u_depth_bias;     // NDC depth units
uniform float u_winding;        // +1, or -1 when the model matrix mirrors (negative determinant)

in vec3 v_view_position[];

bool faces_camera(vec3 a, vec3 b, vec3 c)
{
    return u_winding * dot(cross(b - a, c - a), -a) > 0.0;
}

void emit_quad(vec4 c0, vec4 c1, vec4 c_inner)
{
    if (c0.w <= 0.0 || c1.w <= 0.0 || c_inner.w <= 0.0)
        return;                     // crosses the eye plane: not a visible silhouette
    vec2 half_viewport = 0.5 * u_viewport_size;
    vec2 s0 = c0.xy / c0.w * half_viewport;
    vec2 s1 = c1.xy / c1.w * half_viewport;
    vec2 s_inner = c_inner.xy / c_inner.w * half_viewport;   // the triangle's third vertex
    float z0 = c0.z / c0.w - u_depth_bias;
    float z1 = c1.z / c1.w - u_depth_bias;
    vec2 d = s1 - s0;
    float len = length(d);
    d = len > 0.0 ? d / len : vec2(1.0, 0.0);
    vec2 n = vec2(-d.y, d.x);
    if (dot(n, s_inner - s0) > 0.0)
        n = -n;
    n *= u_width;
    d *= 0.5 * u_width;
    gl_Position = vec4((s0 - d) / half_viewport, z0, 1.0); EmitVertex();
    gl_Position = vec4((s0 - d + n) / half_viewport, z0, 1.0); EmitVertex();
    gl_Position = vec4((s1 + d) / half_viewport, z1, 1.0); EmitVertex();
    gl_Position = vec4((s1 + d + n) / half_viewport, z1, 1.0); EmitVertex();
    EndPrimitive();
}

void main()
{
    vec3 p0 = v_view_position[0], p2 = v_view_position[2], p4 = v_view_position[4];
    if (!faces_camera(p0, p2, p4))
        return;
    if (!faces_camera(p0, v_view_position[1], p2))
        emit_quad(gl_in[0].gl_Position, gl_in[2].gl_Position, gl_in[4].gl_Position);
    if (!faces_camera(p2, v_view_position[3], p4))
        emit_quad(gl_in[2].gl_Position, gl_in[4].gl_Position, gl_in[0].gl_Position);
    if (!faces_camera(p4, v_view_position[5], p0))
        emit_quad(gl_in[4].gl_Position, gl_in[0].gl_Position, gl_in[2].gl_Position);
}
