"""Readable names for a garment's panels, as the UI shows them ("left sleeve, back" for `lbsleeve`); the
document and the files keep the mesh's own names."""

from __future__ import annotations

import re

_SIDES = {"l": "left", "r": "right"}
_FACES = {"f": "front", "b": "back"}
_WORDS = {"sleeve", "cuff", "collar", "pocket", "hood", "yoke", "leg", "skirt", "waistband", "bodice", "panel",
          "front", "back", "top", "bottom", "shoulder", "placket", "lining"}


def panel_label(name: str) -> str:
    """`lbsleeve` -> "left sleeve, back"; `rf_sleeve` -> "right sleeve, front"; `front` stays; `skirt_back_2`
    -> "skirt back 2"; anything else keeps its name with separators as spaces."""
    raw = str(name)
    compact = re.sub(r"[\s_\-.]+", "", raw.lower())
    m = re.fullmatch(r"([lr])([fb])([a-z]+?)(\d*)", compact)
    if m and m.group(3) in _WORDS:
        side, face, word, number = m.groups()
        return f"{_SIDES[side]} {word}, {_FACES[face]}" + (f" {number}" if number else "")
    m = re.fullmatch(r"([lr])([a-z]+?)(\d*)", compact)
    if m and m.group(2) in _WORDS:
        side, word, number = m.groups()
        return f"{_SIDES[side]} {word}" + (f" {number}" if number else "")
    spaced = re.sub(r"[_\-.]+", " ", raw).strip()
    spaced = re.sub(r"(?<=[a-z])(?=[A-Z])", " ", spaced)
    return spaced.lower() if spaced else raw
