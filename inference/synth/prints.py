"""Procedural print / logo generator for synthetic print training pairs.

The paper (Sec. 3.2 "Paired prints (e.g., logos) construction" and Supplementary "Logos and prints
dataset") trains the print model on 7k CC0 PNG prints with a transparent background: the print is
mapped onto a garment over a uniformly coloured fabric for the warped input, and the original RGBA print
(composited over black, see ``print_on_black``) is the flat target. That dataset is not available, so
this module draws prints procedurally: words and slogans in several fonts, simple emblems, shape
arrangements, badges (text + emblem) and monograms, in 1-4 flat ink colours.

Output contract (``generate_print``):

* ``rgba`` is ``size x size x 4`` float32, straight (non-premultiplied) alpha in [0, 1], colour sRGB.
* Alpha is exactly 0 away from the art (in particular on the canvas border: the art is scaled to fit
  inside a margin of 3-8 % of the canvas, at least 2 px) and exactly 1 inside solid ink areas. Only the
  anti-aliased edges (and the holes of the occasional "distressed" print) have fractional alpha.
* Colour where alpha is 0 is not black: it is bled outwards from the nearby ink (a coarse push-pull
  fill), so bilinear sampling of the straight-alpha texture does not produce dark fringes.
* Deterministic per seed: all randomness comes from ``np.random.default_rng(seed)``. The TrueType fonts
  are discovered at import time under /usr/share/fonts, so prints that use them are reproducible on
  machines with the same font files (and the same OpenCV major version, see below); with no fonts
  installed the OpenCV fonts are used alone.

Fonts. On OpenCV 4 the Hershey faces (SIMPLEX, PLAIN, DUPLEX, COMPLEX, TRIPLEX, COMPLEX_SMALL,
SCRIPT_SIMPLEX, SCRIPT_COMPLEX, optionally | FONT_ITALIC, stroke thickness 5-20 % of the cap height) are
sampled. OpenCV 5 (5.1 is installed here) no longer draws Hershey glyphs: every FONT_HERSHEY_* face is
rendered with its built-in sans TrueType font, FONT_ITALIC is ignored. ``HERSHEY_AVAILABLE`` records
which case holds; on OpenCV 5 the built-in variable sans is used through ``cv2.FontFace`` at weights
300-1000 instead. TrueType fonts go through PIL (optionally emboldened with a stroke). Any font may get
a synthetic slant (shear). Letter spacing ("tracking") is laid out glyph by glyph.

Rendering: every print is first designed as a list of ink layers (each a colour, or ``None`` for a
knock-out that erases what is below, plus vector drawing ops) in design units. The design's bounding
box is computed analytically, the layers are rasterised into coverage masks at twice the output
resolution (cv2 ``LINE_AA`` polygons/circles/lines, anti-aliased text), each mask is box-downsampled
exactly 2x with ``cv2.INTER_AREA``, and the layers are composited front to back at the output
resolution (one transmittance pass plus one matrix product). About 8-10 ms per 512 px print on the
2-core development machine.
"""

from __future__ import annotations

import colorsys
import functools
import glob
import os
from dataclasses import dataclass, field

import cv2
import numpy as np
from PIL import Image, ImageDraw, ImageFont

from ..jsonable import jsonable

__all__ = [
    "PrintArt",
    "generate_print",
    "print_on_black",
    "ensure_visible_on",
    "luma",
    "KINDS",
    "HERSHEY_FONTS",
    "HERSHEY_AVAILABLE",
    "TTF_FONTS",
    "DARK_PRINT_LUMA",
    "DARK_BACKGROUND_LUMA",
    "OPAQUE_ALPHA",
]

KINDS = ("text", "emblem", "shapes", "badge", "monogram")
_KIND_P = (0.34, 0.2, 0.1, 0.24, 0.12)

# ----------------------------------------------------------------------------------------------------
# Visibility rule (paper, Supplementary "Logos and prints dataset": "In cases where a print was
# uniformly black, we converted it to white if the background texture was also dark").
# Luminance here is Rec. 709 luma of the sRGB-encoded values (0.2126 R' + 0.7152 G' + 0.0722 B'),
# i.e. on the same perceptual scale the colours are stored in.
DARK_PRINT_LUMA = 0.15        # alpha-weighted mean luma of the opaque print pixels below this = "black"
DARK_BACKGROUND_LUMA = 0.25   # mean luma of the fabric colour below this = "dark background"
OPAQUE_ALPHA = 0.5            # pixels with alpha >= this count as the print's opaque pixels
_LUMA_W = np.array([0.2126, 0.7152, 0.0722], np.float32)

# ----------------------------------------------------------------------------------------------------
# Fonts
HERSHEY_FONTS = {
    name: getattr(cv2, name)
    for name in (
        "FONT_HERSHEY_SIMPLEX",
        "FONT_HERSHEY_PLAIN",
        "FONT_HERSHEY_DUPLEX",
        "FONT_HERSHEY_COMPLEX",
        "FONT_HERSHEY_TRIPLEX",
        "FONT_HERSHEY_COMPLEX_SMALL",
        "FONT_HERSHEY_SCRIPT_SIMPLEX",
        "FONT_HERSHEY_SCRIPT_COMPLEX",
    )
}
_HERSHEY_NAMES = tuple(HERSHEY_FONTS)
_HERSHEY_SCRIPT = ("FONT_HERSHEY_SCRIPT_SIMPLEX", "FONT_HERSHEY_SCRIPT_COMPLEX")


def _probe_hershey() -> bool:
    """True when cv2.putText really draws the Hershey stroke fonts (OpenCV 4.x).

    OpenCV 5 renders every legacy FONT_HERSHEY_* face with its built-in sans TrueType font (the face
    only changes the weight; no script shapes, FONT_ITALIC ignored), so the faces are only sampled on
    OpenCV < 5. The check is by major version: a pixel comparison cannot tell weight changes from
    different glyph designs.
    """
    try:
        return int(cv2.__version__.split(".")[0]) < 5
    except ValueError:
        return True


HERSHEY_AVAILABLE: bool = _probe_hershey()


@functools.lru_cache(maxsize=None)
def _cv2_face():
    """OpenCV >= 5 built-in variable-weight sans font (weights 100-1000), or None on OpenCV 4."""
    if not hasattr(cv2, "FontFace"):
        return None
    try:
        return cv2.FontFace("sans")
    except Exception:
        return None


@functools.lru_cache(maxsize=None)
def _cv2_cap_ratio() -> float:
    img = np.zeros((200, 200), np.uint8)
    cv2.putText(img, "H", (20, 150), 255, _cv2_face(), 100, 400)
    _, _, _, h = cv2.boundingRect(img)
    return max(h, 10) / 100.0

_FONT_DIRS = ("/usr/share/fonts", "/usr/local/share/fonts")
_MAX_TTF = 64
_SKIP_FONT_WORDS = ("math", "symbol", "emoji", "dingbat", "wingding", "icon", "awesome", "braille")


def _discover_ttf() -> tuple[str, ...]:
    """TrueType/OpenType files that render Latin capitals; sorted for determinism; may be empty."""
    paths: set[str] = set()
    for root in _FONT_DIRS:
        if not os.path.isdir(root):
            continue
        for ext in ("ttf", "otf", "TTF", "OTF"):
            paths.update(glob.glob(os.path.join(root, "**", f"*.{ext}"), recursive=True))
    good = []
    for p in sorted(paths):
        if any(w in os.path.basename(p).lower() for w in _SKIP_FONT_WORDS):
            continue
        try:
            f = ImageFont.truetype(p, 24)
            l1, t1, r1, b1 = f.getbbox("H")
            l2, t2, r2, b2 = f.getbbox("W")
            # fonts without Latin glyphs draw the same .notdef box for every letter
            if r1 - l1 <= 0 or b1 - t1 <= 0 or (r1 - l1) == (r2 - l2):
                continue
        except Exception:
            continue
        good.append(p)
        if len(good) >= _MAX_TTF:
            break
    return tuple(good)


TTF_FONTS: tuple[str, ...] = _discover_ttf()


@functools.lru_cache(maxsize=1024)
def _ttf(path: str, px: int) -> ImageFont.FreeTypeFont:
    return ImageFont.truetype(path, px)


@functools.lru_cache(maxsize=None)
def _ttf_cap_ratio(path: str) -> float:
    l, t, r, b = _ttf(path, 100).getbbox("H", anchor="ls")
    return max(b - t, 1) / 100.0


@functools.lru_cache(maxsize=None)
def _hershey_cap1(face: int) -> float:
    """Height of a capital H at fontScale 1 (measured by drawing it at scale 4, thickness 1)."""
    img = np.zeros((200, 200), np.uint8)
    cv2.putText(img, "H", (20, 150), face, 4.0, 255, 1, cv2.LINE_8)
    _, _, _, h = cv2.boundingRect(img)
    return max(h, 4) / 4.0


def _hershey_face(font: dict) -> int:
    face = HERSHEY_FONTS[font["name"]]
    return face | cv2.FONT_ITALIC if font.get("italic") else face


def _render_line(text: str, font: dict, cap: float) -> tuple[np.ndarray, int]:
    """Tight uint8 coverage patch of one line of text whose capitals are ``cap`` px tall.

    Returns (patch, baseline row within the patch). An all-blank text gives a 1x1 empty patch.
    Font dicts (see ``_sample_font``): backend 'hershey' (name, italic, thickness as a fraction of the
    cap height), 'cv2' (OpenCV 5 built-in sans, wght 100-1000) or 'ttf' (path, stroke as a fraction of
    the cap height); all may carry a synthetic 'slant' (horizontal shear per unit height).
    """
    cap = max(float(cap), 3.0)
    if font["backend"] == "hershey":
        face = _hershey_face(font)
        scale = cap / _hershey_cap1(face)
        thick = max(1, int(round(font["thickness"] * cap)))
        (w, h), base = cv2.getTextSize(text, face, scale, thick)
        pad = thick + int(0.4 * cap) + 2
        img = np.zeros((h + base + 2 * pad, w + 2 * pad + int(0.3 * cap)), np.uint8)
        org_y = pad + h
        cv2.putText(img, text, (pad, org_y), face, scale, 255, thick, cv2.LINE_AA)
    elif font["backend"] == "cv2":
        ff = _cv2_face()
        px = max(4, int(round(cap / _cv2_cap_ratio())))
        x, y, w, h = cv2.getTextSize((0, 0), text, (0, 0), ff, px, int(font["wght"]))
        pad = 2 + px // 8
        img = np.zeros((max(h, 1) + 2 * pad, max(w, 1) + 2 * pad), np.uint8)
        org_y = pad - y
        cv2.putText(img, text, (pad - x, org_y), 255, ff, px, int(font["wght"]))
    else:
        px = max(4, int(round(cap / _ttf_cap_ratio(font["path"]))))
        f = _ttf(font["path"], px)
        sw = int(round(font["stroke"] * cap))
        l, t, r, b = f.getbbox(text, anchor="ls", stroke_width=sw)
        pil = Image.new("L", (max(r - l, 1) + 4, max(b - t, 1) + 4), 0)
        ImageDraw.Draw(pil).text((2 - l, 2 - t), text, fill=255, font=f, anchor="ls",
                                 stroke_width=sw, stroke_fill=255)
        img = np.asarray(pil)
        org_y = 2 - t
    slant = float(font.get("slant", 0.0))
    if slant:
        # x' = x + slant * (baseline - y): lean right above the baseline, left below it
        hgt, wid = img.shape
        extra = int(np.ceil(abs(slant) * hgt)) + 2
        m = np.array([[1.0, -slant, slant * org_y + (extra if slant < 0 else 0) + extra],
                      [0.0, 1.0, 0.0]])
        img = cv2.warpAffine(img, m, (wid + 3 * extra, hgt), flags=cv2.INTER_LINEAR, borderValue=0)
    x, y, w, h = cv2.boundingRect(img)
    if w == 0 or h == 0:
        return np.zeros((1, 1), np.uint8), 0
    return np.ascontiguousarray(img[y:y + h, x:x + w]), org_y - y


def _render_glyphs(text: str, font: dict, cap: float) -> list[tuple[str, np.ndarray | None, int, float]]:
    """Per-character patches: (char, patch or None for a space, baseline, advance width)."""
    out = []
    cache: dict[str, tuple[np.ndarray, int]] = {}
    for ch in text:
        if ch.isspace():
            out.append((ch, None, 0, 0.38 * cap))
            continue
        if ch not in cache:
            cache[ch] = _render_line(ch, font, cap)
        p, bl = cache[ch]
        out.append((ch, p, bl, float(p.shape[1])))
    return out


def _render_text(text: str, font: dict, cap: float, track: float = 0.0) -> tuple[np.ndarray, int]:
    """A line of text; with ``track`` > 0 (letter spacing in cap heights) glyphs are laid out one by one."""
    if track <= 0:
        return _render_line(text, font, cap)
    glyphs = _render_glyphs(text, font, cap)
    gap = track * cap
    asc = max([bl for _, p, bl, _ in glyphs if p is not None], default=0)
    desc = max([p.shape[0] - bl for _, p, bl, _ in glyphs if p is not None], default=0)
    width = int(np.ceil(sum(a for *_, a in glyphs) + gap * (len(glyphs) - 1))) + 2
    img = np.zeros((max(asc + desc, 1), max(width, 1)), np.uint8)
    x = 0.0
    for _, p, bl, adv in glyphs:
        if p is not None:
            xi, yi = int(round(x)), asc - bl
            sub = img[yi:yi + p.shape[0], xi:xi + p.shape[1]]
            np.maximum(sub, p[:sub.shape[0], :sub.shape[1]], out=sub)
        x += adv + gap
    x0, y0, w, h = cv2.boundingRect(img)
    if w == 0:
        return np.zeros((1, 1), np.uint8), 0
    return np.ascontiguousarray(img[y0:y0 + h, x0:x0 + w]), asc - y0


# ----------------------------------------------------------------------------------------------------
# Words
_BRAND_WORDS = (
    "ATLAS NOVA APEX SUMMIT NORTHWIND VELO KINETIC ORBIT LUNAR SOLAR RIDGE COASTAL HARBOR PACIFIC "
    "ATLANTIC ALPINE WILD FREE BOLD URBAN METRO RETRO VINTAGE CLASSIC ORIGINAL AUTHENTIC ATHLETIC SPORT "
    "CLUB TEAM ACADEMY COLLEGE SUPPLY WORKS GOODS LABS STUDIO COLLECTIVE SOCIETY UNION LEAGUE CREW SQUAD "
    "RACING MOTORS GARAGE SURF SKATE CYCLE TRAIL OUTDOOR EXPEDITION ADVENTURE MOUNTAIN FOREST RIVER "
    "OCEAN DESERT SUNSET SUNRISE MIDNIGHT THUNDER STORM BLAZE EMBER FROST GLACIER TIGER WOLF EAGLE "
    "FALCON BEAR LION FOX HAWK COBRA PHOENIX DRAGON KNIGHT ROYAL EMPIRE DYNASTY LEGACY LEGEND HERO "
    "REBEL MAVERICK ROGUE NOMAD DRIFTER WANDERER DREAM HOPE LOVE PEACE HAPPY CHILL VIBES GOOD CITY "
    "STREET BLOCK HOME GAME LIFE PRIME ELITE PULSE RUSH VOLT FLUX ZENITH ECHO VERTEX ONYX COBALT "
    "CRIMSON INDIGO SAGE MAPLE CEDAR PINE OAK WILLOW AURORA STELLAR COSMIC GALAXY PIXEL NEON CHROME "
    "ROCKET JET TURBO NITRO DELTA OMEGA ALPHA SIGMA TITAN ZEUS ODIN ARCADE DISCO FUNK SOUL JAZZ "
    "BLUES ROCK PUNK WAVE TIDE DUNE CANYON MESA PRAIRIE HIGHLAND ISLAND BAY"
).split()
_SLOGANS = (
    "STAY WILD", "GOOD VIBES", "JUST RUN", "BORN TO RIDE", "NO LIMITS", "KEEP GOING", "DREAM BIG",
    "HAVE A NICE DAY", "LESS IS MORE", "ONE LOVE", "TEAM SPIRIT", "NEVER STOP", "HELLO WORLD",
    "STAY COOL", "SUMMER VIBES", "WEEKEND MODE", "CHASE THE SUN", "FREE SPIRIT", "WORK HARD",
    "GAME ON", "ALL DAY", "GO FURTHER", "RIDE OR DIE", "STAY GOLD", "BE KIND", "KEEP IT REAL",
    "SEA YOU SOON", "GET LOST", "HOME TEAM", "LOVE WINS", "MAKE WAVES", "TAKE IT EASY",
)
_TAGLINES = (
    "SUPPLY CO.", "ATHLETIC DEPT.", "LIMITED EDITION", "PREMIUM QUALITY", "WORLDWIDE", "HANDMADE",
    "ORIGINAL GOODS", "CALIFORNIA", "NEW YORK", "TOKYO", "PARIS", "LONDON", "BROOKLYN", "SAN DIEGO",
    "SEATTLE", "BERLIN", "MILANO", "CHICAGO", "MIAMI", "OSAKA", "SYDNEY", "TORONTO", "AUTHENTIC",
    "OFFICIAL", "DIVISION", "TRAINING", "SINCE DAY ONE", "EST. 19XX", "NO. XX", "CLASS OF 20XX",
    "VOL. X", "DEPT. OF FUN", "BRAND", "APPAREL", "& CO.", "RESEARCH CLUB", "TEAM XX",
)
_ONSETS = ("b c d f g h j k l m n p r s t v w z br cr dr fr gr pr tr st sk sl sp bl cl fl gl pl "
           "ch sh th qu").split()
_VOWELS = "a e i o u a e o ai ea ou y".split()
_CODAS = ["", "", "", "n", "r", "x", "k", "l", "s", "th", "nd", "rk", "m", "t", "sh"]


def _pick(rng, seq):
    return seq[int(rng.integers(len(seq)))]


def _invented_name(rng) -> str:
    n = int(rng.integers(2, 4))
    s = "".join(_pick(rng, _ONSETS) + _pick(rng, _VOWELS) + (_pick(rng, _CODAS) if i == n - 1 else "")
                for i in range(n))
    return s[:10]


def _letters(rng, lo=2, hi=6) -> str:
    n = int(rng.integers(lo, hi + 1))
    s = "".join(chr(65 + int(rng.integers(26))) for _ in range(n))
    if rng.random() < 0.25:
        s += " " + str(int(rng.integers(0, 100))).zfill(2)
    return s


def _fill_tagline(rng, t: str) -> str:
    t = t.replace("19XX", str(int(rng.integers(1950, 2000)))).replace("20XX", str(int(rng.integers(2000, 2030))))
    return t.replace("XX", str(int(rng.integers(1, 100))).zfill(2)).replace("VOL. X", f"VOL. {int(rng.integers(1, 10))}")


def _main_text(rng) -> str:
    r = rng.random()
    if r < 0.42:
        w = _pick(rng, _BRAND_WORDS)
        if rng.random() < 0.25:
            w += " " + _pick(rng, _BRAND_WORDS)
        return w
    if r < 0.62:
        return _pick(rng, _SLOGANS)
    if r < 0.84:
        return _invented_name(rng).upper()
    return _letters(rng)


def _second_text(rng) -> str:
    r = rng.random()
    if r < 0.6:
        return _fill_tagline(rng, _pick(rng, _TAGLINES))
    if r < 0.8:
        return _pick(rng, _BRAND_WORDS)
    if r < 0.9:
        return f"EST. {int(rng.integers(1950, 2025))}"
    return _letters(rng, 2, 8)


def _is_script(font: dict) -> bool:
    return font["backend"] == "hershey" and font["name"] in _HERSHEY_SCRIPT


def _case(rng, text: str, font: dict) -> str:
    r = rng.random()
    if _is_script(font) or r < 0.2:
        return text.title()
    if r < 0.3:
        return text.lower()
    return text.upper()


_CV2_WEIGHTS = (300, 400, 500, 600, 700, 800, 900, 1000)


def _sample_font(rng, allow_script: bool = True) -> dict:
    """A JSON-able font description; 45 % TrueType when any were found, else OpenCV fonts.

    OpenCV fonts are the Hershey faces (random face, FONT_ITALIC 20 %, stroke thickness 5-20 % of the
    cap height) when this OpenCV draws them, otherwise OpenCV 5's built-in variable sans at a random
    weight. Fonts without a true italic get a synthetic slant 18 % of the time.
    """
    if TTF_FONTS and rng.random() < 0.45:
        p = _pick(rng, TTF_FONTS)
        stroke = 0.0 if rng.random() < 0.7 else float(rng.uniform(0.015, 0.05))
        oblique = any(w in os.path.basename(p).lower() for w in ("italic", "oblique"))
        slant = float(rng.uniform(0.12, 0.25)) if (not oblique and rng.random() < 0.18) else 0.0
        return {"backend": "ttf", "name": os.path.basename(p), "path": p, "stroke": stroke, "slant": slant}
    if HERSHEY_AVAILABLE or _cv2_face() is None:
        names = _HERSHEY_NAMES if allow_script else tuple(n for n in _HERSHEY_NAMES if n not in _HERSHEY_SCRIPT)
        name = _pick(rng, names)
        italic = bool(rng.random() < 0.2)
        if name in _HERSHEY_SCRIPT:
            t = float(rng.uniform(0.05, 0.11))
        elif name == "FONT_HERSHEY_PLAIN":
            t = float(rng.uniform(0.08, 0.16))
        else:
            t = float(rng.uniform(0.07, 0.2))
        return {"backend": "hershey", "name": name, "italic": italic, "thickness": t, "slant": 0.0}
    wght = int(_pick(rng, _CV2_WEIGHTS))
    slant = float(rng.uniform(0.12, 0.25)) if rng.random() < 0.18 else 0.0
    return {"backend": "cv2", "name": "sans", "wght": wght, "slant": slant}


# ----------------------------------------------------------------------------------------------------
# Colours (sRGB in [0, 1])
_INKS = {
    "white": (1.0, 1.0, 1.0), "black": (0.03, 0.03, 0.035), "red": (0.8, 0.1, 0.12),
    "crimson": (0.62, 0.05, 0.15), "navy": (0.08, 0.12, 0.32), "royal": (0.1, 0.3, 0.75),
    "sky": (0.45, 0.7, 0.92), "teal": (0.0, 0.5, 0.5), "forest": (0.1, 0.38, 0.18),
    "lime": (0.55, 0.8, 0.2), "gold": (0.85, 0.65, 0.15), "yellow": (0.98, 0.85, 0.15),
    "orange": (0.95, 0.45, 0.1), "pink": (0.95, 0.55, 0.7), "purple": (0.45, 0.2, 0.6),
    "maroon": (0.45, 0.08, 0.12), "cream": (0.95, 0.9, 0.78), "grey": (0.55, 0.55, 0.55),
    "brown": (0.45, 0.3, 0.18), "silver": (0.76, 0.76, 0.79),
}
_INK_NAMES = tuple(_INKS)


def _sample_palette(rng) -> tuple[str, list[tuple[float, float, float]]]:
    r = rng.random()
    if r < 0.14:
        return "mono_white", [_INKS["white"]]
    if r < 0.28:
        return "mono_black", [_INKS["black"]]
    if r < 0.38:
        if rng.random() < 0.5:
            return "mono_ink", [_INKS[_pick(rng, _INK_NAMES[2:])]]
        h, s, v = rng.random(), rng.uniform(0.4, 1.0), rng.uniform(0.35, 1.0)
        return "mono_random", [colorsys.hsv_to_rgb(h, s, v)]
    n = int(rng.integers(2, 5))
    if rng.random() < 0.55:
        idx = rng.choice(len(_INK_NAMES), size=n, replace=False)
        return "inks", [_INKS[_INK_NAMES[int(i)]] for i in idx]
    scheme = _pick(rng, ("analogous", "complementary", "triadic", "split"))
    offsets = {"analogous": (0, 0.08, -0.08, 0.16), "complementary": (0, 0.5, 0.04, 0.54),
               "triadic": (0, 1 / 3, 2 / 3, 0.05), "split": (0, 0.42, 0.58, 0.0)}[scheme]
    h0 = rng.random()
    cols = []
    for i in range(n):
        s = rng.uniform(0.35, 1.0)
        v = rng.uniform(0.3, 1.0) if i % 2 == 0 else rng.uniform(0.6, 1.0)
        cols.append(colorsys.hsv_to_rgb((h0 + offsets[i]) % 1.0, s, v))
    if rng.random() < 0.35:  # many multi-colour prints pair colours with white or black
        cols[int(rng.integers(n))] = _INKS["white"] if rng.random() < 0.6 else _INKS["black"]
    return f"harmony_{scheme}", [tuple(float(c) for c in col) for col in cols]


# ----------------------------------------------------------------------------------------------------
# Design ops (design units; nominal canvas ~1000). An op is a tuple whose first item is its type:
#   ("poly", [Nx2 float arrays])                       filled polygon(s)
#   ("circle", cx, cy, r)                              filled disc
#   ("ring", cx, cy, r, t)                             circle outline of thickness t (centred on r)
#   ("stroke", [Nx2 arrays], t, closed)                polylines of thickness t
#   ("text", text, font, cap, track, cx, cy, w, h)     a line of text centred on (cx, cy)
#   ("arc", font, cap, [(char, x, y, angle_deg, extent)])  glyphs rotated about their centres
#   ("group", ops, dx, dy, grow)                       ops shifted by (dx, dy) and dilated by grow
#   ("clip", ops_a, ops_b)                             intersection of the two coverages
#   ("cut", ops_a, ops_b)                              ops_a minus ops_b


def _bbox_union(boxes):
    boxes = [b for b in boxes if b is not None]
    if not boxes:
        return None
    a = np.array(boxes, np.float64)
    return (a[:, 0].min(), a[:, 1].min(), a[:, 2].max(), a[:, 3].max())


def _op_bbox(op):
    k = op[0]
    if k == "poly":
        pts = np.concatenate(op[1])
        return (*pts.min(0), *pts.max(0))
    if k == "circle":
        _, cx, cy, r = op
        return (cx - r, cy - r, cx + r, cy + r)
    if k == "ring":
        _, cx, cy, r, t = op
        e = r + t / 2
        return (cx - e, cy - e, cx + e, cy + e)
    if k == "stroke":
        pts = np.concatenate(op[1])
        t = op[2] / 2
        return (pts[:, 0].min() - t, pts[:, 1].min() - t, pts[:, 0].max() + t, pts[:, 1].max() + t)
    if k == "text":
        cx, cy, w, h = op[5:9]
        return (cx - w / 2, cy - h / 2, cx + w / 2, cy + h / 2)
    if k == "arc":
        return _bbox_union([(x + e[0], y + e[1], x + e[2], y + e[3]) for _, x, y, _, e in op[3]])
    if k == "group":
        b = _ops_bbox(op[1])
        if b is None:
            return None
        dx, dy, g = op[2], op[3], op[4]
        return (b[0] + dx - g, b[1] + dy - g, b[2] + dx + g, b[3] + dy + g)
    if k == "clip":
        a, b = _ops_bbox(op[1]), _ops_bbox(op[2])
        if a is None or b is None:
            return None
        return (max(a[0], b[0]), max(a[1], b[1]), min(a[2], b[2]), min(a[3], b[3]))
    if k == "cut":
        return _ops_bbox(op[1])
    raise ValueError(k)


def _ops_bbox(ops):
    return _bbox_union([_op_bbox(o) for o in ops])


def _paste_max(mask: np.ndarray, patch: np.ndarray, x0: int, y0: int) -> None:
    H, W = mask.shape
    ph, pw = patch.shape
    xa, ya, xb, yb = max(x0, 0), max(y0, 0), min(x0 + pw, W), min(y0 + ph, H)
    if xa >= xb or ya >= yb:
        return
    sub = mask[ya:yb, xa:xb]
    np.maximum(sub, patch[ya - y0:yb - y0, xa - x0:xb - x0], out=sub)


def _fx(p, s, tx, ty):
    """Design points -> int32 hi-res points with 4 fractional bits (cv2 ``shift=4``)."""
    q = np.empty_like(p, dtype=np.float64)
    q[:, 0] = p[:, 0] * s + tx
    q[:, 1] = p[:, 1] * s + ty
    return np.round(q * 16).astype(np.int32)


def _grow_ops(ops, g: float):
    """The ops dilated by a disc of radius g, for vector ops; None if some op is not a vector shape."""
    out = []
    for op in ops:
        k = op[0]
        if k == "poly":
            out += [op, ("stroke", op[1], 2 * g, True)]
        elif k == "circle":
            out.append(("circle", op[1], op[2], op[3] + g))
        elif k == "ring":
            out.append(("ring", op[1], op[2], op[3], op[4] + 2 * g))
        elif k == "stroke":
            out.append(("stroke", op[1], op[2] + 2 * g, op[3]))
        elif k == "group" and op[4] <= 0:
            sub = _grow_ops(op[1], g)
            if sub is None:
                return None
            out.append(("group", sub, op[2], op[3], 0.0))
        else:
            return None
    return out


def _draw_ops(mask: np.ndarray, ops, s: float, tx: float, ty: float) -> None:
    for op in ops:
        _draw_op(mask, op, s, tx, ty)


def _draw_op(mask, op, s, tx, ty):
    k = op[0]
    aa = cv2.LINE_AA
    if k == "poly":
        cv2.fillPoly(mask, [_fx(p, s, tx, ty) for p in op[1]], 255, aa, 4)
    elif k == "circle":
        _, cx, cy, r = op
        c = (int(round((cx * s + tx) * 16)), int(round((cy * s + ty) * 16)))
        cv2.circle(mask, c, max(1, int(round(r * s * 16))), 255, -1, aa, 4)
    elif k == "ring":
        _, cx, cy, r, t = op
        c = (int(round((cx * s + tx) * 16)), int(round((cy * s + ty) * 16)))
        cv2.circle(mask, c, max(1, int(round(r * s * 16))), 255, max(1, int(round(t * s))), aa, 4)
    elif k == "stroke":
        _, polys, t, closed = op
        cv2.polylines(mask, [_fx(p, s, tx, ty) for p in polys], bool(closed), 255,
                      max(1, int(round(t * s))), aa, 4)
    elif k == "text":
        _, text, font, cap, track, cx, cy = op[:7]
        patch, _ = _render_text(text, font, cap * s, track)
        ph, pw = patch.shape
        _paste_max(mask, patch, int(round(cx * s + tx - pw / 2)), int(round(cy * s + ty - ph / 2)))
    elif k == "arc":
        _, font, cap, glyphs = op
        cap_px = cap * s
        cache = {}
        for ch, x, y, ang, _ in glyphs:
            if ch not in cache:
                cache[ch] = _render_line(ch, font, cap_px)
            patch, bl = cache[ch]
            ph, pw = patch.shape
            ref = (pw / 2.0, bl - cap_px / 2.0)
            d = int(np.ceil(2 * np.hypot(max(ref[0], pw - ref[0]), max(abs(ref[1]), abs(ph - ref[1]))))) + 2
            m = cv2.getRotationMatrix2D(ref, float(ang), 1.0)
            m[0, 2] += d / 2 - ref[0]
            m[1, 2] += d / 2 - ref[1]
            rot = cv2.warpAffine(patch, m, (d, d), flags=cv2.INTER_LINEAR, borderValue=0)
            _paste_max(mask, rot, int(round(x * s + tx - d / 2)), int(round(y * s + ty - d / 2)))
    elif k == "group":
        _, sub_ops, dx, dy, grow = op
        if grow <= 0:
            _draw_ops(mask, sub_ops, s, tx + dx * s, ty + dy * s)
            return
        grown_ops = _grow_ops(sub_ops, grow)
        if grown_ops is not None:      # exact Minkowski growth of vector shapes: cheap
            _draw_ops(mask, grown_ops, s, tx + dx * s, ty + dy * s)
            return
        tmp = np.zeros_like(mask)
        _draw_ops(tmp, sub_ops, s, tx + dx * s, ty + dy * s)
        g = grow * s
        x, y, w, h = cv2.boundingRect(tmp)
        if w == 0:
            return
        H, W = mask.shape
        e = int(np.ceil(g)) + 2
        xa, ya, xb, yb = max(x - e, 0), max(y - e, 0), min(x + w + e, W), min(y + h + e, H)
        src = tmp[ya:yb, xa:xb]
        if g <= 6:
            r = max(1, int(round(g)))
            grown = cv2.dilate(src, cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * r + 1, 2 * r + 1)))
        else:  # large radius: distance transform (cost independent of the radius), anti-aliased edge
            _, outside = cv2.threshold(src, 127, 255, cv2.THRESH_BINARY_INV)
            dist = cv2.distanceTransform(outside, cv2.DIST_L2, cv2.DIST_MASK_5)
            grown = np.clip((np.float32(g + 0.5) - dist) * np.float32(255.0), 0.0, 255.0).astype(np.uint8)
            grown = cv2.max(grown, src)
        sub = mask[ya:yb, xa:xb]
        np.maximum(sub, grown, out=sub)
    elif k in ("clip", "cut"):
        a = np.zeros_like(mask)
        b = np.zeros_like(mask)
        _draw_ops(a, op[1], s, tx, ty)
        _draw_ops(b, op[2], s, tx, ty)
        r = cv2.min(a, b) if k == "clip" else cv2.subtract(a, b)
        np.maximum(mask, r, out=mask)
    else:
        raise ValueError(k)


# ----------------------------------------------------------------------------------------------------
# Shapes
SHAPES = ("circle", "ring", "star", "heart", "shield", "diamond", "triangle", "striped_circle",
          "chevrons", "crossed_lines", "hexagon", "bolt", "crescent", "square")
_FILLABLE = ("circle", "star", "heart", "shield", "diamond", "triangle", "hexagon", "square")
_CONTAINERS = ("circle", "shield", "hexagon", "diamond", "square", "star")
_ICONS = ("star", "heart", "bolt", "chevrons", "crossed_lines", "circle", "triangle", "diamond",
          "crescent", "ring", "striped_circle")


def _sample_shape_opts(rng, kind: str) -> dict:
    if kind == "ring":
        return {"t": float(rng.uniform(0.12, 0.3))}
    if kind == "star":
        return {"n": int(_pick(rng, (5, 5, 5, 6, 8))), "inner": float(rng.uniform(0.38, 0.55))}
    if kind == "shield":
        return {"top": _pick(rng, ("flat", "arc", "notch")), "waist": float(rng.uniform(0.0, 0.35))}
    if kind == "diamond":
        return {"w": float(rng.uniform(0.55, 1.0))}
    if kind == "triangle":
        return {"down": bool(rng.random() < 0.25)}
    if kind == "striped_circle":
        return {"n": int(rng.integers(3, 8)), "angle": float(_pick(rng, (0.0, 0.0, 90.0, 45.0, -45.0))),
                "duty": float(rng.uniform(0.4, 0.65)), "ring": bool(rng.random() < 0.5)}
    if kind == "chevrons":
        return {"n": int(rng.integers(1, 4)), "t": float(rng.uniform(0.14, 0.26)),
                "down": bool(rng.random() < 0.3)}
    if kind == "crossed_lines":
        return {"style": _pick(rng, ("x", "plus", "hash")), "t": float(rng.uniform(0.12, 0.24))}
    if kind == "hexagon":
        return {"rot": float(_pick(rng, (0.0, 30.0)))}
    if kind == "crescent":
        return {"off": float(rng.uniform(0.3, 0.5)), "angle": float(rng.uniform(-60, 60))}
    if kind == "square":
        return {"rot": float(_pick(rng, (0.0, 0.0, 45.0)))}
    return {}


def _regular(n, r_out, rot_deg=-90.0, r_in=None):
    k = 2 * n if r_in is not None else n
    ang = np.deg2rad(rot_deg) + np.arange(k) * (2 * np.pi / k)
    rad = np.full(k, r_out)
    if r_in is not None:
        rad[1::2] = r_in
    return np.stack([np.cos(ang) * rad, np.sin(ang) * rad], 1)


def _unit_outline(kind: str, o: dict) -> np.ndarray | None:
    """Closed unit outline (in [-1, 1]^2, y down) of the polygonal shapes; None for the others."""
    if kind == "star":
        return _regular(o["n"], 1.0, -90.0, o["inner"])
    if kind == "hexagon":
        return _regular(6, 1.0, o["rot"])
    if kind == "triangle":
        p = _regular(3, 1.0, 90.0 if o["down"] else -90.0)
        p[:, 1] += -0.25 if o["down"] else 0.25  # centre the bounding box
        return p * 1.08
    if kind == "diamond":
        w = o["w"]
        return np.array([(0, -1), (w, 0), (0, 1), (-w, 0)], np.float64)
    if kind == "square":
        if o["rot"]:
            return _regular(4, 1.0, 0.0)
        return np.array([(-0.82, -0.82), (0.82, -0.82), (0.82, 0.82), (-0.82, 0.82)], np.float64)
    if kind == "heart":
        t = np.linspace(0, 2 * np.pi, 96, endpoint=False)
        x = 16 * np.sin(t) ** 3
        y = -(13 * np.cos(t) - 5 * np.cos(2 * t) - 2 * np.cos(3 * t) - np.cos(4 * t))
        y = y - (y.max() + y.min()) / 2
        return np.stack([x, y], 1) / (max(x.max(), y.max()) * 1.02)
    if kind == "shield":
        w, top = 0.82, -0.92
        right = [(w, top), (w + 0.02, -0.1 + 0.3 * o["waist"])]
        tb = np.linspace(0, 1, 14)[1:]
        p0, p1, p2 = np.array([w + 0.02, -0.1 + 0.3 * o["waist"]]), np.array([w, 0.62]), np.array([0.0, 1.0])
        curve = [tuple((1 - u) ** 2 * p0 + 2 * u * (1 - u) * p1 + u ** 2 * p2) for u in tb]
        half = right + curve
        left = [(-x, y) for x, y in reversed(half[:-1])]
        pts = half + left
        if o["top"] == "arc":
            xs = np.linspace(-w, w, 13)[1:-1]
            pts += [(x, top - 0.12 * (1 - (x / w) ** 2)) for x in xs]
        elif o["top"] == "notch":
            pts += [(-0.3, top), (0.0, top + 0.12), (0.3, top)]
        # pts runs right-top -> down -> bottom tip -> up the left side -> across the top back to the start
        return np.array(pts, np.float64)
    if kind == "bolt":
        return np.array([(0.05, -1.0), (0.6, -1.0), (0.18, -0.2), (0.55, -0.2), (-0.3, 1.0),
                         (-0.05, 0.08), (-0.45, 0.08)], np.float64)
    return None


def _shape_ops(kind: str, cx: float, cy: float, r: float, o: dict, stroke: float = 0.0) -> list:
    """Ops drawing the shape (filled, or only its outline when ``stroke`` > 0) in a box of radius r."""
    c = np.array([cx, cy], np.float64)
    if kind in ("circle",):
        return [("ring", cx, cy, r - stroke / 2, stroke)] if stroke > 0 else [("circle", cx, cy, r)]
    if kind == "ring":
        t = o["t"] * r
        return [("ring", cx, cy, r - t / 2, t)]
    outline = _unit_outline(kind, o)
    if outline is not None:
        pts = c + outline * r
        if stroke > 0:
            # stroke centred inside the outline: shrink the path by half the stroke width
            pts = c + outline * max(r - stroke / 2, r * 0.3)
            return [("stroke", [pts], stroke, True)]
        return [("poly", [pts])]
    if kind == "striped_circle":
        ang = np.deg2rad(o["angle"])
        d = np.array([np.cos(ang), np.sin(ang)])
        nrm = np.array([-d[1], d[0]])
        period = 2 * r / o["n"]
        t = o["duty"] * period
        lines = []
        for i in range(o["n"] + 1):
            off = -r + (i + 0.5) * period
            p = c + nrm * off
            lines.append(np.stack([p - d * 1.2 * r, p + d * 1.2 * r]))
        rr = r * 0.82 if o["ring"] else r
        ops = [("clip", [("circle", cx, cy, rr)], [("stroke", lines, t, False)])]
        if o["ring"]:
            ops.append(("ring", cx, cy, r - 0.06 * r, 0.12 * r))
        return ops
    if kind == "chevrons":
        n, t = o["n"], o["t"] * r
        h = 2 * r / (n + 1.6)
        wing = 0.9 * r - t / 2
        polys = []
        for i in range(n):
            y0 = -r + t / 2 + 0.55 * h + i * h * 1.15 if n > 1 else -0.35 * r
            pl = np.array([(-wing, y0 + 0.65 * wing), (0.0, y0), (wing, y0 + 0.65 * wing)])
            if o["down"]:
                pl[:, 1] = -pl[:, 1]
            polys.append(c + pl)
        return [("stroke", polys, t, False)]
    if kind == "crossed_lines":
        t = o["t"] * r
        e = r - t / 2
        if o["style"] == "x":
            k = e / np.sqrt(2) * 1.25
            segs = [np.array([(-k, -k), (k, k)]), np.array([(-k, k), (k, -k)])]
        elif o["style"] == "plus":
            segs = [np.array([(-e, 0), (e, 0)]), np.array([(0, -e), (0, e)])]
        else:
            q = 0.38 * r
            segs = [np.array([(-e, -q), (e, -q)]), np.array([(-e, q), (e, q)]),
                    np.array([(-q, -e), (-q, e)]), np.array([(q, -e), (q, e)])]
        return [("stroke", [c + sg for sg in segs], t, False)]
    if kind == "crescent":
        a = np.deg2rad(o["angle"])
        off = o["off"] * r
        return [("cut", [("circle", cx, cy, r)],
                 [("circle", cx + np.cos(a) * off, cy - np.sin(a) * off, r * 0.86)])]
    raise ValueError(kind)


# ----------------------------------------------------------------------------------------------------
# Design


@dataclass
class _Design:
    rng: np.random.Generator
    palette: list
    knock_ok: bool
    layers: list = field(default_factory=list)   # (colour or None, ops)
    params: dict = field(default_factory=dict)
    fonts: list = field(default_factory=list)
    texts: list = field(default_factory=list)

    def col(self, i: int):
        return self.palette[i % len(self.palette)]

    def contrast(self, i: int, under: int = 0):
        """Colour ``i`` for ink printed over ink ``under``: never the same palette entry as ``under``;
        None (a knock-out showing the fabric) for monochrome prints and now and then otherwise."""
        n = len(self.palette)
        if n == 1 or (self.knock_ok and self.rng.random() < 0.15):
            return None
        j = i % n
        if j == under % n:
            j = (j + 1) % n
        return self.palette[j]

    def add(self, colour, ops):
        self.layers.append((colour, list(ops)))

    def font(self, allow_script=True):
        f = _sample_font(self.rng, allow_script)
        self.fonts.append({k: v for k, v in f.items() if k != "path"})
        return f

    def text_op(self, text, font, cap, cx, cy, track=0.0, max_w=None, max_h=None):
        """A centred text op; ``cap`` is reduced so that the text fits max_w x max_h."""
        patch, _ = _render_text(text, font, cap, track)
        h, w = patch.shape
        f = 1.0
        if max_w is not None and w > max_w:
            f = min(f, max_w / w)
        if max_h is not None and h > max_h:
            f = min(f, max_h / h)
        if f < 0.999:
            cap *= f
            patch, _ = _render_text(text, font, cap, track)
            h, w = patch.shape
        self.texts.append(text)
        return ("text", text, font, float(cap), float(track), float(cx), float(cy), float(w), float(h))


def _move_text(op, cx, cy):
    return op[:5] + (float(cx), float(cy)) + op[7:]


def _arc_op(d: _Design, text, font, cap, cx, cy, radius, top=True, max_span_deg=150.0, track=0.12):
    glyphs = _render_glyphs(text, font, cap)
    gap = track * cap
    total = sum(a for *_, a in glyphs) + gap * (len(glyphs) - 1)
    span = total / radius
    if span > np.deg2rad(max_span_deg):
        cap *= np.deg2rad(max_span_deg) / span
        glyphs = _render_glyphs(text, font, cap)
        gap = track * cap
        total = sum(a for *_, a in glyphs) + gap * (len(glyphs) - 1)
    out = []
    pos = -total / 2
    for ch, p, bl, adv in glyphs:
        mid = pos + adv / 2
        pos += adv + gap
        if p is None:
            continue
        th = mid / radius
        if top:
            x, y, ang = cx + radius * np.sin(th), cy - radius * np.cos(th), -np.rad2deg(th)
        else:
            x, y, ang = cx + radius * np.sin(th), cy + radius * np.cos(th), np.rad2deg(th)
        # extent of the rotated glyph box around its reference point (cv2 angle: counter-clockwise)
        ph, pw = p.shape
        ry = bl - cap / 2
        corners = np.array([(-pw / 2, -ry), (pw / 2, -ry), (pw / 2, ph - ry), (-pw / 2, ph - ry)])
        a = np.deg2rad(ang)
        rot = np.array([[np.cos(a), np.sin(a)], [-np.sin(a), np.cos(a)]])
        rc = corners @ rot.T
        ext = (*(rc.min(0) - 1.0), *(rc.max(0) + 1.0))
        out.append((ch, float(x), float(y), float(ang), tuple(float(v) for v in ext)))
    d.texts.append(text)
    return ("arc", font, float(cap), out)


def _stack_texts(ops, gap, cx=500.0, cy=500.0, align="center", left=None):
    """Re-centre text ops stacked vertically with ``gap`` between them."""
    total = sum(o[8] for o in ops) + gap * (len(ops) - 1)
    y = cy - total / 2
    out = []
    for o in ops:
        x = cx if align == "center" else left + o[7] / 2
        out.append(_move_text(o, x, y + o[8] / 2))
        y += o[8] + gap
    return out


def _design_text(d: _Design):
    rng = d.rng
    f1 = d.font()
    t1 = _case(rng, _main_text(rng), f1)
    two = rng.random() < 0.5
    cap1 = 150.0
    variant = "lines"
    if not two and len(t1) >= 4 and rng.random() < 0.15:
        variant = "arched"
    if variant == "arched":
        radius = float(rng.uniform(500, 1100))
        op = _arc_op(d, t1, f1, cap1, 500, 500 + radius, radius, top=True, max_span_deg=75)
        d.add(d.col(0), [op])
        d.params.update(variant="arched", arc_radius=radius)
        return
    op1 = d.text_op(t1, f1, cap1, 500, 500, max_w=900)
    ops = [op1]
    if two:
        f2 = f1 if rng.random() < 0.5 else d.font(allow_script=False)
        t2 = _case(rng, _second_text(rng), f2)
        small = rng.random() < 0.65
        cap2 = op1[3] * (rng.uniform(0.3, 0.6) if small else rng.uniform(0.75, 1.0))
        track = float(rng.uniform(0.1, 0.5)) if (small and rng.random() < 0.5) else 0.0
        ops.append(d.text_op(t2, f2, cap2, 500, 500, track=track, max_w=900))
        if rng.random() < 0.3:
            ops.reverse()  # small line above the big one
    gap = float(rng.uniform(0.15, 0.45)) * op1[3]
    align = "center" if rng.random() < 0.8 else "left"
    ops = _stack_texts(ops, gap, align=align, left=500 - max(o[7] for o in ops) / 2)
    colours = [d.col(0), d.col(1) if rng.random() < 0.6 else d.col(0)]
    bb = _ops_bbox(ops)
    effects = []
    multi = len(d.palette) > 1
    r = rng.random()
    if multi and r < 0.22:
        grow = float(rng.uniform(0.05, 0.12)) * op1[3]
        d.add(d.col(2 if len(d.palette) > 2 else 1), [("group", ops, 0.0, 0.0, grow)])
        effects.append("outline")
        colours = [d.col(0), d.col(0)]
    elif multi and r < 0.36:
        off = float(rng.uniform(0.04, 0.09)) * op1[3]
        d.add(d.col(1), [("group", ops, off, off, 0.0)])
        effects.append("shadow")
        colours = [d.col(0), d.col(0)]
    elif r < 0.5 and two:
        # the lower line knocked out of (or printed in) a solid bar
        lo = ops[-1]
        pad = 0.35 * lo[8]
        bar = np.array([(bb[0], lo[6] - lo[8] / 2 - pad), (bb[2], lo[6] - lo[8] / 2 - pad),
                        (bb[2], lo[6] + lo[8] / 2 + pad), (bb[0], lo[6] + lo[8] / 2 + pad)])
        for o, c in zip(ops[:-1], colours):
            d.add(c, [o])
        d.add(d.col(0), [("poly", [bar])])
        d.add(d.contrast(1), [lo])
        d.params.update(variant="bar", effects=["bar"])
        return
    for o, c in zip(ops, colours):
        d.add(c, [o])
    r = rng.random()
    if r < 0.15:
        t = 0.07 * op1[3]
        y = bb[3] + 0.25 * op1[3]
        d.add(d.col(1), [("poly", [np.array([(bb[0], y), (bb[2], y), (bb[2], y + t), (bb[0], y + t)])])])
        effects.append("underline")
    elif r < 0.27:
        p = 0.3 * op1[3]
        t = float(rng.uniform(0.04, 0.09)) * op1[3]
        rect = np.array([(bb[0] - p, bb[1] - p), (bb[2] + p, bb[1] - p), (bb[2] + p, bb[3] + p), (bb[0] - p, bb[3] + p)])
        d.add(d.col(0), [("stroke", [rect], t, True)])
        effects.append("frame")
    d.params.update(variant=variant, effects=effects, align=align)


def _emblem_layers(d: _Design, cx, cy, R, variant=None):
    """Adds an emblem's layers; returns the variant used."""
    rng = d.rng
    if variant is None:
        variant = _pick(rng, ("single", "nested", "nested", "pair", "outline"))
    multi = len(d.palette) > 1
    if variant == "single":
        kind = _pick(rng, SHAPES)
        o = _sample_shape_opts(rng, kind)
        ops = _shape_ops(kind, cx, cy, R, o)
        if multi and kind in _FILLABLE and rng.random() < 0.4:
            d.add(d.col(1), [("group", ops, 0.0, 0.0, float(rng.uniform(0.04, 0.09)) * R)])
        d.add(d.col(0), ops)
        if kind in _FILLABLE and kind != "star" and rng.random() < 0.35:
            d.add(d.contrast(1), _shape_ops(kind, cx, cy, R * 0.86, o, stroke=0.05 * R))
        d.params.setdefault("shapes", []).append(kind)
    elif variant == "outline":
        kind = _pick(rng, _FILLABLE)
        o = _sample_shape_opts(rng, kind)
        d.add(d.col(0), _shape_ops(kind, cx, cy, R, o, stroke=float(rng.uniform(0.06, 0.14)) * R))
        icon = _pick(rng, _ICONS)
        io = _sample_shape_opts(rng, icon)
        d.add(d.col(1), _shape_ops(icon, cx, cy + (0.12 * R if kind in ("triangle", "shield") and not o.get("down") else 0.0),
                                   R * 0.45, io))
        d.params.setdefault("shapes", []).extend([kind + "_outline", icon])
    elif variant == "nested":
        kind = _pick(rng, _CONTAINERS)
        o = _sample_shape_opts(rng, kind)
        if kind == "star":
            o["inner"] = max(o["inner"], 0.5)
        d.add(d.col(0), _shape_ops(kind, cx, cy, R, o))
        if kind != "star" and rng.random() < 0.5:
            d.add(d.contrast(2), _shape_ops(kind, cx, cy, R * 0.86, o, stroke=0.045 * R))
        icon = _pick(rng, _ICONS)
        io = _sample_shape_opts(rng, icon)
        ir = R * (0.32 if kind == "star" else rng.uniform(0.42, 0.58))
        icy = cy + (0.08 * R if kind == "shield" else 0.0)
        d.add(d.contrast(1), _shape_ops(icon, cx, icy, ir, io))
        d.params.setdefault("shapes", []).extend([kind, icon])
    else:  # pair: two overlapping shapes
        k1, k2 = _pick(rng, _FILLABLE), _pick(rng, _FILLABLE + ("ring",))
        o1, o2 = _sample_shape_opts(rng, k1), _sample_shape_opts(rng, k2)
        ang = rng.uniform(0, 2 * np.pi)
        off = 0.35 * R
        d.add(d.col(0), _shape_ops(k1, cx - np.cos(ang) * off, cy - np.sin(ang) * off, 0.65 * R, o1))
        ops2 = _shape_ops(k2, cx + np.cos(ang) * off, cy + np.sin(ang) * off, 0.6 * R, o2)
        if len(d.palette) == 1 or rng.random() < 0.3:
            # a knocked-out gap around the front shape separates the two
            d.add(None, [("group", ops2, 0.0, 0.0, 0.06 * R)])
        d.add(d.col(1), ops2)
        d.params.setdefault("shapes", []).extend([k1, k2])
    return variant


def _design_emblem(d: _Design):
    d.params["variant"] = _emblem_layers(d, 500.0, 500.0, 400.0)


def _design_shapes(d: _Design):
    rng = d.rng
    variant = _pick(rng, ("row", "grid", "concentric", "scatter", "bars"))
    shapes = []
    if variant == "row":
        n = int(rng.integers(3, 6))
        kinds = [_pick(rng, _FILLABLE + ("ring", "bolt"))]
        if rng.random() < 0.4:
            kinds.append(_pick(rng, _FILLABLE))
        opts = [_sample_shape_opts(rng, k) for k in kinds]
        r = 90.0
        for i in range(n):
            k, o = kinds[i % len(kinds)], opts[i % len(kinds)]
            d.add(d.col(i), _shape_ops(k, 500 + (i - (n - 1) / 2) * 2.4 * r, 500, r, o))
            shapes.append(k)
    elif variant == "grid":
        rows, cols = int(rng.integers(2, 4)), int(rng.integers(2, 5))
        k = _pick(rng, ("circle", "star", "heart", "diamond", "square", "triangle"))
        o = _sample_shape_opts(rng, k)
        r = 70.0
        for i in range(rows):
            for j in range(cols):
                d.add(d.col(i + j), _shape_ops(k, 500 + (j - (cols - 1) / 2) * 2.5 * r,
                                               500 + (i - (rows - 1) / 2) * 2.5 * r, r, o))
        shapes.append(k)
    elif variant == "concentric":
        n = int(rng.integers(3, 7))
        R = 420.0
        ks = [R * (1 - i / n) for i in range(n)]
        for i, rr in enumerate(ks):
            colour = d.col(i) if len(d.palette) > 1 else (d.col(0) if i % 2 == 0 else None)
            d.add(colour, [("circle", 500.0, 500.0, rr)])
        shapes.append("concentric")
    elif variant == "scatter":
        n = int(rng.integers(5, 13))
        placed = []
        for _ in range(60):
            if len(placed) >= n:
                break
            r = float(rng.uniform(40, 140))
            x, y = rng.uniform(r, 1000 - r, size=2)
            if all(np.hypot(x - px, y - py) > (r + pr) * 1.05 for px, py, pr in placed):
                placed.append((x, y, r))
        for i, (x, y, r) in enumerate(placed):
            k = _pick(rng, _FILLABLE + ("ring", "bolt", "crescent"))
            d.add(d.col(i), _shape_ops(k, float(x), float(y), r, _sample_shape_opts(rng, k)))
            shapes.append(k)
    else:  # bars (retro speed stripes)
        n = int(rng.integers(3, 7))
        th = float(rng.uniform(40, 90))
        gap = th * rng.uniform(0.3, 0.8)
        lens = rng.uniform(400, 900, size=n)
        align_left = rng.random() < 0.5
        for i in range(n):
            y0 = 500 + (i - n / 2) * (th + gap)
            x0 = 50.0 if align_left else 500 - lens[i] / 2
            x1 = x0 + lens[i]
            rr = th / 2
            pts = np.array([(x0 + rr, y0), (x1 - rr, y0), (x1 - rr, y0 + th), (x0 + rr, y0 + th)])
            d.add(d.col(i), [("poly", [pts]), ("circle", x0 + rr, y0 + rr, rr), ("circle", x1 - rr, y0 + rr, rr)])
        shapes.append("bars")
    d.params.update(variant=variant, shapes=shapes)


def _design_badge(d: _Design):
    rng = d.rng
    variant = _pick(rng, ("emblem_text", "emblem_text", "seal", "seal", "banner", "lockup"))
    if variant == "emblem_text":
        R = 260.0
        _emblem_layers(d, 500.0, 280.0, R)
        f = d.font()
        top = 280.0 + R + 60.0
        ops = [d.text_op(_case(rng, _main_text(rng), f), f, 130.0, 500, 0, max_w=900)]
        if rng.random() < 0.5:
            f2 = f if rng.random() < 0.5 else d.font(allow_script=False)
            ops.append(d.text_op(_case(rng, _second_text(rng), f2), f2, ops[0][3] * rng.uniform(0.35, 0.6), 500, 0,
                                 track=float(rng.uniform(0, 0.4)), max_w=900))
        total = sum(o[8] for o in ops) + 40.0 * (len(ops) - 1)
        ops = _stack_texts(ops, 40.0, cy=top + total / 2)
        d.add(d.col(0) if rng.random() < 0.6 else d.col(1), ops)
    elif variant == "seal":
        R = 450.0
        filled = rng.random() < 0.6
        f = d.font(allow_script=False)
        text_col = d.contrast(1) if filled else d.col(0)
        if filled:
            d.add(d.col(0), [("circle", 500.0, 500.0, R)])
        else:
            d.add(d.col(0), [("ring", 500.0, 500.0, R - 0.03 * R, 0.06 * R)])
        cap = 0.15 * R
        rtext = R * 0.79
        t1 = _main_text(rng).upper()
        ops = [_arc_op(d, t1, f, cap, 500.0, 500.0, rtext, top=True, max_span_deg=150)]
        if rng.random() < 0.6:
            t2 = _second_text(rng).upper()
            ops.append(_arc_op(d, t2, f, cap * 0.85, 500.0, 500.0, rtext, top=False, max_span_deg=110))
        else:
            for sx in (-1, 1):
                ops += _shape_ops("star", 500 + sx * rtext, 500.0 + 0.05 * R, 0.07 * R, {"n": 5, "inner": 0.45})
        ops.append(("ring", 500.0, 500.0, R * 0.6, 0.025 * R))
        d.add(text_col, ops)
        if rng.random() < 0.5:
            letters = _letters(rng, 1, 3).split(" ")[0]
            fm = d.font(allow_script=False)
            d.add(d.contrast(2) if filled else d.col(1), [d.text_op(letters, fm, 0.5 * R, 500, 500, max_w=0.85 * R, max_h=0.7 * R)])
        else:
            icon = _pick(rng, _ICONS)
            d.add(d.contrast(2) if filled else d.col(1), _shape_ops(icon, 500.0, 500.0, 0.4 * R, _sample_shape_opts(rng, icon)))
            d.params["shapes"] = [icon]
        d.params["filled"] = filled
    elif variant == "banner":
        R = 380.0
        kind = _pick(rng, ("circle", "shield", "hexagon", "diamond"))
        o = _sample_shape_opts(rng, kind)
        d.add(d.col(0), _shape_ops(kind, 500.0, 500.0, R, o))
        if rng.random() < 0.5:
            icon = _pick(rng, ("star", "heart", "bolt", "crossed_lines", "chevrons"))
            d.add(d.contrast(2), _shape_ops(icon, 500.0, 500.0 - 0.52 * R, 0.28 * R, _sample_shape_opts(rng, icon)))
        bh = 0.34 * R
        bw = 1.25 * R
        notch = 0.3 * bh
        y0, y1 = 500 + 0.12 * R - bh / 2, 500 + 0.12 * R + bh / 2
        ribbon = np.array([(500 - bw, y0), (500 + bw, y0), (500 + bw - notch, (y0 + y1) / 2), (500 + bw, y1),
                           (500 - bw, y1), (500 - bw + notch, (y0 + y1) / 2)])
        bcol = d.col(1) if len(d.palette) > 1 else d.col(0)
        d.add(bcol, [("poly", [ribbon])])
        f = d.font(allow_script=False)
        t = _main_text(rng).upper()
        d.add(d.col(0) if len(d.palette) > 1 and rng.random() < 0.5 else None,
              [d.text_op(t, f, 0.6 * bh, 500, (y0 + y1) / 2, max_w=2 * bw - 3 * notch, max_h=0.7 * bh)])
        d.params["shapes"] = [kind]
    else:  # lockup: emblem left, text right
        R = 170.0
        _emblem_layers(d, 200.0, 500.0, R, variant=_pick(rng, ("single", "nested", "outline")))
        f = d.font()
        ops = [d.text_op(_case(rng, _main_text(rng), f), f, 150.0, 0, 0, max_w=1400, max_h=2 * R * 0.8)]
        if rng.random() < 0.5:
            ops.append(d.text_op(_case(rng, _second_text(rng), f), f, ops[0][3] * 0.45, 0, 0, max_w=1400))
        ops = _stack_texts(ops, 30.0, cy=500.0, align="left", left=200 + R + 70)
        d.add(d.col(0) if rng.random() < 0.5 else d.col(1), ops)
    d.params["variant"] = variant


def _design_monogram(d: _Design):
    rng = d.rng
    n = int(_pick(rng, (1, 2, 2, 3)))
    letters = "".join(chr(65 + int(rng.integers(26))) for _ in range(n))
    f = d.font()
    if _is_script(f) and rng.random() < 0.5:
        letters = letters[0] + letters[1:].lower()
    enclosure = _pick(rng, ("none", "none", "filled", "stroke"))
    R = 420.0
    if enclosure == "filled":
        kind = _pick(rng, ("circle", "shield", "hexagon", "square", "diamond"))
        o = _sample_shape_opts(rng, kind)
        d.add(d.col(0), _shape_ops(kind, 500.0, 500.0, R, o))
        fit = 1.0 if kind in ("circle", "square", "hexagon") else 0.8
        d.add(d.contrast(1), [d.text_op(letters, f, 0.8 * R, 500, 500 + (0.06 * R if kind == "shield" else 0),
                                        max_w=1.25 * R * fit, max_h=1.0 * R * fit)])
    elif enclosure == "stroke":
        kind = _pick(rng, ("circle", "hexagon", "diamond", "square", "shield"))
        o = _sample_shape_opts(rng, kind)
        d.add(d.col(0), _shape_ops(kind, 500.0, 500.0, R, o, stroke=float(rng.uniform(0.04, 0.1)) * R))
        fit = 1.0 if kind in ("circle", "square", "hexagon") else 0.75
        d.add(d.col(1) if rng.random() < 0.5 else d.col(0),
              [d.text_op(letters, f, 0.8 * R, 500, 500, max_w=1.2 * R * fit, max_h=0.95 * R * fit)])
    else:
        kind = None
        op = d.text_op(letters, f, 600.0, 500, 500, max_w=850, max_h=700)
        ops = [op]
        if rng.random() < 0.4:
            f2 = d.font(allow_script=False)
            small = d.text_op(_second_text(rng).upper(), f2, op[3] * 0.16, 500, 0, track=0.3, max_w=max(op[7], 300))
            ops = _stack_texts([op, small], 0.12 * op[8])
        if len(d.palette) > 1 and rng.random() < 0.35:
            d.add(d.col(1), [("group", ops[:1], 0.0, 0.0, 0.05 * op[3])])
        for i, o in enumerate(ops):
            d.add(d.col(i), [o])
    d.params.update(variant=enclosure, letters=letters, shapes=[kind] if kind else [])


_DESIGNERS = {"text": _design_text, "emblem": _design_emblem, "shapes": _design_shapes,
              "badge": _design_badge, "monogram": _design_monogram}


# ----------------------------------------------------------------------------------------------------
# Raster


def _rasterise(layers, size: int, margin_px: int):
    """Premultiplied RGBA (size x size x 4 float32) of the designed layers, scaled to fit the margin."""
    paint_boxes = [_ops_bbox(ops) for c, ops in layers if c is not None]
    bb = _bbox_union(paint_boxes)
    out = np.zeros((size, size, 4), np.float32)
    if bb is None:
        return out
    hi = 2 * size
    target = 2 * (size - 2 * margin_px)
    bw, bh = max(bb[2] - bb[0], 1e-6), max(bb[3] - bb[1], 1e-6)
    s = target / max(bw, bh)
    tx = hi / 2 - (bb[0] + bb[2]) / 2 * s
    ty = hi / 2 - (bb[1] + bb[3]) / 2 * s
    mask = np.zeros((hi, hi), np.uint8)
    patches = []   # (x0, y0, downsampled uint8 patch) at output resolution, bottom to top
    for colour, ops in layers:
        _draw_ops(mask, ops, s, tx, ty)
        x, y, w, h = cv2.boundingRect(mask)
        if w == 0:
            patches.append(None)
            continue
        x0, y0 = x // 2 * 2, y // 2 * 2
        x1, y1 = min(-(-(x + w) // 2) * 2, hi), min(-(-(y + h) // 2) * 2, hi)
        crop = mask[y0:y1, x0:x1]
        small = cv2.resize(crop, ((x1 - x0) // 2, (y1 - y0) // 2), interpolation=cv2.INTER_AREA)
        patches.append((x0 // 2, y0 // 2, small))
        crop[...] = 0
    live = [(i, p) for i, p in enumerate(patches) if p is not None]
    if not live:
        return out
    ux0 = min(p[0] for _, p in live)
    uy0 = min(p[1] for _, p in live)
    ux1 = max(p[0] + p[2].shape[1] for _, p in live)
    uy1 = max(p[1] + p[2].shape[0] for _, p in live)
    uh, uw = uy1 - uy0, ux1 - ux0
    weights = np.zeros((len(live), uh, uw), np.float32)
    trans = np.ones((uh, uw), np.float32)
    cols = np.zeros((len(live), 4), np.float32)
    for j in range(len(live) - 1, -1, -1):       # front to back
        i, (px, py, p) = live[j]
        colour = layers[i][0]
        if colour is not None:
            cols[j, :3] = colour
            cols[j, 3] = 1.0
        a = p.astype(np.float32) / np.float32(255.0)
        ys, xs = slice(py - uy0, py - uy0 + p.shape[0]), slice(px - ux0, px - ux0 + p.shape[1])
        t = trans[ys, xs]
        w = a * t
        t -= w
        weights[j, ys, xs] = w
    out[uy0:uy1, ux0:ux1] = (weights.reshape(len(live), -1).T @ cols).reshape(uh, uw, 4)
    return out


def _distress(rng, prem: np.ndarray) -> dict:
    """Worn-print holes: premultiplied RGBA *= a smooth thresholded noise field (in place)."""
    n = prem.shape[0]
    g = max(8, n // 3)
    noise = rng.random((g, g), dtype=np.float32)
    noise = cv2.GaussianBlur(noise, (0, 0), 1.0)
    noise = cv2.resize(noise, (n, n), interpolation=cv2.INTER_CUBIC)
    noise = (noise - noise.mean()) / (noise.std() + 1e-6)
    thr = float(rng.uniform(-2.0, -1.0))
    keep = np.clip((noise - thr) * 4.0, 0.0, 1.0)
    prem *= keep[..., None]
    return {"threshold": thr}


def _finish(prem: np.ndarray) -> np.ndarray:
    """Straight-alpha RGBA from premultiplied RGBA.

    Alpha within 1e-5 of 0 or 1 is snapped (float noise of the compositing sums), so solid ink is exactly
    1 and the background exactly 0. Transparent pixels get the colour of the nearby ink: a coarse
    (1/16 resolution) alpha-weighted average of the colour, upsampled, falling back to the print's mean.
    """
    n = prem.shape[0]
    r, g_, b, a = cv2.split(prem)
    a = cv2.min(a, 1.0)
    _, hi = cv2.threshold(a, 1.0 - 1e-5, 1.0, cv2.THRESH_BINARY)
    a = cv2.max(a, hi)
    _, a = cv2.threshold(a, 1e-5, 0.0, cv2.THRESH_TOZERO)
    g = max(1, n // 16)
    small = cv2.resize(prem, (g, g), interpolation=cv2.INTER_AREA)
    sa = small[..., 3:4]
    tot = float(small[..., 3].sum())
    mean = small[..., :3].reshape(-1, 3).sum(0) / tot if tot > 0 else np.zeros(3, np.float32)
    fill_small = np.where(sa > 1e-4, small[..., :3] / np.maximum(sa, 1e-4), mean[None, None, :])
    fill = cv2.split(np.clip(fill_small, 0, 1).astype(np.float32))
    transparent = cv2.compare(a, 0.0, cv2.CMP_LE)
    chans = []
    for c, f in zip((r, g_, b), fill):
        c = cv2.min(cv2.divide(c, a), 1.0)                  # 0 where alpha is 0
        f = cv2.resize(f, (n, n), interpolation=cv2.INTER_LINEAR)
        chans.append(cv2.copyTo(f, transparent, c))
    return cv2.merge(chans + [a])


@dataclass
class PrintArt:
    rgba: np.ndarray     # HxWx4 float32, straight (non-premultiplied) alpha in [0, 1]; colour sRGB
    kind: str            # one of KINDS: 'text', 'emblem', 'shapes', 'badge' (text + emblem), 'monogram'
    params: dict         # JSON-serialisable description: texts, fonts, palette, variant, ...


def generate_print(seed: int, size: int = 512) -> PrintArt:
    """A random print/logo on a transparent ``size x size`` canvas; deterministic per ``seed``."""
    if size < 16:
        raise ValueError("size must be at least 16")
    rng = np.random.default_rng(seed)
    kind = KINDS[int(rng.choice(len(KINDS), p=_KIND_P))]
    pal_name, palette = _sample_palette(rng)
    d = _Design(rng=rng, palette=[tuple(float(c) for c in col) for col in palette], knock_ok=len(palette) > 1)
    _DESIGNERS[kind](d)
    margin = float(rng.uniform(0.03, 0.08))
    margin_px = max(2, int(round(margin * size)))
    prem = _rasterise(d.layers, size, margin_px)
    distressed = None
    if kind in ("text", "badge", "monogram") and rng.random() < 0.08:
        distressed = _distress(rng, prem)
    rgba = _finish(prem)
    params = {
        "seed": int(seed), "size": int(size), "kind": kind, "palette_name": pal_name,
        "palette": [list(c) for c in d.palette], "texts": d.texts, "fonts": d.fonts,
        "margin": margin, "distressed": distressed, "n_layers": len(d.layers),
        "knockouts": sum(1 for c, _ in d.layers if c is None),
    }
    params.update(d.params)
    return PrintArt(rgba=rgba, kind=kind, params=jsonable(params))


# ----------------------------------------------------------------------------------------------------
# Helpers for the training pairs


def luma(rgb) -> np.ndarray:
    """Rec. 709 luma of sRGB-encoded colour(s) (last axis = RGB)."""
    return np.asarray(rgb, np.float32)[..., :3] @ _LUMA_W


def print_on_black(rgba: np.ndarray) -> np.ndarray:
    """The flat training target of the print model: colour x alpha composited over black (HxWx3)."""
    rgba = np.asarray(rgba, np.float32)
    return (rgba[..., :3] * rgba[..., 3:4]).astype(np.float32)


def ensure_visible_on(rgba: np.ndarray, background_srgb) -> tuple[np.ndarray, bool]:
    """Switch a black print to white when the fabric under it is dark (paper, Supp. "Logos and prints").

    ``background_srgb``: the fabric colour, an RGB triple or an HxWx3 image (its mean is used).
    The print counts as black when the alpha-weighted mean luma of its opaque pixels (alpha >=
    ``OPAQUE_ALPHA``) is below ``DARK_PRINT_LUMA`` (0.15); the background counts as dark when its mean
    luma is below ``DARK_BACKGROUND_LUMA`` (0.25). Luma = Rec. 709 weights on sRGB-encoded values.
    Recolouring maps each pixel to grey ``1 - (luma - darkest opaque luma)``: a uniformly black print
    becomes exactly white, and darker-on-dark internal details keep their (inverted) contrast.
    Alpha is unchanged. Returns (rgba, switched); the input is returned as is when nothing changes.
    """
    rgba = np.asarray(rgba, np.float32)
    bg = np.asarray(background_srgb, np.float32)
    bg = bg.reshape(-1, bg.shape[-1])[:, :3].mean(0) if bg.ndim > 1 else bg[:3]
    if float(luma(bg)) >= DARK_BACKGROUND_LUMA:
        return rgba, False
    alpha = rgba[..., 3]
    opaque = alpha >= OPAQUE_ALPHA
    if not opaque.any():
        return rgba, False
    y = luma(rgba[..., :3])
    w = alpha[opaque]
    if float((y[opaque] * w).sum() / w.sum()) >= DARK_PRINT_LUMA:
        return rgba, False
    grey = np.clip(1.0 - (y - float(y[opaque].min())), 0.0, 1.0)
    out = rgba.copy()
    out[..., :3] = grey[..., None]
    return out, True
