"""What each candidate tile of an extraction is, in a designer's words, from the details the backend returned:
the app shows it on the sample's tooltip and the CLI prints it, so that a whole-crop sample offered for a
repeat larger than the one found (a gingham's over-check) reads as that, not as a third guess."""

from __future__ import annotations


def candidate_notes(info: dict) -> list[str]:
    """One line per candidate (info: ExtractionResult.info); an empty list where the backend says nothing."""
    per = info.get("candidates") or []
    sizes = info.get("candidate_tile_cm") or []
    method = info.get("method")
    notes = []
    for k, extra in enumerate(per):
        extra = extra if isinstance(extra, dict) else {}
        if extra.get("woven") is not None:
            note = ("the crop's warp and weft straightened: a woven check rebuilt from its stripes across and "
                    "along, the folds' bends taken out")
        elif extra.get("method") == "periodic":
            note = "the whole crop made tileable"
            if method == "lattice":
                note += ": for a repeat larger than the one found (an over-check the crop holds less than twice)"
            elif info.get("striped"):
                note += ": striped, but no repeat of the stripes was found (a larger box may give straight stripes)"
            if extra.get("surround"):
                note += "; its edges joined with the fabric past the box"
        elif "periods" in extra:
            m, n = (int(v) for v in extra["periods"])
            note = "one repeat of the pattern" if (m, n) == (1, 1) else f"{m} x {n} repeats of the pattern"
            if k and any(abs(float(p)) > 1e-6 for p in extra.get("phase", ())):
                note += ", cut at another phase"
            if extra.get("repeat_from_centre"):
                note += ", found in the crop's centre (folds bend it nearer the edges)"
        elif method == "stripes":
            note = "one repeat of the stripes" + (", at another phase" if any(extra.get("roll", ())) else "")
        elif "cut_ratio" in extra or method == "quilting":
            note = "patches of the crop quilted into a tile (no repeat found)"
        else:
            note = str(extra.get("method") or method or "sample")
        if k < len(sizes) and sizes[k]:
            width, height = float(sizes[k][0]), float(sizes[k][1])
            note += f"; about {width:.3g} x {height:.3g} cm"
        notes.append(note)
    return notes
