"""The document a designer edits: its photos, their captures, the materials they became, the garment's panels
with their tiling and prints, and the view. Plain dataclasses that round-trip through JSON, so undo, autosave
and project files all work on one small dict; pixels live apart, in a ResultStore keyed by capture and run."""

from __future__ import annotations

import copy
from dataclasses import asdict, dataclass, field
from typing import Optional

from inference.extraction import KINDS  # 'texture', 'print'

from .document_schema import BACKGROUNDS, check_document  # noqa: F401  (BACKGROUNDS: the view's modes)


@dataclass
class CaptureSettings:
    """How a capture is turned into a material (the inference ExtractOptions the user can change)."""
    backend: str = "analytic"
    seed: int = 0
    samples: int = 3
    steps: int = 20
    guidance: float = 1.5
    checkpoint: str = ""                       # the official backend's diffusers folder
    pbr_estimator: str = "auto"                # inference PBR_ESTIMATORS: auto, analytic, compact
    delighting: str = "auto"                   # inference DELIGHTINGS: auto (learned where installed), analytic, learned


@dataclass
class Capture:
    """A region of the photo (four corners in photo pixels, TL TR BR BL) and the material made from it."""
    id: str
    name: str
    kind: str = "texture"
    corners: list = field(default_factory=list)     # [[x, y]] * 4
    quad: bool = False                               # drawn as a perspective quad (else a box)
    settings: CaptureSettings = field(default_factory=CaptureSettings)
    run: int = 0                                     # which ResultStore entry holds its pixels (0 = none yet)
    status: str = "new"                              # new | queued | running | done | failed | cancelled
    message: str = ""
    chosen: int = 0                                  # the candidate sample the user picked
    normal_strength: float = 1.0
    roughness_offset: float = 0.0
    scale_cm: Optional[list] = None                  # [width, height, sigma] suggested from the photo
    scale_method: str = ""
    photo_id: str = ""                               # the photo it was drawn on (Document.photo_id; '' = any)

    def box(self) -> tuple[float, float, float, float]:
        xs = [p[0] for p in self.corners]
        ys = [p[1] for p in self.corners]
        return min(xs), min(ys), max(xs) - min(xs), max(ys) - min(ys)


@dataclass
class PrintPlacement:
    """A print capture placed on a panel, in the panel's centimetre space (renderer.material.PrintDecal)."""
    capture_id: str
    center_cm: list = field(default_factory=lambda: [0.0, 0.0])
    width_cm: float = 12.0
    angle_deg: float = 0.0
    opacity: float = 1.0


@dataclass
class PanelTiling:
    width_cm: float = 8.0
    height_cm: float = 8.0
    linked: bool = True
    angle_deg: float = 0.0
    offset_cm: list = field(default_factory=lambda: [0.0, 0.0])


@dataclass
class PanelState:
    """Which material a panel wears (a capture id; '' = the garment's default fabric), its tiling and prints."""
    material: str = ""
    tiling: PanelTiling = field(default_factory=PanelTiling)
    prints: list = field(default_factory=list)       # [PrintPlacement]


@dataclass
class ViewState:
    environment: str = "studio_small_03"
    rotation_deg: float = 0.0
    env_exposure: float = 0.0
    exposure: float = 0.0
    background: str = "blurred"                       # one of BACKGROUNDS
    turntable: bool = False
    tone_mapper: str = "neutral"                      # renderer TONE_MAPPERS; "none" is a camera's Standard view
    white_balance: list = field(default_factory=lambda: [1.0, 1.0, 1.0])   # the camera's linear RGB gains


@dataclass
class MaskStrokes:
    """GrabCut refine strokes in photo pixels: each {"points": [[x, y], ...], "radius": r, "foreground": bool}."""
    strokes: list = field(default_factory=list)


@dataclass
class PhotoRef:
    """One photo of the project: its file and its content hash (captures name their photo by it). `strokes`
    keeps the photo's mask strokes while another photo is open (the open photo's are Document.strokes).
    `neutral`: the linear RGB of the grey or white the designer picked in it (the light's colour; empty: none):
    its captures are made from the photo white balanced by it."""
    id: str
    path: str                                         # file name inside the project (or an absolute path)
    strokes: list = field(default_factory=list)
    neutral: list = field(default_factory=list)

    @property
    def name(self) -> str:
        return self.path.replace("\\", "/").rsplit("/", 1)[-1]


@dataclass
class Document:
    photo: str = ""                                   # the open photo: file name inside the project (or absolute)
    photo_id: str = ""                                # the open photo's content hash: which captures were made on it
    photos: list = field(default_factory=list)        # [PhotoRef]: every photo of the project, the open one too
    garment: str = ""                                 # '' = the bundled default
    garment_width_cm: float = 0.0                     # 0 = the default (inference.tile_scale)
    captures: list = field(default_factory=list)      # [Capture]
    panels: dict = field(default_factory=dict)        # panel name -> PanelState
    view: ViewState = field(default_factory=ViewState)
    strokes: MaskStrokes = field(default_factory=MaskStrokes)
    next_capture: int = 1
    next_run: int = 1

    # ---- lookups -------------------------------------------------------------------------------------

    def capture(self, capture_id: str) -> Optional[Capture]:
        for c in self.captures:
            if c.id == capture_id:
                return c
        return None

    def on_current_photo(self, c: Capture) -> bool:
        """Whether the capture was drawn on the photo now open (captures from before photos were told apart
        count as on it)."""
        return not c.photo_id or not self.photo_id or c.photo_id == self.photo_id

    def photo_ref(self, photo_id: str) -> Optional[PhotoRef]:
        for p in self.photos:
            if p.id == photo_id:
                return p
        return None

    def captures_on(self, photo_id: str) -> list:
        return [c for c in self.captures if c.photo_id == photo_id]

    def show_photo(self, ref: PhotoRef) -> None:
        """Make `ref` the open photo (added to the project if new): the open photo's strokes are kept in its
        PhotoRef and the new one's come back."""
        current = self.photo_ref(self.photo_id)
        if current is not None:
            current.strokes = copy.deepcopy(self.strokes.strokes)
        if self.photo_ref(ref.id) is None:
            self.photos.append(ref)
        self.photo, self.photo_id = ref.path, ref.id
        self.strokes = MaskStrokes(copy.deepcopy(ref.strokes))

    def claim_unassigned(self, photo_id: str) -> None:
        """A document from before projects told their photos apart names its one photo without an id, and its
        captures with none: they belong to that photo, whose content hash is photo_id."""
        ref = self.photo_ref(self.photo_id)
        if not self.photo_id:
            self.photo_id = photo_id
        if ref is not None and not ref.id:
            ref.id = photo_id
        for c in self.captures:
            if not c.photo_id:
                c.photo_id = self.photo_id

    def remove_photo(self, photo_id: str) -> None:
        """Drop a photo and the captures drawn on it; the open photo becomes the next one (or none)."""
        for c in self.captures_on(photo_id):
            self.remove_capture(c.id)
        index = next((i for i, p in enumerate(self.photos) if p.id == photo_id), None)
        if index is None:
            return
        self.photos.pop(index)
        if self.photo_id == photo_id:
            self.photo, self.photo_id, self.strokes = "", "", MaskStrokes()
            if self.photos:
                self.show_photo(self.photos[min(index, len(self.photos) - 1)])

    def panel(self, name: str) -> PanelState:
        if name not in self.panels:
            self.panels[name] = PanelState()
        return self.panels[name]

    def new_capture(self, kind: str, corners, quad: bool, settings: CaptureSettings | None = None) -> Capture:
        if kind not in KINDS:
            raise ValueError(f"unknown capture kind '{kind}' (texture or print)")
        n = self.next_capture
        self.next_capture += 1
        c = Capture(id=f"c{n}", name=f"{'Fabric' if kind == 'texture' else 'Print'} {n}", kind=kind,
                    corners=[[float(x), float(y)] for x, y in corners], quad=quad,
                    settings=copy.deepcopy(settings) if settings else CaptureSettings(), photo_id=self.photo_id)
        self.captures.append(c)
        return c

    def remove_capture(self, capture_id: str) -> None:
        self.captures = [c for c in self.captures if c.id != capture_id]
        for p in self.panels.values():
            if p.material == capture_id:
                p.material = ""
            p.prints = [pr for pr in p.prints if pr.capture_id != capture_id]

    # ---- JSON ----------------------------------------------------------------------------------------

    def to_dict(self) -> dict:
        return asdict(self)

    @staticmethod
    def from_dict(d: dict) -> "Document":
        """Build from saved JSON; unknown keys are ignored and missing ones take defaults, so older and newer
        project files both open. The values present are checked first (document_schema: DocumentError names
        the bad field). The input is copied, never shared."""
        check_document(d)
        d = copy.deepcopy(d)

        def make(cls, values):
            if not isinstance(values, dict):
                return cls()
            names = cls.__dataclass_fields__
            return cls(**{k: v for k, v in values.items() if k in names})

        doc = make(Document, {k: v for k, v in d.items()
                              if k not in ("captures", "panels", "view", "strokes", "photos")})
        doc.photos = [PhotoRef(id=str(p.get("id", "")), path=str(p.get("path", "")),
                               strokes=list(p.get("strokes") or []),
                               neutral=[float(v) for v in (p.get("neutral") or [])])
                      for p in (d.get("photos") or []) if isinstance(p, dict)]
        if doc.photo and doc.photo_ref(doc.photo_id) is None:
            # a file from before projects held several photos: its one photo is the open one
            doc.photos.insert(0, PhotoRef(id=doc.photo_id, path=doc.photo))
        doc.view = make(ViewState, d.get("view"))
        doc.strokes = make(MaskStrokes, d.get("strokes"))
        doc.captures = []
        for cd in d.get("captures") or []:
            if not isinstance(cd, dict):
                raise ValueError(f"a capture entry is not an object: {cd!r:.40}")
            c = make(Capture, {k: v for k, v in cd.items() if k != "settings"})
            c.settings = make(CaptureSettings, cd.get("settings"))
            doc.captures.append(c)
        doc.panels = {}
        for name, pd in (d.get("panels") or {}).items():
            if not isinstance(pd, dict):
                raise ValueError(f"panel '{name}' is not an object")
            p = make(PanelState, {k: v for k, v in pd.items() if k not in ("tiling", "prints")})
            p.tiling = make(PanelTiling, pd.get("tiling"))
            p.prints = [make(PrintPlacement, pr) for pr in (pd.get("prints") or []) if isinstance(pr, dict)]
            doc.panels[name] = p
        return doc

    def copy(self) -> "Document":
        return copy.deepcopy(self)
