// Trivial baseline for the viewport benchmark: albedo only, no lighting.
#if defined VERTEX_SHADER
in vec3 in_position;
in vec2 in_uv;
uniform mat4 u_viewProjection;
out vec2 v_uv;
void main() {
    v_uv = in_uv;
    gl_Position = u_viewProjection * vec4(in_position, 1.0);
}
#elif defined FRAGMENT_SHADER
in vec2 v_uv;
out vec4 fragColor;
uniform sampler2D u_albedoMap;
void main() { fragColor = vec4(texture(u_albedoMap, v_uv).rgb, 1.0); }
#endif
