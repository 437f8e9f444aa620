"""The document's JSON checked field by field before it becomes a Document: types, finite numbers within
range, known names, bounded sizes. A project file is input from anywhere; this turns every way it can be
wrong into one DocumentError that names the field (`captures[3].corners[1][0]: not a finite number`),
instead of a crash, a hang or a half-built document later.

Unknown keys are ignored and missing ones take their defaults (older and newer files open), so only values
that are present are checked.
"""

from __future__ import annotations

import math

from inference.extraction import BACKENDS, DELIGHTINGS, KINDS as CAPTURE_KINDS, PBR_ESTIMATORS

WHITE_BALANCE_RANGE = (0.1, 10.0)     # a camera's white-balance gain per channel
MAX_CAPTURES = 4096
MAX_PANELS = 512
MAX_PRINTS_PER_PANEL = 64
MAX_STROKES = 4096
MAX_PHOTOS = 256
MAX_STROKE_POINTS = 200_000          # over all strokes
MAX_TEXT = 1024                      # names, messages, file names
MAX_COORD = 1e6                      # photo pixels and centimetres
CAPTURE_STATUSES = ("new", "queued", "running", "done", "failed", "cancelled")
BACKGROUNDS = ("environment", "blurred", "color")          # the renderer's modes: sharp / blurred / solid
TONE_MAPPERS = ("neutral", "none", "aces")                 # renderer.render_settings.TONE_MAPPERS


class DocumentError(ValueError):
    """A document dict that is not a valid document; the message names the first bad field."""


def check_document(d) -> None:
    """Raise DocumentError at the first value that is not what the document allows."""
    _object(d, "document")
    _text(d, "photo")
    _text(d, "photo_id")
    _text(d, "garment")
    _number(d, "garment_width_cm", 0.0, 1000.0)
    _integer(d, "next_capture", 1, 10 ** 9)
    _integer(d, "next_run", 1, 10 ** 9)
    captures = _list(d, "captures", MAX_CAPTURES)
    for i, c in enumerate(captures or []):
        _check_capture(c, f"captures[{i}]")
    panels = d.get("panels")
    if panels is not None:
        _object(panels, "panels")
        if len(panels) > MAX_PANELS:
            raise DocumentError(f"panels: {len(panels)} panels (at most {MAX_PANELS})")
        for name, p in panels.items():
            if len(name) > MAX_TEXT:
                raise DocumentError("panels: a panel name is too long")
            _check_panel(p, f"panels[{name[:40]!r}]")
    view = d.get("view")
    if view is not None:
        _object(view, "view")
        _text(view, "environment", "view.")
        _number(view, "rotation_deg", -1e5, 1e5, "view.")
        _number(view, "env_exposure", -30.0, 30.0, "view.")
        _number(view, "exposure", -30.0, 30.0, "view.")
        _choice(view, "background", BACKGROUNDS, "view.")
        _choice(view, "tone_mapper", TONE_MAPPERS, "view.")
        _boolean(view, "turntable", "view.")
        if "white_balance" in view:
            wb = view["white_balance"]
            if not isinstance(wb, list) or len(wb) != 3:
                raise DocumentError("view.white_balance: three gains [r, g, b] expected")
            for k, g in enumerate(wb):
                _finite(g, f"view.white_balance[{k}]", WHITE_BALANCE_RANGE[0], WHITE_BALANCE_RANGE[1])
    strokes = d.get("strokes")
    if strokes is not None:
        _object(strokes, "strokes")
        _check_strokes(_list(strokes, "strokes", MAX_STROKES, "strokes.") or [], "strokes.strokes")
    photos = _list(d, "photos", MAX_PHOTOS)
    for i, p in enumerate(photos or []):
        where = f"photos[{i}]"
        _object(p, where)
        _text(p, "id", where + ".")
        _text(p, "path", where + ".")
        _check_strokes(_list(p, "strokes", MAX_STROKES, where + ".") or [], where + ".strokes")
        neutral = p.get("neutral")
        if neutral is not None and neutral != []:
            if not isinstance(neutral, list) or len(neutral) != 3:
                raise DocumentError(f"{where}.neutral: three linear RGB values [r, g, b] expected")
            for k, v in enumerate(neutral):
                _finite(v, f"{where}.neutral[{k}]", 1e-4, 1.0)


def _check_strokes(items, prefix: str) -> None:
    total = 0
    for i, s in enumerate(items):
        where = f"{prefix}[{i}]"
        _object(s, where)
        points = _list(s, "points", MAX_STROKE_POINTS, where + ".") or []
        total += len(points)
        if total > MAX_STROKE_POINTS:
            raise DocumentError(f"strokes: more than {MAX_STROKE_POINTS} points in all")
        for j, pt in enumerate(points):
            _point(pt, f"{where}.points[{j}]")
        _number(s, "radius", 0.0, MAX_COORD, where + ".")
        _boolean(s, "foreground", where + ".")


def _check_capture(c, where: str) -> None:
    _object(c, where)
    p = where + "."
    for key in ("id", "name", "message", "scale_method", "photo_id"):
        _text(c, key, p)
    _choice(c, "kind", CAPTURE_KINDS, p)
    _choice(c, "status", CAPTURE_STATUSES, p)
    _boolean(c, "quad", p)
    _integer(c, "run", 0, 10 ** 9, p)
    _integer(c, "chosen", 0, 64, p)
    _number(c, "normal_strength", 0.0, 100.0, p)
    _number(c, "roughness_offset", -1.0, 1.0, p)
    corners = c.get("corners")
    if corners is not None:
        if not isinstance(corners, list) or len(corners) not in (0, 4):
            raise DocumentError(f"{p}corners: four [x, y] corners expected")
        for j, pt in enumerate(corners):
            _point(pt, f"{p}corners[{j}]")
    scale = c.get("scale_cm")
    if scale is not None:
        if not isinstance(scale, list) or len(scale) != 3:
            raise DocumentError(f"{p}scale_cm: [width, height, sigma] in cm expected")
        for j, v in enumerate(scale):
            _finite(v, f"{p}scale_cm[{j}]", 0.0, 1e4)
    settings = c.get("settings")
    if settings is not None:
        s, q = settings, p + "settings."
        _object(s, q[:-1])
        _choice(s, "backend", BACKENDS, q)
        _integer(s, "seed", 0, 2 ** 63 - 1, q)
        _integer(s, "samples", 1, 16, q)
        _integer(s, "steps", 1, 1000, q)
        _number(s, "guidance", 0.0, 100.0, q)
        _text(s, "checkpoint", q)
        _choice(s, "pbr_estimator", PBR_ESTIMATORS, q)
        _choice(s, "delighting", DELIGHTINGS, q)


def _check_panel(panel, where: str) -> None:
    _object(panel, where)
    p = where + "."
    _text(panel, "material", p)
    tiling = panel.get("tiling")
    if tiling is not None:
        q = p + "tiling."
        _object(tiling, q[:-1])
        _number(tiling, "width_cm", 0.01, 1e4, q)
        _number(tiling, "height_cm", 0.01, 1e4, q)
        _boolean(tiling, "linked", q)
        _number(tiling, "angle_deg", -1e5, 1e5, q)
        _pair(tiling, "offset_cm", q)
    prints = _list(panel, "prints", MAX_PRINTS_PER_PANEL, p) or []
    for i, pr in enumerate(prints):
        q = f"{p}prints[{i}]."
        _object(pr, q[:-1])
        _text(pr, "capture_id", q)
        _pair(pr, "center_cm", q)
        _number(pr, "width_cm", 0.01, 1e4, q)
        _number(pr, "angle_deg", -1e5, 1e5, q)
        _number(pr, "opacity", 0.0, 1.0, q)


# ---- leaves ----------------------------------------------------------------------------------------------

def _object(v, where: str) -> None:
    if not isinstance(v, dict):
        raise DocumentError(f"{where}: an object expected, found {type(v).__name__}")


def _text(d: dict, key: str, prefix: str = "") -> None:
    v = d.get(key)
    if v is None:
        return
    if not isinstance(v, str):
        raise DocumentError(f"{prefix}{key}: text expected, found {type(v).__name__}")
    if len(v) > MAX_TEXT:
        raise DocumentError(f"{prefix}{key}: {len(v)} characters (at most {MAX_TEXT})")


def _list(d: dict, key: str, limit: int, prefix: str = ""):
    v = d.get(key)
    if v is None:
        return None
    if not isinstance(v, list):
        raise DocumentError(f"{prefix}{key}: a list expected, found {type(v).__name__}")
    if len(v) > limit:
        raise DocumentError(f"{prefix}{key}: {len(v)} entries (at most {limit})")
    return v


def _choice(d: dict, key: str, choices: tuple, prefix: str = "") -> None:
    v = d.get(key)
    if v is not None and v not in choices:
        raise DocumentError(f"{prefix}{key}: {v!r:.40} is not one of {', '.join(choices)}")


def _boolean(d: dict, key: str, prefix: str = "") -> None:
    v = d.get(key)
    if v is not None and not isinstance(v, bool):
        raise DocumentError(f"{prefix}{key}: true or false expected, found {type(v).__name__}")


def _integer(d: dict, key: str, lo: int, hi: int, prefix: str = "") -> None:
    v = d.get(key)
    if v is None:
        return
    if isinstance(v, bool) or not isinstance(v, int):
        raise DocumentError(f"{prefix}{key}: a whole number expected, found {type(v).__name__}")
    if not lo <= v <= hi:
        raise DocumentError(f"{prefix}{key}: {v} is out of range [{lo}, {hi}]")


def _finite(v, where: str, lo: float, hi: float) -> None:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise DocumentError(f"{where}: not a finite number ({v!r:.40})")
    if not lo <= v <= hi:
        raise DocumentError(f"{where}: {v:g} is out of range [{lo:g}, {hi:g}]")


def _number(d: dict, key: str, lo: float, hi: float, prefix: str = "") -> None:
    if key in d and d[key] is not None:
        _finite(d[key], prefix + key, lo, hi)


def _point(pt, where: str) -> None:
    if not isinstance(pt, list) or len(pt) != 2:
        raise DocumentError(f"{where}: an [x, y] point expected")
    for k, v in enumerate(pt):
        _finite(v, f"{where}[{k}]", -MAX_COORD, MAX_COORD)


def _pair(d: dict, key: str, prefix: str) -> None:
    if d.get(key) is not None:
        _point(d[key], prefix + key)
