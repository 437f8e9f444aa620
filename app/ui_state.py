"""What the UI remembers between frames that is not part of the document: the active tool, the image pane's
zoom and pan, a drag in progress, the file dialog. Passed explicitly to each pane's draw function."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Optional

TOOLS = ("select", "box", "quad", "paint_garment", "paint_background", "neutral")
TOOL_LABELS = {"select": "Select", "box": "Box", "quad": "4 corners", "paint_garment": "Mask +",
               "paint_background": "Mask -", "neutral": "Neutral"}


@dataclass
class ImageView:
    zoom: float = 0.0                 # screen px per photo px; 0 = fit on next frame
    pan: list = field(default_factory=lambda: [0.0, 0.0])   # screen offset of the photo's top-left, px
    auto_fit: bool = True             # refit when the pane resizes, until the user zooms or pans
    fitted_area: tuple = (0.0, 0.0)
    origin: tuple = (0.0, 0.0)        # screen position of the canvas (last frame), for tests and tools


@dataclass
class Drag:
    kind: str = ""                    # 'box', 'corner', 'pan', 'stroke', 'orbit', 'pan3d', 'print'
    start: tuple = (0.0, 0.0)         # photo px (image pane) or screen px (viewport)
    corner: int = -1
    corners: Optional[list] = None    # the capture's corners while one is dragged
    points: list = field(default_factory=list)
    last: tuple = (0.0, 0.0)          # screen px of the mouse when the drag last moved

    def begin(self, kind: str, mouse) -> None:
        """Start a drag of this kind at the mouse (screen px)."""
        self.kind, self.start, self.last = kind, (float(mouse[0]), float(mouse[1])), (float(mouse[0]), float(mouse[1]))

    def step(self, mouse) -> tuple[float, float]:
        """How far the mouse moved since the drag last moved (screen px). Measured from the press, not from
        the frame before it, so a press after a jump of the cursor (a pen lifted and set down elsewhere, or a
        tap) does not turn the view by the jump."""
        dx, dy = float(mouse[0]) - self.last[0], float(mouse[1]) - self.last[1]
        self.last = (float(mouse[0]), float(mouse[1]))
        return dx, dy


@dataclass
class FileDialogState:
    open: bool = False
    purpose: str = ""                 # 'photo', 'garment', 'project_open', 'project_save', 'glb', 'texture_set'
    title: str = ""
    folder: str = ""
    name: str = ""
    extensions: tuple = ()
    pick_folder: bool = False
    error: str = ""


@dataclass(frozen=True)
class Underlay:
    """A texture drawn opaque over a screen rectangle before the UI: texture coordinates (u, v) at the
    rectangle's top-left and bottom-right corners, so a part of the texture, either way up, fills it."""
    texture: object                   # moderngl.Texture
    rect: tuple                       # x, y, w, h on screen
    uv_top_left: tuple
    uv_bottom_right: tuple


@dataclass
class UiState:
    tool: str = "select"
    capture_kind: str = "texture"
    show_mask: bool = True
    brush_px: float = 18.0
    image: ImageView = field(default_factory=ImageView)
    drag: Drag = field(default_factory=Drag)
    viewport_drag: Drag = field(default_factory=Drag)
    quad_points: list = field(default_factory=list)
    viewport_rect: tuple = (0.0, 0.0, 0.0, 0.0)   # x, y, w, h on screen (last frame)
    # This frame's images drawn straight into the window under the UI, opaque (AppWindow.end_frame): the
    # docked 3D view and photo. A pane that floats shows its image in the UI instead.
    underlays: list = field(default_factory=list)      # of Underlay
    docked_panes: dict = field(default_factory=dict)   # pane name -> docked last frame (app.ui_pane)
    panes_without_background: dict = field(default_factory=dict)   # pane name -> this frame's pane paints none
    place_print: bool = False         # viewport clicks move the selected print there
    dialog: FileDialogState = field(default_factory=FileDialogState)
    export_mode: str = "auto"
    export_bake: int = 2048
    export_preset: str = "blender"
    export_bits: int = 8
    export_size: int = 1024                          # texture-set map size (0: the maps' own)
    export_format: str = "png"
    export_directx: bool = False
    show_demo: bool = False
    fps: float = 0.0
    quit_requested: bool = False
    # The "save changes first?" question is showing, before this ("closing", "opening another project"): what
    # then happens waits in DesktopApp until the answer (and, for Save on an untitled project, the save).
    unsaved_question: str = ""
