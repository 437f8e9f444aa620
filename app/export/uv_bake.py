"""Baking every panel's look into one texture atlas over a repacked UV layout (the GLB's 'baked' mode):
pbr.glsl's sampleFabric and applyPrint evaluated per texel in numpy, then islands padded so mipmaps do not
bleed the background in."""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from common.image_io import linear_to_srgb, srgb_to_linear
from renderer.garment import Garment, Panel
from renderer.material import PanelLook, PrintDecal
from renderer.tiling import panel_cm, print_coordinates, rotate2, tile_angle, tile_coordinates

from .report import ExportError
from .sampling import decode_normal, encode_normal, normalize, prefiltered, sample



@dataclass
class _Layout:
    scale: np.ndarray      # per panel: atlas_uv = uv * scale + shift (uniform scale)
    shift: np.ndarray      # (P, 2)
    owner: np.ndarray      # NxN int16 panel index per texel, -1 for none; row 0 at the top (glTF v = 0)


def _rasterise(tri_uv: np.ndarray, n: int) -> np.ndarray:
    """Texels touched by the triangles (atlas UV, v up), conservative at the edges."""
    mask = np.zeros((n, n), np.uint8)
    shift = 4
    px = np.empty_like(tri_uv)
    px[..., 0] = tri_uv[..., 0] * n - 0.5
    px[..., 1] = (1.0 - tri_uv[..., 1]) * n - 0.5
    fixed = np.round(px * (1 << shift)).astype(np.int32)
    for tri in fixed:
        cv2.fillConvexPoly(mask, tri.reshape(3, 1, 2), 1, lineType=cv2.LINE_8, shift=shift)
    return mask.astype(bool)


def _owners(garment: Garment, scale, shift, n) -> tuple[np.ndarray, int, int]:
    owner = np.full((n, n), -1, np.int16)
    overlap = covered = 0
    for i, panel in enumerate(garment.panels):
        faces = garment.faces[panel.face_start:panel.face_start + panel.face_count]
        tri = garment.uvs[faces].astype(np.float64) * scale[i] + shift[i]
        mask = _rasterise(tri, n)
        overlap += int((mask & (owner >= 0)).sum())
        owner[mask] = i
        covered += int(mask.sum())
    return owner, overlap, covered


def _layout(garment: Garment, n: int, pad: int, warnings: list[str]) -> _Layout:
    """The garment's own UVs when they fit [0, 1] without panels overlapping; the same layout scaled into
    [0, 1] when only the range is off; else each panel repacked (shelf packing at one texel density in cm)."""
    count = len(garment.panels)
    uv = garment.uvs.astype(np.float64)
    lo, hi = uv.min(axis=0), uv.max(axis=0)
    if (lo >= -1e-6).all() and (hi <= 1 + 1e-6).all():
        scale, shift, note = np.ones(count), np.zeros((count, 2)), None
    else:
        s = 1.0 / max(float((hi - lo).max()), 1e-12)
        scale, shift = np.full(count, s), np.tile(-lo * s, (count, 1))
        note = f"the garment's UVs span {lo.round(3).tolist()} to {hi.round(3).tolist()}; scaled into the atlas"
    owner, overlap, covered = _owners(garment, scale, shift, n)
    if overlap > max(16, 0.005 * covered):
        warnings.append(f"panels overlap in UV space ({100.0 * overlap / max(covered, 1):.0f}% of their texels); "
                        "each panel was given its own region of the atlas, so the file's TEXCOORD_0 differs "
                        "from the garment's UVs")
        scale, shift = _pack(garment, pad / n)
        owner, _, _ = _owners(garment, scale, shift, n)
    elif note:
        warnings.append(note + " (the file's TEXCOORD_0 is the scaled layout)")
    return _Layout(scale, shift, owner)


def _pack(garment: Garment, gap: float) -> tuple[np.ndarray, np.ndarray]:
    """Shelf-pack the panels' UV boxes, each sized in centimetres, at the largest common texel density."""
    sizes = np.array([(p.uv_max - p.uv_min) * p.cm_per_uv for p in garment.panels], np.float64)
    sizes = np.maximum(sizes, 1e-6)
    order = np.argsort(-sizes[:, 1], kind="stable")

    def place(s):
        x = y = shelf = 0.0
        spots = {}
        for i in order:
            w, h = sizes[i] * s + 2 * gap
            if x + w > 1.0 and x > 0:
                x, y, shelf = 0.0, y + shelf, 0.0
            spots[i] = (x + gap, y + gap)
            x, shelf = x + w, max(shelf, h)
            if x > 1.0 + 1e-12:
                return None
        return spots if y + shelf <= 1.0 + 1e-12 else None

    low, high = 0.0, 1.0 / float(sizes.max())
    for _ in range(50):
        mid = 0.5 * (low + high)
        low, high = (mid, high) if place(mid) is not None else (low, mid)
    spots = place(low)
    if spots is None:
        raise ExportError(f"{len(sizes)} panels do not fit one atlas with padding; raise bake_size")
    scale = np.array([p.cm_per_uv * low for p in garment.panels])
    shift = np.array([np.array(spots[i]) - garment.panels[i].uv_min * scale[i] for i in range(len(garment.panels))])
    return scale, shift


def bake_atlas(garment: Garment, looks: list[PanelLook], n: int, warnings: list[str]):
    """Every panel's look (prints included) baked into one n x n atlas over a repacked UV layout: (layout,
    albedo sRGB, encoded normal, metallic-roughness as glTF packs it: G roughness, B metallic)."""
    pad = max(2, n // 128)
    layout = _layout(garment, n, pad, warnings)
    albedo = np.zeros((n, n, 3), np.float32)        # sRGB-encoded
    normal = np.zeros((n, n, 3), np.float32)        # unit tangent-space vectors
    rm = np.zeros((n, n, 2), np.float32)            # roughness, metallic
    cache: dict = {}
    for i, (panel, look) in enumerate(zip(garment.panels, looks)):
        ys, xs = np.nonzero(layout.owner == i)
        if len(ys) == 0:
            warnings.append(f"panel '{panel.name}' covers no texel at bake_size {n}; raise bake_size")
            continue
        atlas_uv = np.column_stack([(xs + 0.5) / n, 1.0 - (ys + 0.5) / n])
        uv = (atlas_uv - layout.shift[i]) / layout.scale[i]
        texel_cm = panel.cm_per_uv / (layout.scale[i] * n)
        c, nrm, r, m = _bake_look(uv, panel, look, texel_cm, cache)
        albedo[ys, xs], normal[ys, xs], rm[ys, xs, 0], rm[ys, xs, 1] = linear_to_srgb(c), nrm, r, m
    covered = layout.owner >= 0
    normal_enc = encode_normal(normal)
    _pad_islands([albedo, normal_enc, rm], covered, pad)
    mr = np.concatenate([np.ones((n, n, 1), np.float32), rm], axis=2)
    return layout, albedo, normal_enc, mr


def _bake_look(uv: np.ndarray, panel: Panel, look: PanelLook, texel_cm: float, cache: dict):
    """pbr.glsl's sampleFabric and applyPrint at the given panel UVs: linear albedo, unit tangent-space normal
    (normal_scale applied), roughness and metallic (factors applied)."""
    m, t = look.material, look.tiling
    cm = panel_cm(uv, panel)
    tc = tile_coordinates(cm, panel, t)
    a = tile_angle(panel, t)

    def tile_map(role, img):
        h, w = img.shape[:2]
        return prefiltered(cache, (role, m.uid), img,
                            texel_cm * w / t.tile_width_cm, texel_cm * h / t.tile_height_cm)

    key = ("albedo_linear", m.uid)
    if key not in cache:
        cache[key] = srgb_to_linear(m.albedo)
    color = sample(tile_map("albedo", cache[key]), tc, wrap=True)
    if m.normal is not None:
        n = decode_normal(sample(tile_map("normal", m.normal), tc, wrap=True))
        if m.normal_convention == "directx":
            n[:, 1] = -n[:, 1]
        n[:, :2] *= m.normal_scale
        n[:, :2] = rotate2(n[:, :2], math.cos(a), -math.sin(a))
        n = normalize(n)
    else:
        n = np.tile(np.array([0.0, 0.0, 1.0], np.float32), (len(uv), 1))
    rough = np.clip(sample(tile_map("roughness", m.roughness[:, :, None]), tc, True)[:, 0] * m.roughness_factor, 0, 1)
    metal = np.clip(sample(tile_map("metallic", m.metallic[:, :, None]), tc, True)[:, 0] * m.metallic_factor, 0, 1)
    for d in look.prints[:PanelLook.MAX_PRINTS]:
        _apply_print(d, panel, cm, texel_cm, cache, color, n, rough, metal)
    return color, n, rough, metal


def _apply_print(d: PrintDecal, panel: Panel, cm, texel_cm, cache, color, n, rough, metal):
    p = print_coordinates(cm, panel, d)
    inside = np.all((p >= 0.0) & (p <= 1.0), axis=1)
    if not inside.any():
        return
    key = ("print_linear", d.uid)
    if key not in cache:
        cache[key] = np.concatenate([srgb_to_linear(d.rgba[:, :, :3]), d.rgba[:, :, 3:]], axis=2)
    img = cache[key]
    h, w = img.shape[:2]
    img = prefiltered(cache, ("print", d.uid), img, texel_cm * w / d.size_cm[0], texel_cm * h / d.size_cm[1])
    rgba = sample(img, p[inside], wrap=False)
    alpha = (rgba[:, 3] * float(np.clip(d.opacity, 0.0, 1.0)))[:, None]
    color[inside] = color[inside] * (1 - alpha) + rgba[:, :3] * alpha
    rough[inside] = rough[inside] * (1 - alpha[:, 0]) + d.roughness * alpha[:, 0]
    metal[inside] = metal[inside] * (1 - alpha[:, 0]) + d.metallic * alpha[:, 0]
    flat = np.array([0.0, 0.0, 1.0])
    n[inside] = normalize(n[inside] * (1 - alpha) + flat * alpha)


def _pad_islands(images: list[np.ndarray], covered: np.ndarray, pixels: int) -> None:
    """Extend each island by `pixels` texels with its nearest edge texel and fill the rest with the mean, so
    bilinear and mip-mapped lookups near an island's edge do not pull in background."""
    from scipy import ndimage

    if not covered.any() or covered.all():
        return
    distance, (iy, ix) = ndimage.distance_transform_edt(~covered, return_indices=True)
    ring = (distance > 0) & (distance <= pixels)
    far = distance > pixels
    for img in images:
        mean = img[covered].mean(axis=0)
        img[ring] = img[iy[ring], ix[ring]]
        img[far] = mean
