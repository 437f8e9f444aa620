"""The desktop app's frame loop: window, docked panes, menus, shortcuts, status bar, file dialog, autosave
and crash recovery around one FabricApp. `DesktopApp.frame()` draws one frame, so the tests and the
benchmark drive the same app a designer uses."""

from __future__ import annotations

import os
import sys
import time
from pathlib import Path

from .window import AppWindow  # imports imgui_bundle before glfw

from imgui_bundle import imgui  # noqa: E402

from .export.texture_set import PRESETS  # noqa: E402
from .fabric_app import GARMENT_EXTENSIONS, PHOTO_EXTENSIONS, SETTLE_S, FabricApp  # noqa: E402
from .gl_images import ImageTextures  # noqa: E402
from .ui_environment import draw_environment_pane  # noqa: E402
from .ui_file_dialog import draw_file_dialog, open_dialog  # noqa: E402
from .ui_image_pane import draw_image_pane  # noqa: E402
from .ui_materials import draw_materials_pane  # noqa: E402
from .ui_panels import draw_panels_pane  # noqa: E402
from .ui_state import UiState  # noqa: E402
from .ui_viewport_pane import draw_viewport_pane  # noqa: E402

PANES = ("Photo", "Viewport", "Materials", "Panels", "Lighting")


def default_state_dir() -> Path:
    base = os.environ.get("XDG_STATE_HOME") or str(Path.home() / ".local" / "state")
    return Path(base) / "fabricdiffusion"


class DesktopApp:
    def __init__(self, width: int = 1280, height: int = 800, visible: bool = True, state_dir: Path | None = None,
                 sample: bool = True, autosave_s: float = 30.0):
        # The worker thread's Python holds the GIL in 5 ms slices by default; the UI thread hands it over at
        # every ctypes call, so a frame can wait several slices. 1 ms slices keep frames short while a job runs.
        sys.setswitchinterval(0.001)
        self.window = AppWindow(width, height, visible=visible)
        self.state_dir = Path(state_dir) if state_dir else default_state_dir()
        self.app = FabricApp(self.window.ctx, viewport_size=(max(width // 2, 64), max(height - 80, 64)),
                             state_dir=self.state_dir)
        self.ui = UiState()
        self._after_answer = None      # what the unsaved-changes question, once answered, goes on to do
        self._after_save = None        # ... after the save dialog it opened has saved
        self.textures = ImageTextures(self.window.ctx)
        self._layout_done = False
        self._shown_title = ""
        self._last = time.perf_counter()
        self._frame_times: list[float] = []
        self.frames = 0
        from .autosave import Autosaver, find_recoverable, new_session_folder
        from .recent_files import RecentFiles
        self.recent = RecentFiles(self.state_dir / "recent.json")
        autosave_root = self.state_dir / "autosave"
        self.recoverable = find_recoverable(autosave_root)
        self.autosaver = Autosaver(new_session_folder(autosave_root), interval_s=autosave_s, save_in_background=True)
        self.app.saved_listeners.append(lambda: self.autosaver.mark_saved(self.app.doc, self.app.store))
        self.app.use_spill_folder(self.autosaver.folder / "spill")    # removed with the session's folder
        if sample and not self.recoverable:
            self.app.load_sample()

    # ---- one frame -----------------------------------------------------------------------------------

    def frame(self, capture: bool = False, wait_s: float = 0.0):
        self.window.begin_frame(wait_s)
        now = time.perf_counter()
        dt = now - self._last
        self._last = now
        self._frame_times = (self._frame_times + [dt])[-60:]
        self.ui.fps = len(self._frame_times) / max(sum(self._frame_times), 1e-9)
        for path in self.window.dropped_files:        # a dropped project opens in the background, as below
            if Path(path).is_dir():                    # a project replaces the document: unsaved work asks first
                self._open_project(path)
            else:
                self.app.open_any(path)
        self.window.dropped_files.clear()
        self.app.update()
        # The dockspace paints no background of its own: the window is cleared to the panes' background colour
        # (AppWindow.end_frame), the panes paint theirs and the viewport is drawn under the UI. A passthru
        # dockspace fills WindowBg over everything but an empty central node, which on software GL is one
        # more blended pass over the whole window, and over the 3D view.
        imgui.push_style_color(imgui.Col_.window_bg, imgui.ImVec4(0, 0, 0, 0))
        dock_id = imgui.dock_space_over_viewport(0, None, imgui.DockNodeFlags_.passthru_central_node)
        imgui.pop_style_color()
        if not self._layout_done:
            self._default_layout(dock_id)
        self.ui.underlays = []
        self._menu_bar()
        self._shortcuts()
        draw_image_pane(self.app, self.ui, self.textures)
        draw_viewport_pane(self.app, self.ui, dt)
        draw_materials_pane(self.app, self.ui, self.textures)
        draw_panels_pane(self.app, self.ui)
        draw_environment_pane(self.app, self.ui, self.textures)
        self._status_bar()
        self._dialog()
        if self._after_save is not None and not self.ui.dialog.open:     # the save dialog was cancelled
            self._after_save = None
        self._recovery_popup()
        self._unsaved_popup()
        if self.ui.show_demo:
            self.ui.show_demo = imgui.show_demo_window(True) is not False
        pixels = self.window.end_frame(capture=capture, underlays=self.ui.underlays)
        self.textures.end_frame()
        if not self._input_active() and not self.app.viewport_drawing:
            self.app.renderer.prepare_mipmaps(count=1)     # one driver compile a quiet frame, ahead of need
        self._autosave()
        title = self._title()
        if title != self._shown_title:
            self.window.set_title(title)
            self._shown_title = title
        self.frames += 1
        return pixels

    def run(self) -> None:
        clean = False
        try:
            while self.keep_running():
                self.frame(wait_s=self._idle_wait())
            clean = True
        finally:
            self.close(clean=clean)        # an exception or Ctrl+C keeps the autosave for the next start

    def keep_running(self) -> bool:
        """False once the designer has quit. The window's close button, like Ctrl+Q and File > Quit, first asks
        about unsaved changes: a clean close discards the autosave, so quitting must not lose work silently."""
        if self.window.should_close:
            self.window.cancel_close()
            self.request_quit()
        return not self.ui.quit_requested

    def request_quit(self) -> None:
        self.ask_to_save_then("closing", self._quit)

    def _quit(self) -> None:
        self.ui.quit_requested = True

    def ask_to_save_then(self, before: str, then) -> None:
        """then() at once when nothing is unsaved; otherwise after the designer answers Save / Don't save /
        Cancel (before: what then() does, for the question's wording)."""
        if not self.app.history.dirty:
            then()
            return
        self.ui.unsaved_question = before
        self._after_answer, self._after_save = then, None
        # One popup at a time: a file dialog left open would close the question each frame (and it, them).
        self.ui.dialog.open = False

    def _input_active(self) -> bool:
        """Something moves: a mouse button held (a drag), the turntable, text being typed."""
        io = imgui.get_io()
        return bool(self.app.doc.view.turntable or any(io.mouse_down[i] for i in range(3))
                    or io.want_text_input or self.ui.viewport_drag.kind or self.ui.drag.kind)

    def _idle_wait(self) -> float:
        """How long the next frame may wait for input: not at all while something moves (a drag, the
        turntable, a key held), a little while a job reports progress, longer when nothing happens."""
        if self._input_active() or self.app.viewport_drawing or self.ui.unsaved_question:
            return 0.0                      # bands of the view wait, one a frame; a question shows at once
        if self.app.worker.busy or self.app.opening is not None:
            return 1 / 20
        if self.app.wants_frames():
            return SETTLE_S / 2
        return 0.5

    def close(self, clean: bool = True) -> None:
        self.app.store.wait_spilled()
        if clean:
            self.autosaver.clear()
        self.app.close()
        self.textures.release()
        self.window.close()

    # ---- layout and chrome -------------------------------------------------------------------------------

    def _default_layout(self, dock_id: int) -> None:
        internal = imgui.internal
        self._layout_done = True
        node = internal.dock_builder_get_node(dock_id)
        if node is not None and node.is_split_node():
            return                                   # the user's saved layout
        internal.dock_builder_remove_node(dock_id)
        internal.dock_builder_add_node(dock_id, internal.DockNodeFlagsPrivate_.dock_space)
        internal.dock_builder_set_node_size(dock_id, imgui.get_main_viewport().size)
        split = internal.dock_builder_split_node(dock_id, imgui.Dir.left, 0.30)
        left, rest = split.id_at_dir, split.id_at_opposite_dir
        split = internal.dock_builder_split_node(rest, imgui.Dir.right, 0.32)
        right, centre = split.id_at_dir, split.id_at_opposite_dir
        split = internal.dock_builder_split_node(right, imgui.Dir.down, 0.45)
        right_bottom, right_top = split.id_at_dir, split.id_at_opposite_dir
        split = internal.dock_builder_split_node(left, imgui.Dir.down, 0.30)
        left_bottom, left_top = split.id_at_dir, split.id_at_opposite_dir
        internal.dock_builder_dock_window("Photo", left_top)
        internal.dock_builder_dock_window("Lighting", left_bottom)
        internal.dock_builder_dock_window("Viewport", centre)
        internal.dock_builder_dock_window("Materials", right_top)
        internal.dock_builder_dock_window("Panels", right_bottom)
        internal.dock_builder_finish(dock_id)

    def _title(self) -> str:
        folder = self.app.project_folder.name if self.app.project_folder else "untitled"
        return f"FabricDiffusion — {folder}{' •' if self.app.history.dirty else ''}"

    def _open_project(self, path) -> None:
        self.ask_to_save_then("opening another project", lambda: self._open_project_now(path))

    def _open_project_now(self, path) -> None:
        """Open a project in the background (frames go on; the status bar says so); once it is open it goes
        on the recent list. A folder that is no project gets the one-line message and is not remembered."""
        self.app.open_project(path, wait=False, on_opened=lambda: self.recent.add(path))

    def _menu_bar(self) -> None:
        if not imgui.begin_main_menu_bar():
            return
        d = self.ui.dialog
        if imgui.begin_menu("File"):
            if imgui.menu_item_simple("Open photo...", "Ctrl+O"):
                open_dialog(d, "photo", "Open photo", PHOTO_EXTENSIONS)
            if imgui.menu_item_simple("Open garment..."):
                open_dialog(d, "garment", "Open garment", GARMENT_EXTENSIONS)
            if imgui.begin_menu("Bundled garments"):
                from renderer.assets import bundled_garments
                if imgui.menu_item_simple("T-shirt (default, sewing panels)"):
                    self.app.set_garment_file("")
                for g in bundled_garments():
                    if imgui.menu_item_simple(g.parent.name + " / " + g.name):
                        self.app.set_garment_file(str(g))
                imgui.end_menu()
            imgui.separator()
            if imgui.menu_item_simple("Open project..."):
                open_dialog(d, "project_open", "Open project", (), pick_folder=True)
            if imgui.begin_menu("Recent projects", bool(self.recent.items())):
                for r in self.recent.items():
                    if imgui.menu_item_simple(str(r)):
                        self._open_project(r)
                imgui.end_menu()
            if imgui.menu_item_simple("Save project", "Ctrl+S"):
                self._save()
            if imgui.menu_item_simple("Save project as..."):
                open_dialog(d, "project_save", "Save project as", (), name="my_garment.fabric")
            imgui.separator()
            if imgui.begin_menu("Export"):
                _, self.ui.export_mode = self._choice("GLB tiling", self.ui.export_mode, ("auto", "transform", "baked"))
                _, self.ui.export_bake = self._choice("Bake size", self.ui.export_bake, (1024, 2048, 4096))
                if imgui.menu_item_simple("Garment as GLB..."):
                    open_dialog(d, "glb", "Export GLB", (".glb",), name="garment.glb")
                imgui.separator()
                _, self.ui.export_preset = self._choice("Texture names", self.ui.export_preset, PRESETS)
                _, self.ui.export_bits = self._choice("PNG bits", self.ui.export_bits, (8, 16))
                _, self.ui.export_size = self._choice("Map size", self.ui.export_size, (512, 1024, 2048, 4096))
                _, self.ui.export_format = self._choice("Format", self.ui.export_format, ("png", "exr"))
                _, self.ui.export_directx = imgui.menu_item("DirectX normals", "", self.ui.export_directx)
                if imgui.menu_item_simple("Texture set (or print decal) of the selected capture...", "", False,
                                          bool(self.app.selection.capture)):
                    open_dialog(d, "texture_set", "Export texture set", (), pick_folder=True)
                imgui.end_menu()
            imgui.separator()
            if imgui.menu_item_simple("Quit", "Ctrl+Q"):
                self.request_quit()
            imgui.end_menu()
        if imgui.begin_menu("Edit"):
            h = self.app.history
            if imgui.menu_item_simple(f"Undo {h.undo_label or ''}", "Ctrl+Z", False, h.can_undo):
                self.app.undo()
            if imgui.menu_item_simple(f"Redo {h.redo_label or ''}", "Ctrl+Shift+Z", False, h.can_redo):
                self.app.redo()
            imgui.separator()
            if imgui.menu_item_simple("Delete selected capture", "Del", False, bool(self.app.selection.capture)):
                self.app.remove_capture(self.app.selection.capture)
            imgui.end_menu()
        if imgui.begin_menu("View"):
            for name in PANES:
                if imgui.menu_item_simple(name):
                    imgui.set_window_focus(name)
            _, self.ui.show_demo = imgui.menu_item("ImGui demo", "", self.ui.show_demo)
            imgui.end_menu()
        imgui.end_main_menu_bar()

    @staticmethod
    def _choice(label: str, value, options):
        changed = False
        if imgui.begin_menu(f"{label}: {value}"):
            for o in options:
                if imgui.menu_item(str(o), "", o == value)[0]:
                    value, changed = o, True
            imgui.end_menu()
        return changed, value

    def _shortcuts(self) -> None:
        io = imgui.get_io()
        if io.want_text_input or imgui.is_popup_open("", imgui.PopupFlags_.any_popup_id):
            return
        ctrl = io.key_ctrl
        if ctrl and imgui.is_key_pressed(imgui.Key.z):
            self.app.redo() if io.key_shift else self.app.undo()
        elif ctrl and imgui.is_key_pressed(imgui.Key.y):
            self.app.redo()
        elif ctrl and imgui.is_key_pressed(imgui.Key.s):
            self._save()
        elif ctrl and imgui.is_key_pressed(imgui.Key.o):
            open_dialog(self.ui.dialog, "photo", "Open photo", PHOTO_EXTENSIONS)
        elif ctrl and imgui.is_key_pressed(imgui.Key.q):
            self.request_quit()
        elif imgui.is_key_pressed(imgui.Key.delete) and self.app.selection.capture:
            self.app.remove_capture(self.app.selection.capture)

    def _save(self) -> None:
        if self.app.project_folder is None:
            open_dialog(self.ui.dialog, "project_save", "Save project as", (), name="my_garment.fabric")
        elif self.app.save_project(self.app.project_folder):
            self.recent.add(self.app.project_folder)

    def _dialog(self) -> None:
        d = self.ui.dialog
        purpose = d.purpose
        path = draw_file_dialog(d, [str(r) for r in self.recent.items()] if purpose == "project_open" else ())
        if path is None:
            return
        app, ui = self.app, self.ui
        if purpose == "photo":
            app.open_photo(path)
        elif purpose == "garment":
            app.set_garment_file(path)
        elif purpose == "project_open":
            self._open_project(path)
        elif purpose == "project_save":
            if app.save_project(path):
                self.recent.add(path)
                then, self._after_save = self._after_save, None
                if then is not None:                   # the save the unsaved-changes question asked for
                    then()
        elif purpose == "glb":
            app.export_glb(path, mode=ui.export_mode, bake_size=int(ui.export_bake))
        elif purpose == "texture_set":
            app.export_texture_set(path, app.selection.capture, preset=ui.export_preset, bits=int(ui.export_bits),
                                   fmt=ui.export_format, normal_convention="directx" if ui.export_directx else None,
                                   size=int(ui.export_size) or None)

    def _status_bar(self) -> None:
        vp = imgui.get_main_viewport()
        height = imgui.get_frame_height() + 6
        flags = (imgui.WindowFlags_.no_decoration | imgui.WindowFlags_.no_move | imgui.WindowFlags_.no_docking
                 | imgui.WindowFlags_.no_saved_settings | imgui.WindowFlags_.no_focus_on_appearing
                 | imgui.WindowFlags_.no_nav)
        # A side bar of the main viewport: the panes' dockspace ends above it instead of under it, so the
        # bottom of the 3D view and of the photo is not hidden behind the bar.
        imgui.internal.begin_viewport_side_bar("##status", vp, imgui.Dir.down, height, flags)
        if self.app.opening_status:
            imgui.text(self.app.opening_status)
            imgui.same_line()
        progress = self.app.worker.progress()
        if progress is not None:
            frac = progress.done / progress.total if progress.total else 0.0
            imgui.progress_bar(frac, imgui.ImVec2(220, 0), f"{progress.label} · {progress.stage}")
            imgui.same_line()
            if imgui.small_button("Cancel##job"):
                self.app.worker.cancel(lambda j: j.id == progress.job_id)
            imgui.same_line()
        msgs = self.app.messages
        if msgs:
            m = msgs[-1]
            colour = {"error": imgui.ImVec4(1, 0.45, 0.45, 1), "warning": imgui.ImVec4(1, 0.8, 0.4, 1)}.get(
                m.level, imgui.ImVec4(0.8, 0.8, 0.8, 1))
            line = m.text.splitlines()[0] if m.text else ""
            imgui.text_colored(colour, line if len(line) <= 160 else line[:157] + "...")
            if imgui.is_item_hovered():       # the last messages, the latest whole where the bar cuts it
                earlier = [f"[{x.level}] {x.text.splitlines()[0]}" for x in msgs[-12:-1]]
                imgui.set_tooltip("\n".join(earlier + [f"[{m.level}] {m.text}"]))
            imgui.same_line()
        imgui.set_cursor_pos_x(max(imgui.get_cursor_pos_x(), vp.size.x - 120))
        imgui.text_disabled(f"{self.ui.fps:5.1f} fps")
        imgui.end()

    def _unsaved_popup(self) -> None:
        """Save / Don't save / Cancel, before closing or opening another project with changes on no disk."""
        if not self.ui.unsaved_question or self.recoverable:     # the recovery question is answered first
            return
        title = "Save changes?"
        imgui.open_popup(title)
        centre = imgui.get_main_viewport().get_center()
        imgui.set_next_window_pos(centre, imgui.Cond_.appearing, imgui.ImVec2(0.5, 0.5))
        opened, _ = imgui.begin_popup_modal(title, None, imgui.WindowFlags_.always_auto_resize)
        if not opened:
            return
        name = self.app.project_folder.name if self.app.project_folder else "this untitled project"
        imgui.text(f"The changes to {name} are not saved. {self.ui.unsaved_question.capitalize()} without "
                   f"saving loses them.")
        answer = None
        if imgui.button("Save"):
            answer = "save"
        imgui.same_line()
        if imgui.button("Don't save"):
            answer = "discard"
        imgui.same_line()
        if imgui.button("Cancel") or imgui.is_key_pressed(imgui.Key.escape):
            answer = "cancel"
        if answer:
            self.answer_unsaved(answer)
            imgui.close_current_popup()
        imgui.end_popup()

    def answer_unsaved(self, answer: str) -> None:
        """The designer's answer to the unsaved-changes question: 'save' (a project folder saves in place and
        goes on; an untitled one opens the save dialog and goes on once saved), 'discard' or 'cancel'."""
        then, self._after_answer = self._after_answer, None
        self.ui.unsaved_question = ""
        if then is None or answer == "cancel":
            return
        if answer == "discard":
            then()
        elif answer == "save":
            if self.app.project_folder is None:
                self._save()
                self._after_save = then
            elif self.app.save_project(self.app.project_folder):
                self.recent.add(self.app.project_folder)
                then()

    def _recovery_popup(self) -> None:
        if not self.recoverable:
            return
        imgui.open_popup("Recover unsaved work?")
        opened, _ = imgui.begin_popup_modal("Recover unsaved work?", None, imgui.WindowFlags_.always_auto_resize)
        if not opened:
            return
        cand = self.recoverable[0]
        when = time.strftime("%Y-%m-%d %H:%M", time.localtime(cand.saved_at))
        imgui.text(f"FabricDiffusion did not close cleanly. An autosave from {when} is available "
                   f"({cand.photo_name or 'no photo'}, {cand.captures} capture(s)).")
        if imgui.button("Recover"):
            from .autosave import recover
            try:
                doc, store = recover(cand)
                self.app.adopt(doc, store, None, saved=False)
                self.app.say("Recovered the autosaved document")
                self._forget_recovered_autosave(cand)
            except Exception as exc:  # a damaged autosave must not stop the app from starting
                self.app.say(f"Could not recover: {exc}", "error")
            self.recoverable = []
            imgui.close_current_popup()
        imgui.same_line()
        if imgui.button("Discard"):
            from .autosave import discard_recoverable
            discard_recoverable(cand)
            self.recoverable = []
            self.app.load_sample()
            imgui.close_current_popup()
        imgui.end_popup()

    def _forget_recovered_autosave(self, cand) -> None:
        """The recovered document now lives in this session (and its autosave): drop the crashed session's
        autosave so it is not offered again, unless the photo is only in that autosave (then after a save)."""
        from .autosave import discard_recoverable
        photo = Path(self.app.doc.photo) if self.app.doc.photo else None
        if photo is None or Path(cand.session_folder) not in photo.resolve().parents:
            discard_recoverable(cand)
            return

        def after_save():
            if self.app.project_folder is not None:
                discard_recoverable(cand)
                self.app.saved_listeners.remove(after_save)
        self.app.saved_listeners.append(after_save)

    def _autosave(self) -> None:
        try:
            self.autosaver.maybe_save(self.app.doc, self.app.store)
        except Exception as exc:  # autosave must never take the app down; say it once
            if not getattr(self, "_autosave_warned", False):
                self.app.say(f"Autosave failed: {exc}", "warning")
                self._autosave_warned = True
