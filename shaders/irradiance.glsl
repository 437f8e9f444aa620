// Diffuse irradiance E(n) / pi as an equirectangular map: the source radiance convolved with the clamped
// cosine by cosine-weighted filtered importance sampling (Colbert & Krivanek 2007). Unlike SH9 it does not
// ring around small bright lights (studio softboxes), so the dark side of a garment stays dark.
#include "fullscreen.glsl"

#if defined FRAGMENT_SHADER
#include "sampling.glsl"
#include "equirect.glsl"

in vec2 v_uv;
out vec4 fragColor;

uniform sampler2D u_sourceEnv;
uniform vec2 u_sourceSize;
uniform int u_sampleCount;

void main() {
    vec3 n = equirectDirection(v_uv);
    mat3 frame = tangentFrame(n);
    vec3 sum = vec3(0.0);
    float texelBase = (6.283185307179586 / u_sourceSize.x) * (3.141592653589793 / u_sourceSize.y);
    for (int i = 0; i < u_sampleCount; ++i) {
        vec2 xi = hammersley2d(uint(i), uint(u_sampleCount));
        float phi = 6.283185307179586 * xi.x;
        float cosTheta = sqrt(1.0 - xi.y);
        float sinTheta = sqrt(xi.y);
        vec3 l = frame * vec3(sinTheta * cos(phi), sinTheta * sin(phi), cosTheta);
        float pdf = max(cosTheta, 1e-4) * 0.3183098861837907;
        float omegaS = 1.0 / (float(u_sampleCount) * pdf);
        float omegaP = texelBase * max(sqrt(max(1.0 - l.y * l.y, 0.0)), 1e-3);
        float lod = max(0.5 * log2(omegaS / omegaP) + 1.0, 0.0);
        sum += textureLod(u_sourceEnv, equirectUV(l), lod).rgb;   // cosine / pdf = pi cancels the 1/pi
    }
    fragColor = vec4(sum / float(u_sampleCount), 1.0);
}
#endif
