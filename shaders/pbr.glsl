// Garment shading: glTF 2.0 metallic-roughness under image-based lighting plus one optional punctual light,
// with per-panel metric tiling of the fabric maps and clipped print decals composited over it.
// Composition follows Khronos glTF-Sample-Viewer's pbr.frag; the terms live in lib/. As there, features are
// compile-time defines (PRINT_COUNT, LIGHT_TYPE, USE_IBL, DEBUG_VIEW, MULTIPLE_SCATTERING, TONE_MAPPER,
// ENCODE_SRGB, USE_SHEEN, HIGHLIGHT), one program per combination in use: software GL pays for every branch
// of a uniform `if`.
#ifndef PRINT_COUNT
#define PRINT_COUNT 0
#endif
#ifndef LIGHT_TYPE
#define LIGHT_TYPE 0
#endif
#ifndef USE_IBL
#define USE_IBL 1
#endif
#ifndef DEBUG_VIEW
#define DEBUG_VIEW 0
#endif
#ifndef USE_SHEEN
#define USE_SHEEN 0
#endif
#ifndef HIGHLIGHT
#define HIGHLIGHT 0
#endif

#if defined VERTEX_SHADER

in vec3 in_position;
in vec3 in_normal;
in vec2 in_uv;
in vec4 in_tangent;   // xyz tangent along +U, w = handedness of the bitangent (+V)

uniform mat4 u_viewProjection;

out vec3 v_position;
out vec3 v_normal;
out vec4 v_tangent;
out vec2 v_uv;

void main() {
    v_position = in_position;
    v_normal = in_normal;
    v_tangent = in_tangent;
    v_uv = in_uv;
    gl_Position = u_viewProjection * vec4(in_position, 1.0);
}

#elif defined FRAGMENT_SHADER

#include "brdf.glsl"
#include "sampling.glsl"
#include "ibl.glsl"
#include "tonemap.glsl"

in vec3 v_position;
in vec3 v_normal;
in vec4 v_tangent;
in vec2 v_uv;

#if DEBUG_VIEW == 6
layout(location = 0) out vec4 fragColor;
layout(location = 1) out vec4 fragTiles;   // the second target of the albedo + tiles pass
#elif DEBUG_VIEW == 7
layout(location = 0) out vec4 fragColor;
layout(location = 1) out vec4 fragAlbedo;  // the lit image with its albedo and tile coordinates beside it
layout(location = 2) out vec4 fragTiles;
#else
out vec4 fragColor;
#endif

// Camera
uniform vec3 u_cameraPosition;
uniform bool u_orthographic;
uniform vec3 u_cameraForward;      // for orthographic views: every view ray is parallel to it

// Material maps (repeat-wrapped), two fetches per sample: albedo as SRGB8_ALPHA8 (RGB decoded by the
// sampler) with linear roughness in alpha; the tangent-space normal with metallic in alpha.
uniform sampler2D u_albedoMap;
uniform sampler2D u_normalMap;
uniform vec3 u_albedoFactor;
uniform float u_roughnessFactor;
uniform float u_metallicFactor;
uniform float u_normalScale;
uniform bool u_normalDirectX;      // DirectX convention: green channel points to -V
// KHR_materials_sheen (USE_SHEEN 1): the velvet-like rim of fibres, over the layers below.
uniform vec3 u_sheenColor;         // linear
uniform float u_sheenRoughness;

// Tiling: panel UV -> centimetres on the garment -> tile space.
uniform vec2 u_panelOriginUV;      // the panel's UV bounding-box minimum
uniform float u_cmPerUV;           // centimetres of garment surface per UV unit, measured per panel
uniform vec2 u_tileSizeCm;
uniform vec2 u_tileRotation;       // cos, sin of the tile angle
uniform vec2 u_tileOffsetCm;

// Prints: clipped decals in the panel's centimetre space.
uniform vec2 u_printCenterCm[4];
uniform vec2 u_printSizeCm[4];
uniform vec2 u_printRotation[4];
uniform float u_printOpacity[4];
uniform float u_printRoughness[4];
uniform float u_printMetallic[4];
uniform sampler2D u_printMap0;
uniform sampler2D u_printMap1;
uniform sampler2D u_printMap2;
uniform sampler2D u_printMap3;

// Lights
// USE_IBL 0 turns image-based lighting off (the flat point-light renders); LIGHT_TYPE 0 none, 1 directional, 2 point
uniform vec3 u_lightDirection;     // direction the directional light travels
uniform vec3 u_lightPosition;
uniform vec3 u_lightColor;         // colour * intensity (irradiance at 1 m for a point light)

// Output
const vec3 HIGHLIGHT_COLOR = vec3(1.0, 0.62, 0.18);
uniform float u_exposure;          // stops
uniform vec3 u_whiteBalance;       // the camera's white balance: linear gains per channel
// DEBUG_VIEW: 0 lit, 1 albedo, 2 normal, 3 roughness, 4 metallic, 5 tile coordinates, 6 albedo and tile
// coordinates at once, into two targets, 7 lit, albedo and tile coordinates at once, into three

struct MaterialSample {
    vec3 baseColor;
    vec3 normalTS;                 // tangent-space normal in UV axes
    float perceptualRoughness;
    float metallic;
};

vec2 rotate2(vec2 p, vec2 cs) { return vec2(cs.x * p.x - cs.y * p.y, cs.y * p.x + cs.x * p.y); }

vec2 panelCm() { return (v_uv - u_panelOriginUV) * u_cmPerUV; }

vec2 tileCoordinates(vec2 cm) { return rotate2(cm - u_tileOffsetCm, u_tileRotation) / u_tileSizeCm; }

MaterialSample sampleFabric(vec2 t) {
    MaterialSample m;
    vec4 albedoRoughness = texture(u_albedoMap, t);
    vec4 normalMetallic = texture(u_normalMap, t);
    m.baseColor = albedoRoughness.rgb * u_albedoFactor;
    vec3 n = normalMetallic.rgb * 2.0 - 1.0;
    if (u_normalDirectX) n.y = -n.y;
    n.xy *= u_normalScale;
    // The map's axes are the tile's; turn them back into the panel's UV axes.
    n.xy = rotate2(n.xy, vec2(u_tileRotation.x, -u_tileRotation.y));
    m.normalTS = normalize(n);
    m.perceptualRoughness = clamp(albedoRoughness.a * u_roughnessFactor, 0.0, 1.0);
    m.metallic = clamp(normalMetallic.a * u_metallicFactor, 0.0, 1.0);
    return m;
}

void applyPrint(inout MaterialSample m, sampler2D map, int i, vec2 cm) {
    vec2 local = rotate2(cm - u_printCenterCm[i], vec2(u_printRotation[i].x, -u_printRotation[i].y));
    vec2 p = local / u_printSizeCm[i] + 0.5;
    if (any(lessThan(p, vec2(0.0))) || any(greaterThan(p, vec2(1.0)))) return;   // clipped, never repeated
    vec4 c = texture(map, p);
    float a = c.a * u_printOpacity[i];
    m.baseColor = mix(m.baseColor, c.rgb, a);
    m.perceptualRoughness = mix(m.perceptualRoughness, u_printRoughness[i], a);
    m.metallic = mix(m.metallic, u_printMetallic[i], a);
    m.normalTS = normalize(mix(m.normalTS, vec3(0.0, 0.0, 1.0), a));
}

vec3 shadePunctual(vec3 n, vec3 v, vec3 l, vec3 radiance, vec3 c_diff, vec3 f0, float alphaRoughness) {
    vec3 h = normalize(l + v);
    float NoL = clamp(dot(n, l), 0.0, 1.0);
    float NoV = clamp(abs(dot(n, v)), 1e-4, 1.0);
    float NoH = clamp(dot(n, h), 0.0, 1.0);
    float VoH = clamp(dot(v, h), 0.0, 1.0);
    if (NoL <= 0.0) return vec3(0.0);
    vec3 F = F_Schlick(f0, vec3(1.0), VoH);
    vec3 f_diffuse = (1.0 - F) * Fd_Lambert(c_diff);
    vec3 f_specular = F * BRDF_specularGGX(NoL, NoV, NoH, alphaRoughness);
    vec3 color = f_diffuse + f_specular;
#if USE_SHEEN
    // KHR_materials_sheen: the layers below lose what the sheen reflects, seen from either side.
    float sheenMax = max(u_sheenColor.r, max(u_sheenColor.g, u_sheenColor.b));
    float scaling = min(1.0 - sheenMax * getSheenAlbedo(NoV, u_sheenRoughness),
                        1.0 - sheenMax * getSheenAlbedo(NoL, u_sheenRoughness));
    color = color * scaling + u_sheenColor * BRDF_specularSheen(u_sheenRoughness, NoL, NoV, NoH);
#endif
    return color * radiance * NoL;
}

void main() {
    vec2 cm = panelCm();
    vec2 t = tileCoordinates(cm);
    MaterialSample m = sampleFabric(t);
#if PRINT_COUNT > 0
    applyPrint(m, u_printMap0, 0, cm);
#endif
#if PRINT_COUNT > 1
    applyPrint(m, u_printMap1, 1, cm);
#endif
#if PRINT_COUNT > 2
    applyPrint(m, u_printMap2, 2, cm);
#endif
#if PRINT_COUNT > 3
    applyPrint(m, u_printMap3, 3, cm);
#endif

    vec3 v = u_orthographic ? -u_cameraForward : normalize(u_cameraPosition - v_position);
    vec3 ng = normalize(v_normal);
    bool backSide = dot(ng, v) < 0.0;         // cloth is two-sided: shade the side the camera sees
    if (backSide) ng = -ng;
    vec3 tangent = v_tangent.xyz - ng * dot(ng, v_tangent.xyz);
    tangent = dot(tangent, tangent) > 1e-12 ? normalize(tangent) : tangentFrame(ng)[0];
    vec3 bitangent = cross(ng, tangent) * (v_tangent.w < 0.0 ? -1.0 : 1.0);
    if (backSide) bitangent = -bitangent;
    vec3 n = normalize(mat3(tangent, bitangent, ng) * m.normalTS);

    float perceptualRoughness = clamp(m.perceptualRoughness, 0.03, 1.0);
    float alphaRoughness = perceptualRoughness * perceptualRoughness;
    vec3 f0 = mix(vec3(0.04), m.baseColor, m.metallic);
    vec3 c_diff = mix(m.baseColor, vec3(0.0), m.metallic);
    float NoV = clamp(abs(dot(n, v)), 1e-4, 1.0);

    vec3 f_specular = vec3(0.0);
    vec3 f_diffuse = vec3(0.0);
#if DEBUG_VIEW == 1
    fragColor = vec4(linearTosRGB(m.baseColor), 1.0);
#elif DEBUG_VIEW == 2
    fragColor = vec4(n * 0.5 + 0.5, 1.0);
#elif DEBUG_VIEW == 3
    fragColor = vec4(vec3(m.perceptualRoughness), 1.0);
#elif DEBUG_VIEW == 4
    fragColor = vec4(vec3(m.metallic), 1.0);
#elif DEBUG_VIEW == 5
    fragColor = vec4(fract(t), 0.0, 1.0);
#elif DEBUG_VIEW == 6
    fragColor = vec4(linearTosRGB(m.baseColor), 1.0);
    fragTiles = vec4(fract(t), 0.0, 1.0);
#else
#if USE_IBL
    vec3 FssEss, FmsEms;
    getIBLSpecularWeights(f0, perceptualRoughness, NoV, FssEss, FmsEms);
    vec3 irradiance = getIBLRadianceLambertian(n);
    vec3 k_D = c_diff * (1.0 - (FssEss + FmsEms));
    f_specular += FssEss * getIBLRadianceGGX(n, v, perceptualRoughness) + FmsEms * irradiance;
    f_diffuse += k_D * irradiance;
#endif
    vec3 color = f_specular + f_diffuse;
#if USE_SHEEN && USE_IBL
    float sheenMax = max(u_sheenColor.r, max(u_sheenColor.g, u_sheenColor.b));
    color = color * (1.0 - sheenMax * getSheenAlbedo(NoV, u_sheenRoughness))
          + u_sheenColor * getIBLRadianceCharlie(n, v, u_sheenRoughness, NoV);
#endif
#if LIGHT_TYPE == 1
    color += shadePunctual(n, v, -normalize(u_lightDirection), u_lightColor, c_diff, f0, alphaRoughness);
#elif LIGHT_TYPE == 2
    vec3 toLight = u_lightPosition - v_position;
    float d2 = max(dot(toLight, toLight), 1e-8);
    color += shadePunctual(n, v, toLight * inversesqrt(d2), u_lightColor / d2, c_diff, f0, alphaRoughness);
#endif
    fragColor = vec4(displayTransform(color * u_whiteBalance, u_exposure), 1.0);
#if DEBUG_VIEW == 7
    fragAlbedo = vec4(linearTosRGB(m.baseColor), 1.0);
    fragTiles = vec4(fract(t), 0.0, 1.0);
#endif
#endif
#if HIGHLIGHT
    // The picked panel: its silhouette and grazing parts glow in the selection colour and the rest is tinted
    // a little, after the display transform so exposure does not change how it looks.
    float rim = smoothstep(0.45, 0.9, 1.0 - abs(dot(ng, v)));
    fragColor.rgb = mix(fragColor.rgb, HIGHLIGHT_COLOR, 0.08 + 0.62 * rim);
#endif
}

#endif
