// Split-sum BRDF integration table (Karis 2013): x = NoV, y = perceptual roughness;
// r = A, g = B with integral of the GGX lobe = f0 * A + B. Mirrored in renderer/brdf.py.
#include "fullscreen.glsl"

#if defined FRAGMENT_SHADER
#include "brdf.glsl"
#include "sampling.glsl"

in vec2 v_uv;
out vec4 fragColor;

uniform int u_sampleCount;

void main() {
    float NoV = max(v_uv.x, 1e-4);
    float alpha = max(v_uv.y * v_uv.y, 1e-3);
    vec3 v = vec3(sqrt(1.0 - NoV * NoV), 0.0, NoV);
    float A = 0.0;
    float B = 0.0;
    for (int i = 0; i < u_sampleCount; ++i) {
        vec3 h = importanceSampleGGX(hammersley2d(uint(i), uint(u_sampleCount)), alpha);
        vec3 l = normalize(2.0 * dot(v, h) * h - v);
        float NoL = clamp(l.z, 0.0, 1.0);
        float NoH = clamp(h.z, 0.0, 1.0);
        float VoH = clamp(dot(v, h), 0.0, 1.0);
        if (NoL > 0.0) {
            // pdf(l) = D NoH / (4 VoH); estimator of V * D * NoL / pdf = V * 4 VoH NoL / NoH
            float G_Vis = V_SmithGGXCorrelated(NoL, NoV, alpha) * 4.0 * VoH * NoL / max(NoH, 1e-6);
            float Fc = pow(1.0 - VoH, 5.0);
            A += (1.0 - Fc) * G_Vis;
            B += Fc * G_Vis;
        }
    }
    fragColor = vec4(A / float(u_sampleCount), B / float(u_sampleCount), 0.0, 1.0);
}
#endif
