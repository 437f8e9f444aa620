// Image-based lighting: prefiltered GGX radiance (split sum, Karis 2013), irradiance from a cosine-convolved
// map (shaders/irradiance.glsl; SH9 rang on studio HDRIs) and multiple-scattering energy compensation
// (Fdez-Aguera 2019, "A Multiple-Scattering Microfacet Model for Real-Time Image-based Lighting").
#ifndef IBL_GLSL
#define IBL_GLSL

#include "equirect.glsl"

uniform sampler2D u_specularEnv;     // equirect; mip level i holds perceptual roughness i / (levels - 1)
uniform float u_specularLevels;
uniform sampler2D u_brdfLUT;         // (NoV, perceptualRoughness) -> (A, B): Fss Ess = f0 * A + B
uniform sampler2D u_irradianceEnv;   // E(n) / pi as an equirect map: Lambertian radiance for albedo 1
uniform vec2 u_envRotation;          // cos, sin of the environment rotation about +Y
uniform float u_envIntensity;        // linear multiplier (2^exposure stops)
uniform sampler2D u_sheenLUT;        // (NoV, sheen roughness) -> E: the sheen lobe's directional albedo
#ifndef MULTIPLE_SCATTERING
#define MULTIPLE_SCATTERING 1
#endif

vec3 getIBLRadianceGGX(vec3 n, vec3 v, float perceptualRoughness) {
    vec3 r = rotateEnvironment(reflect(-v, n), u_envRotation);
    float lod = perceptualRoughness * (u_specularLevels - 1.0);
    return textureLod(u_specularEnv, equirectUV(r), lod).rgb * u_envIntensity;
}

vec3 getIBLRadianceLambertian(vec3 n) {
    vec3 d = rotateEnvironment(n, u_envRotation);
    return textureLod(u_irradianceEnv, equirectUV(d), 0.0).rgb * u_envIntensity;
}

vec2 getDFG(float NoV, float perceptualRoughness) {
    return texture(u_brdfLUT, vec2(NoV, perceptualRoughness)).rg;
}

// KHR_materials_sheen: E(NoV) of the Charlie lobe (renderer/brdf.py sheen_albedo_lut).
float getSheenAlbedo(float NoV, float sheenRoughness) {
    return texture(u_sheenLUT, vec2(NoV, sheenRoughness)).r;
}

// Sheen under the environment as Filament lights cloth: the radiance prefiltered at the sheen roughness
// times the lobe's directional albedo (Filament reads the GGX-prefiltered map here too).
vec3 getIBLRadianceCharlie(vec3 n, vec3 v, float sheenRoughness, float NoV) {
    return getIBLRadianceGGX(n, v, sheenRoughness) * getSheenAlbedo(NoV, sheenRoughness);
}

// Single- and multiple-scattering specular weights. FssEss is the split-sum's f0 * A + B with a
// roughness-dependent Fresnel; FmsEms the energy the single-scattering lobe loses, returned as
// multiply-scattered light (it goes out with irradiance, Fdez-Aguera eq. 16).
void getIBLSpecularWeights(vec3 f0, float perceptualRoughness, float NoV, out vec3 FssEss, out vec3 FmsEms) {
    vec2 dfg = getDFG(NoV, perceptualRoughness);
    vec3 Fr = max(vec3(1.0 - perceptualRoughness), f0) - f0;
    vec3 k_S = f0 + Fr * pow(1.0 - NoV, 5.0);
    FssEss = k_S * dfg.x + dfg.y;
#if !MULTIPLE_SCATTERING
    FmsEms = vec3(0.0);
    return;
#endif
    float Ems = 1.0 - (dfg.x + dfg.y);
    vec3 F_avg = f0 + (1.0 - f0) / 21.0;
    FmsEms = Ems * FssEss * F_avg / (1.0 - F_avg * Ems);
}

#endif
