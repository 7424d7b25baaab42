// toonprep 1-bit dither (Return of the Obra Dinn look): every pixel is the paper or the ink colour.
//
//   v = luminance of the shaded colour c (linear light), T = threshold map texel under the pixel
//   out = v > T ? paper : ink
// T is an 8x8 ordered Bayer index computed here (u_dither_blue_noise false), or a blue-noise threshold map
// (toonprep.ramp.dither.blue_noise, void and cluster) in u_blue_noise, texel (x mod W, y mod H) of the screen.
// A flat shade v lights a fraction v of the pixels, so the picture keeps its brightness in linear light.

uniform bool u_dither_blue_noise;
uniform sampler2D u_blue_noise;         // R: thresholds b / 255, b in 1..254 (toonprep.ramp.dither.threshold_bytes), nearest, repeat
uniform vec3 u_paper_color;             // linear
// u_ink_color is declared in hatching.glsl (both styles use it)

float toonprep_bayer8(ivec2 p)
{
    // M_2n = [[4M, 4M+2], [4M+3, 4M+1]] three times: the bits of x^y and y interleaved, lowest bit first
    int x = p.x & 7;
    int y = p.y & 7;
    int xy = x ^ y;
    int index = ((xy & 1) << 5) | ((y & 1) << 4) | ((xy & 2) << 2) | ((y & 2) << 1) | ((xy & 4) >> 1) | ((y & 4) >> 2);
    return (float(index) + 0.5) / 64.0;
}

vec3 toonprep_dither(vec3 c)
{
    float v = dot(c, vec3(0.2126, 0.7152, 0.0722));
    ivec2 p = ivec2(gl_FragCoord.xy);
    float threshold;
    if (u_dither_blue_noise) {
        ivec2 size = textureSize(u_blue_noise, 0);
        threshold = texelFetch(u_blue_noise, ivec2(p.x % size.x, (size.y - 1) - p.y % size.y), 0).r;
    } else {
        threshold = toonprep_bayer8(ivec2(p.x, 7 - (p.y & 7)));
    }
    return v > threshold ? u_paper_color : u_ink_color;
}
