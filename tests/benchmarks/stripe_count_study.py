"""How many stripes (wales, ribs) each box's scoring frame shows: the truth at its extent, the analytic output at
its own, and the crop at one tile per box. The count is the radius of the luminance spectrum's peak over the
256 px frame (Hann-windowed, the lowest frequencies left out), with its angle. Where the output's count differs
from the truth's, the crop's count says whether the photo shows the same difference.

    PYTHONPATH=. .venv/bin/python tests/benchmarks/stripe_count_study.py --data CYCLES_DEV \\
        --garments assets/synth_data/garments --material proc_corduroy
"""

from __future__ import annotations

import argparse

import numpy as np

from inference.evaluation import metrics
from inference.evaluation import photo_cases as cases_
from inference.extraction import ExtractOptions
from inference.pipeline import load_photo

LUMINANCE = np.array([0.2126, 0.7152, 0.0722], np.float32)
LOWEST = 3                    # frequencies up to this many cycles a frame are shading, not stripes


def stripe_count(frame: np.ndarray) -> tuple[float, float]:
    """(cycles over the frame, angle of the wave vector in degrees) at the spectrum's peak."""
    g = frame[..., :3] @ LUMINANCE
    g = g - g.mean()
    n = g.shape[0]
    window = np.hanning(n)[:, None] * np.hanning(n)[None, :]
    spectrum = np.abs(np.fft.fftshift(np.fft.fft2(g * window)))
    c = n // 2
    spectrum[c - LOWEST:c + LOWEST + 1, c - LOWEST:c + LOWEST + 1] = 0
    y, x = np.unravel_index(int(np.argmax(spectrum)), spectrum.shape)
    return float(np.hypot(x - c, y - c)), float(np.degrees(np.arctan2(y - c, x - c)) % 180)


def main() -> None:
    from app.eval_command import _garment_profiles
    ap = argparse.ArgumentParser()
    ap.add_argument("--data", required=True, help="a photo set with cases.json")
    ap.add_argument("--garments", help="the cases' garments, for the tile size (as eval --garments)")
    ap.add_argument("--material", default="proc_corduroy")
    args = ap.parse_args()
    garments = _garment_profiles(args.garments, args.data) if args.garments else None
    options = ExtractOptions()
    print("| box | SSIM | truth | output | crop |\n|---|---|---|---|---|")
    for case in cases_.read_cases(args.data):
        if case.material != args.material:
            continue
        photo = load_photo(case.path("photo"))
        reference = cases_.truth_frame(case, cases_._read_rgb(case.path("flat")))
        tile, fraction, _ = cases_._run_method("analytic", case, photo, options, garments)
        out = cases_.output_frame(tile, fraction, reference)
        crop = cases_.output_frame(cases_._run_method("identity", case, photo, options, garments)[0], (1, 1),
                                   reference)
        counts = [stripe_count(f) for f in (reference, out, crop)]
        cells = " | ".join(f"{n:.0f} at {a:.0f}°" for n, a in counts)
        print(f"| {case.id} | {metrics.ssim(out, reference):.3f} | {cells} |")


if __name__ == "__main__":
    main()
