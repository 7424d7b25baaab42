#version 330 core
// toonprep screen-space edges, vertex stage: one triangle that covers the screen (no vertex buffer; draw 3
// vertices). Stage two is edges_post.frag.

void main()
{
    vec2 p = vec2(float((gl_VertexID << 1) & 2), float(gl_VertexID & 2));   // (0,0), (2,0), (0,2)
    gl_Position = vec4(p * 2.0 - 1.0, 0.0, 1.0);
}
