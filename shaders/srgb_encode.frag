#version 330 core
// toonprep preview output (stages: fullscreen.vert, this): the resolved linear colour -> 8-bit sRGB, rounded to
// nearest, into an integer target read back as is. Previewer plumbing, not part of the toon model: engines render
// into sRGB targets that encode in hardware. Float32 input: a float16 target would round values down first.
//
//   s = 12.92 c                      for c <= 0.0031308
//   s = 1.055 c^(1/2.4) - 0.055      otherwise;   alpha is stored linear

uniform sampler2D u_linear;

out uvec4 f_srgb8;

void main()
{
    vec4 c = texelFetch(u_linear, ivec2(gl_FragCoord.xy), 0);
    c = clamp(mix(c, vec4(0.0), vec4(isnan(c))), 0.0, 1.0);   // NaN -> 0
    vec3 curve = 1.055 * pow(c.rgb, vec3(1.0 / 2.4)) - 0.055;
    vec3 s = mix(curve, 12.92 * c.rgb, vec3(lessThanEqual(c.rgb, vec3(0.0031308))));
    f_srgb8 = uvec4(floor(vec4(s, c.a) * 255.0 + 0.5));
}
