"""The materials pane: every capture as a material (thumbnail, status, progress, cancel), and for the
selected one its kind, backend and sampling settings, the candidate samples to pick from, PBR previews
with normal strength and roughness offset, a 3x3 tiled preview to judge seams, and where to use it."""

from __future__ import annotations

import time
from typing import Optional

import numpy as np
from imgui_bundle import imgui

from inference.extraction import BACKENDS, DELIGHTINGS, PBR_ESTIMATORS

from .fabric_app import FabricApp
from .results import CANDIDATE_PREVIEW_PX, PBR_PREVIEW_PX, THUMBNAIL_PX
from .gl_images import ImageTextures, fit, to_rgba8
from .ui_pane import begin_pane
from .ui_state import UiState
from .ui_viewport_pane import CAPTURE_PAYLOAD, capture_payload_id

_CLAMP = imgui.SliderFlags_.always_clamp          # a drag never leaves its range

THUMB = 56


def _thumbnail(app: FabricApp, textures: ImageTextures, c) -> Optional[int]:
    """The capture's small picture in the list: made once from its run (which may wait in the spill, so the
    texture cache is asked first)."""
    if not c.run:
        return None
    k = int(max(c.chosen, 0))
    key = ("thumb", app.epoch, c.run, k, c.kind)
    if not textures.has(key):
        result = app.store.get(c.run)
        if result is None or not result.candidates:
            return None
        k = min(k, len(result.candidates) - 1)
        return textures.get(key, lambda: result.take_preview(("thumb", k), lambda: result.thumbnail_pixels(k)),
                            max_side=THUMBNAIL_PX)[0]
    return textures.get(key, lambda: None)[0]


PREVIEW_HOLD_S = 2.0        # the live preview stays this long after the drag ends (its capture then runs)


def _live_preview(app: FabricApp, ui: UiState, textures: ImageTextures) -> None:
    """While a box or a corner is dragged (and briefly after), the analytic flatten of the region tiled 2x2,
    so the tiling shows before the capture is made."""
    p = app.preview
    dragging = ui.drag.kind in ("box", "corner")
    if p is None or not (dragging or time.monotonic() - p.arrived < PREVIEW_HOLD_S):
        return
    tex, _ = textures.get(("preview", p.version), lambda t=p.texture: np.tile(t, (2, 2, 1)), max_side=256)
    imgui.text_wrapped(f"Live preview ({p.method}, {p.seconds * 1000:.0f} ms), tiled 2x2:")
    imgui.image(imgui.ImTextureRef(tex), imgui.ImVec2(128, 128))
    imgui.separator()


def draw_materials_pane(app: FabricApp, ui: UiState, textures: ImageTextures) -> None:
    begin_pane(ui, "Materials")
    _live_preview(app, ui, textures)
    if not app.doc.captures:
        imgui.text_wrapped("No captures yet. Drag a box over fabric in the photo (tool: Box), or click four "
                           "corners (tool: 4 corners) for a perspective capture.")
    progress = app.worker.progress()
    for c in list(app.doc.captures):
        imgui.push_id(c.id)
        # rows scrolled out of view make no texture (a long session lists hundreds of captures)
        visible = imgui.is_rect_visible(imgui.ImVec2(THUMB + 8, THUMB + 8))
        tex = _thumbnail(app, textures, c) if visible else None
        selected = app.selection.capture == c.id
        if not visible:
            imgui.dummy(imgui.ImVec2(THUMB + 8, THUMB + 8))
        elif tex is not None:
            if imgui.image_button("thumb", imgui.ImTextureRef(tex), imgui.ImVec2(THUMB, THUMB)):
                app.selection.capture = c.id
        else:
            if imgui.button("...", imgui.ImVec2(THUMB + 8, THUMB + 8)):
                app.selection.capture = c.id
        if imgui.begin_drag_drop_source():
            imgui.set_drag_drop_payload_py_id(CAPTURE_PAYLOAD, capture_payload_id(c.id))
            imgui.text(f"{c.name}: drop on a panel in the viewport")
            imgui.end_drag_drop_source()
        imgui.same_line()
        imgui.begin_group()
        if imgui.selectable(f"{c.name}  [{'fabric' if c.kind == 'texture' else 'print'}]", selected)[0]:
            app.selection.capture = c.id
        status = c.status
        if not app.doc.on_current_photo(c):
            ref = app.doc.photo_ref(c.photo_id)
            imgui.text_disabled(f"on {ref.name if ref else 'a removed photo'}")
            if ref is not None:
                if imgui.small_button(f"Show its photo##{c.id}"):
                    app.switch_photo(ref.id)
        if status in ("queued", "running"):
            if progress is not None and progress.label.startswith(f"{c.name}:"):
                frac = progress.done / progress.total if progress.total else 0.0
                imgui.progress_bar(frac, imgui.ImVec2(160, 0), f"{progress.stage} {progress.done}/{progress.total}")
            else:
                imgui.text_disabled("queued")
            imgui.same_line()
            if imgui.small_button("Cancel"):
                app.cancel_capture(c.id)
        elif status == "failed":
            # the whole message, wrapped to the pane: the reason is what the user needs to go on
            imgui.push_text_wrap_pos(0.0)
            imgui.text_colored(imgui.ImVec4(1, 0.4, 0.4, 1), "failed: " + (c.message or ""))
            imgui.pop_text_wrap_pos()
        elif status == "done" and c.scale_cm:
            imgui.text_disabled(f"tile ~ {c.scale_cm[0]:.1f} × {c.scale_cm[1]:.1f} cm ± {c.scale_cm[2]:.1f}")
        else:
            imgui.text_disabled(status)
        imgui.end_group()
        imgui.pop_id()
    c = app.doc.capture(app.selection.capture)
    if c is not None:
        imgui.separator()
        _details(app, ui, textures, c)
    imgui.end()


def _details(app: FabricApp, ui: UiState, textures: ImageTextures, c) -> None:
    imgui.push_id("details" + c.id)
    changed, name = imgui.input_text("Name", c.name)
    if changed and name.strip():
        app.edit_capture(c.id, merge_key=f"name:{c.id}", name=name)
    changed, k = imgui.combo("Kind", 0 if c.kind == "texture" else 1, ["fabric (tileable texture)", "print / logo"])
    if changed:
        app.edit_capture(c.id, kind="texture" if k == 0 else "print", rerun=True)
    s = c.settings
    reasons = {b: app.backend_unavailable(b, c.kind, s.checkpoint) for b in BACKENDS}
    labels = [b if reasons[b] is None else f"{b} (unavailable)" for b in BACKENDS]
    changed, b = imgui.combo("Backend", BACKENDS.index(s.backend) if s.backend in BACKENDS else 0, labels)
    if changed:
        app.edit_capture(c.id, backend=BACKENDS[b])
    if reasons.get(s.backend):
        imgui.push_text_wrap_pos(0.0)
        imgui.text_colored(imgui.ImVec4(1, 0.55, 0.3, 1), f"{s.backend} cannot run: {reasons[s.backend]}")
        imgui.pop_text_wrap_pos()
    if c.kind == "texture":
        current = PBR_ESTIMATORS.index(s.pbr_estimator) if s.pbr_estimator in PBR_ESTIMATORS else 0
        changed, e = imgui.combo("PBR maps", current, list(PBR_ESTIMATORS))
        if imgui.is_item_hovered():
            imgui.set_tooltip("auto: each map from the estimator that wins it on the dev set: analytic\n"
                              "albedo; compact roughness, and the compact normal map where it refines the\n"
                              "analytic relief (prints flattened, knits and cords deepened), where installed.\n"
                              "The line under the maps says which ran. Takes effect on the next Run or\n"
                              "sample pick.")
        if changed:
            app.edit_capture(c.id, pbr_estimator=PBR_ESTIMATORS[e])
        if s.backend == "analytic":
            current = DELIGHTINGS.index(s.delighting) if s.delighting in DELIGHTINGS else 0
            changed, e = imgui.combo("Delighting", current, list(DELIGHTINGS))
            if imgui.is_item_hovered():
                imgui.set_tooltip("How folds and light fall-off are removed before the tile is cut:\n"
                                  "learned: the compact delighting network; analytic: a smooth shading\n"
                                  "estimate; auto: learned where its weights are installed.")
            if changed:
                app.edit_capture(c.id, delighting=DELIGHTINGS[e], rerun=True)
    if s.backend == "official":
        changed, folder = imgui.input_text("Checkpoint folder", s.checkpoint)
        if changed:
            app.edit_capture(c.id, merge_key=f"ckpt:{c.id}", checkpoint=folder)
    imgui.set_next_item_width(120)
    changed, v = imgui.input_int("Seed", int(s.seed))
    if changed:
        app.edit_capture(c.id, merge_key=f"seed:{c.id}", seed=int(v))
    imgui.set_next_item_width(120)
    changed, v = imgui.slider_int("Samples", int(s.samples), 1, 8)
    if changed:
        app.edit_capture(c.id, merge_key=f"samples:{c.id}", samples=int(v))
    if s.backend != "analytic":
        imgui.set_next_item_width(120)
        changed, v = imgui.slider_int("Steps", int(s.steps), 1, 50)
        if changed:
            app.edit_capture(c.id, merge_key=f"steps:{c.id}", steps=int(v))
        imgui.set_next_item_width(120)
        changed, v = imgui.drag_float("Guidance", float(s.guidance), 0.01, 0.0, 8.0, "%.2f", _CLAMP)
        if changed:
            app.edit_capture(c.id, merge_key=f"guidance:{c.id}", guidance=float(v))
    busy = c.status in ("queued", "running")
    if imgui.button("Cancel" if busy else "Run"):
        app.cancel_capture(c.id) if busy else app.run_capture(c.id)
    imgui.same_line()
    if imgui.button("Delete"):
        app.remove_capture(c.id)
        imgui.pop_id()
        return
    result = app.store.get(c.run) if c.run else None
    if result is None:
        imgui.pop_id()
        return
    if result.info.get("method"):
        how = str(result.info["method"])
        if result.info.get("delighting"):
            how += f", {result.info['delighting']} delighting"
        imgui.text_disabled(f"flattened by {result.info.get('backend', '')}: {how}")
    imgui.text("Samples (click to pick):")
    notes = result.info.get("candidate_notes")                  # saved in the run's info.json: any JSON
    notes = [str(n) for n in notes] if isinstance(notes, list) and c.kind == "texture" else []
    for k in range(len(result.candidates)):
        if k:
            imgui.same_line()
        tex, _ = textures.get(("cand", app.epoch, c.run, k),
                              lambda k=k: result.take_preview(("cand", k), lambda: result.candidates[k]),
                              max_side=CANDIDATE_PREVIEW_PX, repeat=True)
        # Every sample at its true colour (dimming would make it look like a darker fabric); the one picked
        # has a frame.
        chosen = k == c.chosen
        imgui.push_style_var(imgui.StyleVar_.frame_padding, imgui.ImVec2(3, 3))
        imgui.push_style_color(imgui.Col_.button, imgui.ImVec4(1.0, 0.75, 0.2, 1) if chosen else imgui.ImVec4(0, 0, 0, 0))
        clicked = imgui.image_button(f"cand{k}", imgui.ImTextureRef(tex), imgui.ImVec2(72, 72))
        imgui.pop_style_color()
        imgui.pop_style_var()
        if clicked:
            app.choose_candidate(c.id, k)
        if imgui.is_item_hovered():
            what = notes[k].replace("; ", "\n") + "\n" if k < len(notes) else ""     # the size on a line of its own
            imgui.set_tooltip(what + ("the sample in use" if chosen else "click to use this sample"))
    if c.kind == "texture":
        _pbr_and_tiling_preview(app, textures, c, result)
    else:
        rgba = result.print_for(int(np.clip(c.chosen, 0, len(result.candidates) - 1)))
        if rgba is not None:
            imgui.text_disabled(f"print {rgba.shape[1]}x{rgba.shape[0]} px, transparent background; "
                                "drag it onto the garment in the viewport")
    imgui.pop_id()


def _pbr_and_tiling_preview(app: FabricApp, textures: ImageTextures, c, result) -> None:
    chosen = int(np.clip(c.chosen, 0, max(len(result.candidates) - 1, 0)))
    maps = result.pbr_for(chosen)
    if maps is None:
        imgui.text_disabled("estimating PBR maps...")
    else:
        imgui.text("PBR maps: albedo - normal - roughness - metallic")
        imgui.push_text_wrap_pos(0.0)
        imgui.text_disabled(f"estimated by {maps.estimator}")
        imgui.pop_text_wrap_pos()
        for i, (name, arr) in enumerate((("albedo", maps.albedo), ("normal", maps.normal),
                                          ("roughness", maps.roughness), ("metallic", maps.metallic))):
            if i:
                imgui.same_line()
            tex, _ = textures.get(("pbr", app.epoch, c.run, chosen, name),
                                  lambda a=arr, n=name: result.take_preview(("pbr", chosen, n), lambda: a),
                                  max_side=PBR_PREVIEW_PX)
            imgui.image(imgui.ImTextureRef(tex), imgui.ImVec2(64, 64))
            if imgui.is_item_hovered():
                imgui.set_tooltip(name)
        imgui.set_next_item_width(160)
        changed, v = imgui.drag_float("Normal strength", float(c.normal_strength), 0.005, 0.0, 3.0, "%.2f", _CLAMP)
        if changed:
            app.edit_capture(c.id, merge_key=f"normal:{c.id}", normal_strength=float(v))
        imgui.set_next_item_width(160)
        changed, v = imgui.drag_float("Roughness offset", float(c.roughness_offset), 0.002, -0.5, 0.5, "%+.2f", _CLAMP)
        if changed:
            app.edit_capture(c.id, merge_key=f"rough:{c.id}", roughness_offset=float(v))
    imgui.text("Tiled 3x3 (seams show here):")
    # Tiled on the CPU: the sampler state a UI backend binds cannot turn repeats into clamped edges.
    # Tiled in 8 bits: a float tile repeated 3x3 is nine times the pixels to convert.
    tex, _ = textures.get(("tiled3", app.epoch, c.run, chosen),
                          lambda: result.take_preview(("tiled3", chosen), lambda: np.tile(
                              to_rgba8(fit(result.candidates[chosen], CANDIDATE_PREVIEW_PX)), (3, 3, 1))),
                          max_side=3 * CANDIDATE_PREVIEW_PX)
    size = min(imgui.get_content_region_avail().x, 240.0)
    imgui.image(imgui.ImTextureRef(tex), imgui.ImVec2(size, size))
    if imgui.button("Use on selected panel") and app.selection.panel:
        app.assign(app.selection.panel, c.id)
    imgui.same_line()
    if imgui.button("Use on all panels"):
        app.assign(app.panel_names, c.id)
