// toonprep hatching: a tonal art map (toonprep bake-ramp --hatching; Praun et al. 2001) read by the shade.
//
//   tone  t = 1 - D, D = the diffuse term the bands (or the ramp) give, as a grey (luminance)
//   level t lies between tones[k] and tones[k+1] (tone 0 = blank paper below tones[0]); the ink is the two
//         levels' textures mixed by where t falls between them (Praun's blend of adjacent levels):
//         h = mix(ink_k, ink_k+1, w), ink = 1 - texel (the TAM stores paper as 1)
//   colour c = mix(lit, ink_color, h * ink_strength), lit = base * light (the unshaded surface colour)
// The TAM texture holds the K levels side by side, its GL mip levels the TAM's own mips (toonprep.preview.styles);
// texels are read with texelFetch at the mip the pixel footprint asks for, so strokes stay crisp and 1-bit.
// Texture coordinates: screen space, gl_FragCoord.xy / u_hatch_tile_pixels (default), or the mesh's TEXCOORD
// times u_hatch_uv_scale.

uniform sampler2D u_tam;
uniform int u_tam_levels;               // K, 1..16
uniform float u_tam_tones[16];          // ascending ink coverages of the levels
uniform int u_tam_mips;                 // mip levels the TAM has
uniform float u_tam_size;               // texels a side of mip 0
uniform bool u_hatch_screen_space;
uniform float u_hatch_tile_pixels;      // screen space: pixels one texture tile spans
uniform float u_hatch_uv_scale;         // mesh UVs: tiles per unit of TEXCOORD
uniform vec3 u_ink_color;               // linear

float toonprep_tam_texel(int level, vec2 uv, int mip)
{
    int r = textureSize(u_tam, mip).y;
    ivec2 t = clamp(ivec2(floor(fract(uv) * float(r))), ivec2(0), ivec2(r - 1));
    return 1.0 - texelFetch(u_tam, ivec2(level * r + t.x, (r - 1) - t.y), mip).r;  // row 0 of the TAM is the top
}

float toonprep_tam_ink(float tone, vec2 uv, int mip)
{
    float lower = 0.0;
    for (int k = 0; k < u_tam_levels; ++k) {
        float upper = u_tam_tones[k];
        if (tone <= upper || k == u_tam_levels - 1) {
            float w = clamp((tone - lower) / max(upper - lower, 1e-6), 0.0, 1.0);
            float a = k == 0 ? 0.0 : toonprep_tam_texel(k - 1, uv, mip);
            return mix(a, toonprep_tam_texel(k, uv, mip), w);
        }
        lower = upper;
    }
    return 0.0;
}

vec3 toonprep_hatching(vec3 lit, vec3 diffuse, vec2 mesh_uv)
{
    float shade = clamp(dot(diffuse, vec3(0.2126, 0.7152, 0.0722)), 0.0, 1.0);
    vec2 uv = u_hatch_screen_space ? gl_FragCoord.xy / u_hatch_tile_pixels : mesh_uv * u_hatch_uv_scale;
    uv.y = -uv.y;  // v grows downward, as the TAM's rows
    vec2 texels = uv * u_tam_size;
    float footprint = max(length(dFdx(texels)), length(dFdy(texels)));
    int mip = clamp(int(floor(log2(max(footprint, 1e-6)) + 0.5)), 0, u_tam_mips - 1);
    return mix(lit, u_ink_color, toonprep_tam_ink(1.0 - shade, uv, mip));
}
