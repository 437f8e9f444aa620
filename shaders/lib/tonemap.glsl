// Display transforms: exposure, tone mapping, sRGB encoding. The tone mapper and the encoding are chosen when
// the program is built (TONE_MAPPER, ENCODE_SRGB defines): software GL runs every branch of a uniform `if`.
#ifndef TONEMAP_GLSL
#define TONEMAP_GLSL
#ifndef TONE_MAPPER
#define TONE_MAPPER 1
#endif
#ifndef ENCODE_SRGB
#define ENCODE_SRGB 1
#endif

#define TONEMAP_NONE_ID 0              // linear radiance, clipped only by the framebuffer (measurement)
#define TONEMAP_KHRONOS_NEUTRAL_ID 1
#define TONEMAP_ACES_ID 2

// Khronos PBR Neutral tone mapper (Khronos 3D Commerce, 2024): keeps base colours faithful up to ~0.8.
vec3 toneMap_KhronosPbrNeutral(vec3 color) {
    const float startCompression = 0.8 - 0.04;
    const float desaturation = 0.15;
    float x = min(color.r, min(color.g, color.b));
    float offset = x < 0.08 ? x - 6.25 * x * x : 0.04;
    color -= offset;
    float peak = max(color.r, max(color.g, color.b));
    if (peak < startCompression) return color;
    const float d = 1.0 - startCompression;
    float newPeak = 1.0 - d * d / (peak + d - startCompression);
    color *= newPeak / peak;
    float g = 1.0 - 1.0 / (desaturation * (peak - newPeak) + 1.0);
    return mix(color, vec3(newPeak), g);
}

// ACES filmic fit by Stephen Hill (sRGB -> AP1 -> RRT+ODT fit -> sRGB), as in glTF-Sample-Viewer.
vec3 toneMap_ACES_Hill(vec3 color) {
    const mat3 ACESInputMat = mat3(0.59719, 0.07600, 0.02840, 0.35458, 0.90834, 0.13383, 0.04823, 0.01566, 0.83777);
    const mat3 ACESOutputMat = mat3(1.60475, -0.10208, -0.00327, -0.53108, 1.10813, -0.07276, -0.07367, -0.00605, 1.07602);
    color = ACESInputMat * color;
    vec3 a = color * (color + 0.0245786) - 0.000090537;
    vec3 b = color * (0.983729 * color + 0.4329510) + 0.238081;
    color = ACESOutputMat * (a / b);
    return clamp(color, 0.0, 1.0);
}

vec3 linearTosRGB(vec3 c) {
    c = clamp(c, 0.0, 1.0);
    return mix(c * 12.92, 1.055 * pow(c, vec3(1.0 / 2.4)) - 0.055, step(vec3(0.0031308), c));
}

// exposure in stops; returns display-referred sRGB, or linear radiance for TONEMAP_NONE.
vec3 displayTransform(vec3 radiance, float exposureStops) {
    vec3 c = radiance * exp2(exposureStops);
#if TONE_MAPPER == TONEMAP_KHRONOS_NEUTRAL_ID
    c = toneMap_KhronosPbrNeutral(c);
#elif TONE_MAPPER == TONEMAP_ACES_ID
    c = toneMap_ACES_Hill(c);
#endif
#if ENCODE_SRGB
    c = linearTosRGB(c);
#endif
    return c;
}

#endif
