// Part of a texture over the whole viewport, opaque: the app's 3D view and photo drawn into the window
// before the UI, so that no blending pass runs over them. u_uvBottomLeft and u_uvTopRight are the texture
// coordinates at the viewport's corners.
#include "fullscreen.glsl"

#if defined FRAGMENT_SHADER
uniform sampler2D u_texture;
uniform vec2 u_uvBottomLeft;
uniform vec2 u_uvTopRight;
in vec2 v_uv;
out vec4 fragColor;
void main() { fragColor = vec4(texture(u_texture, mix(u_uvBottomLeft, u_uvTopRight, v_uv)).rgb, 1.0); }
#endif
