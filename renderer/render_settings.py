"""Per-frame render options as one typed dataclass (lights, background, display transform, debug views).
Unknown keys are rejected so a typo in a CLI flag or a saved document never passes silently."""

from __future__ import annotations

from dataclasses import dataclass, field, fields

TONE_MAPPERS = {"none": 0, "neutral": 1, "aces": 2}
BACKGROUNDS = {"color": 0, "environment": 1, "blurred": 2}
DEBUG_VIEWS = {"lit": 0, "albedo": 1, "normal": 2, "roughness": 3, "metallic": 4, "tiles": 5}
# Views drawn into several targets at once (GarmentRenderer.render_passes_u8): the shader's DEBUG_VIEW, and the
# views it writes, in the order of its targets.
PAIRED_VIEWS = {6: ("albedo", "tiles"), 7: ("lit", "albedo", "tiles")}
LIGHT_KINDS = {"none": 0, "directional": 1, "point": 2}


@dataclass
class PunctualLight:
    kind: str = "none"                          # 'none', 'directional' or 'point'
    direction: tuple[float, float, float] = (0.0, -1.0, 0.0)   # where a directional light travels
    position: tuple[float, float, float] = (0.0, 1.0, 0.0)
    color: tuple[float, float, float] = (1.0, 1.0, 1.0)
    intensity: float = 3.0                      # irradiance (directional) or at 1 m (point), linear


@dataclass
class RenderSettings:
    exposure: float = 0.0                       # display exposure, stops
    # A camera's white balance: linear gains per channel before the tone mapper, on everything the view
    # shows (a photo white-balanced after it was taken is matched by the same gains)
    white_balance: tuple[float, float, float] = (1.0, 1.0, 1.0)
    tone_mapper: str = "neutral"                # Khronos PBR Neutral keeps fabric colours faithful
    encode_srgb: bool = True
    env_rotation_deg: float = 0.0
    env_exposure: float = 0.0                   # environment intensity, stops
    ibl: bool = True
    multiple_scattering: bool = True
    background: str = "blurred"
    background_blur: float = 0.4
    background_color: tuple[float, float, float] = (0.18, 0.18, 0.18)   # linear
    light: PunctualLight = field(default_factory=PunctualLight)
    debug_view: str = "lit"
    highlight_panel: int = -1                   # the panel drawn outlined (the app's picked one), -1 for none

    def __post_init__(self):
        for name, table in (("tone_mapper", TONE_MAPPERS), ("background", BACKGROUNDS),
                            ("debug_view", DEBUG_VIEWS)):
            if getattr(self, name) not in table:
                raise ValueError(f"{name} must be one of {', '.join(table)}, not '{getattr(self, name)}'")
        try:
            wb = tuple(float(g) for g in self.white_balance if not isinstance(g, bool))
        except (TypeError, ValueError):
            wb = ()
        if len(wb) != 3 or not all(0.0 < g < 100.0 for g in wb):
            raise ValueError(f"white_balance must be three positive gains, not {self.white_balance!r}")
        self.white_balance = wb
        if self.light.kind not in LIGHT_KINDS:
            raise ValueError(f"light kind must be one of {', '.join(LIGHT_KINDS)}, not '{self.light.kind}'")

    @classmethod
    def from_dict(cls, values: dict) -> "RenderSettings":
        known = {f.name for f in fields(cls)}
        unknown = set(values) - known
        if unknown:
            raise ValueError(f"unknown render settings: {', '.join(sorted(unknown))} (known: {', '.join(sorted(known))})")
        values = dict(values)
        if isinstance(values.get("light"), dict):
            values["light"] = PunctualLight(**values["light"])
        return cls(**values)


def linear_measurement_settings(**overrides) -> RenderSettings:
    """Radiance straight out: no tone mapping, no sRGB, no exposure (tests and reference comparisons)."""
    base = dict(tone_mapper="none", encode_srgb=False, background="color", background_color=(0.0, 0.0, 0.0))
    base.update(overrides)
    return RenderSettings(**base)
