"""Procedural textiles for synthetic training data: FabricDiffusion (section 3.2) uses ~100k textile
images as pseudo-BRDF albedo; these are drawn instead, as many as a data builder needs.

Every pattern lives on the torus (integer repeat counts, FFT-filtered noise sampled with wrap-around,
wrap-around distances and stamps), so a texture tiles exactly at any size; every draw comes from one
``numpy.random.default_rng`` per call. Woven and knitted families also return height, tangent-space normal
(OpenGL: +Y = +V, image row 0 is the top) and roughness maps; printed ones return None for those.
Coordinates are u = (i + 0.5) / size. Lattice patterns put the tile border through a cell centre, where
they are mirror-symmetric, so the seam is calm and a phase error shows at once in ``wrap_seam_ratio``;
prints of random features choose their origin instead (``_calm_border``).
"""

from __future__ import annotations

import colorsys
import functools
import json
import zlib
from dataclasses import dataclass, field

import cv2
import numpy as np

# ----------------------------------------------------------------------------------------- small helpers


def _u(size: int) -> np.ndarray:
    """Pixel-centre coordinates in (0, 1): a pattern periodic in u with period 1/k (k integer) tiles."""
    return (np.arange(size, dtype=np.float32) + 0.5) / size


def _cells(size: int, n: int, phase: float = 0.5):
    """Cell index (mod n) and position in [0, 1) inside the cell, for n cells per tile along one axis."""
    t = _u(size) * n + phase
    i = np.floor(t)
    return i.astype(np.int64) % n, (t - i).astype(np.float32)


def _smooth(x):
    x = np.clip(x, 0.0, 1.0)
    return x * x * (3.0 - 2.0 * x)


def _bump(f, width=1.0, power=2):
    """Yarn cross-section across a cell, 1 at the centre, 0 at +-width/2; power > 2: a squashed yarn."""
    d = np.abs((f - 0.5) * (2.0 / width))
    return np.sqrt(np.clip(1.0 - d ** power, 0.0, 1.0))


def _cover(f: np.ndarray, thr: float = 0.0) -> np.ndarray:
    """Anti-aliased f > thr: a ~1 px ramp across the iso-line, scaled by the field's wrap-around gradient."""
    gx = np.roll(f, -1, 1) - np.roll(f, 1, 1)
    gy = np.roll(f, -1, 0) - np.roll(f, 1, 0)
    return np.clip((f - thr) / (0.5 * np.sqrt(gx * gx + gy * gy) + 1e-6) + 0.5, 0.0, 1.0)


def _line(d_px, width_px):
    """Exact box-filtered coverage of a line width_px wide whose centre is d_px from the pixel centre."""
    d = np.abs(d_px)
    return np.clip(np.minimum(d + 0.5, width_px / 2) - np.maximum(d - 0.5, -width_px / 2), 0.0, 1.0)


def _paint(size, ground, layers, grain=None):
    """Composite (colour, coverage) layers over `ground`, times `grain`, one channel plane at a time (planar
    float32 is several times faster than (H, W, 3) broadcasting); colour entries may be (H, W) planes."""
    planes = []
    for c in range(3):
        p = np.full((size, size), ground[c], np.float32)
        for colour, cov in layers:
            p += (colour[c] - p) * cov
        planes.append(p * grain if grain is not None else p)
    return cv2.merge(planes)


def _calm_border(layers):
    """Roll layers together so the tile border runs along the calmest row and column. A seam line crosses
    few random features, so its busyness would be luck; the origin of a torus is arbitrary, and a roll keeps
    every plane periodic. Returns the rolled layers and the origin chosen."""
    covs = [c for _, c in layers]
    rows = sum(np.abs(c - np.roll(c, -1, 0)).sum(1) for c in covs)
    cols = sum(np.abs(c - np.roll(c, -1, 1)).sum(0) for c in covs)
    shift = (-int(np.argmin(rows)) - 1, -int(np.argmin(cols)) - 1)

    def roll(a):
        return np.roll(a, shift, (0, 1)) if np.ndim(a) == 2 else a
    return [([roll(v) for v in colour], roll(c)) for colour, c in layers], [-shift[0], -shift[1]]


# ------------------------------------------------------------------------------------- periodic noise


def _maps(size, gx, gy):
    """remap coordinates that lay a gy x gx periodic grid exactly once over a size x size tile."""
    u = _u(size)
    return (np.ascontiguousarray(np.broadcast_to(u[None, :] * gx - 0.5, (size, size))),
            np.ascontiguousarray(np.broadcast_to(u[:, None] * gy - 0.5, (size, size))))


@functools.lru_cache(maxsize=8)
def _fixed_maps(size, gx, gy):
    """The same in cv2's fixed-point form (twice as fast to remap with); grids are powers of two, so few."""
    return cv2.convertMaps(*_maps(size, gx, gy), cv2.CV_16SC2)


def _field(rng, size, fx, fy=None, rough=0.0, warp=None):
    """Periodic noise (zero mean, unit std), features ~1/f of the tile (fx across, fy down): white noise
    filtered by FFT on a grid independent of `size` (same pattern at every resolution), sampled with
    wrap-around cubic interpolation. rough mixes in a 1/f^2 tail (ragged edges); warp: (dx, dy) in tiles."""
    fy = fx if fy is None else fy
    gx, gy = [256 if rough > 0 else int(min(256, max(16, 2 ** np.ceil(np.log2(8 * f))))) for f in (fx, fy)]
    ky = np.fft.fftfreq(gy, 1.0 / gy)[:, None] / fy
    kx = np.fft.rfftfreq(gx, 1.0 / gx)[None, :] / fx
    r = np.sqrt(kx * kx + ky * ky)
    amp = (1 - rough) * np.exp(-0.5 * r * r) + rough / (1 + r) ** 2
    amp[0, 0] = 0.0
    grid = np.fft.irfft2(np.fft.rfft2(rng.standard_normal((gy, gx))) * amp, s=(gy, gx))
    grid = (grid / (grid.std() + 1e-12)).astype(np.float32)
    if warp is None:
        mx, my = _fixed_maps(size, gx, gy)
    else:
        mx, my = _maps(size, gx, gy)
        mx, my = np.mod(mx + warp[0] * gx, gx).astype(np.float32), np.mod(my + warp[1] * gy, gy).astype(np.float32)
    return cv2.remap(grid, mx, my, cv2.INTER_CUBIC, borderMode=cv2.BORDER_WRAP)


def _yarn_noise(rng, size, n, f):
    """(size, n): per yarn, periodic noise along its length (f features per tile), by zero-padded iFFT."""
    k = np.arange(17)
    spec = (rng.standard_normal((17, n)) + 1j * rng.standard_normal((17, n))) * np.exp(-0.5 * (k / f) ** 2)[:, None]
    spec[0] = 0
    out = np.fft.irfft(spec, n=size, axis=0)
    return (out / (out.std() + 1e-12)).astype(np.float32)


def _grain(rng, size, amount=None):
    """Multiplicative base cloth (fine plain weave or twill, fibre noise): prints are on cloth, not paper."""
    t = _u(size) * (4 * max(4, int(round(size / rng.uniform(2.2, 3.6) / 4))))
    if rng.random() < 0.5:
        w = np.cos(np.pi * t)[None, :] * np.cos(np.pi * t)[:, None]          # plain weave: checker of bumps
    else:
        w = np.cos(0.5 * np.pi * (t[None, :] + t[:, None]))                   # 2/2 twill diagonals
    a = rng.uniform(0.03, 0.07) if amount is None else amount
    return (1 + a * w + 0.25 * a * _field(rng, size, 48, rough=0.6)).astype(np.float32)


# --------------------------------------------------------------------------------------------- palettes

_FABRIC_HUES = (0.0, 0.02, 0.05, 0.08, 0.11, 0.14, 0.17, 0.25, 0.33, 0.42, 0.5, 0.55, 0.6, 0.63, 0.7, 0.8,
                0.9, 0.96)
_NEUTRALS = ((0.95, 0.94, 0.9), (0.93, 0.9, 0.82), (0.82, 0.8, 0.76), (0.55, 0.55, 0.56), (0.3, 0.3, 0.32),
             (0.1, 0.1, 0.11), (0.12, 0.15, 0.27), (0.78, 0.7, 0.56))
_MOODS = {"muted": ((0.08, 0.38), (0.22, 0.85)), "medium": ((0.35, 0.65), (0.28, 0.85)),
          "vivid": ((0.6, 0.85), (0.45, 0.9)), "dark": ((0.2, 0.6), (0.08, 0.42)),
          "pastel": ((0.1, 0.35), (0.75, 0.97))}
_SCHEMES = {"mono": (0.0,), "analogous": (-1 / 12, 0.0, 1 / 12), "complementary": (0.0, 0.5),
            "triadic": (0.0, 1 / 3, 2 / 3), "split": (0.0, 5 / 12, 7 / 12)}


def _palette(rng, n: int) -> np.ndarray:
    """n coherent fabric colours (sRGB): harmonic hues leaning on dye colours (navy, burgundy, olive...),
    one mood (mostly muted or medium, sometimes dark, pastel, vivid), values spread for contrast; half
    the palettes swap in a neutral (white, cream, grey, black, navy, camel), as most cloth has one."""
    hue = rng.choice(_FABRIC_HUES) + rng.normal(0, 0.015) if rng.random() < 0.65 else rng.random()
    scheme = _SCHEMES[rng.choice(list(_SCHEMES), p=[0.25, 0.3, 0.2, 0.1, 0.15])]
    (s0, s1), (v0, v1) = _MOODS[rng.choice(list(_MOODS), p=[0.36, 0.26, 0.12, 0.14, 0.12])]
    values = v0 + (v1 - v0) * (rng.permutation(n) + rng.random(n)) / n        # stratified: distinct values
    cols = [colorsys.hsv_to_rgb((hue + scheme[i % len(scheme)] + rng.normal(0, 0.012)) % 1.0,
                                rng.uniform(s0, s1), values[i]) for i in range(n)]
    if rng.random() < 0.5:
        cols[int(rng.integers(n))] = _NEUTRALS[int(rng.integers(len(_NEUTRALS)))]
    return np.clip(np.asarray(cols, np.float32) + rng.normal(0, 0.01, (n, 3)), 0, 1).astype(np.float32)


def _jitter(rng, rgb, amount=0.04):
    return np.clip(np.asarray(rgb, np.float32) * (1 + rng.normal(0, amount, 3)), 0, 1).astype(np.float32)


def _hsv(h, s, v):
    return np.array(colorsys.hsv_to_rgb(h, s, v), np.float32)


def _dark_light(pal):
    return (pal[0], pal[1]) if pal[0].sum() < pal[1].sum() else (pal[1], pal[0])


def _sequence(rng, pal, nb):
    """nb palette indices with no two neighbours equal (stripe and sett colour orders)."""
    idx = [int(rng.integers(len(pal)))]
    for _ in range(nb - 1):
        idx.append(int((idx[-1] + rng.integers(1, len(pal))) % len(pal)))
    return idx


# ----------------------------------------------------------------------------------- shared constructions


def _bands(t, widths, colours, footprint, lut=4096):
    """Colour of a periodic band sequence at phase t (cycles), box-filtered over `footprint` cycles: with
    the phase change per pixel, exact coverage at edges (thin lines don't alias); wider blurs (chalk)."""
    edges = np.cumsum(widths) / np.sum(widths)
    x = (np.arange(lut) + 0.5) / lut
    table = np.asarray(colours, np.float32)[np.minimum(np.searchsorted(edges, x, side="right"), len(widths) - 1)]
    w = min(int(round(footprint * lut)), lut)
    if w > 1:                                                   # circular moving average via cumulative sums
        ext = np.concatenate([table[-w:], table, table[:w]])
        cs = np.concatenate([np.zeros((1, 3)), np.cumsum(ext, 0, np.float64)])
        i = np.arange(lut) - w // 2
        table = ((cs[i + 2 * w] - cs[i + w]) / w).astype(np.float32)
    return table[np.floor(np.asarray(t) * lut).astype(np.int64) % lut]


def _interlace(warp, weft, size, rng, kind, contrast):
    """Mix per-column warp and per-row weft colours through a yarn-level weave mask: the three tones of a
    gingham and a tartan's twill hatch come out of it. The hatch fades for yarns under ~2.5 px (aliasing)."""
    n = 4 * max(4, int(round(size / rng.uniform(1.8, 3.2) / 4)))
    a = contrast * np.clip((size / n - 1.0) / 1.5, 0, 1)
    t = _u(size) * n
    if kind == "twill":
        m = 0.5 + 0.5 * a * np.cos(0.5 * np.pi * (t[None, :] + t[:, None]))
    else:
        m = 0.5 + 0.5 * a * np.cos(np.pi * t)[None, :] * np.cos(np.pi * t)[:, None]
    m = m[..., None].astype(np.float32)
    return warp[None, :, :] * m + weft[:, None, :] * (1 - m), n


def _weave(rng, size, pattern, nx, ny, warp_rgb, weft_rgb, wobble=0.1, thick=(0.78, 0.96), slub=0.07,
           shade=0.25, under=0.45):
    """Albedo and height of a woven cloth. pattern[r, c] = 1 where the warp (vertical yarn) floats over the
    weft; nx, ny are multiples of its shape. Yarns dip to `under` where they pass under, the lower layer shows
    in the gaps; widths, centres and slubs vary per yarn and a periodic warp of `wobble` pitches bends their
    paths (fading out on the border, which stays on yarn centres). Colours are per yarn (n, 3) or per
    crossing (ny, nx, 3); gap shading is baked in mildly. Per pixel all is table lookup: the 5 bits of a
    crossing and its neighbours, with the pixel's row (column), give the dip of the floating yarn."""
    p, q = pattern.shape
    ix, fx = _cells(size, nx)
    iy, fy = _cells(size, ny)
    jit = 0.04 if thick[1] <= 1 else 0.01                      # packed (warp-faced) yarns barely move
    off_x, off_y = rng.normal(0, jit, nx).astype(np.float32), rng.normal(0, jit, ny).astype(np.float32)
    off_x[0] = off_y[0] = 0                                     # the yarns the seam runs along stay centred
    bx = _bump(fx - off_x[ix], rng.uniform(*thick, nx).astype(np.float32)[ix], 4)
    by = _bump(fy - off_y[iy], rng.uniform(*thick, ny).astype(np.float32)[iy], 4)
    pat = pattern.astype(np.int64)
    code = pat + 2 * np.roll(pat, 1, 0) + 4 * np.roll(pat, -1, 0) + 8 * np.roll(pat, 1, 1) + 16 * np.roll(pat, -1, 1)
    code = np.take(code[:, ix % q], iy % p, axis=0)
    b = (np.arange(32)[None, :] >> np.arange(5)[:, None]) & 1                  # bits of every code
    up, down = _smooth(fy * 2.2)[:, None], _smooth((1 - fy) * 2.2)[:, None]
    left, right = _smooth(fx * 2.2)[:, None], _smooth((1 - fx) * 2.2)[:, None]
    dip_w = np.minimum(np.maximum(b[1], up), np.maximum(b[2], down))            # warp continues above/below?
    dip_f = np.minimum(np.maximum(1 - b[3], left), np.maximum(1 - b[4], right))  # weft continues left/right?
    tab_w = (under + (1 - under) * b[0] * dip_w).astype(np.float32)            # (rows, 32)
    tab_f = (under + (1 - under) * (1 - b[0]) * dip_f).astype(np.float32).T.copy()  # (32, columns)
    hw = bx[None, :] * np.take(tab_w.ravel(), (np.arange(size) * 32)[:, None] + code)
    hf = by[:, None] * np.take(tab_f.ravel(), code * size + np.arange(size)[None, :])
    wv = (hw >= hf).astype(np.float32)                                         # warp visible
    s_warp = np.take(_yarn_noise(rng, size, nx, ny / 5), ix, axis=1)
    s_weft = np.take(_yarn_noise(rng, size, ny, nx / 5), iy, axis=1).T
    streak = s_weft + wv * (s_warp - s_weft)
    h = np.maximum(hw, hf) * (1 + 0.06 * streak)
    if np.ndim(warp_rgb) == 3:
        table = np.concatenate([warp_rgb.reshape(-1, 3), weft_rgb.reshape(-1, 3)])
        iw = iy[:, None] * nx + ix[None, :]
        jf = iw + nx * ny
    else:
        table = np.concatenate([warp_rgb, weft_rgb])
        iw, jf = ix[None, :], nx + iy[:, None]
    idx = jf + wv.astype(np.int64) * (iw - jf)
    col = np.take(table.astype(np.float32), idx, axis=0) * ((1 - shade) + shade * h + slub * streak)[..., None]
    if wobble > 0:
        pitch, env = np.float32(size / nx), np.sin(np.pi * _u(size)) ** 2
        mx, my = _maps(size, size, size)
        dx = mx + wobble * pitch * _field(rng, size, 2, 8) * env[None, :]      # BORDER_WRAP wraps what
        dy = my + wobble * pitch * _field(rng, size, 8, 2) * env[:, None]      # leaves the tile
        both = cv2.remap(np.concatenate([col, h[..., None]], -1, dtype=np.float32), dx, dy, cv2.INTER_LINEAR,
                         borderMode=cv2.BORDER_WRAP)
        col, h = both[..., :3], both[..., 3]
    return col, h.astype(np.float32)


def _count(rng, size, lo, hi, multiple, min_px=3.0):
    """Yarns (stitches, wales) per tile: drawn independently of size, a multiple of the repeat, capped so
    each covers >= min_px pixels (finer would only alias)."""
    n = min(rng.uniform(lo, hi), size / min_px)
    return int(max(multiple, multiple * round(n / multiple)))


def _twill(p, q=None):
    """Twill matrix: warp over p of every p + q crossings, stepping one yarn per row."""
    q = p if q is None else q
    c = np.arange(p + q)
    return np.array([((c - r) % (p + q)) < p for r in range(p + q)], np.uint8)


def _yarns(rgb, n, rng, spread):
    return (np.asarray(rgb, np.float32) * (1 + rng.normal(0, spread, (n, 1)))).astype(np.float32)  # dye lots


def _knit(rng, size, ncol, nrow, purl_cols=None):
    """Height of knitted loops, each stitch a V of two tilted legs reaching into the rows above and below
    (interlocking loops: a pixel takes the higher of its row's leg and the nearer neighbour's), and the
    winning row and column indices for colours. purl_cols: recessed purl wales with wavy heads (rib).
    Leg coordinates are affine, so they and the ply-twist cosine are built from 1-D pieces."""
    cw, ch = size / ncol, size / nrow
    ix, fx = _cells(size, ncol)
    iy, fy = _cells(size, nrow)
    x0, x1, y0 = 0.1 * cw, 0.36 * cw, 0.6 * ch                  # leg from (x0, y0) bottom-inner to (x1, -y0)
    length = float(np.hypot(x1 - x0, 2 * y0))
    dx, dy = (x1 - x0) / length, -2 * y0 / length
    half, rad, twist = 0.5 * length, 0.21 * cw, rng.uniform(0.25, 0.4) * 0.5 * length
    x = np.abs((fx - 0.5) * cw) - (x0 + x1) / 2
    px = 2 * np.pi * x * (dx / twist - 0.6 * dy / rad)
    side = np.where(fy > 0.5, 1, -1)
    best = win = None
    for o in (0, 1):
        y = (fy - 0.5) * ch - o * ch * side.astype(np.float32)
        a = (x * dx)[None, :] + (y * dy)[:, None]
        b = (-x * dy)[None, :] + (y * dx)[:, None]
        q = a * a * (1 / half ** 2)
        e = np.sqrt(np.clip(1 - b * b * (1 / rad ** 2), 0, 1) * np.clip(1 - q * q, 0, 1))
        py = 2 * np.pi * y * (dy / twist + 0.6 * dx / rad)
        e *= 1 + 0.05 * (np.cos(px)[None, :] * np.cos(py)[:, None] - np.sin(px)[None, :] * np.sin(py)[:, None])
        best, win = (e, None) if best is None else (np.maximum(best, e), e > best)
    row = iy[:, None] + win * side[:, None]
    if purl_cols is not None:
        purl = purl_cols[ix][None, :].astype(np.float32)
        arc = fy[:, None] - 0.12 * np.cos(2 * np.pi * fx)[None, :]              # purl heads: wavy arcs
        best = best + purl * (0.5 * _bump(arc, 0.8) * (0.55 + 0.45 * _bump(fx)[None, :]) - best)
        row = row + (purl > 0) * (iy[:, None] - row)
    return best.astype(np.float32), row % nrow, ix


# --------------------------------------------------------------------------------------- printed families


def plaid(rng, size):
    """Tartan: a symmetric sett of coloured thread bands in warp and weft, crossed in a 2/2 twill."""
    pal = _palette(rng, int(rng.integers(3, 6)))
    k = int(rng.integers(1, 5))

    def sett():
        nb = int(rng.integers(3, 7))
        idx, w = _sequence(rng, pal, nb), list(rng.choice([2, 4, 6, 8, 12, 16, 24, 36], nb))
        return idx + idx[-2:0:-1], w + w[-2:0:-1], nb - 1                 # mirrored about both pivots

    def border_pivot(idx, w, p, other, ow):
        """On the border, the pivot whose colour differs least from the crossing threads (a calm band);
        the sett is symmetric about either pivot."""
        cost = [np.dot(ow, np.abs(pal[idx[j]] - pal[other]).sum(1)) for j in (0, p)]
        r = p if cost[1] < cost[0] else 0
        return idx[r:] + idx[:r], w[r:] + w[:r]
    wi, ww, wp = sett()
    fi, fw, fp = (wi, ww, wp) if rng.random() < 0.7 else sett()
    wi, ww, fi, fw = *border_pivot(wi, ww, wp, fi, fw), *border_pivot(fi, fw, fp, wi, ww)
    u = _u(size)
    warp = _bands(u * k + ww[0] / (2 * sum(ww)), ww, pal[wi], k / size)
    weft = _bands(u * k + fw[0] / (2 * sum(fw)), fw, pal[fi], k / size)
    col, n = _interlace(warp, weft, size, rng, "twill", rng.uniform(0.3, 0.6))
    return col * _grain(rng, size, 0.02)[..., None], None, dict(
        repeats=k, warp_sett=ww, weft_sett=fw, warp_colours=wi, weft_colours=fi, yarns=n, palette=pal)


def gingham(rng, size):
    """Even checks of one colour and white (or a pale tint) in warp and weft: three tones where they cross."""
    pal = _palette(rng, 2)
    ground = np.asarray(_NEUTRALS[int(rng.integers(2))], np.float32) if rng.random() < 0.75 else pal[1] * 0.3 + 0.7
    colour = pal[0] if pal[0].max() - pal[0].min() > 0.15 else _hsv(rng.random(), rng.uniform(0.4, 0.8),
                                                                      rng.uniform(0.35, 0.75))
    k = int(rng.integers(4, 21))
    prof = _bands(_u(size) * k + 0.25, [1, 1], [colour, ground], k / size)
    col, n = _interlace(prof, prof, size, rng, "plain", rng.uniform(0.2, 0.5))
    return col * _grain(rng, size, 0.025)[..., None], None, dict(checks=k, yarns=n, palette=[colour, ground])


def stripes(rng, size):
    """Bands of varied widths and colours; vertical, horizontal or diagonal."""
    pal = _palette(rng, int(rng.integers(2, 6)))
    nb = int(rng.integers(2, 9))
    idx, w = _sequence(rng, pal, nb), np.exp(rng.normal(0, 0.8, nb))
    r = int(np.argmax(w))                                           # the widest band on the border
    idx, w = idx[r:] + idx[:r], np.roll(w, -r)
    k = int(rng.integers(1, 11))
    orient = str(rng.choice(["vertical", "horizontal", "diagonal"], p=[0.4, 0.4, 0.2]))
    u = _u(size)
    if orient == "diagonal":
        col = _bands(k * (u[None, :] + u[:, None]), w, pal[idx], k * 1.42 / size)
    else:
        prof = _bands(u * k + w[0] / (2 * w.sum()), w, pal[idx], k / size)   # border mid-band
        col = np.broadcast_to(prof[None] if orient == "vertical" else prof[:, None], (size, size, 3))
    return col * _grain(rng, size)[..., None], None, dict(
        repeats=k, orientation=orient, widths=w / w.sum(), colours=idx, palette=pal)


def pinstripe(rng, size):
    """Thin light lines (single, double or chalk) on a dark worsted ground; coverage is box-filtered."""
    ground = _jitter(rng, _NEUTRALS[int(rng.choice([4, 5, 6, 3]))] if rng.random() < 0.7 else
                     _hsv(rng.choice([0.6, 0.08, 0.97, 0.33]), rng.uniform(0.3, 0.6), rng.uniform(0.12, 0.3)))
    line = _jitter(rng, _NEUTRALS[0] if rng.random() < 0.6 else
                   _hsv(rng.choice([0.58, 0.0, 0.12]), rng.uniform(0.2, 0.6), rng.uniform(0.6, 0.9)))
    k = int(rng.integers(6, 25))
    style = str(rng.choice(["single", "double", "chalk"], p=[0.55, 0.25, 0.2]))
    wl = rng.uniform(0.0016, 0.0035) * k if style != "chalk" else rng.uniform(0.004, 0.008) * k
    if style == "double":
        widths, cols = [(1 - 3 * wl) / 2, wl, wl, wl, (1 - 3 * wl) / 2], [ground, line, ground, line, ground]
    else:
        widths, cols = [(1 - wl) / 2, wl, (1 - wl) / 2], [ground, line, ground]
    u = _u(size)
    prof = _bands(u * k, widths, cols, k / size * (1 if style != "chalk" else rng.uniform(2.5, 5)))
    n = 4 * max(4, int(round(size / rng.uniform(2.4, 3.6) / 4)))
    dash = 1 - 0.18 * (0.5 + 0.5 * np.cos(np.pi * (u * n)))[:, None, None]      # the line yarn interlaces
    amt = np.clip((prof - ground).sum(-1, keepdims=True) / max((line - ground).sum(), 1e-3), 0, 1)
    col = ground + (prof[None] - ground) * (1 + (dash - 1) * amt[None])
    return col * _grain(rng, size, 0.04)[..., None], None, dict(
        lines=k, style=style, line_width=wl / k, ground=ground, line=line)


def polka_dots(rng, size):
    """Round dots on a square or staggered lattice, anti-aliased by distance; sometimes two dot colours."""
    pal = _palette(rng, 3)
    two = rng.random() < 0.25
    k = int(rng.integers(2, 9)) * 2 if two else int(rng.integers(3, 17))    # alternation needs even counts
    stagger = rng.random() < 0.5
    ky = 2 * max(1, int(round(k / np.sqrt(3)))) if stagger else k
    iy, fy = _cells(size, ky)
    tx = _u(size)[None, :] * k + (0.5 + 0.5 * (iy % 2) * stagger).astype(np.float32)[:, None]
    ix = np.floor(tx)
    dx, dy = (tx - ix - 0.5) * np.float32(size / k), ((fy - 0.5) * np.float32(size / ky))[:, None]
    rad = rng.uniform(0.14, 0.36) * size / max(k, ky)
    cov = np.clip(rad - np.sqrt(dx * dx + dy * dy) + 0.5, 0, 1)
    m = (((ix.astype(np.int64) + iy[:, None]) % 2 == 0) | (not two)).astype(np.float32)
    col = _paint(size, pal[0], [(pal[1], cov * m), (pal[2], cov * (1 - m))], _grain(rng, size))
    return col, None, dict(columns=k, rows=ky, staggered=stagger, radius=rad / size, palette=pal)


def chevron(rng, size):
    """Zigzag bands: stripes whose phase follows a triangle wave across the tile."""
    pal = _palette(rng, int(rng.integers(2, 5)))
    nb = int(rng.integers(2, 6))
    idx, w = _sequence(rng, pal, nb), np.exp(rng.normal(0, 0.5, nb))
    kv, ku = int(rng.integers(2, 9)), int(rng.integers(2, 9))
    amp = float(kv * np.tan(np.radians(rng.uniform(25, 50))) * 0.5 / ku)
    off, centres = w[0] / (2 * w.sum()), (np.cumsum(w) - w / 2) / w.sum()
    amp += float(((centres - (off + amp)) % 1).min())             # troughs and peaks mid-band on the border
    u = _u(size)
    t = kv * u[:, None] + amp * (np.abs((u * ku) % 1.0 - 0.5) * 2)[None, :] + float(off)
    col = _bands(t, w, pal[idx], float(np.hypot(kv, 2 * amp * ku)) / size)
    return col * _grain(rng, size)[..., None], None, dict(
        rows=kv, zigzags=ku, amplitude=amp / kv, widths=w / w.sum(), palette=pal)


def argyle(rng, size):
    """Diamonds in two alternating colours on a third, crossed by thin diagonal raker lines."""
    pal = _palette(rng, 4)
    kx = int(rng.integers(2, 7))
    ky = max(1, int(round(kx / rng.uniform(1.0, 1.6))))
    ix, fx = _cells(size, kx)
    iy, fy = _cells(size, ky)
    g = np.abs(fx - 0.5)[None, :] * 2 + np.abs(fy - 0.5)[:, None] * 2 - 1      # L1 diamond, <0 inside
    grad = float(np.hypot(kx, ky)) / size
    cov = np.clip(0.5 - g / (2 * grad), 0, 1)
    even = ((ix[None, :] + iy[:, None]) % 2 == 0).astype(np.float32)
    u = _u(size)
    lw = rng.uniform(0.8, 2.5) * size / 512
    lines = np.maximum(*[_line((0.5 - np.abs(s - np.floor(s) - 0.5)) / grad, lw)
                         for s in (u[None, :] * kx + u[:, None] * ky, u[None, :] * kx - u[:, None] * ky)])
    col = _paint(size, pal[2], [(pal[0], cov * even), (pal[1], cov * (1 - even)), (pal[3], lines)],
                 _grain(rng, size))
    return col, None, dict(columns=kx, rows=ky, line_width=lw / size, palette=pal)


def _ornament(rng, X, Y, radius, terms):
    """Mirror-symmetric ornament: low integer-frequency cosines under a round envelope (X row, Y column,
    so each cosine of a sum is built from 1-D factors)."""
    ax = np.abs(X)
    f = np.zeros((Y.shape[0], X.shape[1]), np.float32)
    for _ in range(terms):
        m, n = rng.integers(1, 7, 2)
        a, ph = rng.uniform(0.5, 1), rng.uniform(0, 2 * np.pi)
        f += (a * np.cos(np.pi * m * ax)) * np.cos(np.pi * n * Y + ph)
        f -= (a * np.sin(np.pi * m * ax)) * np.sin(np.pi * n * Y + ph)
    env = np.clip(1 - (ax * ax + Y * Y) / radius ** 2, 0, 1)
    return f / terms * env + 0.55 * env - 0.3


def jacquard(rng, size):
    """Damask: mirror-symmetric ornaments on a half-drop lattice, shown by the weave direction's sheen."""
    pal = _palette(rng, 2)
    base = pal[0]
    motif = base * rng.uniform(0.78, 0.9) + 0.1 if rng.random() < 0.55 else pal[1]     # tone on tone
    kx = int(rng.integers(2, 6))
    ky = kx if rng.random() < 0.5 else kx + 1
    _, fx = _cells(size, kx)
    _, fy = _cells(size, ky)
    X, Y = (fx - 0.5)[None, :] * 2, (fy - 0.5)[:, None] * 2
    X2, Y2 = ((fx + 0.5) % 1 - 0.5)[None, :] * 2, ((fy + 0.5) % 1 - 0.5)[:, None] * 2
    cov = _cover(np.maximum(_ornament(rng, X, Y, 0.95, 7), _ornament(rng, X2, Y2, 0.5, 4)))
    n = 4 * max(4, int(round(size / rng.uniform(2.0, 3.0) / 4)))
    t = _u(size) * n                      # warp-faced ground, weft-faced figure: the sheen runs crosswise
    sheen = 1 + 0.06 * (np.cos(np.pi * t)[None, :] + (np.cos(np.pi * t)[:, None] - np.cos(np.pi * t)[None, :]) * cov)
    col = _paint(size, base, [(motif, cov)], sheen * _grain(rng, size, 0.02))
    return col, None, dict(columns=kx, rows=ky, yarns=n, palette=[base, motif])


def _stamp(img, cx, cy, rad, colour, shape):
    """Blend colour into img over a wrapped window around (cx, cy) px, with coverage shape(dx, dy)."""
    size, r = img.shape[0], int(np.ceil(rad)) + 2
    xs = np.arange(int(np.floor(cx)) - r, int(np.floor(cx)) + r + 1)
    ys = np.arange(int(np.floor(cy)) - r, int(np.floor(cy)) + r + 1)
    c = shape((xs + 0.5 - cx).astype(np.float32)[None, :], (ys + 0.5 - cy).astype(np.float32)[:, None])[..., None]
    sub = np.ix_(ys % size, xs % size)
    img[sub] = img[sub] * (1 - c) + colour * c


def _disc(r):
    return lambda dx, dy: np.clip(r - np.sqrt(dx * dx + dy * dy) + 0.5, 0, 1)


def floral(rng, size):
    """Flowers with leaves, or paisley-like teardrops with nested outlines, scattered on the torus."""
    pal = _palette(rng, 5)
    col = np.broadcast_to(pal[0], (size, size, 3)).copy()
    g = int(rng.integers(2, 7))
    paisley = rng.random() < 0.35
    leaf = _jitter(rng, _hsv(rng.uniform(0.2, 0.38), rng.uniform(0.3, 0.6), rng.uniform(0.25, 0.55)))
    cell, motifs = size / g, []
    for j in range(g):                                      # one motif per cell of a jittered grid, mostly
        for i in range(g):
            if rng.random() < 0.85:
                motifs.append(((i + rng.uniform(0.2, 0.8)) * cell, (j + rng.uniform(0.2, 0.8)) * cell,
                               cell * rng.uniform(0.2, 0.4), rng.uniform(0, 2 * np.pi), int(rng.integers(1, 5))))
    for cx, cy, R, rot, ci in motifs:
        if paisley:                                         # teardrop = union of discs along a curling arc
            s = np.linspace(0, 1, 7)
            pts = [(np.cos(a) * R * 0.9 * t, np.sin(a) * R * 0.9 * t, R * (0.55 - 0.5 * t))
                   for a, t in zip(rot + 2.2 * s, s)]
            for scale, c in ((1.0, ci), (0.72, ci % 4 + 1), (0.45, (ci + 1) % 4 + 1)):
                _stamp(col, cx, cy, 1.9 * R, pal[c], lambda dx, dy, sc=scale: np.max(
                    [_disc(r * sc)(dx - px, dy - py) for px, py, r in pts], axis=0))
            continue
        for a in rot + np.arange(int(rng.integers(1, 4))) * 2.1:          # leaves: pointed lenses
            def lens(dx, dy, a=a, la=R * 0.75, lb=R * 0.3):
                p, q = dx * np.cos(a) + dy * np.sin(a), -dx * np.sin(a) + dy * np.cos(a)
                return np.clip(lb * (1 - (p / la) ** 2) - np.abs(q) + 0.5, 0, 1)
            _stamp(col, cx + np.cos(a) * R * 1.15, cy + np.sin(a) * R * 1.15, R * 0.75, leaf, lens)
        petals, depth = int(rng.integers(4, 9)), rng.uniform(0.2, 0.55)

        def flower(dx, dy, R=R, rot=rot, petals=petals, depth=depth):
            edge = R * (1 - depth * (1 - np.abs(np.cos(petals * (np.arctan2(dy, dx) + rot) / 2)) ** 0.6))
            return np.clip(edge - np.sqrt(dx * dx + dy * dy) + 0.5, 0, 1)
        _stamp(col, cx, cy, R, pal[ci], flower)
        _stamp(col, cx, cy, 0.3 * R, pal[ci % 4 + 1], _disc(0.24 * R))
    return col * _grain(rng, size)[..., None], None, dict(
        grid=g, motifs=len(motifs), paisley=paisley, palette=pal, leaf=leaf)


_CAMO = {"woodland": ((0.33, 0.35, 0.22), (0.42, 0.32, 0.22), (0.62, 0.58, 0.44), (0.12, 0.12, 0.1)),
         "desert": ((0.76, 0.67, 0.5), (0.62, 0.5, 0.36), (0.45, 0.38, 0.28), (0.55, 0.55, 0.42)),
         "urban": ((0.62, 0.62, 0.62), (0.4, 0.41, 0.43), (0.22, 0.22, 0.24), (0.85, 0.85, 0.84)),
         "navy": ((0.15, 0.2, 0.32), (0.3, 0.38, 0.5), (0.08, 0.1, 0.16), (0.55, 0.6, 0.68))}


def camouflage(rng, size):
    """Layers of thresholded ragged noise (woodland, desert, urban...), blotchy or digital (pixel blocks)."""
    name = str(rng.choice(list(_CAMO) + ["fashion"], p=[0.35, 0.2, 0.15, 0.1, 0.2]))
    pal = _palette(rng, 4) if name == "fashion" else np.stack([_jitter(rng, c) for c in _CAMO[name]])
    digital = rng.random() < 0.25
    f = rng.uniform(2, 5)
    stretch = rng.uniform(1, 2.5) if rng.random() < 0.3 else 1.0                       # tiger-stripe-like
    b, layers = int(rng.integers(40, 90)), []
    for i in range(1, len(pal)):
        if digital:
            iy, _ = _cells(size, b)
            cov = (_field(rng, b, f, f * stretch, rough=0.3)[iy][:, iy] > rng.uniform(0.0, 0.5)).astype(np.float32)
        else:
            cov = _cover(_field(rng, size, f, f * stretch, rough=0.5), rng.uniform(0.0, 0.5) + 0.15 * i)
        layers.append((pal[i], cov))
    layers, origin = _calm_border(layers)
    return _paint(size, pal[0], layers, _grain(rng, size)), None, dict(
        scheme=name, digital=digital, blobs_per_tile=f, stretch=stretch, blocks=b if digital else None,
        origin=origin, palette=pal)


def _worley(rng, size, g, phase=0.0):
    """Distances (cells) to the nearest and second of g x g jittered points on the torus, and the nearest's id."""
    jx, jy = rng.uniform(0.15, 0.85, (2, g, g)).astype(np.float32)
    t = _u(size) * g + phase
    c = np.floor(t).astype(np.int64)
    f = (t - c).astype(np.float32)
    f1 = np.full((size, size), 9, np.float32)
    f2, nid = f1.copy(), np.zeros((size, size), np.int64)
    for oy in (-1, 0, 1):
        ry = (c + oy) % g
        for ox in (-1, 0, 1):
            rx = (c + ox) % g
            dx = f[None, :] - ox - np.take(np.take(jx, ry, 0), rx, 1)
            dy = f[:, None] - oy - np.take(np.take(jy, ry, 0), rx, 1)
            d = np.sqrt(dx * dx + dy * dy)
            nid += (d < f1) * (ry[:, None] * g + rx[None, :] - nid)
            f2 = np.minimum(f2, np.maximum(f1, d))
            f1 = np.minimum(f1, d)
    return f1, f2, nid


def animal(rng, size):
    """Leopard rosettes, cheetah spots, giraffe patches (jittered-cell distances) or zebra stripes (warped)."""
    kind = str(rng.choice(["leopard", "cheetah", "zebra", "giraffe"]))
    natural = rng.random() < 0.7
    nat = {"leopard": ((0.8, 0.6, 0.34), (0.1, 0.07, 0.05), (0.62, 0.4, 0.2)),
           "cheetah": ((0.85, 0.68, 0.4), (0.1, 0.07, 0.05), (0.1, 0.07, 0.05)),
           "zebra": ((0.93, 0.91, 0.86), (0.08, 0.07, 0.07), (0.08, 0.07, 0.07)),
           "giraffe": ((0.93, 0.86, 0.7), (0.55, 0.32, 0.15), (0.55, 0.32, 0.15))}[kind]
    pal = _palette(rng, 3)
    ground, dark, mid = [_jitter(rng, c) for c in nat] if natural else pal[np.argsort(-pal.sum(1))][[0, 2, 1]]
    g = int(rng.integers(5, 11))
    wob = 0.06 * _field(rng, size, 2 * g, rough=0.3)                              # ragged, organic edges
    if kind == "zebra":
        k = int(rng.integers(5, 13))
        s = np.cos(2 * np.pi * (_u(size)[None, :] * k + rng.uniform(0.35, 0.8) * _field(rng, size, 1.5, 3)))
        cov = _cover(s + 3 * wob, rng.uniform(-0.2, 0.3))
        layers = [(dark, np.ascontiguousarray(cov.T) if rng.random() < 0.5 else cov)]
    else:
        f1, f2, nid = _worley(rng, size, g, 0.5 if kind == "giraffe" else 0.0)
        r = np.take(rng.uniform(0.22, 0.34, g * g).astype(np.float32), nid)
        if kind == "giraffe":                                 # per-patch tone, light lines between cells
            tone = 1 + 0.12 * np.take(rng.standard_normal(g * g).astype(np.float32), nid)
            layers = [([m * tone for m in mid], _cover(f2 - f1 + wob, rng.uniform(0.06, 0.12)))]
        elif kind == "cheetah":
            layers = [(dark, _cover(r * 0.7 - f1 + wob))]
        else:                                                 # broken dark ring round a darker centre
            w = rng.uniform(0.05, 0.09)
            broken = _cover(_field(rng, size, 3 * g), -0.5)
            layers = [(mid, _cover(r - w - f1 + wob)), (dark, _cover(w - np.abs(f1 - r + wob)) * broken)]
    layers, origin = _calm_border(layers)
    return _paint(size, ground, layers, _grain(rng, size)), None, dict(
        kind=kind, natural=natural, cells=g, origin=origin, palette=[ground, dark, mid])


def ikat(rng, size):
    """Nested diamonds whose edges are feathered by per-warp-yarn shifts, as in resist-dyed warp ikat."""
    pal = _palette(rng, 4)
    kx = int(rng.integers(2, 6))
    ky = max(1, int(round(kx * rng.uniform(0.6, 1.0))))
    n = _count(rng, size, 90, 200, 1, 2.0)
    yi, _ = _cells(size, n)
    shift = rng.normal(0, rng.uniform(0.006, 0.02), n).astype(np.float32)
    shift = 0.6 * shift + 0.2 * (np.roll(shift, 1) + np.roll(shift, -1))      # neighbouring yarns correlate
    _, fx = _cells(size, kx)
    ty = _u(size)[:, None] * ky + shift[yi][None, :] * ky                      # border between diamonds
    g = np.abs(fx - 0.5)[None, :] * 2 + np.abs(ty - np.floor(ty) - 0.5) * 2
    rings = int(rng.integers(2, 5))
    idx, w = _sequence(rng, pal, rings), np.exp(rng.normal(0, 0.4, rings))
    col = _bands(np.clip(g, 0, 0.999) * 0.999, w, pal[idx], rng.uniform(1.5, 3.0) * kx / size)
    col = col * (1 + 0.04 * rng.standard_normal(n).astype(np.float32))[yi][:, None, None]  # weft yarns vary
    return col * _grain(rng, size)[..., None], None, dict(
        columns=kx, rows=ky, warp_yarns=n, rings=rings, palette=pal)


# ------------------------------------------------------------------------------- woven families (relief)


def plain_weave(rng, size):
    """1/1 weave with irregular yarns: solid, chambray (coloured warp, white weft) or shot (two hues)."""
    pal = _palette(rng, 2)
    n = _count(rng, size, 40, 120, 2)
    mode = str(rng.choice(["solid", "chambray", "shot"], p=[0.5, 0.3, 0.2]))
    weft_c = pal[0] * rng.uniform(0.9, 1.1) if mode == "solid" else (
        np.asarray(_NEUTRALS[int(rng.integers(2))], np.float32) if mode == "chambray" else pal[1])
    col, h = _weave(rng, size, np.array([[1, 0], [0, 1]], np.uint8), n, n, _yarns(pal[0], n, rng, 0.05),
                    _yarns(weft_c, n, rng, 0.05), wobble=rng.uniform(0.08, 0.25), thick=(rng.uniform(0.55, 0.8), 0.98))
    return col, h, dict(yarns=n, mode=mode, pitch_px=size / n, palette=[pal[0], weft_c])


def twill(rng, size):
    """Twill: mostly denim (3/1, indigo warp with ring-dye streaks over an ecru weft), else a 2/1 or 2/2."""
    denim = rng.random() < 0.6
    pattern = _twill(3, 1) if denim else _twill(*[(2, 1), (2, 2)][int(rng.integers(2))])
    n = _count(rng, size, 50, 130, pattern.shape[0])
    if denim:
        warp_c = _hsv(rng.uniform(0.6, 0.64), rng.uniform(0.5, 0.8), rng.uniform(0.22, 0.5))
        weft_c = _jitter(rng, (0.74, 0.73, 0.68)) * 0.5 + warp_c * 0.5         # ecru, greyed by indigo fuzz
    else:
        pal = _palette(rng, 2)
        warp_c, weft_c = pal[0], pal[0] * 0.85 + pal[1] * 0.15
    col, h = _weave(rng, size, pattern, n, n, _yarns(warp_c, n, rng, 0.08 if denim else 0.03),
                    _yarns(weft_c, n, rng, 0.03), wobble=rng.uniform(0.05, 0.12), slub=0.12 if denim else 0.05,
                    thick=(1.1, 1.25) if denim else (0.8, 0.97), shade=0.15 if denim else 0.25,
                    under=0.3 if denim else 0.45)                   # warp-faced: the weft hides
    return col, h, dict(yarns=n, denim=denim, weave=pattern, pitch_px=size / n, palette=[warp_c, weft_c])


def herringbone(rng, size):
    """Broken twill reversing direction every m warp yarns: the V columns of a herringbone suiting."""
    m = int(rng.integers(3, 9))
    cols = [(c if c < m else 2 * m - 1 - c + 2) for c in range(2 * m)]           # shift 2 at the break
    pattern = np.array([[((c - r) % 4) < 2 for c in cols] for r in range(4)], np.uint8)
    nx, ny = _count(rng, size, 60, 130, 2 * m), _count(rng, size, 60, 130, 4)
    pal = _palette(rng, 2)
    dark, light = _dark_light(pal * 0.6 + pal.mean(1, keepdims=True) * 0.4)      # subdued
    dark = dark * 0.6 if light.sum() - dark.sum() < 0.45 else dark                 # but the Vs must show
    col, h = _weave(rng, size, pattern, nx, ny, _yarns(dark, nx, rng, 0.05), _yarns(light, ny, rng, 0.05),
                    wobble=0.08)
    return col, h, dict(yarns=[nx, ny], half_width=m, pitch_px=size / nx, palette=[dark, light])


def houndstooth(rng, size):
    """2/2 twill with warp and weft both in blocks of 4 dark and 4 light yarns: the broken-check teeth."""
    dark, light = _dark_light(_palette(rng, 2))
    if rng.random() < 0.6:
        dark, light = _jitter(rng, _NEUTRALS[5]), _jitter(rng, _NEUTRALS[int(rng.integers(2))])
    n = _count(rng, size, 64, 160, 8)
    blocks = np.where((np.arange(n) // 4 % 2 == 0)[:, None], dark, light).astype(np.float32)
    col, h = _weave(rng, size, _twill(2), n, n, blocks, np.roll(blocks, -1, 0), wobble=0.05,
                    thick=(0.85, 0.98), shade=0.2)
    return col, h, dict(yarns=n, teeth=n // 8, pitch_px=size / n, palette=[dark, light])


def basketweave(rng, size):
    """Plain weave with yarns in pairs or triples (hopsack / basket)."""
    s = int(rng.integers(2, 4))
    pattern = np.kron(np.array([[1, 0], [0, 1]], np.uint8), np.ones((s, s), np.uint8))
    n = _count(rng, size, 50, 120, 2 * s)
    pal = _palette(rng, 2)
    weft_c = pal[0] if rng.random() < 0.6 else pal[1]
    col, h = _weave(rng, size, pattern, n, n, _yarns(pal[0], n, rng, 0.04), _yarns(weft_c, n, rng, 0.04),
                    wobble=0.08)
    return col, h, dict(yarns=n, group=s, pitch_px=size / n, palette=[pal[0], weft_c])


def tweed(rng, size):
    """2/2 twill of heathered yarns: every crossing draws its fibre colour, with rare bright flecks."""
    n = _count(rng, size, 60, 140, 4)
    pal = _palette(rng, 2)
    base = pal[0] * 0.6 + pal[0].mean() * 0.4
    fleck = _hsv(rng.random(), rng.uniform(0.5, 0.8), rng.uniform(0.6, 0.9))
    tones = np.stack([base * 0.8, base, np.clip(base * 1.2, 0, 1), pal[1] * 0.7 + base * 0.3, fleck])
    runs = np.arange(n) // 2                              # a fibre colour lasts two crossings along the yarn
    warp = tones[rng.choice(5, (n // 2, n), p=[0.3, 0.35, 0.2, 0.13, 0.02])[runs]]
    weft = tones[rng.choice(5, (n, n // 2), p=[0.2, 0.3, 0.3, 0.18, 0.02])[:, runs]]
    col, h = _weave(rng, size, _twill(2), n, n, warp, weft, wobble=0.2, thick=(0.7, 0.98), slub=0.1)
    col = col * (1 + 0.05 * _field(rng, size, 16, rough=0.7))[..., None]          # fuzz
    return col, h, dict(yarns=n, pitch_px=size / n, palette=tones)


def corduroy(rng, size):
    """Vertical cut-pile wales with narrow grooves; pile streaks along the wales."""
    k = _count(rng, size, 25, 70, 1, 6.0)
    _, fx = _cells(size, k)
    d = np.abs(fx - 0.5) * 2 / rng.uniform(0.8, 0.92)
    h = np.broadcast_to((np.clip(1 - d ** 2.5, 0, 1) ** 0.5)[None, :], (size, size))
    streak = _field(rng, size, 3 * k, 8)
    h = np.clip(h * (0.92 + 0.05 * streak) + 0.03 * _field(rng, size, 100, rough=0.5), 0, 1)
    colour = _palette(rng, 1)[0]
    col = colour * (0.72 + 0.28 * h + 0.05 * streak)[..., None]
    return col, h, dict(wales=k, pitch_px=size / k, roughness_base=rng.uniform(0.8, 0.9), palette=[colour])


# ------------------------------------------------------------------------------- knitted families (relief)


def _knit_family(rng, size, rib):
    """Knit in a solid, striped or (stockinette) colour-work repeat; stitch counts are multiples of it."""
    pal = _palette(rng, 3)
    mode = str(rng.choice(["solid", "stripes", "chart"], p=[0.65, 0.35, 0] if rib else [0.5, 0.25, 0.25]))
    if mode == "stripes":
        table = np.concatenate([np.full(int(rng.integers(1, 6)), s)
                                for s in _sequence(rng, pal, int(rng.integers(2, 5)))])[:, None]
    elif mode == "chart":                                           # small mirror-symmetric motif
        half = rng.random((int(rng.integers(3, 7)), int(rng.integers(2, 5)))) < 0.45
        table = np.concatenate([half, half[:, -2::-1]], 1).astype(np.int64)
    else:
        table = np.zeros((1, 1), np.int64)
    tr, tc = table.shape
    ncol = _count(rng, size, 14, 40, int(np.lcm(tc, 2 * rib if rib else 1)), 7.0)
    nrow = max(tr, tr * int(round(ncol / rng.uniform(0.65, 0.8) / tr)))        # stitches wider than tall
    h, row, col_idx = _knit(rng, size, ncol, nrow, (np.arange(ncol) % (2 * rib) >= rib) if rib else None)
    heather = _field(rng, size, 2 * ncol, 2 * nrow)
    col = np.take(pal[table].reshape(-1, 3), (row % tr) * tc + (col_idx % tc)[None, :], axis=0)
    col *= ((1 + 0.06 * heather) * (0.68 + 0.32 * h))[..., None]
    h = np.clip(h * (1 + 0.05 * heather), 0, 1)
    return col, h, dict(stitches=[ncol, nrow], colouring=mode, rib=rib, pitch_px=size / ncol,
                        colour_repeat=table, palette=pal)


def stockinette(rng, size):
    return _knit_family(rng, size, 0)                               # columns of V stitches


def rib_knit(rng, size):
    return _knit_family(rng, size, int(rng.integers(1, 3)))        # 1x1 or 2x2: knit and recessed purl wales


# ----------------------------------------------------------------------------------------- registry / API

_BUILDERS = {f.__name__: f for f in (
    plaid, gingham, stripes, pinstripe, polka_dots, houndstooth, herringbone, twill, plain_weave, stockinette,
    rib_knit, jacquard, floral, camouflage, animal, argyle, chevron, basketweave, corduroy, tweed, ikat)}
FAMILIES: tuple[str, ...] = tuple(_BUILDERS)
RELIEF_FAMILIES: frozenset[str] = frozenset({"plain_weave", "twill", "herringbone", "houndstooth", "basketweave",
                                             "stockinette", "rib_knit", "corduroy", "tweed"})


@dataclass
class Textile:
    family: str
    seed: int
    albedo: np.ndarray                      # HxWx3 float32 sRGB in [0, 1]
    height: np.ndarray | None               # HxW float32 in [0, 1]
    normal: np.ndarray | None               # HxWx3 float32, encoded n*0.5+0.5, OpenGL (+Y = +V)
    roughness: np.ndarray | None            # HxW float32
    params: dict = field(default_factory=dict)


def normal_from_height(height: np.ndarray, strength: float = 2.0) -> np.ndarray:
    """Tangent-space normal map from a height map with wrap-around central differences (so it tiles).

    OpenGL: row 0 is the top (+V), so dh/dv = (h[row-1] - h[row+1]) / 2; z = strength * h has the normal
    (-dz/du, -dz/dv, 1) normalised. The upper flank of a bump faces +V (green > 0.5), a slope rising
    towards the top faces -V (green < 0.5). Encoded as n * 0.5 + 0.5.
    """
    h = np.asarray(height, np.float32)
    k = np.float32(0.5 * strength)
    dx = (np.roll(h, -1, 1) - np.roll(h, 1, 1)) * k
    dv = (np.roll(h, 1, 0) - np.roll(h, -1, 0)) * k
    inv = 1 / np.sqrt(1 + dx * dx + dv * dv)
    return cv2.merge([0.5 - 0.5 * dx * inv, 0.5 - 0.5 * dv * inv, 0.5 + 0.5 * inv]).astype(np.float32)


def generate_textile(family: str, seed: int, size: int = 512) -> Textile:
    """One textile; (family, seed, size) fixes every pixel. size >= 32, any integer. The normal strength
    scales with the yarn pitch (alike at any size); roughness is a drawn fabric value, lower on yarn tops."""
    if family not in _BUILDERS:
        raise ValueError(f"unknown textile family {family!r}; choose from: {', '.join(FAMILIES)}")
    size, seed = int(size), int(seed)
    if size < 32:
        raise ValueError(f"size must be >= 32, got {size}")
    if seed < 0:
        raise ValueError(f"seed must be >= 0, got {seed}")
    rng = np.random.default_rng([seed, zlib.crc32(family.encode())])      # families decorrelated per seed
    albedo, height, params = _BUILDERS[family](rng, size)
    albedo = np.ascontiguousarray(np.clip(albedo, 0, 1), np.float32)
    normal = roughness = None
    if height is not None:
        h = np.asarray(height, np.float32)
        height = ((h - h.min()) / max(float(h.max() - h.min()), 1e-6)).astype(np.float32)
        strength = float(rng.uniform(1.0, 2.0) * np.clip(params.get("pitch_px", 4.0) / 4, 0.5, 4))
        base = float(params.pop("roughness_base", rng.uniform(0.65, 0.88)))
        normal = normal_from_height(height, strength)
        roughness = np.clip(base + 0.12 * (0.5 - height), 0.5, 0.95).astype(np.float32)
        params.update(normal_strength=strength, roughness_base=base)
    params = json.loads(json.dumps(dict(params, size=size), default=lambda o: o.tolist()))   # numpy -> plain
    return Textile(family, seed, albedo, height, normal, roughness, params)


def random_textile(seed: int, size: int = 512) -> Textile:
    """A textile of a family picked uniformly from the seed."""
    family = FAMILIES[int(np.random.default_rng(int(seed)).integers(len(FAMILIES)))]
    return generate_textile(family, seed, size)
