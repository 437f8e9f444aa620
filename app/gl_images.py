"""numpy images → GL textures the UI can show (imgui.image wants a GL texture name). Cached by a key the
caller chooses (what the pixels depend on), so a thumbnail is uploaded once, and released when unused."""

from __future__ import annotations

import time

import numpy as np

MAX_SIDE = 4096


def to_rgba8(image: np.ndarray) -> np.ndarray:
    a = np.asarray(image)
    if a.dtype != np.uint8:
        a = np.round(np.clip(np.nan_to_num(a.astype(np.float32)), 0, 1) * 255).astype(np.uint8)
    if a.ndim == 2:
        a = a[:, :, None]
    if a.shape[2] == 1:
        a = np.repeat(a, 3, axis=2)
    if a.shape[2] == 3:
        a = np.concatenate([a, np.full(a.shape[:2] + (1,), 255, np.uint8)], axis=2)
    return np.ascontiguousarray(a[:, :, :4])


def fit(image: np.ndarray, max_side: int) -> np.ndarray:
    import cv2
    h, w = image.shape[:2]
    s = max(h, w) / max_side
    if s <= 1:
        return image
    return cv2.resize(image, (max(1, round(w / s)), max(1, round(h / s))), interpolation=cv2.INTER_AREA)


class ImageTextures:
    MIPMAPS_PER_FRAME = 4
    UPLOADS_PER_FRAME = 4
    KEEP_SECONDS = 5.0       # a texture not shown for this long is released (made again if shown again)

    def __init__(self, ctx):
        self.ctx = ctx
        self._cache: dict = {}
        self._last_used: dict = {}               # key -> (frame, time) it was last shown
        self._frame = 0
        self._mipmaps_pending: list = []
        self._uploads = 0                        # textures made this frame
        self._placeholder = None                 # shown for a texture whose upload waits for the next frame

    def __len__(self) -> int:
        return len(self._cache)

    def has(self, key) -> bool:
        """Whether key's texture is made (it then counts as shown this frame)."""
        if key in self._cache:
            self._last_used[key] = (self._frame, time.monotonic())
            return True
        return False

    def get(self, key, make_pixels, max_side: int = MAX_SIDE, repeat: bool = False) -> tuple[int, tuple[int, int]]:
        """(GL texture name, (width, height)) for key; make_pixels() is called only on a miss. At most
        UPLOADS_PER_FRAME textures are made a frame (a result brings a dozen): the others show a grey
        placeholder, (1, 1), until a later frame makes them."""
        hit = self._cache.get(key)
        if hit is None and self._uploads >= self.UPLOADS_PER_FRAME:
            if self._placeholder is None:
                self._placeholder = self.ctx.texture((1, 1), 4, bytes((64, 64, 64, 255)))
            return self._placeholder.glo, (1, 1)
        self._last_used[key] = (self._frame, time.monotonic())
        if hit is None:
            self._uploads += 1
            pixels = to_rgba8(fit(np.asarray(make_pixels()), max_side))
            h, w = pixels.shape[:2]
            tex = self.ctx.texture((w, h), 4, pixels.tobytes())
            tex.filter = (self.ctx.LINEAR, self.ctx.LINEAR)    # mipmapped in end_frame, a few a frame
            tex.repeat_x = tex.repeat_y = repeat
            self._mipmaps_pending.append(key)
            hit = self._cache[key] = (tex, (w, h))
        return hit[0].glo, hit[1]

    def texture(self, key):
        """The moderngl texture made for key by get() this frame, or None (its upload waits)."""
        hit = self._cache.get(key)
        return None if hit is None else hit[0]

    def end_frame(self) -> None:
        """Release what has not been shown for KEEP_SECONDS (a deleted capture, a replaced photo, a capture
        no longer selected)."""
        now = time.monotonic()
        for key in [k for k, (f, t) in self._last_used.items() if f < self._frame and now - t > self.KEEP_SECONDS]:
            self._cache.pop(key)[0].release()
            del self._last_used[key]
        # Mipmaps are built after the frame that shows a texture first, MIPMAPS_PER_FRAME at a time: the
        # frame a result arrives in (a dozen new thumbnails) stays short.
        for key in self._mipmaps_pending[:self.MIPMAPS_PER_FRAME]:
            hit = self._cache.get(key)
            if hit is not None:
                hit[0].build_mipmaps()
                hit[0].filter = (self.ctx.LINEAR_MIPMAP_LINEAR, self.ctx.LINEAR)
        del self._mipmaps_pending[:self.MIPMAPS_PER_FRAME]
        self._uploads = 0
        self._frame += 1

    def release(self) -> None:
        for tex, _ in self._cache.values():
            tex.release()
        if self._placeholder is not None:
            self._placeholder.release()
            self._placeholder = None
        self._cache.clear()
        self._last_used.clear()
