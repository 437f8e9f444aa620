"""Where the bundled defaults live (assets/ at the repository root), so every command has a garment, a
material and environments to show on a fresh clone with nothing downloaded."""

from __future__ import annotations

from pathlib import Path

from .garment import SUPPORTED_SUFFIXES

ASSETS_DIR = Path(__file__).resolve().parent.parent / "assets"
DEFAULT_GARMENT = ASSETS_DIR / "garments" / "gpg_tee" / "tee_sim.obj"
DEFAULT_MATERIAL = ASSETS_DIR / "materials" / "Fabric048"
DEFAULT_ENVIRONMENT = ASSETS_DIR / "hdri" / "studio_small_03_1k.hdr"
DEFAULT_TILE_CM = (8.0, 8.0)


def bundled_garments() -> list[Path]:
    return sorted(p for p in (ASSETS_DIR / "garments").glob("*/*") if p.suffix.lower() in SUPPORTED_SUFFIXES)


def bundled_environments() -> list[Path]:
    return sorted(p for p in (ASSETS_DIR / "hdri").iterdir() if p.suffix.lower() in (".hdr", ".exr"))


def resolve_environment(name_or_path: str) -> Path:
    """A path, or the name of a bundled environment ('venice_sunset' finds venice_sunset_1k.hdr)."""
    p = Path(name_or_path)
    if p.exists():
        return p
    for env in bundled_environments():
        if env.stem == name_or_path or env.stem.startswith(name_or_path):
            return env
    names = ", ".join(e.stem for e in bundled_environments())
    raise FileNotFoundError(f"environment '{name_or_path}' is neither a file nor a bundled one ({names})")
