"""The photo pane: zoom and pan, box and four-corner captures with draggable corner handles, the GrabCut
garment mask as an overlay with refine strokes, and every capture drawn with its name."""

from __future__ import annotations

import cv2
import numpy as np
from imgui_bundle import IM_COL32, imgui

from .fabric_app import FabricApp
from .gl_images import ImageTextures, fit, to_rgba8
from .ui_pane import begin_pane
from .ui_state import TOOL_LABELS, TOOLS, Underlay, UiState

_CLAMP = imgui.SliderFlags_.always_clamp          # a drag never leaves its range

HANDLE_PX = 6.0
SHOWN_PHOTO_MAX_SIDE = 4096              # the pane's copy of the photo (zoomed in, it is read 1:1)
MASK_DIM = 150 / 255                      # what is not garment is dimmed this much towards MASK_DIM_COLOUR
MASK_DIM_COLOUR = (10, 10, 30)
COLOURS = {"texture": (90, 200, 255), "print": (255, 170, 60)}


def _col(rgb, a=255):
    return IM_COL32(int(rgb[0]), int(rgb[1]), int(rgb[2]), int(a))


def photo_to_screen(ui: UiState, origin, p):
    return imgui.ImVec2(origin.x + ui.image.pan[0] + p[0] * ui.image.zoom,
                        origin.y + ui.image.pan[1] + p[1] * ui.image.zoom)


def screen_to_photo(ui: UiState, origin, s):
    z = max(ui.image.zoom, 1e-6)
    return ((s.x - origin.x - ui.image.pan[0]) / z, (s.y - origin.y - ui.image.pan[1]) / z)


def fit_photo(ui: UiState, photo_wh, area_wh) -> None:
    pw, ph = photo_wh
    aw, ah = area_wh
    z = min(aw / pw, ah / ph) * 0.96
    ui.image.zoom = z
    ui.image.pan = [(aw - pw * z) / 2, (ah - ph * z) / 2]


def _photo_switcher(app: FabricApp) -> None:
    """With several photos in the project: which one is shown (its captures are drawn and new ones made on
    it), and a button that takes it out of the project with its captures."""
    photos = app.doc.photos
    if len(photos) < 2:
        return
    labels = [f"{k + 1}. {p.name} ({len(app.doc.captures_on(p.id))} captures)" for k, p in enumerate(photos)]
    current = next((k for k, p in enumerate(photos) if p.id == app.doc.photo_id), 0)
    remove_w = imgui.calc_text_size("Remove").x + 2 * imgui.get_style().frame_padding.x
    imgui.set_next_item_width(max(120.0, imgui.get_content_region_avail().x - remove_w
                                  - imgui.get_style().item_spacing.x))
    changed, k = imgui.combo("##photo", current, labels)
    if changed:
        app.switch_photo(photos[k].id)
    if imgui.is_item_hovered():
        imgui.set_tooltip(f"The photo shown (its captures are drawn on it): {photos[current].path}")
    imgui.same_line()
    if imgui.button("Remove"):
        app.remove_photo(app.doc.photo_id)
    if imgui.is_item_hovered():
        imgui.set_tooltip("Take this photo and its captures out of the project (Edit > Undo brings them back)")


def _toolbar(app: FabricApp, ui: UiState) -> None:
    _photo_switcher(app)
    style = imgui.get_style()
    avail, line_w = imgui.get_content_region_avail().x, 0.0
    for i, tool in enumerate(t for t in TOOLS if t != "neutral"):     # the neutral picker sits by the view's options
        # as many on a line as fit the pane: a narrow pane wraps them rather than cutting them off
        w = imgui.get_frame_height() + style.item_inner_spacing.x + imgui.calc_text_size(TOOL_LABELS[tool]).x
        if i and line_w + style.item_spacing.x + w <= avail:
            imgui.same_line()
            line_w += style.item_spacing.x + w
        else:
            line_w = w
        if imgui.radio_button(TOOL_LABELS[tool], ui.tool == tool):
            ui.tool = tool
            ui.quad_points = []
    imgui.set_next_item_width(90)
    changed, k = imgui.combo("##kind", 0 if ui.capture_kind == "texture" else 1, ["fabric", "print"])
    if changed:
        ui.capture_kind = "texture" if k == 0 else "print"
    imgui.same_line()
    _, ui.show_mask = imgui.checkbox("Mask", ui.show_mask)
    imgui.same_line()
    if imgui.button("Fit"):
        ui.image.zoom = 0.0
    imgui.same_line()
    if imgui.radio_button(TOOL_LABELS["neutral"], ui.tool == "neutral"):
        ui.tool, ui.quad_points = "neutral", []
    if imgui.is_item_hovered():
        imgui.set_tooltip("White balance: click something grey or white in the photo")
    if ui.tool == "neutral":
        _neutral_controls(app)
    if ui.tool.startswith("paint"):
        imgui.same_line()
        imgui.set_next_item_width(80)
        _, ui.brush_px = imgui.drag_float("brush", ui.brush_px, 0.25, 2.0, 80.0, "%.0f px", _CLAMP)
        imgui.same_line()
        if imgui.button("Clear strokes"):
            app.clear_strokes()


def _neutral_controls(app: FabricApp) -> None:
    """The neutral tool: click something grey or white in the photo (a label, seam tape, a wall) and the
    photo's captures are made again white balanced by its colour; the swatch shows the light it found."""
    neutral = app.photo_neutral(app.doc.photo_id)
    if neutral is None:
        imgui.text_wrapped("Click something grey or white in the photo: its colour is the light's, and the "
                           "captures are made as under white light.")
        return
    rgb = np.asarray(neutral, np.float64) / max(neutral)
    shown = np.where(rgb <= 0.0031308, 12.92 * rgb, 1.055 * rgb ** (1 / 2.4) - 0.055)
    imgui.color_button("##neutral", imgui.ImVec4(*(float(v) for v in shown), 1.0),
                       imgui.ColorEditFlags_.no_tooltip, imgui.ImVec2(18, 18))
    imgui.same_line()
    imgui.text("light's colour")
    imgui.same_line()
    if imgui.button("No white balance"):
        app.clear_neutral()
    if imgui.is_item_hovered():
        imgui.set_tooltip("Make this photo's captures from its colours as they are")


def draw_image_pane(app: FabricApp, ui: UiState, textures: ImageTextures) -> None:
    visible = begin_pane(ui, "Photo")
    _toolbar(app, ui)
    if app.photo is None:
        imgui.text_wrapped("Open a photo of a garment (File > Open photo, or drop a JPEG/PNG/TIFF/EXR here), then "
                           "drag a box over the fabric or a print.")
        imgui.end()
        return
    h, w = app.photo.shape[:2]
    origin = imgui.get_cursor_screen_pos()
    ui.image.origin = (origin.x, origin.y)
    avail = imgui.get_content_region_avail()
    area = (max(avail.x, 50.0), max(avail.y, 50.0))
    if ui.image.zoom <= 0 or (ui.image.auto_fit and ui.image.fitted_area != area):
        fit_photo(ui, (w, h), area)
        ui.image.auto_fit, ui.image.fitted_area = True, area
    imgui.invisible_button("photo_canvas", imgui.ImVec2(*area),
                           imgui.ButtonFlags_.mouse_button_left | imgui.ButtonFlags_.mouse_button_right
                           | imgui.ButtonFlags_.mouse_button_middle)
    hovered = imgui.is_item_hovered()
    dl = imgui.get_window_draw_list()
    dl.push_clip_rect(origin, imgui.ImVec2(origin.x + area[0], origin.y + area[1]), True)
    # Under the UI only where nothing of the pane's own is drawn over it (docked now and the frame before)
    under = visible and imgui.is_window_docked() and ui.panes_without_background.get("Photo", False)
    _draw_photo(app, ui, textures, dl, origin, area, docked=under)
    for s in app.doc.strokes.strokes:
        col = _col((80, 255, 120) if s["foreground"] else (255, 80, 80), 160)
        for p in s["points"]:
            dl.add_circle_filled(photo_to_screen(ui, origin, p), s["radius"] * ui.image.zoom, col)

    _draw_captures(app, ui, dl, origin)
    _handle_mouse(app, ui, origin, hovered, (w, h))
    dl.pop_clip_rect()
    imgui.end()


def shown_photo(photo: np.ndarray, mask: np.ndarray | None, background=(0, 0, 0)) -> np.ndarray:
    """The photo as the pane shows it, opaque RGBA8: a transparent photo over the background colour (8-bit
    RGB), and what is not garment dimmed when the mask is given."""
    rgba = to_rgba8(fit(np.asarray(photo), SHOWN_PHOTO_MAX_SIDE))
    if rgba is photo or np.shares_memory(rgba, photo):
        rgba = rgba.copy()                            # the caller's pixels stay as they are
    if (rgba[:, :, 3] < 255).any():
        a = rgba[:, :, 3:].astype(np.float32) / 255.0
        rgba[:, :, :3] = (rgba[:, :, :3] * a + np.asarray(background, np.float32) * (1.0 - a) + 0.5).astype(np.uint8)
        rgba[:, :, 3] = 255
    if mask is not None:
        m = np.asarray(mask, bool)
        if m.shape != rgba.shape[:2]:
            m = cv2.resize(m.astype(np.uint8), rgba.shape[1::-1], interpolation=cv2.INTER_NEAREST) > 0
        rgb = rgba[:, :, :3]
        rgb[~m] = (rgb[~m] * (1.0 - MASK_DIM) + np.multiply(MASK_DIM_COLOUR, MASK_DIM) + 0.5).astype(np.uint8)
    return rgba


def _draw_photo(app: FabricApp, ui: UiState, textures: ImageTextures, dl, origin, area, docked: bool) -> None:
    """The photo with the mask's dimming in one texture. Docked, it goes into the window under the UI, opaque
    (UiState.underlays): blended in the UI it would cost a pass over the pane's area on software GL."""
    h, w = app.photo.shape[:2]
    mask = app.mask if ui.show_mask else None
    neutral = app.photo_neutral(app.doc.photo_id)          # the photo as its captures see it: white balanced
    key = ("photo", app.photo_version, app.mask_version if mask is not None else None, neutral)
    bg = imgui.get_style().color_(imgui.Col_.window_bg)

    def pixels():
        from inference.white_balance import white_balanced
        photo = app.photo if neutral is None else white_balanced(app.photo, neutral)
        return shown_photo(photo, mask, (bg.x * 255, bg.y * 255, bg.z * 255))
    glo, _ = textures.get(key, pixels)
    p0, p1 = photo_to_screen(ui, origin, (0, 0)), photo_to_screen(ui, origin, (w, h))
    texture = textures.texture(key)
    if not docked or texture is None:
        dl.add_image(imgui.ImTextureRef(glo), p0, p1)
        return
    x0, y0 = max(p0.x, origin.x), max(p0.y, origin.y)           # the part of the photo inside the canvas
    x1, y1 = min(p1.x, origin.x + area[0]), min(p1.y, origin.y + area[1])
    if x1 <= x0 or y1 <= y0:
        return
    sx, sy = max(p1.x - p0.x, 1e-6), max(p1.y - p0.y, 1e-6)
    ui.underlays.append(Underlay(texture, (x0, y0, x1 - x0, y1 - y0), ((x0 - p0.x) / sx, (y0 - p0.y) / sy),
                                 ((x1 - p0.x) / sx, (y1 - p0.y) / sy)))


def _draw_captures(app: FabricApp, ui: UiState, dl, origin) -> None:
    for c in app.doc.captures:
        if not app.doc.on_current_photo(c):
            continue                      # drawn on another photo: its box means nothing on this one
        corners = c.corners
        if ui.drag.kind == "corner" and ui.drag.corners is not None and c.id == app.selection.capture:
            corners = ui.drag.corners
        pts = [photo_to_screen(ui, origin, p) for p in corners]
        selected = c.id == app.selection.capture
        col = _col(COLOURS[c.kind], 255 if selected else 170)
        dl.add_quad(pts[0], pts[1], pts[2], pts[3], col, 2.5 if selected else 1.5)
        label = c.name + ("" if c.status == "done" else f" ({c.status})")
        dl.add_text(imgui.ImVec2(pts[0].x + 3, pts[0].y - 16), col, label)
        if selected:
            for p in pts:
                dl.add_rect_filled(imgui.ImVec2(p.x - HANDLE_PX, p.y - HANDLE_PX),
                                   imgui.ImVec2(p.x + HANDLE_PX, p.y + HANDLE_PX), col)
    if ui.drag.kind == "box":
        a = photo_to_screen(ui, origin, ui.drag.start)
        b = imgui.get_mouse_pos()
        dl.add_rect(a, b, _col(COLOURS[ui.capture_kind]), 0.0, 2.0)
    if ui.quad_points:
        pts = [photo_to_screen(ui, origin, p) for p in ui.quad_points] + [imgui.get_mouse_pos()]
        for a, b in zip(pts[:-1], pts[1:]):
            dl.add_line(a, b, _col(COLOURS[ui.capture_kind]), 2.0)
        for p in pts[:-1]:
            dl.add_circle_filled(p, HANDLE_PX, _col(COLOURS[ui.capture_kind]))


def _hit_corner(app: FabricApp, ui: UiState, origin, mouse) -> int:
    c = app.doc.capture(app.selection.capture)
    if c is None or not app.doc.on_current_photo(c):
        return -1
    for i, p in enumerate(c.corners):
        s = photo_to_screen(ui, origin, p)
        if abs(s.x - mouse.x) <= HANDLE_PX + 2 and abs(s.y - mouse.y) <= HANDLE_PX + 2:
            return i
    return -1


def _inside(corners, p) -> bool:
    import cv2
    return cv2.pointPolygonTest(np.asarray(corners, np.float32), (float(p[0]), float(p[1])), False) >= 0


def _handle_mouse(app: FabricApp, ui: UiState, origin, hovered: bool, photo_wh) -> None:
    io = imgui.get_io()
    mouse = imgui.get_mouse_pos()
    p = screen_to_photo(ui, origin, mouse)
    drag = ui.drag

    if hovered and io.mouse_wheel != 0:                       # zoom about the cursor
        z0 = ui.image.zoom
        z1 = float(np.clip(z0 * (1.15 ** io.mouse_wheel), 0.02, 40.0))
        ui.image.pan = [mouse.x - origin.x - p[0] * z1, mouse.y - origin.y - p[1] * z1]
        ui.image.zoom = z1
        ui.image.auto_fit = False
    if hovered and (imgui.is_mouse_clicked(2) or imgui.is_mouse_clicked(1)):
        drag.begin("pan", (mouse.x, mouse.y))
    if drag.kind == "pan":
        if imgui.is_mouse_down(2) or imgui.is_mouse_down(1):
            dx, dy = drag.step((mouse.x, mouse.y))
            ui.image.pan = [ui.image.pan[0] + dx, ui.image.pan[1] + dy]
            ui.image.auto_fit = False
        else:
            drag.kind = ""
        return

    if hovered and imgui.is_mouse_clicked(0):
        corner = _hit_corner(app, ui, origin, mouse)
        if corner >= 0 and ui.tool in ("select", "box", "quad") and not ui.quad_points:
            c = app.doc.capture(app.selection.capture)
            drag.kind, drag.corner, drag.corners = "corner", corner, [list(q) for q in c.corners]
        elif ui.tool == "box":
            drag.kind, drag.start = "box", p
        elif ui.tool == "quad":
            ui.quad_points.append([p[0], p[1]])
            if len(ui.quad_points) == 4:
                app.add_capture(ui.capture_kind, ui.quad_points, quad=True)
                ui.quad_points = []
        elif ui.tool.startswith("paint"):
            drag.kind, drag.points = "stroke", [[p[0], p[1]]]
        elif ui.tool == "neutral":
            app.pick_neutral(p[0], p[1])
        else:                                                   # select the capture under the cursor
            hits = [c for c in app.doc.captures if app.doc.on_current_photo(c) and _inside(c.corners, p)]
            app.selection.capture = hits[-1].id if hits else ""

    if drag.kind == "corner":
        c = app.doc.capture(app.selection.capture)
        if c is None:
            drag.kind = ""
        elif imgui.is_mouse_down(0):
            drag.corners = _moved_corners(drag.corners, drag.corner, p, c.quad)
            app.preview_region(drag.corners, c.quad, capture_id=c.id)
        else:
            app.end_preview()
            if drag.corners != c.corners:
                app.move_capture(c.id, drag.corners)
            drag.kind, drag.corners = "", None
    elif drag.kind == "box" and imgui.is_mouse_down(0):
        x0, y0 = drag.start
        xa, xb, ya, yb = min(x0, p[0]), max(x0, p[0]), min(y0, p[1]), max(y0, p[1])
        if (xb - xa) * ui.image.zoom >= 6 and (yb - ya) * ui.image.zoom >= 6:
            app.preview_region([[xa, ya], [xb, ya], [xb, yb], [xa, yb]])
    elif drag.kind == "box" and not imgui.is_mouse_down(0):
        app.end_preview()
        x0, y0 = drag.start
        x1, y1 = p
        drag.kind = ""
        if abs(x1 - x0) * ui.image.zoom >= 6 and abs(y1 - y0) * ui.image.zoom >= 6:
            xa, xb, ya, yb = min(x0, x1), max(x0, x1), min(y0, y1), max(y0, y1)
            app.add_capture(ui.capture_kind, [[xa, ya], [xb, ya], [xb, yb], [xa, yb]])
    elif drag.kind == "stroke":
        if imgui.is_mouse_down(0):
            last = drag.points[-1]
            if np.hypot(p[0] - last[0], p[1] - last[1]) * ui.image.zoom > 3:
                drag.points.append([p[0], p[1]])
            dl = imgui.get_window_draw_list()
            col = _col((80, 255, 120) if ui.tool == "paint_garment" else (255, 80, 80), 160)
            for q in drag.points:
                dl.add_circle_filled(photo_to_screen(ui, origin, q), ui.brush_px, col)
        else:
            app.add_stroke(drag.points, ui.brush_px / max(ui.image.zoom, 1e-6), ui.tool == "paint_garment")
            drag.kind, drag.points = "", []
    if imgui.is_key_pressed(imgui.Key.escape):
        ui.quad_points = []
        drag.kind = ""


def _moved_corners(corners, index: int, p, quad: bool):
    out = [list(q) for q in corners]
    if quad:
        out[index] = [p[0], p[1]]
        return out
    # A box keeps its sides axis-aligned: the opposite corner stays, the two neighbours follow.
    opposite = out[(index + 2) % 4]
    xa, xb = sorted((opposite[0], p[0]))
    ya, yb = sorted((opposite[1], p[1]))
    return [[xa, ya], [xb, ya], [xb, yb], [xa, yb]]
