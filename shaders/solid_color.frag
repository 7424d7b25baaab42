#version 330 core
// toonprep flat colour (linear): the fragment stage of the inverted hull (outline_hull.vert), of the
// geometry-shader silhouettes (silhouette.geom) and of the normal-inspection lines (debug_normals.geom).

uniform vec4 u_color;

out vec4 f_color;

void main()
{
    f_color = u_color;
}
