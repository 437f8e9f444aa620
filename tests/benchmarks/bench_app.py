"""The desktop app's frame rate at 1280x800 on this machine's GL (llvmpipe here), measured in one run:

- idle: the UI redrawn with the viewport unchanged (the 3D view is re-rendered only when something in it
  changes);
- while a job runs: the same, with extraction jobs (analytic, 3 samples) back to back on the worker thread
  (goal: >= 30 fps); apart from those, a result's frames (the one it arrives in, with its thumbnails, and
  those that draw it into the viewport, in bands; goal: <= 50 ms) and the full-quality frame's bands after it;
- orbiting: a mouse drag in the viewport, which re-renders it every frame (without MSAA while it moves);
- the unlit baseline: the same drag with the trivial unlit shader, for the ratio, in blocks that alternate
  with the PBR ones over the same stretch of time;
- dragging a capture box over the photo: frames per second while the live preview follows (goal: >= 20),
  and the time from a mouse move to the frame that shows its preview (goal: median <= 100 ms), against the
  idle frame time of the same run.

Run under a display: xvfb-run -a -s "-screen 0 1600x1000x24" .venv/bin/python tests/benchmarks/bench_app.py
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))


ORBIT_BLOCK_S = 0.5      # the orbit's PBR and unlit frames alternate in blocks this long


def summary(times: list) -> dict:
    if not times:
        return {"frames": 0}
    return {"fps_median": round(1.0 / statistics.median(times), 1), "fps_mean": round(len(times) / sum(times), 1),
            "p95_ms": round(sorted(times)[int(0.95 * (len(times) - 1))] * 1000, 1), "frames": len(times)}


def measure(frame, seconds: float, classify=None, raw: bool = False):
    """Frame times; with classify() (called after each frame: a label for it, or None), the labelled frames
    are reported apart from the others, per label. raw=True returns the list of frame times."""
    times, labelled = [], {}
    end = time.perf_counter() + seconds
    while time.perf_counter() < end:
        t = time.perf_counter()
        frame()
        dt = time.perf_counter() - t
        label = classify() if classify else None
        (labelled.setdefault(label, []) if label else times).append(dt)
    if raw:
        return times
    out = summary(times[2:] or times)
    for label, marked in labelled.items():
        out[f"{label}_frames"] = summary(marked)
    return out


def box_drag(d, seconds: float) -> dict:
    """A box drawn over the sample photo and its corner moved a few pixels a frame, as a hand does: the
    frame times, and for each preview that reaches the screen the time since the mouse move it flattens."""
    from imgui_bundle import imgui
    app, io = d.app, imgui.get_io()
    im = d.ui.image
    screen = lambda p: (im.origin[0] + im.pan[0] + p[0] * im.zoom, im.origin[1] + im.pan[1] + p[1] * im.zoom)
    d.ui.tool, d.ui.capture_kind = "box", "texture"
    h, w = app.photo.shape[:2]
    start = (0.36 * w, 0.48 * h)
    io.add_mouse_pos_event(*screen(start))
    d.frame()
    io.add_mouse_button_event(0, True)
    d.frame()
    pending: list[float] = []                  # move times of the previews submitted, oldest first
    real_preview = app.preview_region
    moved_at = [0.0]

    def preview_region(*args, **kwargs):
        before = app._preview_signature
        real_preview(*args, **kwargs)
        if app._preview_signature != before:
            pending.append(moved_at[0])
    app.preview_region = preview_region
    times, latencies, step = [], [], 0
    shown = app.preview.version if app.preview else 0
    end = time.perf_counter() + seconds
    while time.perf_counter() < end:
        step += 1
        side = 0.12 + 0.06 * abs((step % 60) - 30) / 30          # the corner goes out and back
        t = time.perf_counter()
        moved_at[0] = t
        io.add_mouse_pos_event(*screen((start[0] + side * w, start[1] + side * w)))
        d.frame()
        now = time.perf_counter()
        times.append(now - t)
        if app.preview is not None and app.preview.version != shown:
            shown = app.preview.version
            if pending:
                latencies.append(now - pending.pop(0))
            pending.clear()                                         # the newest one reached the screen
    app.preview_region = real_preview
    io.add_mouse_button_event(0, False)
    d.frame()
    app.worker.wait_idle(120)
    app.undo()                                                      # the box the drag made
    d.frame()
    out = summary(times[2:])
    out["previews_shown"] = len(latencies)
    if latencies:
        out["move_to_preview_ms_median"] = round(statistics.median(latencies) * 1000, 1)
        out["move_to_preview_ms_p95"] = round(sorted(latencies)[int(0.95 * (len(latencies) - 1))] * 1000, 1)
    return out


def sample_desktop(wait_s: float = 180.0):
    """The desktop app at 1280x800 on the bundled sample, its first capture done."""
    from app.desktop import DesktopApp
    d = DesktopApp(1280, 800, state_dir=Path(tempfile.mkdtemp()), sample=True)
    for _ in range(5):
        d.frame()
    d.app.worker.wait_idle(wait_s)
    return d


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seconds", type=float, default=6.0)
    args = ap.parse_args()
    d = sample_desktop()
    app = d.app
    for _ in range(5):
        d.frame()
    vw, vh = d.ui.viewport_rect[2:]
    results = {"window": [1280, 800], "viewport": [int(vw), int(vh)],
               "gl": d.window.ctx.info["GL_RENDERER"]}

    results["idle"] = measure(d.frame, args.seconds)

    capture = app.doc.captures[0]
    arrived = []
    real_poll, real_render = app.poll_jobs, app.render_viewport
    drew = set()                                 # what the viewport drew in bands this frame

    def poll_and_mark():
        outcomes = real_poll()
        arrived.append(bool(outcomes))
        return outcomes

    def render_and_mark(*args, **kwargs):
        drew.add(app.viewport_drawing)
        texture = real_render(*args, **kwargs)
        drew.add(app.viewport_drawing)
        return texture
    app.poll_jobs, app.render_viewport = poll_and_mark, render_and_mark

    def busy_frame():
        drew.clear()
        if not app.worker.busy:
            app.run_capture(capture.id)
        d.frame()

    def classify():
        # A result's frames: the one it arrives in and those that draw it into the viewport (in bands). The
        # full-quality frame that follows, also drawn in bands, is reported apart.
        if arrived[-1] or "result" in drew:
            return "result"
        return "settle" if "settle" in drew else None
    app.run_capture(capture.id)
    results["job_running"] = measure(busy_frame, args.seconds, classify=classify)
    app.render_viewport = real_render
    app.poll_jobs = real_poll
    app.worker.wait_idle(120)

    results["box_drag"] = box_drag(d, args.seconds)

    from imgui_bundle import imgui
    io = imgui.get_io()
    vx, vy, vw, vh = d.ui.viewport_rect
    pointer = [vx + vw * 0.3, vy + vh * 0.5]
    io.add_mouse_pos_event(*pointer)
    d.frame()
    io.add_mouse_button_event(0, True)          # a real drag in the viewport: frames drawn without MSAA

    def orbit_frame():
        pointer[0] += 3.0 if pointer[0] < vx + vw * 0.7 else -vw * 0.4
        io.add_mouse_pos_event(*pointer)
        d.frame()

    renderer = app.renderer
    real_render = renderer.render

    def unlit_render(fbo, camera, settings, viewport=None, unlit=False):
        return real_render(fbo, camera, settings, viewport, unlit=True)
    # The two shaders take turns in short blocks over the same stretch of time, so that the machine's drift
    # (a neighbour's load, the clock) reaches both alike; each block's first frames (the switch) are left out.
    times = {"orbit_pbr": [], "orbit_unlit": []}
    end = time.perf_counter() + 2 * args.seconds
    while time.perf_counter() < end:
        for mode, render in (("orbit_pbr", real_render), ("orbit_unlit", unlit_render)):
            renderer.render = render
            block = measure(orbit_frame, ORBIT_BLOCK_S, raw=True)
            times[mode] += block[2:]
    renderer.render = real_render
    io.add_mouse_button_event(0, False)
    d.frame()
    results.update({mode: summary(t) for mode, t in times.items()})
    results["ratio_pbr_over_unlit"] = round(results["orbit_pbr"]["fps_median"]
                                            / results["orbit_unlit"]["fps_median"], 3)
    d.close(clean=True)
    print(json.dumps(results, indent=1))


if __name__ == "__main__":
    main()
