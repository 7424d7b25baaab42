// Unity HLSL, preset `tangent`: TANGENT.xyz = object-space outline normal (only on materials without a normal map).
// float3 posOS = v.vertex.xyz + normalize(v.tangent.xyz) * _OutlineWidth;
float3 OutlineDirectionTangent(float4 tangentOS) { return normalize(tangentOS.xyz); }
