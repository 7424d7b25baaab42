// Unity HLSL, preset `unity-uv`: TEXCOORD_3 (Unity's uv3) = octahedral tangent-space outline normal, float.
// For --encoding unorm16 first map e = uv * 2 - 1.
float3 OctahedralDecode(float2 e)
{
    float3 v = float3(e, 1 - abs(e.x) - abs(e.y));
    float t = saturate(-v.z);
    v.xy += (1 - 2 * step(0, v.xy)) * t;                            // = (1 - |v.yx|) * sign(v.xy) below the equator
    return normalize(v);
}
float3 OutlineDirectionUV3(float3 normalOS, float4 tangentOS, float2 uv3)
{
    float3 n = OctahedralDecode(uv3);
    float3 bitangent = cross(normalOS, tangentOS.xyz) * tangentOS.w;
    return normalize(tangentOS.xyz * n.x + bitangent * n.y + normalOS * n.z);
}
