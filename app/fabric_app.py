"""The app: one document, its undo history and pixels, the worker thread, the garment renderer, and every
action a designer can take (the UI's buttons and the tests call the same methods). Only the main thread
calls in here; results from the worker arrive through `poll_jobs` once per frame, and a project opened in the
background (`open_project(wait=False)`) is read on its own thread and applied by `update`."""

from __future__ import annotations

import json
import threading
import time
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Callable, Optional

import numpy as np

from inference.extraction import ExtractionError, ExtractOptions
from inference.garment_profile import garment_profile
from inference.region import Region
from renderer.assets import ASSETS_DIR, DEFAULT_GARMENT, DEFAULT_MATERIAL, DEFAULT_TILE_CM, bundled_environments
from renderer.environment import load_environment
from renderer.garment import SUPPORTED_SUFFIXES, Garment, load_garment
from renderer.material import Material, PanelLook
from renderer.render_settings import TONE_MAPPERS, RenderSettings
from renderer.scene_renderer import GarmentRenderer
from renderer.texture_set import load_texture_set

from .document import (BACKGROUNDS, Capture, CaptureSettings, Document, PanelState, PanelTiling, PhotoRef,
                       PrintPlacement)
from .history import History
from .jobs import Job, JobOutcome, Worker, threads_beside_the_ui
from .results import ResultStore, RunResult
from .scene_looks import SceneLooks
from .viewport import OrbitView

SAMPLE_PHOTO = ASSETS_DIR / "photos" / "sample_tee_check.png"
PHOTO_EXTENSIONS = (".png", ".jpg", ".jpeg", ".tif", ".tiff", ".exr", ".hdr", ".webp", ".bmp")
GARMENT_EXTENSIONS = SUPPORTED_SUFFIXES


DEFAULT_PRINT_WIDTH_CM = 12.0


@dataclass
class Message:
    text: str
    level: str = "info"          # 'info', 'warning', 'error'
    time: float = field(default_factory=time.monotonic)


@dataclass
class Selection:
    capture: str = ""            # capture id
    panel: str = ""              # panel name
    print_index: int = -1        # index into the selected panel's prints


def resolve_in(path: str, folder: Optional[Path]) -> str:
    """A relative path names a file in `folder` when there is one there; otherwise it stays as it is."""
    p = Path(path)
    if not p.is_absolute() and folder is not None and (folder / p).exists():
        return str(folder / p)
    return str(p)


@dataclass
class ProjectRead:
    """Everything opening a project reads from disk: the document, its runs' pixels, the decoded photo and
    the parsed garment. read_project_files makes one without touching the app, GL or imgui, so it runs on
    any thread; FabricApp.adopt then makes it current on the main thread in one step. A photo or garment
    that cannot be read does not stop the open (as when the app loads them itself): its message is kept."""
    folder: Path
    doc: Document
    store: ResultStore
    photo: Optional[np.ndarray] = None
    photo_error: str = ""
    garment: Optional[Garment] = None
    garment_error: str = ""


def read_project_files(folder: str | Path) -> ProjectRead:
    """Read, validate and decode a project folder. Raises ProjectError (or OSError) when it cannot be opened."""
    from inference.pipeline import load_photo
    from .project_files import read_project
    folder = Path(folder)
    doc, store = read_project(folder)
    read = ProjectRead(folder, doc, store)
    if doc.photo:
        try:
            read.photo = load_photo(resolve_in(doc.photo, folder))
        except (ExtractionError, OSError, ValueError) as exc:
            read.photo_error = str(exc)
    try:
        read.garment = load_garment(resolve_in(doc.garment, folder) if doc.garment else DEFAULT_GARMENT)
    except (ValueError, OSError) as exc:
        read.garment_error = str(exc)
    return read


class ProjectOpening:
    """One project being read on its own thread. Not on the Worker: that runs the models one job at a time,
    so an open would wait behind an extraction, and making the opened document current cancels its jobs."""

    def __init__(self, folder: Path, on_opened: Optional[Callable[[], None]] = None):
        self.folder = folder
        self.on_opened = on_opened
        self.started = time.monotonic()
        self.result: Optional[ProjectRead] = None
        self.error = ""
        self.done = threading.Event()
        self._thread: Optional[threading.Thread] = None

    def start(self) -> None:
        self._thread = threading.Thread(target=self.run, name="fabricdiffusion-open-project", daemon=True)
        self._thread.start()

    def run(self) -> None:
        from .project_files import ProjectError
        try:
            self.result = read_project_files(self.folder)
        except (ProjectError, OSError) as exc:
            self.error = str(exc) or type(exc).__name__
        except Exception as exc:  # a bug in a reader must not leave the app opening forever
            self.error = f"{type(exc).__name__}: {exc}"
        finally:
            self.done.set()


SETTLE_S = 0.25              # a still view is drawn in full this long after its last change
MOVING_SCALE = 0.5           # the viewport's resolution while the view moves (a quarter of the shading)
RESULT_BANDS = 6             # a result's fast frame is drawn over this many frames after the one it arrives in
SETTLE_BANDS = 12            # the full-quality (multisampled) frame is drawn over this many frames
HOT_RUNS = 8                 # runs kept in memory besides the shown ones (the rest wait in the spill)
PREVIEW_CROP_PX = 160        # the live preview flattens the dragged region at most this large


@dataclass
class LivePreview:
    """The analytic flatten of the region being dragged, at reduced resolution."""
    texture: np.ndarray
    method: str
    seconds: float
    arrived: float           # time.monotonic() when it arrived
    version: int


def white_balance_gains(values) -> tuple[float, float, float]:
    """The view's white balance as three gains, neutral where the document holds something else."""
    try:
        gains = tuple(float(g) for g in values)
    except (TypeError, ValueError):
        return (1.0, 1.0, 1.0)
    return gains if len(gains) == 3 and all(0.0 < g < 100.0 for g in gains) else (1.0, 1.0, 1.0)


@dataclass
class _Bands:
    """A viewport image drawn in bands, one a frame: the view it shows, how many bands, the next one."""
    signature: tuple
    count: int
    multisample: bool
    next: int = 0


class FabricApp:
    def __init__(self, ctx, viewport_size=(800, 640), samples: int = 4, state_dir: Path | None = None):
        self.ctx = ctx
        self.doc = Document()
        self.history = History(self.doc.to_dict())
        self.store = ResultStore()
        self._spill = None                               # RunSpill once use_spill_folder is called
        self._settle_at = 0.0                            # when the fast viewport frame is redrawn in full
        self.worker = Worker()
        self.worker.thread_limit = threads_beside_the_ui()
        self.selection = Selection()
        self.messages: list[Message] = []
        self.view = OrbitView()
        self.project_folder: Optional[Path] = None
        self.state_dir = state_dir
        self.photo: Optional[np.ndarray] = None          # HxWx3 float32 sRGB
        self.photo_version = 0                           # bumps when the photo pixels change (UI re-uploads)
        self.mask: Optional[np.ndarray] = None           # HxW bool garment mask
        self._fresh_previews: Optional[RunResult] = None  # the newest run, whose previews wait to be shown
        self.mask_version = 0
        self.environments = bundled_environments()
        self._env_cache: dict[str, object] = {}
        self._loaded_env = ""
        self.renderer = GarmentRenderer(ctx, *viewport_size, samples=samples, output_dtype="f1")
        self.renderer.lazy_mipmaps = True       # a new material's mipmaps wait for the full-quality frame
        default = load_texture_set(DEFAULT_MATERIAL, max_size=1024)
        default.name = "Fabric048 (bundled)"
        self.looks = SceneLooks(default)
        self.garment: Optional[Garment] = None
        self._bounds_of, self._bounds = None, None       # camera(): the garment's bounds, per positions array
        self.garment_profile = None          # its silhouette profile, for the tile size (inference.garment_profile)
        self.render_count = 0
        self.saved_listeners: list = []               # called after a save or an open (the autosaver resets)
        self._apply_scale_when_ready = ""   # the sample's capture: its tile size goes on the panels when done
        self._sample_edits = -1             # history.edits when the sample was loaded, until it has settled
        self.epoch = 0            # bumps when another document's pixels replace these (open, recover)
        self._run_counter = 1     # run numbers never go back, not even when undo rolls doc.next_run back
        self._last_signature = None
        self._last_multisampled = True
        self._result_arrived = False      # a job's result was filed this frame (render_viewport draws it in bands)
        self._bands: Optional[_Bands] = None     # a view being drawn in bands, one a frame
        self.opening: Optional[ProjectOpening] = None    # a project being read in the background
        self._backend_reasons: dict = {}                 # (backend, kind, checkpoint) -> why it cannot run
        self.preview: Optional[LivePreview] = None      # the flatten of the region being dragged
        self._preview_signature = None
        self.previewing = False                          # a drag is on: the viewport wears the preview
        self.preview_capture: Optional[str] = None       # the capture whose corner is dragged (None: a new box)
        self._preview_material: Optional[tuple[int, Material]] = None   # (preview version, its material)
        self.set_garment_file("")

    # ---- messages and history ----------------------------------------------------------------------------

    def say(self, text: str, level: str = "info") -> None:
        self.messages.append(Message(text, level))
        del self.messages[:-50]

    def commit(self, label: str, merge_key: str | None = None) -> None:
        self.history.commit(self.doc, label, merge_key=merge_key)
        self.forget_unreachable_runs()

    def forget_unreachable_runs(self) -> None:
        """Free the pixels of runs that neither the document nor any state undo or redo reaches (a re-run
        capture's old results once the history has let go of them)."""
        held = {c.run for c in self.doc.captures if c.run}
        if len(self.store) > len(held):
            self.store.keep_only(self.history.referenced_runs() | held)

    def undo(self) -> None:
        doc = self.history.undo()
        if doc is not None:
            self._replace_document(doc)

    def redo(self) -> None:
        doc = self.history.redo()
        if doc is not None:
            self._replace_document(doc)

    def _replace_document(self, doc: Document) -> None:
        photo_changed = doc.photo != self.doc.photo
        garment_changed = doc.garment != self.doc.garment
        strokes_changed = doc.strokes != self.doc.strokes
        self.doc = doc
        if photo_changed:
            self._load_photo_pixels(doc.photo, clear_on_failure=True)
        elif strokes_changed:
            self.refresh_mask()
        if garment_changed:
            self._load_garment(doc.garment)
        if self.selection.capture and doc.capture(self.selection.capture) is None:
            self.selection.capture = ""

    # ---- photo and mask ----------------------------------------------------------------------------------

    def open_photo(self, path: str | Path) -> bool:
        """Add a photo to the project and show it (a photo already in the project is shown again)."""
        from .project_files import file_identity
        path = Path(path)
        pixels = self._read_photo(str(path))
        if pixels is None:
            return False
        photo_id = file_identity(path)
        if self.doc.photo_ref(photo_id) is not None:
            return self.switch_photo(photo_id)
        self.doc.show_photo(PhotoRef(photo_id, str(path)))
        self._show_photo(pixels)
        self.commit(f"Open photo {path.name}")
        return True

    def switch_photo(self, photo_id: str) -> bool:
        """Show another photo of the project: only its captures are drawn, and new ones are made on it."""
        ref = self.doc.photo_ref(photo_id)
        if ref is None:
            return False
        if ref.id == self.doc.photo_id and self.photo is not None:
            return True
        pixels = self._read_photo(ref.path)
        if pixels is None:
            return False
        self.doc.show_photo(ref)
        self._show_photo(pixels)
        c = self.doc.capture(self.selection.capture)
        if c is not None and not self.doc.on_current_photo(c):
            self.selection.capture = ""
        self.commit(f"Show photo {ref.name}")
        return True

    def pick_neutral(self, x: float, y: float) -> bool:
        """The open photo's neutral: the colour of the grey or white at photo pixel (x, y), which is the light's.
        The photo's captures are made again from the photo white balanced by it (one undo step)."""
        from inference.white_balance import neutral_at, neutral_gains
        ref = self.doc.photo_ref(self.doc.photo_id)
        if self.photo is None or ref is None:
            return False
        try:
            neutral = neutral_at(self.photo, x, y)
            neutral_gains(neutral)
        except ExtractionError as exc:
            self.say(f"Neutral: {exc}", "error")
            return False
        ref.neutral = [round(float(v), 6) for v in neutral]
        self._rerun_photo_captures(ref.id)
        self.commit(f"Pick neutral in {ref.name}")
        return True

    def clear_neutral(self) -> None:
        """The open photo's captures made from its colours as they are again."""
        ref = self.doc.photo_ref(self.doc.photo_id)
        if ref is None or not ref.neutral:
            return
        ref.neutral = []
        self._rerun_photo_captures(ref.id)
        self.commit(f"Clear neutral of {ref.name}")

    def photo_neutral(self, photo_id: str) -> Optional[tuple]:
        """The neutral picked in a photo of the project, or None."""
        ref = self.doc.photo_ref(photo_id)
        return tuple(ref.neutral) if ref is not None and len(ref.neutral) == 3 else None

    def _rerun_photo_captures(self, photo_id: str) -> None:
        for c in self.doc.captures:
            if (c.photo_id or self.doc.photo_id) == photo_id and c.status != "new":
                self._queue_extraction(c)

    def remove_photo(self, photo_id: str) -> None:
        """Take a photo out of the project with the captures drawn on it (one undo step)."""
        ref = self.doc.photo_ref(photo_id)
        if ref is None:
            return
        dropped = {c.id for c in self.doc.captures_on(photo_id)}
        was_open = photo_id == self.doc.photo_id
        self.worker.cancel(lambda j: j.key.get("capture") in dropped)
        self.doc.remove_photo(photo_id)
        if self.selection.capture and self.doc.capture(self.selection.capture) is None:
            self.selection.capture = ""
        if was_open:
            self._load_photo_pixels(self.doc.photo, clear_on_failure=True)
        self.commit(f"Remove photo {ref.name}" + (f" and its {len(dropped)} capture(s)" if dropped else ""))

    def _read_photo(self, path: str) -> Optional[np.ndarray]:
        """The photo's pixels, or None with the reason said."""
        from inference.pipeline import load_photo
        try:
            return load_photo(self.resolve_path(path))
        except (ExtractionError, OSError, ValueError) as exc:
            self.say(f"Could not open the photo: {exc}", "error")
            return None

    def _load_photo_pixels(self, path: str, clear_on_failure: bool = False) -> bool:
        from inference.pipeline import load_photo
        if not path:
            self._show_photo(None)
            return True
        try:
            pixels = load_photo(self.resolve_path(path))
        except (ExtractionError, OSError, ValueError) as exc:
            self._photo_failed(str(exc), clear_on_failure)
            return False
        self._show_photo(pixels)
        return True

    def _show_photo(self, pixels: Optional[np.ndarray]) -> None:
        """These pixels (or none) are the photo now; its mask is made again from them."""
        self.photo, self.mask = pixels, None
        self.photo_version += 1
        self.mask_version += 1
        self.refresh_mask()

    def _photo_failed(self, message: str, clear_on_failure: bool) -> None:
        self.say(f"Could not open the photo: {message}", "error")
        if clear_on_failure:     # the document names another photo now: never show (or cut) the old one
            self._show_photo(None)

    def resolve_path(self, path: str) -> str:
        return resolve_in(path, self.project_folder)

    def refresh_mask(self) -> None:
        """Re-run GrabCut (with the refine strokes) on the worker thread."""
        if self.photo is None:
            return
        from inference.segmentation import garment_mask
        image = self.photo
        strokes = [([tuple(p) for p in s["points"]], float(s["radius"]), bool(s["foreground"]))
                   for s in self.doc.strokes.strokes]
        version = self.photo_version
        self.worker.cancel(lambda j: j.kind == "mask")
        self.worker.submit(Job("mask", "Garment mask", lambda progress, cancel: garment_mask(image, strokes=strokes),
                               key={"photo_version": version, "epoch": self.epoch}))

    def add_stroke(self, points, radius: float, foreground: bool) -> None:
        self.doc.strokes.strokes.append({"points": [[float(x), float(y)] for x, y in points],
                                         "radius": float(radius), "foreground": bool(foreground)})
        self.commit("Refine mask")
        self.refresh_mask()

    def clear_strokes(self) -> None:
        if self.doc.strokes.strokes:
            self.doc.strokes.strokes = []
            self.commit("Clear mask strokes")
            self.refresh_mask()

    # ---- captures ----------------------------------------------------------------------------------------

    def add_capture(self, kind: str, corners, quad: bool = False, settings: CaptureSettings | None = None,
                    run: bool = True) -> Optional[Capture]:
        if self.photo is None:
            self.say("Open a photo first (File > Open photo, or drop one on the window).", "warning")
            return None
        corners = [[float(x), float(y)] for x, y in corners]
        try:
            region = self._region(corners, quad)
            if not quad:
                region, note = region.clipped_to(self.photo.shape[1], self.photo.shape[0])
                if note:
                    self.say(note, "warning")
                corners = [[float(x), float(y)] for x, y in region.corners()]
            region.validate(self.photo.shape[1], self.photo.shape[0])
        except ExtractionError as exc:
            self.say(f"That region cannot be captured: {exc}", "error")
            return None
        capture = self.doc.new_capture(kind, corners, quad, settings)
        self.selection.capture = capture.id
        if run:
            self._queue_extraction(capture)
        self.commit(f"Capture {capture.name}")
        return capture

    @staticmethod
    def _region(corners, quad: bool) -> Region:
        if quad:
            return Region.from_quad(corners)
        xs, ys = [p[0] for p in corners], [p[1] for p in corners]
        return Region.box(min(xs), min(ys), max(xs) - min(xs), max(ys) - min(ys))

    def move_capture(self, capture_id: str, corners, quad: Optional[bool] = None) -> None:
        c = self.doc.capture(capture_id)
        if c is None:
            return
        c.corners = [[float(x), float(y)] for x, y in corners]
        if quad is not None:
            c.quad = quad
        self._queue_extraction(c)
        self.commit(f"Move {c.name}")

    def remove_capture(self, capture_id: str) -> None:
        c = self.doc.capture(capture_id)
        if c is None:
            return
        self.worker.cancel(lambda j: j.key.get("capture") == capture_id)
        self.doc.remove_capture(capture_id)
        if self.selection.capture == capture_id:
            self.selection.capture = ""
        self.commit(f"Delete {c.name}")

    def edit_capture(self, capture_id: str, merge_key: str | None = None, rerun: bool = False, **changes) -> None:
        c = self.doc.capture(capture_id)
        if c is None:
            return
        for name, value in changes.items():
            if name in CaptureSettings.__dataclass_fields__:
                setattr(c.settings, name, value)
            else:
                setattr(c, name, value)
        if rerun:
            self._queue_extraction(c)
        self.commit(f"Edit {c.name}", merge_key=merge_key)

    def run_capture(self, capture_id: str) -> None:
        c = self.doc.capture(capture_id)
        if c is not None:
            self._queue_extraction(c)
            self.commit(f"Run {c.name}")

    def cancel_capture(self, capture_id: str) -> None:
        if self.worker.cancel(lambda j: j.key.get("capture") == capture_id):
            self.say("Cancelling...")

    def _queue_extraction(self, c: Capture) -> None:
        photo_path = ""                              # set when the capture was drawn on a photo not shown now
        if not self.doc.on_current_photo(c):
            ref = self.doc.photo_ref(c.photo_id)
            if ref is None:
                c.status, c.message = "failed", "its photo is no longer in the project"
                self.say(f"{c.name}: its photo is no longer in the project; draw it again on an open photo.",
                         "error")
                return
            photo_path = self.resolve_path(ref.path)
        self.worker.cancel(lambda j: j.kind == "extract" and j.key.get("capture") == c.id)
        try:
            options = ExtractOptions(backend=c.settings.backend, kind=c.kind, samples=int(c.settings.samples),
                                     seed=int(c.settings.seed), steps=int(c.settings.steps),
                                     guidance=float(c.settings.guidance),
                                     checkpoint=c.settings.checkpoint or None, pbr=True,
                                     pbr_estimator=c.settings.pbr_estimator, delighting=c.settings.delighting,
                                     neutral=self.photo_neutral(c.photo_id or self.doc.photo_id))
            region = self._region(c.corners, c.quad)
        except ExtractionError as exc:
            c.status, c.message = "failed", str(exc)
            self.say(f"{c.name}: {exc}", "error")
            return
        run = max(self.doc.next_run, self._run_counter)
        self._run_counter = run + 1
        self.doc.next_run = run + 1
        photo, mask, width_cm = self.photo, self.mask, (self.doc.garment_width_cm or None)
        if photo_path:
            photo = mask = None                      # read (and segmented) on the worker, from its own photo
        # The garment in hand gives the tile size, unless the user typed the garment's width.
        profile = self.garment_profile if width_cm is None else None
        c.status, c.message = "queued", ""

        key = {"capture": c.id, "run": run, "options": options, "epoch": self.epoch}

        def work(progress, cancel):
            from inference.pipeline import extract, load_photo
            image = photo if not photo_path else load_photo(photo_path)
            result = extract(image, region, options, progress=progress, cancel=cancel, garment_mask=mask,
                             garment_width_cm=width_cm, garment_profile=profile)
            # The run as the document files it, and the pictures the Materials pane shows of it, made here:
            # the frame the result arrives in only files and uploads them.
            run_result = self._run_result(result, key)
            run_result.make_previews(int(result.chosen))
            return result, run_result

        self.worker.submit(Job("extract", f"{c.name}: {options.backend}", work, key=key))

    def backend_unavailable(self, name: str, kind: str, checkpoint: str = "") -> Optional[str]:
        """Why a backend cannot run this capture (None when it can), remembered per backend, kind and
        checkpoint folder: the Materials pane asks every frame, and the official check reads the disk."""
        key = (name, kind, checkpoint or "")
        if key not in self._backend_reasons:
            from inference.pipeline import backend_unavailable
            self._backend_reasons[key] = backend_unavailable(name, kind, checkpoint or None)
        return self._backend_reasons[key]

    def preview_region(self, corners, quad: bool = False, capture_id: Optional[str] = None) -> None:
        """While a box or a corner is dragged: a reduced-resolution analytic flatten of the region, run on the
        worker only when it is idle (a preview never delays a capture); the newest arrives as self.preview,
        and the viewport shows it on the panels that wear the capture (a new box: the picked panel, else all)
        until end_preview()."""
        self.previewing, self.preview_capture = True, capture_id
        self.worker.thread_limit = 1                 # the UI thread keeps a core while the user drags
        if self.photo is None or self.worker.busy:
            return
        signature = (tuple(tuple(round(float(v), 1) for v in q) for q in corners), bool(quad), self.photo_version)
        if signature == self._preview_signature:
            return
        try:
            region = self._region(corners, quad)
            region.validate(self.photo.shape[1], self.photo.shape[0])
        except ExtractionError:
            return
        self._preview_signature = signature
        photo, mask = self.photo, self.mask          # the mask: the preview in the same light as the result
        # Analytic delighting, and the crop closed on itself: the preview must answer within a frame or two,
        # with no model to load first and no second rectification of the photo around the box.
        options = ExtractOptions(backend="analytic", samples=1, pbr=False, max_crop_px=PREVIEW_CROP_PX,
                                 delighting="analytic", neutral=self.photo_neutral(self.doc.photo_id),
                                 fabric_beyond=False)

        def work(progress, cancel):
            from inference.pipeline import extract
            t = time.perf_counter()
            r = extract(photo, region, options, cancel=cancel, estimate_scale=False, garment_mask=mask)
            return r.texture, str(r.info.get("method", "")), time.perf_counter() - t

        self.worker.submit(Job("preview", "Live preview", work, key={"epoch": self.epoch}))

    def end_preview(self) -> None:
        """The drag ended: the viewport goes back to the document's looks (the capture's job is queued)."""
        self.previewing, self.preview_capture = False, None
        self.worker.thread_limit = threads_beside_the_ui()

    def _with_preview(self, looks: list) -> list:
        """The looks with the live preview on the panels it is meant for, at their tiling."""
        if not self.previewing or self.preview is None:
            return looks
        if self._preview_material is None or self._preview_material[0] != self.preview.version:
            self._preview_material = (self.preview.version, Material("live preview", self.preview.texture))
        material = self._preview_material[1]
        names = self.panel_names
        wearing = [i for i, n in enumerate(names) if self.preview_capture
                   and (self.doc.panels.get(n) or PanelState()).material == self.preview_capture]
        picked = [names.index(self.selection.panel)] if self.selection.panel in names else []
        targets = wearing or picked or range(len(names))
        out = list(looks)
        for i in targets:
            out[i] = PanelLook(material, looks[i].tiling, looks[i].prints)
        return out

    def choose_candidate(self, capture_id: str, index: int) -> None:
        c = self.doc.capture(capture_id)
        result = self.store.get(c.run) if c and c.run else None
        if result is None or not 0 <= index < len(result.candidates):
            return
        c.chosen = int(index)
        sizes = result.info.get("candidate_tile_cm")
        if isinstance(sizes, list) and index < len(sizes) and c.scale_cm:
            c.scale_cm = [float(v) for v in sizes[index]]     # each sample covers its own extent of the crop
        self.commit(f"Pick sample {index + 1} of {c.name}")
        if result.kind == "texture" and result.pbr_for(index) is None:
            self._queue_pbr(c, result, index)

    def _queue_pbr(self, c: Capture, result: RunResult, index: int) -> None:
        from inference.pipeline import estimate_pbr
        texture, white = result.candidates[index], result.info.get("photo_white")
        if not (isinstance(white, (int, float)) and not isinstance(white, bool) and 0.05 <= white <= 4.0):
            white = None                   # a run from before, or an info.json edited by hand: as the texture is
        try:
            options = ExtractOptions(backend=c.settings.backend, kind="texture",
                                     checkpoint=c.settings.checkpoint or None,
                                     pbr_estimator=c.settings.pbr_estimator)
        except ExtractionError as exc:
            self.say(f"{c.name}: {exc}", "error")
            return
        self.worker.submit(Job("pbr", f"{c.name}: PBR of sample {index + 1}",
                               lambda progress, cancel: estimate_pbr(texture, options, photo_white=white),
                               key={"capture": c.id, "run": c.run, "index": index, "epoch": self.epoch}))

    # ---- worker results ----------------------------------------------------------------------------------

    def poll_jobs(self) -> list[JobOutcome]:
        outcomes = self.worker.collect()
        # this frame's: a result of the open document (render_viewport draws it in bands)
        self._result_arrived = any(o.status == "done" and o.job.kind in ("extract", "pbr")
                                   and o.job.key.get("epoch", self.epoch) == self.epoch for o in outcomes)
        for o in outcomes:
            if o.job.key.get("epoch", self.epoch) != self.epoch:
                continue                          # a job of the document that was open before
            if o.job.kind == "mask":
                self._mask_arrived(o)
            elif o.job.kind == "extract":
                self._extraction_arrived(o)
            elif o.job.kind == "preview":
                if o.status == "done":
                    texture, method, seconds = o.result
                    self.preview = LivePreview(texture, method, seconds, time.monotonic(),
                                               (self.preview.version + 1) if self.preview else 1)
            elif o.job.kind == "pbr":
                if o.status == "done":
                    self.store.add_pbr(o.job.key["run"], o.job.key["index"], o.result)
                elif o.status == "failed":
                    self.say(f"PBR estimation failed: {o.message}", "error")
        self._running_status()
        return outcomes

    def _running_status(self) -> None:
        progress = self.worker.progress()
        if progress is not None:
            for c in self.doc.captures:
                if c.status == "queued" and progress.label.startswith(f"{c.name}:"):
                    c.status = "running"

    def _mask_arrived(self, o: JobOutcome) -> None:
        if o.status == "done" and o.job.key.get("photo_version") == self.photo_version:
            self.mask = np.asarray(o.result, bool)
            self.mask_version += 1
        elif o.status == "failed":
            self.say(f"The garment mask failed: {o.message}", "warning")

    def _extraction_arrived(self, o: JobOutcome) -> None:
        key = o.job.key
        c = self.doc.capture(key["capture"])
        if c is None:
            # Deleted (or undone) while it ran: file the outcome anyway, so a redo finds it finished.
            if o.status == "done":
                ex, run_result = o.result
                run_result.previews.clear()              # nothing shows it
                self.store.put(key["run"], run_result)
                self._set_in_history(key["capture"], run=key["run"], status="done", message="",
                                     chosen=int(ex.chosen))
            else:
                self._set_in_history(key["capture"], status=o.status, message=o.message)
            return
        if o.status != "done":
            if o.status == "failed":
                self.say(f"{c.name}: {o.message.splitlines()[0] if o.message else 'failed'}", "error")
            # A superseded job (the capture was moved or re-run) says nothing.
            if not any(j.key.get("capture") == c.id for j in self.worker.queued()):
                self._set_in_history(c.id, status=o.status, message=o.message)
                if o.status == "cancelled":
                    self.say(f"{c.name}: cancelled")      # the status bar's "Cancelling..." is over
            return
        ex, run_result = o.result
        # Only the newest run's previews wait to be shown: the pane of a capture not shown makes its own.
        if self._fresh_previews is not None:
            self._fresh_previews.previews.clear()
        self._fresh_previews = run_result
        self.store.put(key["run"], run_result)
        scale = ex.tile_scale
        fields = dict(run=key["run"], status="done", message="", chosen=int(ex.chosen),
                      scale_cm=None if scale is None else [round(scale.width_cm, 3), round(scale.height_cm, 3),
                                                           round(scale.sigma_cm, 3)],
                      scale_method="" if scale is None else scale.method)
        self._set_in_history(c.id, **fields)
        total = sum(ex.timings.values())
        self.say(f"{c.name}: {len(ex.candidates)} sample(s) in {total:.2f} s ({key['options'].backend})")

    @staticmethod
    def _run_result(ex, key: dict) -> RunResult:
        from inference.candidate_notes import candidate_notes
        kind = key["options"].kind
        result = RunResult(kind=kind, candidates=ex.candidates, crop=ex.crop,
                           info={"timings": ex.timings, "confidence": ex.confidence, "backend": key["options"].backend,
                                 "candidate_tile_cm": ex.info.get("candidate_tile_cm"),
                                 "method": ex.info.get("method"), "delighting": ex.info.get("delighting"),
                                 "photo_white": ex.info.get("photo_white"),
                                 "candidate_notes": candidate_notes(ex.info) if kind == "texture" else []})
        if kind == "texture" and ex.pbr is not None:
            result.pbr[ex.chosen] = ex.pbr
        if kind == "print":
            from inference.print_alpha import print_from_generated
            result.prints[ex.chosen] = ex.print_rgba
            for k, cand in enumerate(ex.candidates):
                if k not in result.prints:
                    result.prints[k] = print_from_generated(cand, rule=key["options"].alpha_rule,
                                                            threshold=key["options"].alpha_threshold)
        return result

    def _set_in_history(self, capture_id: str, **fields) -> None:
        """A job's result belongs to the capture that asked for it: write it into the live document and into
        every undo snapshot holding that capture's pending state, so undo/redo never resurrects 'queued'."""
        c = self.doc.capture(capture_id)
        if c is not None:
            for k, v in fields.items():
                setattr(c, k, v)

        def patch(snapshot: dict) -> None:
            for cd in snapshot.get("captures", []):
                if cd.get("id") == capture_id and cd.get("status") in ("queued", "running", "new"):
                    cd.update(fields)

        self.history.rewrite(patch)

    # ---- garment and panels ------------------------------------------------------------------------------

    def set_garment_file(self, path: str) -> bool:
        if not self._load_garment(path):
            return False
        if self.doc.garment != path:
            self.doc.garment = path
            self.commit(f"Open garment {Path(path).name if path else 'default'}")
        return True

    def _load_garment(self, path: str) -> bool:
        try:
            garment = load_garment(self.resolve_path(path) if path else DEFAULT_GARMENT)
        except (ValueError, OSError) as exc:
            self.say(f"Could not open the garment: {exc}", "error")
            return False
        return self._show_garment(garment)

    def _show_garment(self, garment: Garment) -> bool:
        """Upload a loaded garment to the renderer and make it current (main thread: GL)."""
        try:
            self.renderer.set_garment(garment)
        except (ValueError, OSError) as exc:
            self.say(f"Could not open the garment: {exc}", "error")
            return False
        self.garment = garment
        try:
            self.garment_profile = garment_profile(garment.positions, garment.faces)
        except ValueError:
            self.garment_profile = None          # a flat or degenerate mesh: the width prior is used
        for p in garment.panels:
            if p.name not in self.doc.panels:
                self.doc.panels[p.name] = PanelState(tiling=self._default_tiling())
        self.view.frame_all()
        self._last_signature = None
        if garment.unwrapped:
            self.say(f"{garment.name} had no UVs: unwrapped with xatlas into {len(garment.panels)} panels")
        return True

    @staticmethod
    def _default_tiling():
        return PanelTiling(width_cm=DEFAULT_TILE_CM[0], height_cm=DEFAULT_TILE_CM[1])

    @property
    def panel_names(self) -> list[str]:
        return [p.name for p in self.garment.panels] if self.garment else []

    def assign(self, panel_names, capture_id: str) -> None:
        """The capture's material on these panels; a panel that changes material takes the new one's tile size
        from the photo when there is an estimate (the old material's size means nothing for the new one)."""
        names = [panel_names] if isinstance(panel_names, str) else list(panel_names)
        c = self.doc.capture(capture_id)
        for n in names:
            panel = self.doc.panel(n)
            if panel.material != capture_id and c is not None and c.scale_cm:
                panel.tiling.width_cm, panel.tiling.height_cm = float(c.scale_cm[0]), float(c.scale_cm[1])
            panel.material = capture_id
        self.commit(f"Use {c.name if c else 'default fabric'} on {len(names)} panel(s)")

    def set_tiling(self, panel_name: str, merge_key: str | None = None, **changes) -> None:
        t = self.doc.panel(panel_name).tiling
        if "width_cm" in changes and t.linked and "height_cm" not in changes and t.width_cm > 0:
            changes["height_cm"] = t.height_cm * float(changes["width_cm"]) / t.width_cm
        elif "height_cm" in changes and t.linked and "width_cm" not in changes and t.height_cm > 0:
            changes["width_cm"] = t.width_cm * float(changes["height_cm"]) / t.height_cm
        for k, v in changes.items():
            if k in ("width_cm", "height_cm"):
                v = float(np.clip(v, 0.1, 500.0))
            setattr(t, k, v)
        self.commit(f"Tiling of {panel_name}", merge_key=merge_key)

    def scale_from_photo(self, panel_names) -> bool:
        """Set the panels' tile size from their material's silhouette-based estimate."""
        names = [panel_names] if isinstance(panel_names, str) else list(panel_names)
        done = 0
        for n in names:
            c = self.doc.capture(self.doc.panel(n).material)
            if c is None or not c.scale_cm:
                continue
            t = self.doc.panel(n).tiling
            t.width_cm, t.height_cm = float(c.scale_cm[0]), float(c.scale_cm[1])
            done += 1
        if done:
            self.commit(f"Scale from photo on {done} panel(s)")
        else:
            self.say("No estimate yet: the panel's material has no scale from the photo.", "warning")
        return bool(done)

    def add_print(self, panel_name: str, capture_id: str, center_cm=None, width_cm: float | None = None) -> None:
        """Place a print capture on a panel, at the panel's centre unless center_cm says; its width is the
        photo's estimate of the print's size when there is one (else DEFAULT_PRINT_WIDTH_CM)."""
        from renderer.material import PanelLook
        state = self.doc.panel(panel_name)
        if width_cm is None:
            c = self.doc.capture(capture_id)
            width_cm = (float(c.scale_cm[0]) if c is not None and c.scale_cm and 1.0 <= c.scale_cm[0] <= 200.0
                        else DEFAULT_PRINT_WIDTH_CM)
        if len(state.prints) >= PanelLook.MAX_PRINTS:
            self.say(f"A panel holds at most {PanelLook.MAX_PRINTS} prints.", "warning")
            return
        if center_cm is None:
            panel = self.garment.panels[self.garment.panel_index(panel_name)]
            w, h = panel.size_cm
            center_cm = [w / 2, h / 2]
        state.prints.append(PrintPlacement(capture_id, [float(center_cm[0]), float(center_cm[1])], float(width_cm)))
        self.selection.panel, self.selection.print_index = panel_name, len(state.prints) - 1
        self.commit(f"Place print on {panel_name}")

    def edit_print(self, panel_name: str, index: int, merge_key: str | None = None, **changes) -> None:
        prints = self.doc.panel(panel_name).prints
        if 0 <= index < len(prints):
            for k, v in changes.items():
                setattr(prints[index], k, v)
            self.commit(f"Edit print on {panel_name}", merge_key=merge_key)

    def move_print_to(self, panel_name: str, index: int, target_panel: str, center_cm) -> None:
        prints = self.doc.panel(panel_name).prints
        if not 0 <= index < len(prints):
            return
        placement = prints[index]
        from renderer.material import PanelLook
        target = self.doc.panel(target_panel).prints
        if target_panel != panel_name and len(target) >= PanelLook.MAX_PRINTS:
            return
        placement.center_cm = [float(center_cm[0]), float(center_cm[1])]
        if target_panel != panel_name:
            prints.pop(index)
            target.append(placement)
            self.selection.panel, self.selection.print_index = target_panel, len(target) - 1
        self.commit("Move print", merge_key="move-print")

    def remove_print(self, panel_name: str, index: int) -> None:
        prints = self.doc.panel(panel_name).prints
        if 0 <= index < len(prints):
            prints.pop(index)
            self.selection.print_index = -1
            self.commit(f"Remove print from {panel_name}")

    def panel_cm_at(self, panel_index: int, uv) -> list[float]:
        from renderer.tiling import panel_cm
        return [float(v) for v in panel_cm(uv, self.garment.panels[panel_index])]

    # ---- environment and view ----------------------------------------------------------------------------

    def set_view(self, merge_key: str | None = None, **changes) -> None:
        for k, v in changes.items():
            setattr(self.doc.view, k, v)
        self.commit("View", merge_key=merge_key or "view:" + ",".join(sorted(changes)))

    def environment_path(self, name: str) -> Optional[Path]:
        for p in self.environments:
            if p.stem == name or p.stem.startswith(name + "_") or str(p) == name:
                return p
        p = Path(name)
        return p if p.exists() else None

    def _sync_environment(self) -> None:
        name = self.doc.view.environment
        if name == self._loaded_env:
            return
        path = self.environment_path(name)
        if path is None:
            self.say(f"Environment '{name}' not found; using {self.environments[0].stem}", "warning")
            self.doc.view.environment = name = self.environments[0].stem
            path = self.environments[0]
        try:
            env = self._env_cache.get(str(path)) or load_environment(path)
        except (ValueError, OSError) as exc:
            self.say(f"Could not load the environment: {exc}", "error")
            self._loaded_env = name
            return
        self._env_cache[str(path)] = env
        self.renderer.set_environment(env)
        self._loaded_env = name

    def render_settings(self) -> RenderSettings:
        v = self.doc.view
        background = v.background if v.background in BACKGROUNDS else "blurred"
        tone = v.tone_mapper if v.tone_mapper in TONE_MAPPERS else "neutral"
        names = self.panel_names
        highlight = names.index(self.selection.panel) if self.selection.panel in names else -1
        return RenderSettings(exposure=float(v.exposure), env_rotation_deg=float(v.rotation_deg),
                              env_exposure=float(v.env_exposure), background=background, tone_mapper=tone,
                              white_balance=white_balance_gains(v.white_balance), highlight_panel=highlight)

    def _garment_mean_linear(self, settings: RenderSettings) -> Optional[np.ndarray]:
        """Mean linear RGB of the garment's pixels in the current view (main thread: GL), or None when the
        garment does not show. The garment's pixels are those that do not change with the background."""
        from common.image_io import srgb_to_linear
        shots = [self.renderer.render_image_u8(self.camera(), replace(settings, background="color", highlight_panel=-1,
                                                                       background_color=bg)).astype(np.float32)
                 for bg in ((0.0, 0.0, 0.0), (1.0, 1.0, 1.0))]
        garment = np.abs(shots[0] - shots[1]).sum(axis=2) < 1.5
        if garment.sum() < 50:
            return None
        return srgb_to_linear(shots[0][garment] / 255.0).mean(axis=0)

    def match_photo(self) -> Optional[float]:
        """Show the garment as the photo does: the Standard display (no tone mapping, as a camera's or
        Blender's default view) and the exposure at which the garment's mean luminance in the viewport equals
        its mean in the photo (over the garment mask). Returns the mean-colour ΔE (CIELAB) left between the
        two, which is what lighting and colour, not exposure, still differ by; None when there is nothing to
        match (no photo, no garment mask yet, or the garment out of view)."""
        from common.image_io import linear_to_srgb, srgb_to_linear
        from inference.evaluation.metrics import mean_colour_delta_e
        if self.photo is None or self.mask is None or not self.mask.any():
            self.say("Match photo needs a photo and its garment mask (open a photo and wait for the mask).",
                     "warning")
            return None
        photo = srgb_to_linear(self.photo[self.mask]).mean(axis=0)
        luma = np.array([0.2126, 0.7152, 0.0722])
        view = self.doc.view
        exposure = float(view.exposure)
        for _ in range(3):                   # clipping at 1 bends the response: a few steps settle it
            settings = replace(self.render_settings(), tone_mapper="none", exposure=exposure)
            shown = self._garment_mean_linear(settings)
            if shown is None:
                self.say("Match photo: the garment is not in view.", "warning")
                return None
            exposure = float(np.clip(exposure + np.log2(max(photo @ luma, 1e-6) / max(shown @ luma, 1e-6)),
                                     -10.0, 10.0))
        view.tone_mapper, view.exposure = "none", round(exposure, 3)
        shown = self._garment_mean_linear(self.render_settings())
        de = mean_colour_delta_e(linear_to_srgb(shown)[None, None], linear_to_srgb(photo)[None, None])
        self.commit("Match photo")
        self.say(f"Matched the photo: Standard view, exposure {exposure:+.2f} stops; the garment's mean colour "
                 f"is {de:.1f} ΔE from the photo's")
        return float(de)

    def camera(self):
        # The garment's bounds, kept per positions array: a min and max over every vertex each frame the
        # camera is built costs about a millisecond.
        positions = self.garment.positions
        if self._bounds_of is not positions:
            self._bounds_of, self._bounds = positions, self.garment.bounds
        return self.view.camera(*self._bounds)

    def render_viewport(self, width: int, height: int, force: bool = False, moving: bool = False):
        """Bring the renderer up to date and draw if anything visible changed; returns the image texture.
        While the view moves (orbit, pan, turntable, a capture's live preview) frames are drawn without MSAA at
        MOVING_SCALE of the resolution (renderer.output_extent: the part drawn); once it stops, one
        multisampled frame at full resolution replaces the last fast one.

        Two kinds of frame are drawn in bands, one band a frame (renderer.render_offscreen(band=...)), the view
        showing the image before until the last band is drawn: a change that a job's result brings (not the
        user's hand), in RESULT_BANDS bands from the frame after the one it arrives in, which makes the result's
        thumbnails; and the full-quality frame, in SETTLE_BANDS bands. On software GL a whole fast frame costs
        as much as the rest of a frame, and a multisampled one several times that."""
        self._sync_environment()
        looks = self._with_preview(self.looks.looks(self.doc, self.store, self.panel_names))
        for i, look in enumerate(looks):
            self.renderer.set_look(i, look)
        self.renderer.resize(width, height)
        v = self.doc.view
        signature = (self.view.signature(), (width, height), self._loaded_env, v.rotation_deg, v.env_exposure,
                     v.exposure, v.background, v.tone_mapper, white_balance_gains(v.white_balance), self.selection.panel,
                     id(self.garment),
                     tuple((lk.material.uid, lk.material.normal_scale, lk.tiling.tile_width_cm, lk.tiling.tile_height_cm,
                            lk.tiling.rotation_deg, lk.tiling.offset_cm,
                            tuple((d.uid, d.center_cm, d.size_cm, d.rotation_deg, d.opacity) for d in lk.prints))
                           for lk in looks))
        moving = moving or self.previewing          # a box drag re-renders with every preview that arrives
        now = time.monotonic()
        changed = force or signature != self._last_signature
        arrived, self._result_arrived = self._result_arrived, False
        if self._bands is not None and (force or moving or self._bands.signature != signature):
            self._bands = None                      # overtaken by the user's hand or by another change
        if self._bands is not None:
            self._draw_band(now)
        elif changed and arrived and not moving and not force and self._last_signature is not None \
                and self._last_signature[1] == (width, height):    # the view before is there to show meanwhile
            self._bands = _Bands(signature, RESULT_BANDS, multisample=False)     # drawn from the next frame on
        elif changed:
            # A change by hand (a slider, the view moving) is drawn fast at once, whole: a drag stays fluid.
            fast = not force
            self.renderer.render_offscreen(self.camera(), self.render_settings(), multisample=not fast,
                                           scale=MOVING_SCALE if fast else 1.0)
            self._drawn(signature, multisampled=not fast, settle_at=now if moving else now + SETTLE_S)
        elif not moving and not self._last_multisampled and now >= self._settle_at:
            self._bands = _Bands(signature, SETTLE_BANDS, multisample=True)      # nothing changed for SETTLE_S
            self._draw_band(now)
        return self.renderer.output_texture

    def _draw_band(self, now: float) -> None:
        b = self._bands
        self.renderer.render_offscreen(self.camera(), self.render_settings(), multisample=b.multisample,
                                       scale=1.0 if b.multisample else MOVING_SCALE, band=(b.next, b.count))
        b.next += 1
        if b.next == b.count:
            self._bands = None
            self._drawn(b.signature, multisampled=b.multisample, settle_at=now + SETTLE_S)

    def _drawn(self, signature, multisampled: bool, settle_at: float) -> None:
        self.render_count += 1
        self._last_signature = signature
        self._last_multisampled = multisampled
        self._settle_at = settle_at
        self.renderer.forget_unused_textures()

    @property
    def viewport_settled(self) -> bool:
        """The viewport shows its full-quality frame (not the fast one drawn while things change)."""
        return self._last_multisampled and self._bands is None

    @property
    def viewport_drawing(self) -> str:
        """What the view is drawing in bands: 'result' (a job's result, from the frame after it arrived),
        'settle' (the full-quality frame) or '' (nothing: the view shows what it last drew)."""
        if self._bands is None:
            return ""
        return "settle" if self._bands.multisample else "result"

    def wants_frames(self) -> bool:
        """A fast viewport frame waits to be redrawn in full, or bands of a new one wait to be drawn: the UI
        loop must not sleep past SETTLE_S."""
        return not self._last_multisampled or self._bands is not None

    def pick(self, x: float, y: float, width: int, height: int):
        """(panel index or -1, panel name, uv) under viewport pixel (x, y)."""
        index, _, uv = self.renderer.pick(self.camera(), x, y, width, height)
        name = self.garment.panels[index].name if 0 <= index < len(self.garment.panels) else ""
        return index, name, uv

    # ---- files -------------------------------------------------------------------------------------------

    def save_project(self, folder: str | Path) -> bool:
        from .project_files import ProjectError, save_project
        try:
            path = save_project(folder, self.doc, self.store)
        except (ProjectError, OSError) as exc:
            self.say(f"Could not save: {exc}", "error")
            return False
        self.project_folder = Path(path)
        self._use_saved_photo_names(path)
        self.history.mark_saved()
        for listener in self.saved_listeners:
            listener()
        self.say(f"Saved {path}")
        return True

    def _use_saved_photo_names(self, folder) -> None:
        """After a save the document names its photos by their copies in the project (later saves link them)."""
        try:
            saved = json.loads((Path(folder) / "project.json").read_text())["document"]
        except (OSError, KeyError, ValueError):
            return
        names = {p.get("id"): p.get("path") for p in saved.get("photos") or [] if isinstance(p, dict)}
        for ref in self.doc.photos:
            ref.path = names.get(ref.id) or ref.path
        self.doc.photo = saved.get("photo") or self.doc.photo

    def open_project(self, folder: str | Path, wait: bool = True,
                     on_opened: Optional[Callable[[], None]] = None) -> bool:
        """Open a project folder; on_opened() runs once it is the current document.

        With wait (the tests, the CLI) the folder is read here and the answer is whether it opened. Without
        wait (the desktop UI) it is read, validated and its images decoded on a background thread while
        frames go on; True means the read started, and `update` makes the result current in one step. Either
        way a project that cannot be opened leaves the current one untouched and says why in one line. One
        open at a time: another one asked for meanwhile is refused with a message."""
        if self.opening is not None:
            self.say(f"Still opening {self.opening.folder.name}; open {Path(folder).name} once it is open",
                     "warning")
            return False
        opening = ProjectOpening(Path(folder), on_opened)
        if wait:
            opening.run()
            return self._finish_opening(opening)
        self.opening = opening
        opening.start()
        return True

    @property
    def opening_status(self) -> str:
        """What the status bar shows while a project is read in the background ('' when none is)."""
        if self.opening is None:
            return ""
        return f"Opening {self.opening.folder.name}... {time.monotonic() - self.opening.started:.0f} s"

    def _finish_opening(self, opening: ProjectOpening) -> bool:
        """Apply a finished read: the opened project becomes current, or the error is said."""
        from .project_files import project_opened
        if opening.result is None:
            message = (opening.error or "unknown error").splitlines()[0]
            self.say(f"Could not open the project: {message}", "error")
            return False
        project_opened(opening.folder)
        self.adopt(opening.result.doc, opening.result.store, opening.folder, read=opening.result)
        for listener in self.saved_listeners:
            listener()
        self.say(f"Opened {opening.folder}")
        if opening.on_opened is not None:
            opening.on_opened()
        return True

    def adopt(self, doc: Document, store: ResultStore, project_folder: Optional[Path], saved: bool = True,
              read: Optional[ProjectRead] = None) -> None:
        """Make another document current (an opened project, a recovered autosave): its photo, garment and
        pixels replace these, and results of jobs started for the old one are ignored. With `read`, the photo
        and garment come from that already decoded project instead of from disk."""
        self.worker.cancel()
        self.epoch += 1
        self._apply_scale_when_ready = ""
        self._sample_edits = -1
        self.project_folder = project_folder
        self.store.wait_spilled()
        self.store = store
        store.use_spill(self._spill)
        self.doc = doc
        self._run_counter = max(self._run_counter, doc.next_run)
        if read is None:
            self._load_photo_pixels(doc.photo, clear_on_failure=True)
            self._load_garment(doc.garment)
        else:
            if read.photo_error:
                self._photo_failed(read.photo_error, clear_on_failure=True)
            else:
                self._show_photo(read.photo)
            if read.garment is not None:
                self._show_garment(read.garment)
            else:
                self.say(f"Could not open the garment: {read.garment_error}", "error")
        self._claim_unassigned_captures()
        self.selection = Selection()
        self.history.reset(self.doc)
        if not saved:
            self.history.mark_unsaved()

    def _claim_unassigned_captures(self) -> None:
        """Captures saved before photos were told apart are tied to the document's photo (else they would
        show over, and re-run on, every photo opened later)."""
        from .project_files import file_identity
        if not self.doc.photo or (self.doc.photo_id and all(c.photo_id for c in self.doc.captures)):
            return
        try:
            photo_id = self.doc.photo_id or file_identity(self.resolve_path(self.doc.photo))
        except OSError:
            return
        self.doc.claim_unassigned(photo_id)

    def export_glb(self, path: str | Path, mode: str = "auto", bake_size: int = 2048):
        from .export import ExportError, export_glb
        looks = self.looks.looks(self.doc, self.store, self.panel_names)
        try:
            report = export_glb(path, self.garment, looks, mode=mode, bake_size=bake_size)
        except (ExportError, OSError) as exc:
            self.say(f"Export failed: {exc}", "error")
            return None
        self.say(f"Exported {report.path} ({report.mode})")
        for w in report.warnings:
            self.say(w, "warning")
        return report

    def export_texture_set(self, folder: str | Path, capture_id: str, preset: str = "blender", bits: int = 8,
                           fmt: str = "png", normal_convention: str | None = None, size: int | None = 1024):
        from .export import ExportError, export_print_decal, export_texture_set
        c = self.doc.capture(capture_id)
        if c is not None and c.kind == "print":
            return self._export_print_decal(folder, c, export_print_decal, ExportError)
        material = self.looks.material(self.doc, self.store, capture_id) if c else None
        if c is None or material is self.looks.default_material:
            self.say("Pick a fabric capture that has finished to export its texture set.", "warning")
            return None
        from .scene_looks import worn_tile_cm
        tile_cm = worn_tile_cm(self.doc, capture_id)      # the tile's size in cm goes with the maps
        try:
            report = export_texture_set(folder, c.name.replace(" ", "_"), material, preset=preset, bits=bits,
                                        fmt=fmt, normal_convention=normal_convention, tile_size_cm=tile_cm,
                                        size=size)
        except (ExportError, OSError) as exc:
            self.say(f"Export failed: {exc}", "error")
            return None
        self.say(f"Exported {c.name} to {report.path} ({preset})")
        return report

    def _export_print_decal(self, folder, c: Capture, export_print_decal, ExportError):
        """A print capture as its decal set: RGBA and its size in cm (as placed, else the photo's estimate)."""
        from .scene_looks import print_rgba_for_capture, print_width_cm
        rgba = print_rgba_for_capture(c, self.store)
        if rgba is None:
            self.say("Pick a print capture that has finished to export its decal.", "warning")
            return None
        try:
            report = export_print_decal(folder, c.name.replace(" ", "_"), rgba,
                                        print_width_cm(self.doc, c.id, DEFAULT_PRINT_WIDTH_CM))
        except (ExportError, OSError) as exc:
            self.say(f"Export failed: {exc}", "error")
            return None
        self.say(f"Exported the print {c.name} to {report.path}")
        return report

    def open_any(self, path: str | Path, wait: bool = True, on_opened: Optional[Callable[[], None]] = None) -> bool:
        """What a dropped file means: a photo, a garment or a project folder (opened as open_project does,
        with wait and on_opened)."""
        p = Path(path)
        if p.is_dir() and (p / "project.json").exists():
            return self.open_project(p, wait=wait, on_opened=on_opened)
        if p.suffix.lower() in PHOTO_EXTENSIONS:
            return self.open_photo(p)
        if p.suffix.lower() in GARMENT_EXTENSIONS:
            return self.set_garment_file(str(p))
        self.say(f"Cannot open {p.name}: not a photo ({', '.join(PHOTO_EXTENSIONS)}), a garment "
                 f"({', '.join(GARMENT_EXTENSIONS)}) or a project folder", "error")
        return False

    # ---- the embedded default ----------------------------------------------------------------------------

    def load_sample(self) -> Optional[Capture]:
        """The bundled product photo with one capture on its check fabric, to be used on every panel."""
        meta = json.loads(SAMPLE_PHOTO.with_suffix(".json").read_text())
        if not self.open_photo(SAMPLE_PHOTO):
            return None
        x, y, w, h = meta["crop_box_xywh"]
        c = self.add_capture("texture", [[x, y], [x + w, y], [x + w, y + h], [x, y + h]])
        if c is not None:
            self.assign(self.panel_names, c.id)
            self._apply_scale_when_ready = c.id
            self._sample_edits = self.history.edits
        return c

    def _sample_settled(self, untouched: bool) -> None:
        """The sample is the untitled document's starting point, not the designer's work: once its capture is
        done (and its tile size applied), quitting does not ask to save it, unless the designer edited the
        document before then (untouched False)."""
        if untouched and self._sample_edits >= 0:
            self.history.mark_saved()
        self._sample_edits = -1

    def update(self) -> None:
        """Once per frame, before drawing: results in (jobs, a project read in the background), deferred
        actions."""
        opening = self.opening
        if opening is not None and opening.done.is_set():
            self.opening = None
            self._finish_opening(opening)
        self.poll_jobs()
        cid = self._apply_scale_when_ready
        if cid:
            c = self.doc.capture(cid)
            if c is None or c.status in ("failed", "cancelled"):
                self._apply_scale_when_ready = ""
                self._sample_settled(self.history.edits == self._sample_edits)
            elif c.status == "done":
                self._apply_scale_when_ready = ""
                untouched = self.history.edits == self._sample_edits
                self.scale_from_photo([n for n in self.panel_names if self.doc.panel(n).material == cid])
                self._sample_settled(untouched)
        if self._spill is not None and self.store.in_memory() > HOT_RUNS:
            self.store.spill_cold(self.shown_runs(), hot=HOT_RUNS)

    def use_spill_folder(self, folder: Path) -> None:
        """Keep the runs nothing shows in this folder instead of in memory (the desktop app: a folder of its
        session, removed with it)."""
        from .run_spill import RunSpill
        self._spill = RunSpill(folder)
        self.store.use_spill(self._spill)

    def shown_runs(self) -> set[int]:
        """The runs the viewport or the panes show now: worn by a panel, printed on one, or selected."""
        ids = {p.material for p in self.doc.panels.values()} | {pr.capture_id for p in self.doc.panels.values()
                                                                 for pr in p.prints}
        ids.add(self.selection.capture)
        return {c.run for c in self.doc.captures if c.run and c.id in ids}

    def close(self) -> None:
        self.worker.stop()
        self.store.wait_spilled()
        self.renderer.release()
