"""A print pair's target in the crop's frame: the flat print on black, warped to where the crop shows it.

The synthetic print target is the upright art canvas, filling the frame; the crop shows the same print
smaller (the crop has a margin of 1.12-1.45 around it), off-centre, turned a little and foreshortened by the
cloth. No pixel of the crop is where its target pixel is, so a pixel loss teaches a blur of where the print
may be. The synth records a first-order map from target pixels to crop
pixels (meta print_affine_target_to_crop: the panel's screen Jacobian at the print's centre; the cloth's
curvature over the print is left out), and this puts the target where the crop has the print: for training
(--align-targets) and for the evaluation's in-frame columns.
"""

from __future__ import annotations

import cv2
import numpy as np

AFFINE_KEY = "print_affine_target_to_crop"


def print_in_crop_frame(print_on_black: np.ndarray, meta: dict, size: tuple[int, int]) -> np.ndarray:
    """size: the crop's (height, width). Raises ValueError for pairs built before the map was recorded."""
    affine = meta.get(AFFINE_KEY)
    if affine is None:
        raise ValueError(f"this print pair has no target-to-crop map (meta {AFFINE_KEY}); rebuild the pairs "
                         f"with `fabricdiffusion synth --kind print`")
    h, w = size
    return cv2.warpAffine(np.asarray(print_on_black, np.float32), np.asarray(affine, np.float64), (w, h),
                          flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=0)
