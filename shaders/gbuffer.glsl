// Geometry buffer: world position, facing and panel index per pixel, for picking panels in the viewport
// (with UVs, for placing prints where the user clicks) and for placing crops in the synthetic-data builder (coverage, on-screen tile size, facing ratio).
#if defined VERTEX_SHADER
in vec3 in_position;
in vec3 in_normal;
in vec2 in_uv;
uniform mat4 u_viewProjection;
out vec3 v_position;
out vec3 v_normal;
out vec2 v_uv;
void main() {
    v_position = in_position;
    v_normal = in_normal;
    v_uv = in_uv;
    gl_Position = u_viewProjection * vec4(in_position, 1.0);
}
#elif defined FRAGMENT_SHADER
in vec3 v_position;
in vec3 v_normal;
in vec2 v_uv;
uniform vec3 u_cameraPosition;
uniform bool u_orthographic;
uniform vec3 u_cameraForward;
uniform float u_panelIndex;
layout(location = 0) out vec4 out_position;   // xyz world position, w = panel index + 1 (0 = empty)
layout(location = 1) out vec4 out_normal;     // xyz normal facing the camera, w = |cos| to the view ray
layout(location = 2) out vec4 out_uv;         // garment UV (only attached when a caller asks for it)
void main() {
    vec3 v = u_orthographic ? -u_cameraForward : normalize(u_cameraPosition - v_position);
    vec3 n = normalize(v_normal);
    if (dot(n, v) < 0.0) n = -n;              // two-sided cloth, as the shading does
    out_position = vec4(v_position, u_panelIndex + 1.0);
    out_normal = vec4(n, dot(n, v));
    out_uv = vec4(v_uv, 0.0, 1.0);
}
#endif
