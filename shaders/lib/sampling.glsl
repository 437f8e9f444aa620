// Low-discrepancy sampling for the GGX prefilter and the split-sum BRDF LUT (Karis 2013, "Real Shading in
// Unreal Engine 4"; Colbert & Krivanek 2007, GPU Gems 3 ch. 20 for filtered importance sampling).
#ifndef SAMPLING_GLSL
#define SAMPLING_GLSL

float radicalInverse_VdC(uint bits) {
    bits = (bits << 16u) | (bits >> 16u);
    bits = ((bits & 0x55555555u) << 1u) | ((bits & 0xAAAAAAAAu) >> 1u);
    bits = ((bits & 0x33333333u) << 2u) | ((bits & 0xCCCCCCCCu) >> 2u);
    bits = ((bits & 0x0F0F0F0Fu) << 4u) | ((bits & 0xF0F0F0F0u) >> 4u);
    bits = ((bits & 0x00FF00FFu) << 8u) | ((bits & 0xFF00FF00u) >> 8u);
    return float(bits) * 2.3283064365386963e-10;
}

vec2 hammersley2d(uint i, uint n) {
    return vec2(float(i) / float(n), radicalInverse_VdC(i));
}

// GGX normal distribution sampled in tangent space (z = normal): returns the half vector.
vec3 importanceSampleGGX(vec2 xi, float alphaRoughness) {
    float a2 = alphaRoughness * alphaRoughness;
    float phi = 2.0 * 3.141592653589793 * xi.x;
    float cosTheta = sqrt(clamp((1.0 - xi.y) / (1.0 + (a2 - 1.0) * xi.y), 0.0, 1.0));
    float sinTheta = sqrt(clamp(1.0 - cosTheta * cosTheta, 0.0, 1.0));
    return vec3(sinTheta * cos(phi), sinTheta * sin(phi), cosTheta);
}

mat3 tangentFrame(vec3 n) {
    vec3 up = abs(n.y) < 0.999 ? vec3(0.0, 1.0, 0.0) : vec3(1.0, 0.0, 0.0);
    vec3 t = normalize(cross(up, n));
    vec3 b = cross(n, t);
    return mat3(t, b, n);
}

#endif
