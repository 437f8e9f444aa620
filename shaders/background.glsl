// The environment behind the garment: sharp, blurred (a prefiltered level) or a solid colour.
#include "fullscreen.glsl"

#if defined FRAGMENT_SHADER
#include "equirect.glsl"
#include "tonemap.glsl"

in vec2 v_uv;
out vec4 fragColor;

uniform mat4 u_inverseViewProjection;
uniform sampler2D u_sourceEnv;
uniform sampler2D u_specularEnv;
uniform float u_specularLevels;
uniform vec2 u_envRotation;
uniform float u_envIntensity;
// BACKGROUND_MODE (define): 0 solid colour, 1 sharp environment, 2 blurred environment
#ifndef BACKGROUND_MODE
#define BACKGROUND_MODE 2
#endif
uniform float u_backgroundBlur;    // 0..1, as a perceptual roughness
uniform vec3 u_backgroundColor;    // linear
uniform float u_exposure;
uniform vec3 u_whiteBalance;       // the camera's white balance: linear gains per channel

void main() {
#if BACKGROUND_MODE == 0
    vec3 radiance = u_backgroundColor;
#else
    vec4 nearP = u_inverseViewProjection * vec4(v_uv * 2.0 - 1.0, -1.0, 1.0);
    vec4 farP = u_inverseViewProjection * vec4(v_uv * 2.0 - 1.0, 1.0, 1.0);
    vec3 d = rotateEnvironment(normalize(farP.xyz / farP.w - nearP.xyz / nearP.w), u_envRotation);
#if BACKGROUND_MODE == 1
    vec3 radiance = textureLod(u_sourceEnv, equirectUV(d), 0.0).rgb * u_envIntensity;
#else
    vec3 radiance = textureLod(u_specularEnv, equirectUV(d), u_backgroundBlur * (u_specularLevels - 1.0)).rgb * u_envIntensity;
#endif
#endif
    fragColor = vec4(displayTransform(radiance * u_whiteBalance, u_exposure), 1.0);
}
#endif
