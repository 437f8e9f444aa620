"""The 3D viewport pane: the garment relit under the current environment. Left-drag orbits, right- or
middle-drag pans, the wheel zooms, F frames all; a click selects the panel under the cursor; a fabric dropped
on a panel is assigned to it, a print dropped on the garment is placed where it lands; with "Move print"
on, dragging moves the selected print over the garment."""

from __future__ import annotations

import time

from imgui_bundle import imgui

from .fabric_app import FabricApp
from .panel_labels import panel_label
from .ui_state import Underlay, UiState

CAPTURE_PAYLOAD = "CAPTURE"
CLICK_SLOP_PX = 3.0


def capture_payload_id(capture_id: str) -> int:
    return int(capture_id.lstrip("c"))


def draw_viewport_pane(app: FabricApp, ui: UiState, dt: float) -> None:
    imgui.push_style_var(imgui.StyleVar_.window_padding, imgui.ImVec2(0, 0))
    imgui.set_next_window_bg_alpha(0.0)
    visible, _ = imgui.begin("Viewport", None, imgui.WindowFlags_.no_background | imgui.WindowFlags_.no_scrollbar)
    imgui.pop_style_var()
    if not visible:                                  # another tab of its dock node is in front
        imgui.end()
        return
    avail = imgui.get_content_region_avail()
    w, h = max(int(avail.x), 16), max(int(avail.y), 16)
    if app.doc.view.turntable:
        app.view.turn(dt)
    io = imgui.get_io()
    moving = (app.doc.view.turntable or ui.viewport_drag.kind in ("orbit", "pan3d", "print")
              or (imgui.is_window_hovered() and io.mouse_wheel != 0))
    texture = app.render_viewport(w, h, moving=moving)
    origin = imgui.get_cursor_screen_pos()
    ui.viewport_rect = (origin.x, origin.y, w, h)
    imgui.invisible_button("viewport_canvas", imgui.ImVec2(w, h),
                           imgui.ButtonFlags_.mouse_button_left | imgui.ButtonFlags_.mouse_button_right
                           | imgui.ButtonFlags_.mouse_button_middle)
    hovered = imgui.is_item_hovered()
    dl = imgui.get_window_draw_list()
    ex, ey = app.renderer.output_extent           # a moving view is drawn in part of the texture, smaller
    if imgui.is_window_docked():
        # Docked panes never overlap, and this one paints no background: the view goes into the window
        # first, opaque, and the UI over it. As an image in the UI it would be blended, which on software
        # GL costs about four times as much per pixel, over the largest pane.
        ui.underlays.append(Underlay(texture, (origin.x, origin.y, w, h), (0.0, ey), (ex, 0.0)))
    else:
        dl.add_image(imgui.ImTextureRef(texture.glo), origin, imgui.ImVec2(origin.x + w, origin.y + h),
                     imgui.ImVec2(0, ey), imgui.ImVec2(ex, 0))
    _accept_drops(app, origin, w, h)
    _handle_mouse(app, ui, origin, w, h, hovered)
    sel = panel_label(app.selection.panel) if app.selection.panel else "none"
    hint = "drag: orbit - right-drag: pan - wheel: zoom - F: frame - click: select panel"
    if ui.place_print:
        hint = "Move print: click or drag on the garment to place the selected print"
    dl.add_text(imgui.ImVec2(origin.x + 8, origin.y + 6), imgui.get_color_u32(imgui.Col_.text),
                f"panel: {sel}    {hint}")
    imgui.end()


def _accept_drops(app: FabricApp, origin, w: int, h: int) -> None:
    if not imgui.begin_drag_drop_target():
        return
    payload = imgui.accept_drag_drop_payload_py_id(CAPTURE_PAYLOAD)
    if payload is not None:
        capture_id = f"c{payload.data_id}"
        m = imgui.get_mouse_pos()
        index, name, uv = app.pick(m.x - origin.x, m.y - origin.y, w, h)
        c = app.doc.capture(capture_id)
        if c is not None and index >= 0:
            if c.kind == "texture":
                app.assign(name, capture_id)
            else:
                app.add_print(name, capture_id, center_cm=app.panel_cm_at(index, uv))
            app.selection.panel = name
    imgui.end_drag_drop_target()


def _handle_mouse(app: FabricApp, ui: UiState, origin, w: int, h: int, hovered: bool) -> None:
    io = imgui.get_io()
    drag = ui.viewport_drag
    m = imgui.get_mouse_pos()
    local = (m.x - origin.x, m.y - origin.y)
    if hovered and io.mouse_wheel != 0:
        app.view.zoom_by(io.mouse_wheel)
    if hovered and imgui.is_key_pressed(imgui.Key.f):
        app.view.frame_all()
    if hovered and imgui.is_mouse_clicked(0):
        has_print = bool(app.selection.panel) and app.selection.print_index >= 0
        drag.begin("print" if (ui.place_print and has_print) else "orbit", (m.x, m.y))
        drag.points = [time.monotonic()]
    elif hovered and (imgui.is_mouse_clicked(1) or imgui.is_mouse_clicked(2)):
        drag.begin("pan3d", (m.x, m.y))

    if drag.kind == "orbit":
        if imgui.is_mouse_down(0):
            app.view.orbit(*drag.step((m.x, m.y)))
        else:
            moved = abs(m.x - drag.start[0]) + abs(m.y - drag.start[1])
            if moved <= CLICK_SLOP_PX:                      # a click, not a drag: select the panel
                index, name, _ = app.pick(*local, w, h)
                app.selection.panel = name if index >= 0 else ""
                app.selection.print_index = -1
            drag.kind = ""
    elif drag.kind == "pan3d":
        if imgui.is_mouse_down(1) or imgui.is_mouse_down(2):
            dx, dy = drag.step((m.x, m.y))
            app.view.pan_by(dx, dy, h, app.camera())
        else:
            drag.kind = ""
    elif drag.kind == "print":
        if imgui.is_mouse_down(0) or imgui.is_mouse_released(0):
            index, name, uv = app.pick(*local, w, h)
            if index >= 0:
                app.move_print_to(app.selection.panel, app.selection.print_index, name, app.panel_cm_at(index, uv))
        if not imgui.is_mouse_down(0):
            drag.kind = ""
