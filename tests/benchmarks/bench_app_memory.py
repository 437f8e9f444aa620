"""The desktop app's memory over a long session: 100 captures in a row on the sample photo (each a new box,
extracted with the shipped models, PBR included, then put on the front panel as a designer trying fabrics
does), with the resident set size and the GL objects alive after each.

Goals: RSS <= 1.5 GB after capture 100 with every model loaded; growth from capture 10 to capture 100
<= 50 MB; the live GL objects (textures, buffers, framebuffers, vertex arrays, programs made after start-up
and not released) the same at capture 100 as at capture 10.

    xvfb-run -a -s "-screen 0 1600x1000x24" .venv/bin/python tests/benchmarks/bench_app_memory.py [--captures 100]
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

GL_FACTORIES = ("texture", "depth_texture", "texture_cube", "texture_array", "texture3d", "buffer", "framebuffer",
                "renderbuffer", "depth_renderbuffer", "vertex_array", "simple_vertex_array", "program", "sampler")


def rss_mb() -> float:
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024
    return float("nan")


class GLObjectCount:
    """Wraps the context's factories: every object made from now on is kept, and `live` counts those not
    released (moderngl swaps a released object's handle for an InvalidObject)."""

    def __init__(self, ctx):
        self.made: list = []
        for name in GL_FACTORIES:
            factory = getattr(ctx, name, None)
            if factory is not None:
                setattr(ctx, name, self._tracking(factory))

    def _tracking(self, factory):
        def make(*args, **kwargs):
            obj = factory(*args, **kwargs)
            self.made.append(obj)
            return obj
        return make

    @property
    def live(self) -> int:
        return sum(type(getattr(o, "mglo", None)).__name__ != "InvalidObject" for o in self.made)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--captures", type=int, default=100)
    args = ap.parse_args()
    from bench_app import sample_desktop
    d = sample_desktop()
    app = d.app
    gl = GLObjectCount(d.window.ctx)
    for _ in range(3):
        d.frame()
    meta = json.loads(Path(app.doc.photo).with_suffix(".json").read_text()) if app.doc.photo else {}
    x, y, w, h = meta.get("crop_box_xywh", (460, 620, 200, 200))
    rows = []
    for k in range(1, args.captures + 1):
        dx, dy = 12 * (k % 7) - 36, 10 * (k % 5) - 20          # a slightly different box each time
        c = app.add_capture("texture", [[x + dx, y + dy], [x + dx + w, y + dy], [x + dx + w, y + dy + h],
                                        [x + dx, y + dy + h]])
        app.worker.wait_idle(180)
        for _ in range(3):
            d.frame()
        if c.status == "done":
            app.assign("front", c.id)
        for _ in range(2):
            d.frame()
        rows.append({"capture": k, "status": c.status, "rss_mb": round(rss_mb(), 1), "gl_live": gl.live,
                     "runs_in_memory": app.store.in_memory(), "runs": len(app.store)})
        if k in (1, 10, 25, 50, 75, 100) or k == args.captures:
            print(json.dumps(rows[-1]), flush=True)
    at10 = rows[min(9, len(rows) - 1)]
    last = rows[-1]
    print(json.dumps({"captures": len(rows), "failed": sum(r["status"] != "done" for r in rows),
                      "rss_mb_last": last["rss_mb"], "growth_mb_10_to_last": round(last["rss_mb"] - at10["rss_mb"], 1),
                      "gl_live_10": at10["gl_live"], "gl_live_last": last["gl_live"],
                      "gl": d.window.ctx.info["GL_RENDERER"]}, indent=1))
    d.close(clean=True)


if __name__ == "__main__":
    main()
