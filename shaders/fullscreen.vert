#version 330 core
// toonprep full-screen pass, vertex stage: one triangle that covers the screen, from gl_VertexID alone (draw 3
// vertices, no vertex buffer). Used by edges_post.frag and srgb_encode.frag.

void main()
{
    vec2 p = vec2(float((gl_VertexID << 1) & 2), float(gl_VertexID & 2));   // (0,0), (2,0), (0,2)
    gl_Position = vec4(p * 2.0 - 1.0, 0.0, 1.0);
}
