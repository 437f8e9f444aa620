// BRDF terms of the glTF 2.0 metallic-roughness model (glTF 2.0 spec, Appendix B), named as the literature
// names them. A numpy mirror with the same names lives in renderer/brdf.py so tests can check values.
#ifndef BRDF_GLSL
#define BRDF_GLSL

const float M_PI = 3.141592653589793;

// Schlick 1994, "An Inexpensive BRDF Model for Physically-based Rendering".
vec3 F_Schlick(vec3 f0, vec3 f90, float VoH) {
    return f0 + (f90 - f0) * pow(clamp(1.0 - VoH, 0.0, 1.0), 5.0);
}

// Walter et al. 2007, "Microfacet Models for Refraction through Rough Surfaces" (Trowbridge-Reitz / GGX).
float D_GGX(float NoH, float alphaRoughness) {
    float a2 = alphaRoughness * alphaRoughness;
    float f = (NoH * NoH) * (a2 - 1.0) + 1.0;
    return a2 / (M_PI * f * f);
}

// Heitz 2014, "Understanding the Masking-Shadowing Function in Microfacet-Based BRDFs": height-correlated
// Smith, folded with the 1 / (4 NoL NoV) of the microfacet BRDF (glTF spec's V term).
float V_SmithGGXCorrelated(float NoL, float NoV, float alphaRoughness) {
    float a2 = alphaRoughness * alphaRoughness;
    float ggxV = NoL * sqrt(NoV * NoV * (1.0 - a2) + a2);
    float ggxL = NoV * sqrt(NoL * NoL * (1.0 - a2) + a2);
    float ggx = ggxV + ggxL;
    return ggx > 0.0 ? 0.5 / ggx : 0.0;
}

// Lambert 1760: the diffuse lobe, 1 / pi times the diffuse colour.
vec3 Fd_Lambert(vec3 diffuseColor) {
    return diffuseColor / M_PI;
}

// Specular microfacet lobe without Fresnel: the glTF spec's specular_brdf = V * D (F applied by the caller).
float BRDF_specularGGX(float NoL, float NoV, float NoH, float alphaRoughness) {
    return V_SmithGGXCorrelated(NoL, NoV, alphaRoughness) * D_GGX(NoH, alphaRoughness);
}

// Estevez and Kulla 2017, "Production Friendly Microfacet Sheen BRDF": the Charlie distribution of
// KHR_materials_sheen, alpha = sheenRoughness^2. sin^2 is floored as Filament does (no 0^0 at NoH = 1).
float D_Charlie(float sheenRoughness, float NoH) {
    float alpha = max(sheenRoughness * sheenRoughness, 1e-3);
    float invAlpha = 1.0 / alpha;
    float sin2h = max(1.0 - NoH * NoH, 0.0078125);
    return (2.0 + invAlpha) * pow(sin2h, invAlpha * 0.5) / (2.0 * M_PI);
}

// Neubelt and Pettineo 2013, "Crafting a Next-Gen Material Pipeline for The Order: 1886": the cloth
// visibility term Filament pairs with the Charlie distribution.
float V_Neubelt(float NoV, float NoL) {
    return 1.0 / (4.0 * max(NoL + NoV - NoL * NoV, 1e-4));
}

// The sheen lobe without its colour: KHR_materials_sheen's sheen_brdf = D * V (no Fresnel).
float BRDF_specularSheen(float sheenRoughness, float NoL, float NoV, float NoH) {
    return D_Charlie(sheenRoughness, NoH) * V_Neubelt(NoV, NoL);
}

#endif
