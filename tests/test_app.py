"""The real desktop app, driven under Xvfb: a capture drawn with the mouse on the sample photo, the analytic
backend on the worker thread, materials on panels, tile size and environment changes seen in the viewport's
pixels, a print dropped on the garment, export, save/open, undo, bad files and a failing job."""

from __future__ import annotations

import json
import struct
from pathlib import Path

import numpy as np
import pytest

pytestmark = pytest.mark.slow          # renders, trains, or runs the CLI and the app: make test-fast leaves it out

ROOT = Path(__file__).resolve().parent.parent
SAMPLE = ROOT / "assets" / "photos" / "sample_tee_check.png"
PRINT_SAMPLE = ROOT / "assets" / "photos" / "sample_print_tee.png"
# The README's picture: refreshed by UPDATE_SCREENSHOTS=1 make test; every run also writes out/screenshots/.
SCREENSHOT = ROOT / "assets" / "screenshots" / "app.png"
SCREENSHOT_OUT = ROOT / "out" / "screenshots" / "app.png"


@pytest.fixture(scope="module")
def desk(display, tmp_path_factory):
    from app.desktop import DesktopApp
    d = DesktopApp(1280, 800, state_dir=tmp_path_factory.mktemp("state"), sample=False)
    yield d
    d.close(clean=True)


def frames(d, n=2):
    for _ in range(n):
        d.frame()


def settle(d, timeout=120):
    """Frames until the worker is idle and its results are filed."""
    assert d.app.worker.wait_idle(timeout), "the worker did not finish"
    frames(d, 3)


def viewport_pixels(d) -> np.ndarray:
    """The viewport's full-quality frame (after a change it first shows a fast one for SETTLE_S)."""
    import time
    deadline = time.monotonic() + 5.0
    while not d.app.viewport_settled and time.monotonic() < deadline:
        time.sleep(0.05)
        d.frame()
    assert d.app.viewport_settled, "the viewport was not redrawn in full"
    tex = d.app.renderer.output_texture
    w, h = tex.size
    if tex.dtype == "f1":
        return np.frombuffer(tex.read(), np.uint8).reshape(h, w, 4)[::-1, :, :3].astype(np.float32) / 255.0
    return np.frombuffer(tex.read(), np.float32).reshape(h, w, 4)[::-1, :, :3].copy()


def drag_in_photo(d, a_px, b_px, hold=None):
    """A left-button drag in the photo from a_px to b_px (photo pixels); hold(d) runs while the button is
    still down at b_px."""
    from imgui_bundle import imgui
    im = d.ui.image
    screen = lambda p: (im.origin[0] + im.pan[0] + p[0] * im.zoom, im.origin[1] + im.pan[1] + p[1] * im.zoom)
    a, b = screen(a_px), screen(b_px)
    io = imgui.get_io()
    io.add_mouse_pos_event(*a)
    d.frame()
    io.add_mouse_button_event(0, True)
    d.frame()
    for t in (0.25, 0.5, 0.75, 1.0):
        io.add_mouse_pos_event(a[0] + (b[0] - a[0]) * t, a[1] + (b[1] - a[1]) * t)
        d.frame()
    if hold is not None:
        hold(d)
    io.add_mouse_button_event(0, False)
    d.frame()


def click_viewport(d, fx, fy):
    from imgui_bundle import imgui
    x, y, w, h = d.ui.viewport_rect
    io = imgui.get_io()
    io.add_mouse_pos_event(x + fx * w, y + fy * h)
    d.frame()
    io.add_mouse_button_event(0, True)
    d.frame()
    io.add_mouse_button_event(0, False)
    frames(d, 2)


def test_capture_extract_assign_tile_light_export(desk, tmp_path):
    d, app = desk, desk.app
    assert app.open_photo(SAMPLE)
    frames(d, 3)
    meta = json.loads(SAMPLE.with_suffix(".json").read_text())
    x, y, w, h = meta["crop_box_xywh"]
    d.ui.tool, d.ui.capture_kind = "box", "texture"
    app.worker.wait_idle(60)                           # the garment mask

    def live_preview(d):
        """While the button is still down the region's flatten arrives and shows, tiled, before any capture."""
        for _ in range(200):
            frames(d, 1)
            if app.preview is not None:
                break
        assert app.preview is not None and not app.doc.captures
        assert max(app.preview.texture.shape[:2]) <= 256 and app.preview.method
        frames(d, 2)
        # the viewport wears it too: no panel is picked, so every panel
        assert all(lk.material.name == "live preview" for lk in app.renderer.looks)
        assert app.worker.thread_limit == 1              # the worker's jobs on one thread while the user drags

    import os
    cores = len(os.sched_getaffinity(0))
    assert app.worker.thread_limit == max(1, cores - 1)  # else every core but the UI thread's
    drag_in_photo(d, (x, y), (x + w, y + h), hold=live_preview)   # the user's drag, through imgui's input
    frames(d, 1)
    assert app.worker.thread_limit == max(1, cores - 1)
    assert not any(lk.material.name == "live preview" for lk in app.renderer.looks)   # back once it ends
    print(f"live preview: {app.preview.method}, {app.preview.seconds * 1000:.0f} ms")
    assert len(app.doc.captures) == 1
    c = app.doc.captures[0]
    assert abs(c.box()[2] - w) < 4 and abs(c.box()[3] - h) < 4
    settle(d)
    assert c.status == "done", c.message
    result = app.store.get(c.run)
    assert len(result.candidates) == 3 and result.pbr_for(c.chosen) is not None
    # the exposure it was put in the flat light with, from the photo's garment: another sample's PBR maps
    # read their relief at the photo's levels with it
    assert 0.25 <= result.info["photo_white"] <= 1.0
    # the Materials pane's pictures of the run came made from the worker, and the pane took them
    assert not [name for name in result.previews if name[0] in ("cand", "thumb")], sorted(result.previews)
    assert c.scale_cm and c.scale_cm[0] > 0
    # the loaded garment measures the tile: the third sample is the whole crop made tileable, whose true width
    # is the box's (one 8 cm map repeat spans crop_tile_px_at_centre there); picking a sample takes its size
    sizes = result.info["candidate_tile_cm"]
    assert c.scale_cm[:2] == pytest.approx(sizes[0][:2])
    notes = result.info["candidate_notes"]                  # each sample's tooltip says what it is
    assert len(notes) == 3 and notes[2].startswith("the whole crop made tileable")
    crop_cm = w * meta["tile_cm"] / meta["crop_tile_px_at_centre"]
    assert abs(sizes[2][0] / crop_cm - 1) < 0.10, (sizes, crop_cm)
    app.choose_candidate(c.id, 2)
    assert c.scale_cm[0] == pytest.approx(sizes[2][0])
    app.undo()
    assert app.doc.captures[0].scale_cm[0] == pytest.approx(sizes[0][0]) and app.doc.captures[0].chosen == 0
    c = app.doc.captures[0]

    app.assign(app.panel_names, c.id)
    assert app.doc.panel("front").tiling.width_cm == pytest.approx(c.scale_cm[0])   # the new material's size
    frames(d, 2)
    before = viewport_pixels(d)
    uploads = app.renderer.texture_uploads
    for name in app.panel_names:
        app.set_tiling(name, width_cm=16.0)
    frames(d, 2)
    after_tile = viewport_pixels(d)
    assert app.renderer.texture_uploads == uploads, "a tiling change must not upload textures"
    assert app.doc.panel("front").tiling.height_cm == pytest.approx(16.0 * c.scale_cm[1] / c.scale_cm[0])  # linked
    # (about 0.01 with the shipped compact PBR maps, whose normals are nearly flat; 0.02 with analytic relief)
    assert np.abs(after_tile - before).mean() > 0.004, "the viewport did not change with the tile size"

    # the colour round trip: under the photo's own light and camera (its JSON: the HDRI, its rotation and
    # strength, and the white balance applied after rendering, R +13 %, B -14 %), "Match photo" sets the
    # Standard display and the exposure, and the garment's mean colour in the viewport lies within 5 ΔE of the
    # photo's. Without the camera's white balance the view is bluer than the photo (5.1-5.3 ΔE).
    import math
    light = meta["hdri"]
    gains = [float(g) ** float(light.get("white_balance_amount", 1.0)) for g in light["white_balance_rgb_multiplier"]]
    app.set_view(environment=Path(light["file"]).stem.replace("_1k", ""), rotation_deg=float(light["rotation_z_deg"]),
                 env_exposure=math.log2(float(light["strength"])), white_balance=gains)
    frames(d, 2)
    de = app.match_photo()
    print(f"match photo: exposure {app.doc.view.exposure:+.2f} stops, mean colour dE {de:.2f}")
    assert app.doc.view.tone_mapper == "none" and de is not None and de <= 5.0, de
    app.undo()
    app.undo()                                     # and the photo's light: the view as it was
    assert app.doc.view.tone_mapper == "neutral" and app.doc.view.env_exposure == 0.0
    assert app.doc.view.white_balance == [1.0, 1.0, 1.0]

    app.set_view(environment="venice_sunset")
    frames(d, 2)
    after_env = viewport_pixels(d)
    assert np.abs(after_env - after_tile).mean() > 0.01, "the viewport did not change with the environment"

    for background in ("environment", "color", "blurred"):
        app.set_view(background=background)
        frames(d, 1)
        assert np.abs(viewport_pixels(d) - after_env).mean() > 0.001 or background == "blurred"

    click_viewport(d, 0.5, 0.5)                         # a click selects the panel under the cursor
    assert app.selection.panel in app.panel_names

    assert app.scale_from_photo(app.panel_names)
    assert app.doc.panel("front").tiling.width_cm == pytest.approx(c.scale_cm[0])

    report = app.export_glb(tmp_path / "tee.glb", mode="auto", bake_size=512)
    assert report is not None
    blob = (tmp_path / "tee.glb").read_bytes()
    magic, version, length = struct.unpack_from("<III", blob)
    assert magic == 0x46546C67 and version == 2 and length == len(blob)
    ts = app.export_texture_set(tmp_path / "set", c.id, preset="unreal")
    assert ts is not None and any(p.name.endswith("_N.png") for p in (tmp_path / "set").iterdir())
    sidecar = json.loads(next((tmp_path / "set").glob("*_material.json")).read_text())
    front = app.doc.panel("front").tiling
    assert sidecar["tile_size_cm"] == pytest.approx([front.width_cm, front.height_cm])   # the size it is worn at

    pixels = d.frame(capture=True)
    assert pixels.shape == (800, 1280, 3) and pixels.std() > 10
    import os
    from common.image_io import write_image
    write_image(SCREENSHOT_OUT, pixels)
    if os.environ.get("UPDATE_SCREENSHOTS"):
        write_image(SCREENSHOT, pixels)


def test_the_window_shows_the_3d_view_as_rendered(desk):
    """The docked viewport is drawn into the window under the UI, opaque: the screen inside the pane holds the
    renderer's image pixel for pixel down to its bottom edge (the status bar does not cover it), and the UI
    still draws over it (the pane's hint line)."""
    d = desk
    frames(d, 3)                                       # the docked layout is in place
    view = viewport_pixels(d)
    screen = d.frame(capture=True).astype(np.float32) / 255.0
    x, y, w, h = (int(round(v)) for v in d.ui.viewport_rect)
    assert d.ui.underlays and view.shape[:2] == (h, w)
    shown = screen[y:y + h, x:x + w]
    below_hint = slice(30, h)                          # the hint line is text drawn over the view; the
    #                                                    status bar lies below the pane, not over it
    difference = np.abs(shown[below_hint] - view[below_hint])
    assert difference.max() <= 1.5 / 255, f"{difference.max() * 255:.0f} levels, {(difference > 2 / 255).mean():.1%} of pixels"
    assert np.abs(shown[:20] - view[:20]).max() > 0.2, "the pane's text is not drawn over the view"


def test_the_photo_is_drawn_under_the_ui_with_the_mask_dimmed(desk):
    """The docked Photo pane's photo is drawn into the window under the UI (one opaque pass, the mask's dimming
    baked in), and the capture boxes are still drawn over it. The panes paint no background of their own:
    what shows between widgets is the colour the window is cleared to."""
    import cv2
    from app.ui_image_pane import shown_photo
    d, app = desk, desk.app
    assert app.photo is not None and app.mask is not None
    for show_mask in (True, False):
        d.ui.show_mask = show_mask
        frames(d, 3)
        screen = d.frame(capture=True).astype(np.float32)
        vx, vy, vw, vh = d.ui.viewport_rect
        photo_rects = [u.rect for u in d.ui.underlays if abs(u.rect[0] - vx) > 1 or abs(u.rect[1] - vy) > 1]
        assert len(photo_rects) == 1, d.ui.underlays
        x, y, w, h = (int(round(v)) for v in photo_rects[0])
        expected = shown_photo(app.photo, app.mask if show_mask else None)[:, :, :3]
        expected = cv2.resize(expected, (w, h), interpolation=cv2.INTER_AREA).astype(np.float32)
        shown = screen[y:y + h, x:x + w]
        blur = lambda a: cv2.GaussianBlur(a, (0, 0), 1.5)
        off = np.abs(blur(shown) - blur(expected)).max(axis=2)
        assert (off > 16).mean() < 0.03, f"{(off > 16).mean():.1%} of the photo's pixels differ"   # boxes, labels
        background = cv2.resize((~app.mask).astype(np.uint8), (w, h), interpolation=cv2.INTER_NEAREST) > 0
        level = float(shown[background].mean())
        raw = float(cv2.resize(to_rgb8(app.photo), (w, h), interpolation=cv2.INTER_AREA)[background].mean())
        assert (level < 0.6 * raw) if show_mask else abs(level - raw) < 4, (show_mask, level, raw)
    assert all(d.ui.docked_panes.get(name) for name in ("Photo", "Materials", "Panels", "Lighting"))


def to_rgb8(image) -> np.ndarray:
    from app.gl_images import to_rgba8
    return to_rgba8(image)[:, :, :3].astype(np.float32)


def test_a_result_reaches_the_view_in_bands_and_then_in_full(desk):
    """The frame a job's result arrives in draws nothing of it in 3D (it makes the thumbnails); the frames after
    draw it in RESULT_BANDS bands, the view showing the image before until the last one; the full-quality frame
    follows SETTLE_S later, in SETTLE_BANDS bands."""
    import time
    from app.fabric_app import RESULT_BANDS, SETTLE_BANDS, SETTLE_S
    d, app = desk, desk.app
    fabric = next(c for c in app.doc.captures if c.kind == "texture" and c.run)
    app.assign(app.panel_names, fabric.id)
    viewport_pixels(d)                                  # settled on it
    app.edit_capture(fabric.id, seed=int(fabric.settings.seed) + 1)
    app.run_capture(fabric.id)
    assert app.worker.wait_idle(120)
    before = d.app.renderer.output_texture.read()
    d.frame()                                           # the result arrives
    assert app.viewport_drawing == "result"
    assert d.app.renderer.output_texture.read() == before
    for k in range(RESULT_BANDS):
        assert app.viewport_drawing == "result", k
        d.frame()
        assert (d.app.renderer.output_texture.read() == before) == (k < RESULT_BANDS - 1), k
    assert app.viewport_drawing == "" and not app.viewport_settled
    time.sleep(SETTLE_S + 0.05)
    fast = d.app.renderer.output_texture.read()
    for k in range(SETTLE_BANDS):
        d.frame()
        assert app.viewport_drawing == ("settle" if k < SETTLE_BANDS - 1 else ""), k
        assert (d.app.renderer.output_texture.read() == fast) == (k < SETTLE_BANDS - 1), k
    assert app.viewport_settled


def test_print_dropped_on_the_garment(desk):
    d, app = desk, desk.app
    fabric = next(c for c in app.doc.captures if c.kind == "texture")         # drawn on the check tee
    run_before = fabric.run
    assert app.open_photo(PRINT_SAMPLE)
    frames(d, 2)
    # a capture belongs to the photo it was drawn on: hidden over another, and re-run on its own photo
    assert fabric.photo_id and fabric.photo_id != app.doc.photo_id and not app.doc.on_current_photo(fabric)
    assert [p.id for p in app.doc.photos] == [fabric.photo_id, app.doc.photo_id]
    shown = app.doc.photo_id
    app.run_capture(fabric.id)
    settle(d)
    assert fabric.status == "done" and fabric.run != run_before and app.doc.photo_id == shown
    assert np.abs(app.store.get(fabric.run).crop - app.store.get(run_before).crop).max() < 2 / 255
    assert app.doc.on_current_photo(app.add_capture("texture", [[400, 900], [600, 900], [600, 1060],
                                                                [400, 1060]], run=False))
    app.undo()
    meta = json.loads(PRINT_SAMPLE.with_suffix(".json").read_text())
    x, y, w, h = meta["print"]["bbox_xywh"]
    c = app.add_capture("print", [[x - 12, y - 12], [x + w + 12, y - 12], [x + w + 12, y + h + 12], [x - 12, y + h + 12]])
    settle(d)
    assert c.status == "done", c.message
    rgba = app.store.get(c.run).print_for(c.chosen)
    assert rgba.shape[2] == 4 and 0.02 < rgba[..., 3].mean() < 0.9
    vx, vy, vw, vh = d.ui.viewport_rect
    index, name, uv = app.pick(vw * 0.5, vh * 0.45, int(vw), int(vh))
    assert index >= 0
    # the print goes on the shirt it was printed on (the sample's navy), where its white shows as it would
    navy = app.add_capture("texture", [[420, 700], [620, 700], [620, 860], [420, 860]])
    settle(d)
    assert navy.status == "done", navy.message
    app.assign(name, navy.id)
    frames(d, 2)
    before = viewport_pixels(d)
    app.add_print(name, c.id, center_cm=app.panel_cm_at(index, uv), width_cm=20.0)
    frames(d, 2)
    after = viewport_pixels(d)
    diff = np.abs(after - before).max(axis=2)
    assert (diff > 0.05).mean() > 0.002, "the print does not show on the garment"
    app.edit_print(name, 0, width_cm=30.0)
    frames(d, 2)
    assert np.abs(viewport_pixels(d) - after).mean() > 0.0005
    # Placed without a width, a print takes the photo's estimate of its size.
    assert c.scale_cm, "the print capture has no size estimate"
    app.add_print(name, c.id)
    assert app.doc.panel(name).prints[-1].width_cm == pytest.approx(c.scale_cm[0])
    print(f"print width from the photo: {c.scale_cm[0]:.1f} cm (the sample's JSON: {meta['print'].get('width_cm')})")


def test_photos_of_a_project_switch_save_and_reopen(desk, tmp_path):
    d, app = desk, desk.app
    assert len(app.doc.photos) == 2
    print_photo, tee_photo = app.doc.photo_id, app.doc.photos[0].id
    shown = app.photo.copy()
    assert app.switch_photo(tee_photo)
    frames(d, 2)
    assert app.photo.shape != shown.shape or np.abs(app.photo - shown).mean() > 0.01
    on_tee = [c.id for c in app.doc.captures if app.doc.on_current_photo(c)]
    assert on_tee and all(app.doc.capture(i).photo_id == tee_photo for i in on_tee)
    app.undo()                                                   # switching is one undo step
    assert app.doc.photo_id == print_photo
    app.redo()
    assert app.save_project(tmp_path / "two photos")
    files = sorted(p.name for p in (tmp_path / "two photos").iterdir() if p.name.startswith("photo"))
    assert files == ["photo-2.png", "photo.png"]
    assert app.open_project(tmp_path / "two photos")
    assert [p.id for p in app.doc.photos] == [tee_photo, print_photo] and app.doc.photo_id == tee_photo
    assert app.switch_photo(print_photo) and app.photo is not None
    assert sorted(Path(p.path).name for p in app.doc.photos) == files
    # taking a photo out takes its captures with it, and undo brings both back
    n = len(app.doc.captures)
    on_print = len(app.doc.captures_on(print_photo))
    app.remove_photo(print_photo)
    assert len(app.doc.photos) == 1 and app.doc.photo_id == tee_photo and len(app.doc.captures) == n - on_print
    app.undo()
    frames(d, 2)
    assert len(app.doc.photos) == 2 and app.doc.photo_id == print_photo and len(app.doc.captures) == n


def test_numeric_fields_take_typing_after_one_click(desk, monkeypatch):
    """A single click (press and release without moving) on a drag field turns it into a text field: the
    typed value and Enter set it, as in any design tool. Driven with imgui's mouse and keyboard events."""
    from imgui_bundle import imgui
    d, app = desk, desk.app
    rects = {}
    real_drag = imgui.drag_float

    def recording_drag(label, *args, **kwargs):
        out = real_drag(label, *args, **kwargs)
        a, b = imgui.get_item_rect_min(), imgui.get_item_rect_max()
        rects[label] = ((a.x + b.x) / 2, (a.y + b.y) / 2)
        return out
    monkeypatch.setattr(imgui, "drag_float", recording_drag)
    app.selection.panel = "front"
    frames(d, 3)
    io = imgui.get_io()
    for label, typed, field in (("Tile width (cm)", "12.5", "width_cm"), ("Angle (°)", "-30", "angle_deg")):
        assert label in rects, f"{label} is not drawn"
        io.add_mouse_pos_event(*rects[label])
        d.frame()
        io.add_mouse_button_event(0, True)
        d.frame()
        io.add_mouse_button_event(0, False)
        frames(d, 2)
        io.add_key_event(imgui.Key.mod_ctrl, True)       # select what the field holds, then type over it
        io.add_key_event(imgui.Key.a, True)
        d.frame()
        io.add_key_event(imgui.Key.a, False)
        io.add_key_event(imgui.Key.mod_ctrl, False)
        io.add_input_characters_utf8(typed)
        d.frame()
        io.add_key_event(imgui.Key.enter, True)
        d.frame()
        io.add_key_event(imgui.Key.enter, False)
        frames(d, 2)
        assert getattr(app.doc.panel("front").tiling, field) == pytest.approx(float(typed)), label
    app.undo()
    app.undo()


def test_a_click_after_the_cursor_jumps_selects_without_turning_the_view(desk):
    """A press that comes right after the cursor jumped (a pen set down elsewhere, a tap, a fast move) is a
    click: it selects the panel under it and leaves the view where it was; a drag from there turns it by the
    drag alone. Driven with imgui's mouse events."""
    from imgui_bundle import imgui
    d, app = desk, desk.app
    app.selection.panel = ""
    frames(d, 3)
    io = imgui.get_io()
    before = (app.view.azimuth_deg % 360.0, app.view.elevation_deg)
    io.add_mouse_pos_event(1130.0, 300.0)              # over the Materials pane
    d.frame()
    io.add_mouse_pos_event(690.0, 420.0)               # the garment's front, in the viewport
    io.add_mouse_button_event(0, True)
    frames(d, 2)
    io.add_mouse_button_event(0, False)
    frames(d, 2)
    assert (app.view.azimuth_deg, app.view.elevation_deg) == pytest.approx(before)
    assert app.selection.panel == "front"
    io.add_mouse_button_event(0, True)
    d.frame()
    for x in (700.0, 710.0, 720.0):
        io.add_mouse_pos_event(x, 420.0)
        d.frame()
    io.add_mouse_button_event(0, False)
    frames(d, 2)
    assert app.view.azimuth_deg == pytest.approx((before[0] - 30 * 0.4) % 360.0)


def test_undo_redo_save_open(desk, tmp_path):
    d, app = desk, desk.app
    n = len(app.doc.captures)
    first = app.doc.captures[0]
    app.remove_capture(first.id)
    frames(d)
    assert len(app.doc.captures) == n - 1
    app.undo()
    frames(d)
    assert len(app.doc.captures) == n and app.doc.capture(first.id).status == "done"
    app.redo()
    app.undo()
    width = app.doc.panel("front").tiling.width_cm
    app.set_tiling("front", width_cm=width + 3)
    app.undo()
    assert app.doc.panel("front").tiling.width_cm == pytest.approx(width)

    folder = tmp_path / "proj.fabric"
    assert app.save_project(folder)
    saved = app.doc.to_dict()
    app.remove_capture(first.id)
    assert app.open_project(folder)
    settle(d)
    assert app.doc.to_dict()["captures"] == saved["captures"]
    assert app.store.get(app.doc.captures[0].run) is not None
    frames(d, 2)
    assert viewport_pixels(d).std() > 0.02


def test_unsaved_changes_are_asked_about_before_closing_or_opening_a_project(desk, tmp_path):
    """The window's close button, Ctrl+Q, File > Quit and opening another project ask Save / Don't save /
    Cancel while there are unsaved changes (a clean close discards the autosave; an opened project replaces
    the document): Escape cancels, Save saves in place or opens the save dialog and goes on once saved, and
    with nothing unsaved nothing is asked."""
    from imgui_bundle import imgui
    from app.ui_file_dialog import open_dialog
    d, app = desk, desk.app
    folder, other = tmp_path / "quit.fabric", tmp_path / "other.fabric"
    assert app.save_project(other) and app.save_project(folder) and not app.history.dirty
    width = app.doc.panel("front").tiling.width_cm
    app.set_tiling("front", width_cm=width + 2)
    assert app.history.dirty
    d.window.request_close()                                  # the window manager's close button
    assert d.keep_running() and d.ui.unsaved_question == "closing" and not d.window.should_close
    frames(d, 2)
    assert d.ui.unsaved_question                              # shown until answered: Escape in it cancels
    io = imgui.get_io()
    io.add_key_event(imgui.Key.escape, True)
    d.frame()
    io.add_key_event(imgui.Key.escape, False)
    frames(d, 2)
    assert not d.ui.unsaved_question and d.keep_running() and app.history.dirty
    io.add_key_event(imgui.Key.mod_ctrl, True)                # Ctrl+Q asks too
    io.add_key_event(imgui.Key.q, True)
    d.frame()
    io.add_key_event(imgui.Key.q, False)
    io.add_key_event(imgui.Key.mod_ctrl, False)
    frames(d, 1)
    assert d.ui.unsaved_question == "closing" and not d.ui.quit_requested
    d.answer_unsaved("save")                                  # saved in place, then quits
    assert d.ui.quit_requested and not app.history.dirty
    saved = json.loads((folder / "project.json").read_text())["document"]
    assert saved["panels"]["front"]["tiling"]["width_cm"] == pytest.approx(width + 2)
    d.ui.quit_requested = False
    d.request_quit()                                          # nothing unsaved: no question
    assert d.ui.quit_requested and not d.ui.unsaved_question
    d.ui.quit_requested = False

    # opening another project over unsaved work: Don't save opens it, the change is gone
    app.set_tiling("front", width_cm=width + 5)
    d._open_project(other)
    assert d.ui.unsaved_question == "opening another project" and app.project_folder == folder
    d.answer_unsaved("discard")
    for _ in range(600):                                      # it opens in the background, frames going on
        if app.opening is None:
            break
        d.frame(wait_s=0.05)
    settle(d)
    assert app.project_folder == other and app.doc.panel("front").tiling.width_cm == pytest.approx(width)

    # untitled: Save opens the save dialog; cancelled, nothing happens; saved, the app goes on to quit
    app.set_tiling("front", width_cm=width + 1)
    app.project_folder = None
    open_dialog(d.ui.dialog, "photo", "Open photo", (".png",), folder=str(tmp_path))
    frames(d, 1)
    d.window.request_close()                                  # one popup at a time: the question wins
    assert d.keep_running() and d.ui.unsaved_question and not d.ui.dialog.open
    frames(d, 2)
    assert d.ui.unsaved_question and d._idle_wait() == 0.0    # shown now, not at the next input event
    d.answer_unsaved("save")
    assert d.ui.dialog.open and d.ui.dialog.purpose == "project_save"
    d.ui.dialog.open = False                                  # cancelled: the app stays, and so does the change
    frames(d, 2)
    assert not d.ui.quit_requested and app.history.dirty
    d.request_quit()
    d.answer_unsaved("save")
    d.ui.dialog.folder, d.ui.dialog.name = str(tmp_path), "untitled.fabric"
    frames(d, 1)
    io.add_key_event(imgui.Key.enter, True)                   # the dialog's OK
    d.frame()
    io.add_key_event(imgui.Key.enter, False)
    frames(d, 2)
    assert (tmp_path / "untitled.fabric" / "project.json").is_file() and d.ui.quit_requested
    assert not app.history.dirty
    d.ui.quit_requested = False
    frames(d, 2)


def test_bad_files_and_failing_jobs_keep_the_app_running(desk, tmp_path):
    d, app = desk, desk.app
    junk = tmp_path / "notes.txt"
    junk.write_text("not a photo")
    assert not app.open_any(junk)
    broken = tmp_path / "broken.png"
    broken.write_bytes(b"\x89PNG\r\n\x1a\n" + b"\0" * 40)
    photo_before = app.doc.photo
    assert not app.open_photo(broken)
    assert app.doc.photo == photo_before and app.messages[-1].level == "error"
    assert not app.open_project(tmp_path / "missing")
    # The official backend without a checkpoint folder fails with a message; the app goes on.
    from app.document import CaptureSettings
    c = app.add_capture("texture", [[300, 500], [500, 500], [500, 700], [300, 700]],
                        settings=CaptureSettings(backend="official"))
    settle(d)
    assert c.status == "failed" and c.message
    frames(d, 3)
    assert app.add_capture("texture", [[-50, -50], [-10, -50], [-10, -10], [-50, -10]]) is None
    # A cancelled run says so once it has stopped (the status bar does not keep "Cancelling...").
    c = app.add_capture("texture", [[300, 500], [700, 500], [700, 900], [300, 900]],
                        settings=CaptureSettings(samples=8))
    assert c is not None, app.messages[-1].text
    app.cancel_capture(c.id)
    settle(d)
    assert c.status == "cancelled" and app.messages[-1].text.endswith("cancelled"), app.messages[-1].text


def test_menus_and_file_dialog_draw(desk, tmp_path):
    """Open each menu and walk the pointer down it (submenus open on hover), then show the file dialog."""
    from imgui_bundle import imgui
    from app.ui_file_dialog import open_dialog
    d = desk
    io = imgui.get_io()
    for x in (25, 70, 113):                              # File, Edit, View in the main menu bar
        io.add_mouse_pos_event(x, 9)
        d.frame()
        io.add_mouse_button_event(0, True)
        d.frame()
        io.add_mouse_button_event(0, False)
        d.frame()
        for y in range(30, 420, 18):
            io.add_mouse_pos_event(x + 30, y)
            frames(d, 2)
        io.add_key_event(imgui.Key.escape, True)
        d.frame()
        io.add_key_event(imgui.Key.escape, False)
        d.frame()
    assert not d.ui.quit_requested
    (tmp_path / "a.png").write_bytes(b"")
    open_dialog(d.ui.dialog, "photo", "Open photo", (".png",), folder=str(tmp_path))
    frames(d, 3)
    assert d.ui.dialog.open
    d.ui.dialog.open = False
    frames(d, 2)

    def press_enter():
        io.add_key_event(imgui.Key.enter, True)
        d.frame()
        io.add_key_event(imgui.Key.enter, False)
        frames(d, 2)

    # Enter confirms; a destination that cannot work keeps the dialog open with the reason
    open_dialog(d.ui.dialog, "glb", "Export GLB", (".glb",), folder=str(tmp_path / "missing"), name="g.glb")
    frames(d, 2)
    press_enter()
    assert d.ui.dialog.open and "does not exist" in d.ui.dialog.error
    d.ui.dialog.folder = str(tmp_path)
    frames(d, 1)
    press_enter()
    assert not d.ui.dialog.open and (tmp_path / "g.glb").is_file()        # exported on Enter
    open_dialog(d.ui.dialog, "photo", "Open photo", (".png",), folder=str(tmp_path), name="nothere.png")
    frames(d, 2)
    press_enter()
    assert d.ui.dialog.open and "no file nothere.png" in d.ui.dialog.error
    d.ui.dialog.open = False
    frames(d, 2)


def _large_project(folder: Path, captures: int, runs: int) -> Path:
    """A project of `captures` captures over `runs` runs of small images. One run is saved; the others link
    its files and repeat its index entry, so making it takes a fraction of a second and opening it (every
    run's images decoded) takes seconds."""
    import os
    import app.project_files as pf
    from app.document import Document
    from app.results import ResultStore, RunResult
    from common.image_io import write_image
    from inference.extraction import PBRMaps
    rng = np.random.default_rng(3)
    image = lambda *shape: rng.random(shape, dtype=np.float32)
    photo = folder.parent / "large_photo.png"
    write_image(photo, image(48, 64, 3))
    doc = Document(photo=str(photo))
    c = doc.new_capture("texture", [[2, 2], [30, 2], [30, 30], [2, 30]], quad=False)
    c.run, c.status = 1, "done"
    result = RunResult(kind="texture", candidates=[image(16, 16, 3) for _ in range(3)], crop=image(16, 16, 3))
    result.pbr[0] = PBRMaps(albedo=image(16, 16, 3), normal=image(16, 16, 3), roughness=image(16, 16),
                            metallic=image(16, 16))
    store = ResultStore()
    store.put(1, result)
    pf.save_project(folder, doc, store)
    meta = json.loads((folder / "project.json").read_text())
    for run in range(2, runs + 1):
        (folder / "runs" / str(run)).mkdir()
        for f in (folder / "runs" / "1").iterdir():
            os.link(f, folder / "runs" / str(run) / f.name)
        meta["runs"][str(run)] = meta["runs"]["1"]
    first = meta["document"]["captures"][0]
    meta["document"]["captures"] = [dict(first, id=f"c{i}", name=f"Fabric {i}", run=1 + i % runs)
                                    for i in range(1, captures + 1)]
    meta["document"]["next_capture"], meta["document"]["next_run"] = captures + 1, runs + 1
    (folder / "project.json").write_text(json.dumps(meta))
    return folder


def test_a_large_project_opens_while_frames_go_on(desk, tmp_path, monkeypatch):
    """Reading, validating and decoding a project happen on a background thread: frames keep coming while
    the status bar says 'Opening ...', then one frame makes the whole project current. A second open
    meanwhile is refused; a damaged project says why in one line and leaves the open one as it is."""
    import time
    import app.project_files as pf
    monkeypatch.setattr(pf, "DURABLE", False)
    d, app = desk, desk.app
    folder = _large_project(tmp_path / "large.fabric", captures=2000, runs=200)
    bad = tmp_path / "bad.fabric"
    bad.mkdir()
    (bad / "project.json").write_text('{"format": "fabricdiffusion-project", "version": 1, "document": {"capt')
    frames(d, 2)
    app.history.mark_saved()          # nothing unsaved, so nothing is asked first (the question is tested above)
    before = app.doc
    started = time.perf_counter()
    d._open_project(folder)                              # what File > Open project and Recent projects do
    assert app.opening is not None and app.opening_status.startswith("Opening large.fabric...")
    assert not app.open_project(bad, wait=False)         # one open at a time
    assert app.messages[-1].level == "warning" and "Still opening large.fabric" in app.messages[-1].text
    loading_frames = []
    while app.opening is not None and time.perf_counter() - started < 60:
        t = time.perf_counter()
        d.frame(wait_s=d._idle_wait())                  # as DesktopApp.run draws them
        if app.opening is not None:
            loading_frames.append(time.perf_counter() - t)
            assert app.doc is before and app.project_folder != folder
    load_s = time.perf_counter() - started
    assert app.opening is None, "the project did not open within 60 s"
    print(f"opened 2000 captures / 200 runs in {load_s:.2f} s over {len(loading_frames)} frames "
          f"(longest {max(loading_frames, default=0) * 1000:.0f} ms)")
    assert len(loading_frames) >= 3, f"only {len(loading_frames)} frames in {load_s:.2f} s of opening"
    assert max(loading_frames) < load_s / 2
    assert len(app.doc.captures) == 2000 and len(app.store.runs()) == 200
    assert app.project_folder == folder and not app.history.dirty
    assert app.messages[-1].text == f"Opened {folder}"
    assert folder in d.recent.items()
    settle(d)
    assert app.photo is not None and app.photo.shape == (48, 64, 3)

    opened = app.doc
    d._open_project(bad)
    assert app.opening is not None
    while app.opening is not None and time.perf_counter() - started < 90:
        d.frame()
    m = app.messages[-1]
    assert m.level == "error" and m.text.startswith("Could not open the project: ") and "\n" not in m.text
    assert "damaged" in m.text, m.text
    assert app.doc is opened and app.project_folder == folder and len(app.doc.captures) == 2000
    assert bad not in d.recent.items()
    assert not app.open_project(bad)                     # the synchronous open says the same
    assert app.messages[-1].text == m.text and app.doc is opened

    from app.document import Document
    from app.results import ResultStore
    app.adopt(Document(), ResultStore(), None)           # leave the shared app light for whatever runs next
    frames(d, 2)


def test_a_long_session_keeps_memory_and_gl_objects_flat(desk, monkeypatch):
    """Captures in a row, each worn by the front panel: the runs nothing shows wait in the session's spill,
    the textures of what is no longer shown are released, and a spilled capture comes back when picked."""
    import sys
    sys.path.insert(0, str(ROOT / "tests" / "benchmarks"))
    from bench_app_memory import GLObjectCount, rss_mb
    from app.fabric_app import HOT_RUNS
    from app.gl_images import ImageTextures
    from app.results import RunResult
    d, app = desk, desk.app
    monkeypatch.setattr(ImageTextures, "KEEP_SECONDS", 0.0)     # released the frame it is not shown
    assert app.open_photo(SAMPLE)
    settle(d)
    gl = GLObjectCount(d.window.ctx)
    x, y, w, h = json.loads(SAMPLE.with_suffix(".json").read_text())["crop_box_xywh"]
    counts, first = {}, None
    for k in range(1, 25):
        dx = 10 * (k % 6) - 25
        c = app.add_capture("texture", [[x + dx, y], [x + dx + w, y], [x + dx + w, y + h], [x + dx, y + h]])
        settle(d)
        assert c.status == "done", c.message
        app.assign("front", c.id)
        app.store.wait_spilled()
        frames(d, 3)
        first = first or c
        counts[k] = (gl.live, rss_mb(), app.store.in_memory())
    assert counts[24][2] <= HOT_RUNS + len(app.shown_runs()) + 1
    assert counts[24][0] == counts[10][0], f"GL objects alive: {counts[10][0]} at capture 10, {counts[24][0]} at 24"
    # RSS itself is measured over 100 captures by tests/benchmarks/bench_app_memory.py (here the worker's
    # and the autosave's threads make it too noisy to hold to a few MB)
    spilled = app.store.runs()[first.run]
    assert not isinstance(spilled, RunResult), "the first capture's run is still in memory"
    app.selection.capture = first.id                           # picked again: read back from the spill
    frames(d, 3)
    result = app.store.get(first.run)
    assert isinstance(app.store.runs()[first.run], RunResult) and len(result.candidates) == 3
    print(f"capture 10 -> 24: GL objects {counts[10][0]} -> {counts[24][0]}, "
          f"RSS {counts[10][1]:.0f} -> {counts[24][1]:.0f} MB, runs in memory {counts[24][2]}")


def test_a_neutral_picked_in_the_photo_white_balances_its_captures(desk, tmp_path):
    """The Neutral tool: a click on something white in a photo shot under warm light re-makes that photo's
    captures as under white light; undo takes it back, and the project keeps it."""
    from common.image_io import linear_to_srgb, read_image, srgb_to_linear, write_image
    d, app = desk, desk.app
    tee = np.asarray(read_image(SAMPLE), np.float32)[..., :3]
    sunset = np.array([1.35, 0.95, 0.55], np.float32)
    write_image(tmp_path / "sunset.png", linear_to_srgb(np.clip(srgb_to_linear(tee) * sunset, 0, 1)))
    assert app.open_photo(tmp_path / "sunset.png")
    settle(d)
    x, y, w, h = json.loads(SAMPLE.with_suffix(".json").read_text())["crop_box_xywh"]
    c = app.add_capture("texture", [[x, y], [x + w, y], [x + w, y + h], [x, y + h]])
    settle(d)

    def tint():
        rgb = app.store.get(c.run).candidates[c.chosen].reshape(-1, 3).mean(axis=0)
        return float((rgb.max() - rgb.min()) / rgb.mean())

    def shown_warmth():
        """Red over blue of the photo as the Photo pane draws it (its underlay, not the viewport's)."""
        screen = d.frame(capture=True).astype(np.float32)
        vx, vy = d.ui.viewport_rect[:2]
        (ux, uy, uw, uh), = [u.rect for u in d.ui.underlays if abs(u.rect[0] - vx) > 1 or abs(u.rect[1] - vy) > 1]
        rgb = screen[int(uy):int(uy + uh), int(ux):int(ux + uw)].reshape(-1, 3).mean(axis=0)
        return float(rgb[0] / rgb[2])

    warm, run_before, shown_before = tint(), c.run, shown_warmth()
    d.ui.tool = "neutral"
    drag_in_photo(d, (x + w / 2, y + h / 2), (x + w / 2, y + h / 2))      # a click on the white fabric
    settle(d)
    shown_after = shown_warmth()                         # the pane shows the photo white balanced too
    assert shown_before > 1.3 and shown_after < 0.5 * (1 + shown_before), (shown_before, shown_after)
    neutral = app.photo_neutral(app.doc.photo_id)
    assert neutral is not None and neutral[0] > 1.5 * neutral[2]         # the warm light, found
    assert c.run != run_before and c.status == "done", c.message
    assert warm > 0.25 and tint() < 0.06, (warm, tint())
    app.undo()
    assert app.photo_neutral(app.doc.photo_id) is None and app.doc.capture(c.id).run == run_before
    app.redo()
    assert app.save_project(tmp_path / "neutral")
    assert app.open_project(tmp_path / "neutral")
    shown = next(p for p in app.doc.photos if Path(p.path).name.startswith("photo") and p.neutral)
    assert np.allclose(shown.neutral, neutral, atol=1e-5)
    d.ui.tool = "select"
