// One level of the prefiltered specular environment: radiance convolved with the GGX lobe for
// N = V = R (Karis 2013), by filtered importance sampling (Colbert & Krivanek 2007) over the
// source environment's mip chain. Output is equirectangular, like the source.
#include "fullscreen.glsl"

#if defined FRAGMENT_SHADER
#include "brdf.glsl"
#include "sampling.glsl"
#include "equirect.glsl"

in vec2 v_uv;
out vec4 fragColor;

uniform sampler2D u_sourceEnv;
uniform vec2 u_sourceSize;          // width, height of the source's level 0
uniform float u_perceptualRoughness;
uniform int u_sampleCount;

void main() {
    vec3 n = equirectDirection(v_uv);
    if (u_perceptualRoughness <= 0.0) {
        fragColor = vec4(textureLod(u_sourceEnv, v_uv, 0.0).rgb, 1.0);
        return;
    }
    float alpha = max(u_perceptualRoughness * u_perceptualRoughness, 1e-3);
    mat3 frame = tangentFrame(n);
    vec3 sum = vec3(0.0);
    float weight = 0.0;
    float texelBase = (6.283185307179586 / u_sourceSize.x) * (3.141592653589793 / u_sourceSize.y);
    for (int i = 0; i < u_sampleCount; ++i) {
        vec3 h = frame * importanceSampleGGX(hammersley2d(uint(i), uint(u_sampleCount)), alpha);
        vec3 l = normalize(2.0 * dot(n, h) * h - n);
        float NoL = dot(n, l);
        if (NoL <= 0.0) continue;
        float NoH = clamp(dot(n, h), 0.0, 1.0);
        float pdf = D_GGX(NoH, alpha) * 0.25;                  // D NoH / (4 VoH), with V = N
        float omegaS = 1.0 / (float(u_sampleCount) * pdf + 1e-6);
        float sinTheta = max(sqrt(max(1.0 - l.y * l.y, 0.0)), 1e-3);
        float omegaP = texelBase * sinTheta;
        float lod = max(0.5 * log2(omegaS / omegaP) + 1.0, 0.0);
        sum += textureLod(u_sourceEnv, equirectUV(l), lod).rgb * NoL;
        weight += NoL;
    }
    fragColor = vec4(sum / max(weight, 1e-6), 1.0);
}
#endif
