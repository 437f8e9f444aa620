"""argparse types that refuse what a command cannot use: every number finite and in range, every output path
non-empty. A bad value is argparse's one-line usage error (exit 2) before any work starts."""

from __future__ import annotations

import argparse
import math


def number(lo: float, hi: float, *, integer: bool = False):
    """A finite number in [lo, hi] (a whole one with integer=True)."""

    def parse(text: str):
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected a number, got '{text[:40]}'")
        if not math.isfinite(value):
            raise argparse.ArgumentTypeError(f"expected a finite number, got '{text[:40]}'")
        if integer:
            if value != int(value):
                raise argparse.ArgumentTypeError(f"expected a whole number, got '{text[:40]}'")
            value = int(value)
        if not lo <= value <= hi:
            raise argparse.ArgumentTypeError(f"{text[:40]} is out of range [{lo:g}, {hi:g}]")
        return value

    parse.__name__ = "integer" if integer else "number"
    return parse


def whole(lo: int, hi: int):
    return number(lo, hi, integer=True)


def path(text: str) -> str:
    """A file or folder name: not empty, no NUL, no line breaks."""
    if not text or not text.strip():
        raise argparse.ArgumentTypeError("expected a path, got an empty string")
    if any(c in text for c in "\0\n\r"):
        raise argparse.ArgumentTypeError("a path may not contain NUL or line breaks")
    return text
