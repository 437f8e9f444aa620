"""The train/test split config (splits.json beside this file): which garments, materials, environment maps
and seed ranges each split may use. Checked on load so a test pair can never share any of them with training."""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

SPLITS_FILE = Path(__file__).with_name("splits.json")
SPLIT_NAMES = ("train", "test")
DEFAULT_DATA_ROOT = Path(__file__).resolve().parents[2] / "assets" / "synth_data"   # bundled with the project


@dataclass(frozen=True)
class GarmentSource:
    path: Path
    units: float | None = None

    @property
    def name(self) -> str:
        return self.path.stem


@dataclass(frozen=True)
class Split:
    name: str
    garments: tuple[GarmentSource, ...]
    pbr_materials: tuple[Path, ...]
    albedo_only: tuple[Path, ...]
    procedural_seeds: tuple[int, int]       # [start, stop)
    print_seeds: tuple[int, int]
    environments: tuple[Path, ...]


class SplitError(ValueError):
    pass


def load_split(name: str, data_root: str | Path | None = None, config: str | Path = SPLITS_FILE) -> Split:
    if name not in SPLIT_NAMES:
        raise SplitError(f"unknown split '{name}' (choose from {', '.join(SPLIT_NAMES)})")
    root = Path(data_root) if data_root else DEFAULT_DATA_ROOT
    if not root.is_dir():
        raise SplitError(f"data root not found: {root} (pass --data-root)")
    table = json.loads(Path(config).read_text())
    check_disjoint(table)

    def paths(key):
        out = tuple(root / p for p in table[key][name])
        missing = [str(p) for p in out if not p.exists()]
        if missing:
            raise SplitError(f"split '{name}' lists files that do not exist: {', '.join(missing)}")
        return out

    garments = tuple(GarmentSource(root / g["path"], g.get("units")) for g in table["garments"][name])
    missing = [str(g.path) for g in garments if not g.path.is_file()]
    if missing:
        raise SplitError(f"split '{name}' lists garments that do not exist: {', '.join(missing)}")
    return Split(name, garments, paths("pbr_materials"), paths("albedo_only"),
                 tuple(table["procedural_seeds"][name]), tuple(table["print_seeds"][name]), paths("environments"))


def check_disjoint(table: dict) -> None:
    """Raise if train and test share a garment, a material, an environment or a seed range."""
    for key in ("pbr_materials", "albedo_only", "environments"):
        shared = set(table[key]["train"]) & set(table[key]["test"])
        if shared:
            raise SplitError(f"train and test share {key}: {sorted(shared)}")
    train_g = {g["path"] for g in table["garments"]["train"]}
    test_g = {g["path"] for g in table["garments"]["test"]}
    if train_g & test_g:
        raise SplitError(f"train and test share garments: {sorted(train_g & test_g)}")
    for key in ("procedural_seeds", "print_seeds"):
        (a0, a1), (b0, b1) = table[key]["train"], table[key]["test"]
        if a0 < b1 and b0 < a1:
            raise SplitError(f"train and test {key} ranges overlap: {table[key]}")
