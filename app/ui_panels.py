"""The panels pane: the garment's panels, which material each wears, its tiling in centimetres (linked or
not, angle, offset, scale from the photo with its uncertainty) and its prints (size, angle, opacity)."""

from __future__ import annotations

from imgui_bundle import imgui

from .fabric_app import FabricApp
from .panel_labels import panel_label
from .ui_pane import begin_pane
from .ui_state import UiState
from .ui_viewport_pane import CAPTURE_PAYLOAD

_CLAMP = imgui.SliderFlags_.always_clamp          # a drag never leaves its range
_TURN = _CLAMP | imgui.SliderFlags_.wrap_around   # an angle dragged past 180 comes round to -180


def draw_panels_pane(app: FabricApp, ui: UiState) -> None:
    begin_pane(ui, "Panels")
    fabrics = [c for c in app.doc.captures if c.kind == "texture"]
    prints = [c for c in app.doc.captures if c.kind == "print"]
    names = ["default fabric"] + [c.name for c in fabrics]
    ids = [""] + [c.id for c in fabrics]
    for name in app.panel_names:
        state = app.doc.panel(name)
        imgui.push_id(name)
        current = ids.index(state.material) if state.material in ids else 0
        if imgui.selectable(f"{panel_label(name)}##sel", app.selection.panel == name, 0, imgui.ImVec2(150, 0))[0]:
            app.selection.panel = name
            app.selection.print_index = -1
        if imgui.begin_drag_drop_target():
            payload = imgui.accept_drag_drop_payload_py_id(CAPTURE_PAYLOAD)
            if payload is not None:
                c = app.doc.capture(f"c{payload.data_id}")
                if c is not None and c.kind == "texture":
                    app.assign(name, c.id)
                elif c is not None:
                    app.add_print(name, c.id)
            imgui.end_drag_drop_target()
        imgui.same_line()
        imgui.set_next_item_width(-1)
        changed, k = imgui.combo("##material", current, names)
        if changed:
            app.assign(name, ids[k])
        imgui.pop_id()
    if imgui.button("All panels: scale from photo"):
        app.scale_from_photo(app.panel_names)

    name = app.selection.panel
    if name and name in app.panel_names:
        imgui.separator()
        _tiling(app, name)
        imgui.separator()
        _prints(app, ui, name, prints)
    else:
        imgui.text_disabled("Select a panel (here or by clicking the garment) to edit its tiling and prints.")
    imgui.end()


def _tiling(app: FabricApp, name: str) -> None:
    state = app.doc.panel(name)
    t = state.tiling
    panel = app.garment.panels[app.garment.panel_index(name)]
    pw, ph = panel.size_cm
    imgui.text(f"{panel_label(name)}: {pw:.0f} × {ph:.0f} cm")
    imgui.set_next_item_width(110)
    changed, v = imgui.drag_float("Tile width (cm)", float(t.width_cm), 0.05, 0.1, 500.0, "%.2f")
    if changed:
        app.set_tiling(name, merge_key=f"tw:{name}", width_cm=v)
    imgui.same_line()
    changed, linked = imgui.checkbox("linked", bool(t.linked))
    if changed:
        app.set_tiling(name, linked=linked)
    imgui.set_next_item_width(110)
    changed, v = imgui.drag_float("Tile height (cm)", float(t.height_cm), 0.05, 0.1, 500.0, "%.2f")
    if changed:
        app.set_tiling(name, merge_key=f"th:{name}", height_cm=v)
    imgui.set_next_item_width(110)
    changed, v = imgui.drag_float("Angle (°)", float(t.angle_deg), 0.2, -180.0, 180.0, "%.1f", _TURN)
    if changed:
        app.set_tiling(name, merge_key=f"ta:{name}", angle_deg=v)
    imgui.set_next_item_width(160)
    changed, v = imgui.drag_float2("Offset (cm)", [float(t.offset_cm[0]), float(t.offset_cm[1])], 0.05)
    if changed:
        app.set_tiling(name, merge_key=f"to:{name}", offset_cm=[float(v[0]), float(v[1])])
    c = app.doc.capture(state.material)
    if c is not None and c.scale_cm:
        label = f"Scale from photo: {c.scale_cm[0]:.1f} × {c.scale_cm[1]:.1f} cm ± {c.scale_cm[2]:.1f}"
        if imgui.button(label):
            app.scale_from_photo(name)
        if imgui.is_item_hovered():
            imgui.set_tooltip(f"proportion-aware estimate from the garment silhouette ({c.scale_method}); "
                              "± is one standard deviation")
    elif c is not None:
        imgui.text_disabled("scale from photo: not estimated yet")
    if imgui.button("Copy tiling to all panels"):
        for other in app.panel_names:
            o = app.doc.panel(other).tiling
            o.width_cm, o.height_cm, o.linked, o.angle_deg = t.width_cm, t.height_cm, t.linked, t.angle_deg
            o.offset_cm = list(t.offset_cm)
        app.commit("Copy tiling to all panels")


def _prints(app: FabricApp, ui: UiState, name: str, print_captures) -> None:
    state = app.doc.panel(name)
    imgui.text(f"Prints on {panel_label(name)} ({len(state.prints)}/4)")
    for i, p in enumerate(list(state.prints)):
        imgui.push_id(f"print{i}")
        c = app.doc.capture(p.capture_id)
        if imgui.selectable(c.name if c else p.capture_id, app.selection.print_index == i)[0]:
            app.selection.print_index = i
        if app.selection.print_index == i:
            imgui.set_next_item_width(110)
            changed, v = imgui.drag_float("Width (cm)", float(p.width_cm), 0.05, 0.5, 200.0, "%.1f")
            if changed:
                app.edit_print(name, i, merge_key=f"pw:{name}:{i}", width_cm=float(v))
            imgui.set_next_item_width(110)
            changed, v = imgui.drag_float("Angle (°)##p", float(p.angle_deg), 0.2, -180.0, 180.0, "%.1f", _TURN)
            if changed:
                app.edit_print(name, i, merge_key=f"pa:{name}:{i}", angle_deg=float(v))
            imgui.set_next_item_width(110)
            changed, v = imgui.drag_float("Opacity", float(p.opacity), 0.005, 0.0, 1.0, "%.2f", _CLAMP)
            if changed:
                app.edit_print(name, i, merge_key=f"po:{name}:{i}", opacity=float(v))
            imgui.set_next_item_width(160)
            changed, v = imgui.drag_float2("Centre (cm)", [float(p.center_cm[0]), float(p.center_cm[1])], 0.1)
            if changed:
                app.edit_print(name, i, merge_key=f"pc:{name}:{i}", center_cm=[float(v[0]), float(v[1])])
            _, ui.place_print = imgui.checkbox("Move print in the viewport", ui.place_print)
            if imgui.button("Remove print"):
                app.remove_print(name, i)
        imgui.pop_id()
    if print_captures and len(state.prints) < 4:
        if imgui.begin_combo("##addprint", "Add a print..."):
            for c in print_captures:
                if imgui.selectable(c.name, False)[0]:
                    app.add_print(name, c.id)
            imgui.end_combo()
    elif not print_captures:
        imgui.text_disabled("Capture a print (kind: print) to place it here.")
