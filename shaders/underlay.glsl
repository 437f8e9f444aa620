// A texture's lower-left u_extent part over the whole viewport, opaque: the app's 3D view drawn into the
// window before the UI, so that no blending pass runs over it.
#include "fullscreen.glsl"

#if defined FRAGMENT_SHADER
uniform sampler2D u_texture;
uniform vec2 u_extent;
in vec2 v_uv;
out vec4 fragColor;
void main() { fragColor = vec4(texture(u_texture, v_uv * u_extent).rgb, 1.0); }
#endif
