"""What an export returns, and the error it raises."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path


class ExportError(ValueError):
    """An export that cannot be done; the message says why and what to do instead."""


@dataclass
class ExportReport:
    path: Path                   # the .glb file, or the texture-set folder
    mode: str                    # 'transform' / 'baked' for GLB, the preset for a texture set
    panels: int
    bytes: int                   # size of everything written
    warnings: list[str] = field(default_factory=list)
    files: list[Path] = field(default_factory=list)
