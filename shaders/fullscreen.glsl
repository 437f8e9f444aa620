// A full-screen triangle; v_uv spans [0, 1] over the viewport. Shared by the screen-space passes.
#ifndef FULLSCREEN_GLSL
#define FULLSCREEN_GLSL
#if defined VERTEX_SHADER
out vec2 v_uv;
void main() {
    vec2 p = vec2(float((gl_VertexID << 1) & 2), float(gl_VertexID & 2));
    v_uv = p;
    gl_Position = vec4(p * 2.0 - 1.0, 0.0, 1.0);
}
#endif
#endif
