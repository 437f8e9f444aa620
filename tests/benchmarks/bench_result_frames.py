"""A result's frames under two settings of the app, taken in turns in one run: extraction jobs run back to back
on the worker, and each job's result is drawn with the setting of its turn, so that both see the same load
and the same drift of this noisy machine. Reported per setting: the frames a result arrives in, the band
frames that draw it into the viewport (app.fabric_app.RESULT_BANDS), the other frames while a job runs, and
the jobs' wall times.

    --compare bands        RESULT_BANDS 3 against the shipped value
    --compare threads      the worker's jobs on every core (no limit) against threads_beside_the_ui()
    --compare mipmaps      the GPU's box mipmaps against the tile's own, filtered on the torus (shipped)

Run under a display: xvfb-run -a -s "-screen 0 1600x1000x24" .venv/bin/python \\
    tests/benchmarks/bench_result_frames.py --compare bands --seconds 100
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_app import sample_desktop  # noqa: E402


def _setting(owner, name: str, value):
    """A callable that sets owner.name to value (a module constant or an attribute)."""
    return lambda: setattr(owner, name, value)


def settings(compare: str, app):
    """(label, apply) for the two settings compared, the shipped one second."""
    import app.fabric_app as fabric_app
    from app.jobs import threads_beside_the_ui
    if compare == "bands":
        shipped = fabric_app.RESULT_BANDS
        return [("RESULT_BANDS 3", _setting(fabric_app, "RESULT_BANDS", 3)),
                (f"RESULT_BANDS {shipped}", _setting(fabric_app, "RESULT_BANDS", shipped))]
    if compare == "mipmaps":
        from renderer import periodic_mipmaps
        shipped = periodic_mipmaps.MAX_SIDE
        return [("GPU box mipmaps", _setting(periodic_mipmaps, "MAX_SIDE", 0)),
                ("torus mipmaps", _setting(periodic_mipmaps, "MAX_SIDE", shipped))]
    limit = threads_beside_the_ui()
    return [("worker threads: no limit", _setting(app.worker, "thread_limit", None)),
            (f"worker threads: {limit}", _setting(app.worker, "thread_limit", limit))]


def stats(ms: list) -> dict:
    if not ms:
        return {"frames": 0}
    ms = sorted(ms)
    return {"frames": len(ms), "median_ms": round(statistics.median(ms), 1),
            "p95_ms": round(ms[int(0.95 * (len(ms) - 1))], 1)}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--compare", choices=("bands", "threads", "mipmaps"), default="bands")
    ap.add_argument("--seconds", type=float, default=60.0)
    ap.add_argument("--wait", action="store_true", help="frames wait for input as the app's loop does "
                                                        "(else back to back, as in bench_app.py)")
    args = ap.parse_args()

    d = sample_desktop()
    app = d.app
    for _ in range(40):                    # quiet frames: the renderer's mipmap variants get prepared
        d.frame()
    capture = app.doc.captures[0]
    turns = settings(args.compare, app)
    arrived, drew = [False], set()
    real_poll, real_render, real_run = app.poll_jobs, app.render_viewport, app.worker._run

    def poll():
        outcomes = real_poll()
        arrived[0] = arrived[0] or bool(outcomes)
        return outcomes

    def render(*a, **k):
        drew.add(app.viewport_drawing)
        texture = real_render(*a, **k)
        drew.add(app.viewport_drawing)
        return texture

    turn = [1]
    job_seconds: dict = {}

    def run(job):                           # on the worker: the setting is the one its job was submitted in
        label = turns[turn[0]][0]
        outcome = real_run(job)
        job_seconds.setdefault(label, []).append(outcome.seconds)
        return outcome
    app.poll_jobs, app.render_viewport, app.worker._run = poll, render, run
    import glfw
    waited = [0.0]
    real_wait = glfw.wait_events_timeout

    def wait_events_timeout(seconds):       # the time spent waiting for input is not the frame's cost
        t = time.perf_counter()
        real_wait(seconds)
        waited[0] += time.perf_counter() - t
    glfw.wait_events_timeout = wait_events_timeout

    frames: dict = {}
    end = time.perf_counter() + args.seconds
    while time.perf_counter() < end:
        arrived[0], waited[0] = False, 0.0
        drew.clear()
        if not app.worker.busy:             # the result before is collected in this frame, drawn in this turn
            turn[0] = 1 - turn[0]
            turns[turn[0]][1]()
            app.run_capture(capture.id)
        wait = d._idle_wait() if args.wait else 0.0
        t = time.perf_counter()
        d.frame(wait_s=wait)
        dt = (time.perf_counter() - t - waited[0]) * 1000
        kind = "arrival" if arrived[0] else "band" if "result" in drew else "settle" if "settle" in drew else "other"
        frames.setdefault(turns[turn[0]][0], {}).setdefault(kind, []).append(dt)
    app.poll_jobs, app.render_viewport, app.worker._run = real_poll, real_render, real_run
    glfw.wait_events_timeout = real_wait
    app.worker.wait_idle(120)

    out = {"compare": args.compare, "seconds": args.seconds, "wait": args.wait}
    for label, _ in turns:
        f = frames.get(label, {})
        out[label] = {kind: stats(f.get(kind, [])) for kind in ("arrival", "band", "settle", "other")}
        out[label]["result"] = stats(f.get("arrival", []) + f.get("band", []))
        seconds = job_seconds.get(label, [])
        out[label]["job_s_median"] = round(statistics.median(seconds), 3) if seconds else None
    (a, _), (b, _) = turns
    if out[a]["result"]["frames"] and out[b]["result"]["frames"]:
        out["result_median_ratio"] = round(out[b]["result"]["median_ms"] / out[a]["result"]["median_ms"], 3)
        out["result_p95_ratio"] = round(out[b]["result"]["p95_ms"] / out[a]["result"]["p95_ms"], 3)
    print(json.dumps(out, indent=1))
    d.close(clean=True)


if __name__ == "__main__":
    main()
