"""The environment pane: bundled HDRIs as thumbnails, rotation, exposure, background, turntable."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from imgui_bundle import imgui

from .document import BACKGROUNDS
from .fabric_app import FabricApp, white_balance_gains
from .gl_images import ImageTextures
from .ui_pane import begin_pane
from .ui_state import UiState



def environment_thumbnail(path: Path) -> np.ndarray:
    import cv2
    from common.image_io import read_image
    radiance = np.asarray(read_image(path), np.float32)[..., :3]
    small = cv2.resize(radiance, (128, 64), interpolation=cv2.INTER_AREA)
    mapped = small / (1.0 + small)                       # Reinhard, then sRGB-ish gamma: a preview only
    return np.clip(mapped, 0, 1) ** (1 / 2.2)


def draw_environment_pane(app: FabricApp, ui: UiState, textures: ImageTextures) -> None:
    begin_pane(ui, "Lighting")
    v = app.doc.view
    per_row = max(1, int(imgui.get_content_region_avail().x // 104))
    for i, path in enumerate(app.environments):
        if i % per_row:
            imgui.same_line()
        tex, _ = textures.get(("env", str(path)), lambda p=path: environment_thumbnail(p), max_side=128)
        selected = path.stem == v.environment or path.stem.startswith(v.environment + "_")
        bg = imgui.ImVec4(0.3, 0.6, 1.0, 1) if selected else imgui.ImVec4(0, 0, 0, 0)
        if imgui.image_button(f"env{i}", imgui.ImTextureRef(tex), imgui.ImVec2(96, 48), None, None, bg):
            app.set_view(environment=path.stem)
        if imgui.is_item_hovered():
            imgui.set_tooltip(path.stem)
    clamp = imgui.SliderFlags_.always_clamp
    changed, x = imgui.drag_float("Rotation (°)", float(v.rotation_deg), 0.5, -180.0, 180.0, "%.0f",
                                  clamp | imgui.SliderFlags_.wrap_around)
    if changed:
        app.set_view(rotation_deg=x)
    changed, x = imgui.drag_float("Light (stops)", float(v.env_exposure), 0.01, -4.0, 4.0, "%.2f", clamp)
    if changed:
        app.set_view(env_exposure=x)
    changed, x = imgui.drag_float("Exposure (stops)", float(v.exposure), 0.01, -10.0, 10.0, "%.2f", clamp)
    if changed:
        app.set_view(exposure=x)
    tones = ("neutral", "none", "aces")
    changed, k = imgui.combo("Display", tones.index(v.tone_mapper) if v.tone_mapper in tones else 0,
                             ["Khronos PBR Neutral", "Standard (as a camera)", "ACES filmic"])
    if changed:
        app.set_view(tone_mapper=tones[k])
    gains = list(white_balance_gains(v.white_balance))
    changed, gains = imgui.drag_float3("White balance", gains, 0.002, 0.25, 4.0, "%.3f", clamp)
    if changed:
        app.set_view(white_balance=[float(g) for g in gains])
    if imgui.is_item_hovered():
        imgui.set_tooltip("The camera's white balance: red, green and blue gains on what the view shows.\n"
                          "To match a photo that was white-balanced after it was taken, use the same gains.")
    if gains != [1.0, 1.0, 1.0]:
        imgui.same_line()
        if imgui.small_button("neutral"):
            app.set_view(white_balance=[1.0, 1.0, 1.0])
    if imgui.button("Match photo"):
        app.match_photo()
    if imgui.is_item_hovered():
        imgui.set_tooltip("Standard display and the exposure at which the garment looks as bright as in the photo;\n"
                          "the status bar says how far its colour still is from the photo's (ΔE).")
    changed, k = imgui.combo("Background", BACKGROUNDS.index(v.background) if v.background in BACKGROUNDS else 1,
                             ["sharp", "blurred", "solid"])
    if changed:
        app.set_view(background=BACKGROUNDS[k])
    changed, on = imgui.checkbox("Turntable", bool(v.turntable))
    if changed:
        app.set_view(turntable=on)
    imgui.same_line()
    if imgui.button("Frame all (F)"):
        app.view.frame_all()
    imgui.end()
