// Unity HLSL, preset `liltoon`: COLOR_0.rgb = tangent-space outline normal * 0.5 + 0.5 (unorm8), COLOR_0.a = width.
// Vertex stage of the outline pass (Cull Front). glTF's frame: T = tangent.xyz, B = cross(N, T) * tangent.w.
float3 OutlineDirectionLilToon(float3 normalOS, float4 tangentOS, float4 color)
{
    float3 n = color.rgb * 2 - 1;                                   // tangent space
    float3 bitangent = cross(normalOS, tangentOS.xyz) * tangentOS.w;
    return normalize(tangentOS.xyz * n.x + bitangent * n.y + normalOS * n.z);
}
// float3 posOS = v.vertex.xyz + OutlineDirectionLilToon(v.normal, v.tangent, v.color) * _OutlineWidth * v.color.a;
