// Equirectangular environment mapping, Y up. Direction d maps to u = 0.5 + atan(d.x, -d.z) / 2pi and
// v = acos(d.y) / pi with v = 0 the image's top row (zenith); the image centre looks along -Z.
// Textures are uploaded top row first, so texture t = 1 - v.
#ifndef EQUIRECT_GLSL
#define EQUIRECT_GLSL

vec2 equirectUV(vec3 d) {
    float u = 0.5 + atan(d.x, -d.z) * 0.15915494309189535;
    float v = acos(clamp(d.y, -1.0, 1.0)) * 0.3183098861837907;
    return vec2(u, 1.0 - v);
}

vec3 equirectDirection(vec2 uv) {
    float phi = (uv.x - 0.5) * 6.283185307179586;
    float theta = (1.0 - uv.y) * 3.141592653589793;
    return vec3(sin(theta) * sin(phi), cos(theta), -sin(theta) * cos(phi));
}

// Environment rotation about +Y, applied to lookup directions (u_envRotation = [cos, sin] of the angle).
vec3 rotateEnvironment(vec3 d, vec2 cs) {
    return vec3(cs.x * d.x - cs.y * d.z, d.y, cs.y * d.x + cs.x * d.z);
}

#endif
