// toonprep outline-normal decoding (included by outline_hull.vert and debug_normals.vert).
//
// The bake step writes the outline normal n into one channel; u_outline_encoding says how it decodes:
//   OUTLINE_VECTOR           _OUTLINE_NORMAL (float VEC3) or TANGENT.xyz: the vector as stored (its length is kept,
//                            so a bake may scale it, e.g. by 1/cos, to keep the hull's faces parallel)
//   OUTLINE_COLOR            COLOR_n: n = rgb * 2 - 1; COLOR_n.a is the width mask
//   OUTLINE_OCTAHEDRAL       TEXCOORD_n: a unit vector, octahedral; unorm values in [0,1] are first mapped to
//                            [-1,1] with e * 2 - 1 (u_outline_unorm); float values are used as they are
//   OUTLINE_LIGHTING_NORMAL  no baked channel: the lighting NORMAL itself (split normals tear the hull)
// and u_outline_tangent_space whether n is in object space or in the vertex's tangent frame, glTF's:
// x = T = TANGENT.xyz, y = B = cross(N, T) * TANGENT.w, z = N (the bake writes tangent space for COLOR and
// TEXCOORD by default: such a normal follows skinning and morphing through the frame).

const int OUTLINE_VECTOR = 0;
const int OUTLINE_COLOR = 1;
const int OUTLINE_OCTAHEDRAL = 2;
const int OUTLINE_LIGHTING_NORMAL = 3;

// Standard octahedral unfold: e in [-1,1]^2 -> unit vector. For the lower hemisphere (z < 0) the folded
// triangles are flipped back: xy = (1 - |yx|) * s(xy), s(a) = a >= 0 ? 1 : -1, written here in the equivalent
// form xy -= t * s(xy) with t = -z.
vec3 octahedral_decode(vec2 e)
{
    vec3 n = vec3(e, 1.0 - abs(e.x) - abs(e.y));
    float t = max(-n.z, 0.0);
    n.x += n.x >= 0.0 ? -t : t;
    n.y += n.y >= 0.0 ? -t : t;
    return normalize(n);
}

// Object-space outline direction from the raw channel value `data` (as the accessor decodes it: normalized
// integers already in [0,1]), the lighting normal and the glTF tangent (xyz, w = bitangent sign).
vec3 outline_direction(int encoding, bool tangent_space, bool unorm, vec4 data, vec3 normal, vec4 tangent)
{
    if (encoding == OUTLINE_LIGHTING_NORMAL)
        return normalize(normal);
    vec3 n = data.xyz;
    if (encoding == OUTLINE_COLOR)
        n = data.rgb * 2.0 - 1.0;
    else if (encoding == OUTLINE_OCTAHEDRAL)
        n = octahedral_decode(unorm ? data.xy * 2.0 - 1.0 : data.xy);
    if (!tangent_space)
        return n;
    vec3 N = normalize(normal);
    vec3 T = normalize(tangent.xyz);
    vec3 B = cross(N, T) * tangent.w;
    return T * n.x + B * n.y + N * n.z;
}

// Width mask in [0,1]: the alpha of the colour channel that holds the outline normal, else COLOR_0's alpha.
float outline_width_mask(int encoding, vec4 data, vec4 color)
{
    return encoding == OUTLINE_COLOR ? data.a : color.a;
}
