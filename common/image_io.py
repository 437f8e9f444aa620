"""Image files in and out, through OpenImageIO (EXR, HDR, 16-bit PNG/TIFF, JPEG).

Why one module: every reader in the project (textures, environments, photos) needs the same answers to the
same bad inputs (unreadable, truncated, absurdly large, EXIF-rotated), and every writer must be atomic so a
crash never leaves half a file behind. No GL and no torch here, so inference/ may import it too.
"""

from __future__ import annotations

import os
import sys
import tempfile
import threading
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import OpenImageIO as oiio

from .atomic_files import atomic_path

# The pixel budget of one image (about 8700x5800, a 50 MP camera's frame): above it a file is refused before
# its pixels are decoded, because a tiny compressed file can decode to gigabytes (8000x8000 of one colour
# is a 62 KB PNG and about 1 GB as float RGBA, several GB with the copies processing makes).
MAX_PIXELS = 50_000_000
MAX_CHANNELS = 16


class ImageReadError(ValueError):
    """A file that is not a readable image; the message says which file and why."""


@dataclass(frozen=True)
class ImageInfo:
    width: int
    height: int
    channels: int
    format: str  # OpenImageIO's pixel type name of the file, e.g. "uint8", "half", "float"
    colorspace: str


def read_image_info(path: str | os.PathLike) -> ImageInfo:
    """Header only: size, channels and pixel type, without decoding the pixels."""
    path = _checked_path(path)
    inp = oiio.ImageInput.open(str(path))
    if inp is None:
        raise ImageReadError(f"{path}: not a readable image ({_oiio_error()})")
    try:
        spec = inp.spec()
        return ImageInfo(spec.width, spec.height, spec.nchannels, str(spec.format),
                         spec.getattribute("oiio:ColorSpace") or "")
    finally:
        inp.close()


def read_image(path: str | os.PathLike, max_pixels: int = MAX_PIXELS) -> np.ndarray:
    """Decode an image as float32 HxWxC, row 0 at the top.

    Integer files are scaled to [0, 1] (values stay encoded: sRGB stays sRGB); float files (EXR, HDR) keep
    their linear values. EXIF orientation is applied so the array is upright. Non-finite values are zeroed.
    """
    path = _checked_path(path)
    with _decoder_messages() as said:
        try:
            return _read(path, max_pixels)
        except ImageReadError as exc:
            error = exc
    detail = said()
    raise ImageReadError(f"{error} ({detail})" if detail else str(error)) from None


def _read(path: Path, max_pixels: int) -> np.ndarray:
    config = oiio.ImageSpec()
    config.attribute("oiio:UnassociatedAlpha", 1)     # straight alpha, as prints are stored
    inp = oiio.ImageInput.open(str(path), config)
    if inp is None:
        raise ImageReadError(f"{path}: not a readable image ({_oiio_error()})")
    try:
        spec = inp.spec()
        if spec.width <= 0 or spec.height <= 0 or spec.nchannels <= 0:
            raise ImageReadError(f"{path}: image has no pixels ({spec.width}x{spec.height})")
        if spec.width * spec.height > max_pixels:
            raise ImageReadError(
                f"{path}: {spec.width}x{spec.height} is larger than the {max_pixels / 1e6:.0f} MP this tool reads; "
                "downsize it first")
        if spec.nchannels > MAX_CHANNELS:
            raise ImageReadError(f"{path}: {spec.nchannels} channels (this tool reads at most {MAX_CHANNELS})")
        orientation = int(spec.get_int_attribute("Orientation", 1))
        pixels = inp.read_image(0, 0, 0, spec.nchannels, "float")
        if pixels is None:
            raise ImageReadError(f"{path}: pixel data is damaged or truncated ({_oiio_error()})")
    finally:
        inp.close()
    pixels = np.asarray(pixels, dtype=np.float32).reshape(spec.height, spec.width, spec.nchannels)
    if not np.isfinite(pixels).all():
        pixels = np.nan_to_num(pixels, nan=0.0, posinf=65504.0, neginf=0.0)
    return np.ascontiguousarray(_apply_exif_orientation(pixels, orientation))


def write_image(path: str | os.PathLike, pixels: np.ndarray, bits: int = 8, data: bool = False) -> Path:
    """Write HxW or HxWxC pixels atomically (a temporary file in the same folder, then a rename).

    bits: 8 or 16 for integer files (values clipped to [0, 1]); EXR/HDR are written as half/float.
    data: the pixels are not colour (normals, roughness, masks): no colour-space tags (a PNG gets no sRGB,
    gAMA or cHRM chunk), so no reader decodes them as sRGB.
    """
    path = Path(path)
    pixels = np.asarray(pixels)
    if pixels.ndim == 2:
        pixels = pixels[:, :, None]
    if pixels.ndim != 3 or pixels.shape[0] == 0 or pixels.shape[1] == 0:
        raise ValueError(f"cannot write an image of shape {pixels.shape} to {path}")
    height, width, channels = pixels.shape
    suffix = path.suffix.lower()
    if suffix in (".exr",):
        file_format, values = "half", pixels.astype(np.float32)
    elif suffix in (".hdr",):
        file_format, values = "float", pixels.astype(np.float32)
    else:
        if pixels.dtype == np.uint8 and bits == 8:
            values = pixels
        elif pixels.dtype == np.uint16 and bits == 16:
            values = pixels
        else:
            scale = 255.0 if bits == 8 else 65535.0
            values = np.round(np.clip(pixels.astype(np.float32), 0.0, 1.0) * scale)
            values = values.astype(np.uint8 if bits == 8 else np.uint16)
        file_format = "uint8" if bits == 8 else "uint16"
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(path, keep_suffix=True) as tmp:
        tmp_name = str(tmp)
        out = oiio.ImageOutput.create(tmp_name)
        if out is None:
            raise OSError(f"{path}: no writer for '{suffix}' ({_oiio_error()})")
        spec = oiio.ImageSpec(width, height, channels, file_format)
        if channels in (2, 4):              # straight alpha: OIIO would clip colour above alpha
            spec.attribute("oiio:UnassociatedAlpha", 1)
        if data:
            spec.attribute("oiio:ColorSpace", "Raw")
        if not out.open(tmp_name, spec) or not out.write_image(np.ascontiguousarray(values)):
            err = out.geterror()
            out.close()
            raise OSError(f"{path}: write failed ({err})")
        out.close()
    return path


def srgb_to_linear(c: np.ndarray) -> np.ndarray:
    """IEC 61966-2-1 decoding, the same curve the GPU applies to SRGB8_ALPHA8 textures."""
    c = np.asarray(c, dtype=np.float32)
    return np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4).astype(np.float32)


def linear_to_srgb(c: np.ndarray) -> np.ndarray:
    c = np.clip(np.asarray(c, dtype=np.float32), 0.0, 1.0)
    return np.where(c <= 0.0031308, c * 12.92, 1.055 * np.power(c, 1 / 2.4) - 0.055).astype(np.float32)


def to_rgb(pixels: np.ndarray) -> np.ndarray:
    """Grey, grey+alpha, RGB or RGBA (or more channels) to RGB, dropping alpha."""
    if pixels.ndim == 2:
        pixels = pixels[:, :, None]
    c = pixels.shape[2]
    if c in (1, 2):
        return np.repeat(pixels[:, :, :1], 3, axis=2)
    return pixels[:, :, :3]


def to_grey(pixels: np.ndarray) -> np.ndarray:
    """First channel of a grey map; the mean of RGB for colour files saved as grey maps."""
    if pixels.ndim == 2:
        return pixels
    if pixels.shape[2] >= 3:
        return pixels[:, :, :3].mean(axis=2)
    return pixels[:, :, 0]


def _checked_path(path) -> Path:
    path = Path(path)
    if not path.exists():
        raise ImageReadError(f"{path}: no such file")
    if path.is_dir():
        raise ImageReadError(f"{path}: is a folder, not an image")
    if path.stat().st_size == 0:
        raise ImageReadError(f"{path}: file is empty")
    return path


_stderr_lock = threading.Lock()


@contextmanager
def _decoder_messages():
    """Hold back what the codec libraries write to the process's stderr while a file is decoded (libpng's
    "libpng error: ..." lines come before, and apart from, the one-line message a bad file gets); yields a
    function that returns what they said, as one line, for that message."""
    with _stderr_lock, tempfile.TemporaryFile() as sink:
        try:
            sys.stderr.flush()
            saved = os.dup(2)
        except (OSError, ValueError):
            yield lambda: ""
            return
        os.dup2(sink.fileno(), 2)
        text = []

        def said() -> str:
            return text[0] if text else ""
        try:
            yield said
        finally:
            os.dup2(saved, 2)
            os.close(saved)
            sink.seek(0)
            lines = [line.strip() for line in sink.read(4096).decode("utf-8", "replace").splitlines() if line.strip()]
            text.append("; ".join(dict.fromkeys(lines))[:300])


def _oiio_error() -> str:
    msg = oiio.geterror() or "unknown format"
    return msg.strip().splitlines()[0] if msg.strip() else "unknown format"


def _apply_exif_orientation(pixels: np.ndarray, orientation: int) -> np.ndarray:
    """EXIF orientation tags 1-8 (TIFF 6.0): flips and quarter turns back to upright."""
    if orientation == 2:
        return pixels[:, ::-1]
    if orientation == 3:
        return pixels[::-1, ::-1]
    if orientation == 4:
        return pixels[::-1]
    if orientation == 5:
        return np.transpose(pixels, (1, 0, 2))
    if orientation == 6:
        return np.rot90(pixels, k=-1)
    if orientation == 7:
        return np.rot90(np.transpose(pixels, (1, 0, 2)), k=2)
    if orientation == 8:
        return np.rot90(pixels, k=1)
    return pixels
