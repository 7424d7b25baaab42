// toonprep outline-normal decoding (included by outline_hull.vert and debug_normals.vert).
//
// The bake step writes the outline normal n into one of these channels; u_outline_encoding says which:
//   OUTLINE_OBJECT              _OUTLINE_NORMAL (float VEC3) or TANGENT.xyz: an object-space vector, used as is
//                               (its length is kept, so a bake may scale it, e.g. by 1/cos, to keep faces parallel)
//   OUTLINE_TANGENT_COLOR       COLOR_n.rgb: tangent space, n_ts = rgb * 2 - 1; COLOR_n.a is the width mask
//   OUTLINE_TANGENT_OCTAHEDRAL  TEXCOORD_n: tangent-space unit vector, octahedral; unorm values in [0,1] are
//                               first mapped to [-1,1] with e * 2 - 1 (u_outline_unorm)
//   OUTLINE_LIGHTING_NORMAL     no baked channel: the lighting NORMAL itself (split normals tear the hull)
// Tangent space is glTF's: x = T = TANGENT.xyz, y = B = cross(N, T) * TANGENT.w, z = N.

const int OUTLINE_OBJECT = 0;
const int OUTLINE_TANGENT_COLOR = 1;
const int OUTLINE_TANGENT_OCTAHEDRAL = 2;
const int OUTLINE_LIGHTING_NORMAL = 3;

// Standard octahedral unfold: e in [-1,1]^2 -> unit vector. For the lower hemisphere (z < 0) the folded
// triangles are flipped back: xy = (1 - |yx|) * sign(xy), written here in the equivalent form xy -= t * sign(xy).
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
vec3 outline_direction(int encoding, bool unorm, vec4 data, vec3 normal, vec4 tangent)
{
    if (encoding == OUTLINE_OBJECT)
        return data.xyz;
    if (encoding == OUTLINE_LIGHTING_NORMAL)
        return normalize(normal);
    vec3 n_ts;
    if (encoding == OUTLINE_TANGENT_COLOR)
        n_ts = data.rgb * 2.0 - 1.0;
    else
        n_ts = octahedral_decode(unorm ? data.xy * 2.0 - 1.0 : data.xy);
    vec3 N = normalize(normal);
    vec3 T = normalize(tangent.xyz);
    vec3 B = cross(N, T) * tangent.w;
    return normalize(T * n_ts.x + B * n_ts.y + N * n_ts.z);
}

// Width mask in [0,1]: the alpha of the colour channel that holds the outline normal, else COLOR_0's alpha.
float outline_width_mask(int encoding, vec4 data, vec4 color)
{
    return encoding == OUTLINE_TANGENT_COLOR ? data.a : color.a;
}
