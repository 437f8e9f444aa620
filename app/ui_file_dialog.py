"""A file dialog drawn with imgui (works on any display, Xvfb included, with no desktop portal): a folder
you can walk, the files it holds that match, a name box for saving. Enter confirms as OK does; a choice that
cannot work (a missing folder to save into, a file that is not there) is refused with a message while the
dialog stays open. Returns the chosen path once."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Optional

from imgui_bundle import imgui

from .ui_state import FileDialogState


def open_dialog(state: FileDialogState, purpose: str, title: str, extensions=(), folder: str = "",
                name: str = "", pick_folder: bool = False) -> None:
    state.open, state.purpose, state.title = True, purpose, title
    state.extensions = tuple(e.lower() for e in extensions)
    state.folder = folder or state.folder or str(Path.cwd())
    state.name, state.pick_folder, state.error = name, pick_folder, ""


SAVE_PURPOSES = {"project_save", "glb", "texture_set"}     # the dialog names where something will be written
OPEN_FILE_PURPOSES = {"photo", "garment"}


def check_choice(purpose: str, path: str) -> Optional[str]:
    """Why the dialog cannot take this path (it stays open and says so), or None. Saving needs a folder that
    exists and can be written to (a texture set's own folder may be new); opening needs an existing file, or a
    folder holding project.json."""
    p = Path(path).expanduser()
    if purpose in SAVE_PURPOSES:
        target = p if purpose == "texture_set" and p.is_dir() else p.parent
        if not target.is_dir():
            return f"the folder {target} does not exist"
        if not os.access(target, os.W_OK):
            return f"the folder {target} cannot be written to"
        if p.is_dir() and purpose == "glb":
            return f"{p.name} is a folder; type a file name"
        return None
    if purpose in OPEN_FILE_PURPOSES and not p.is_file():
        return f"there is no file {p.name} in {p.parent}"
    if purpose == "project_open" and not (p / "project.json").is_file():
        return f"{p} is not a project folder (no project.json in it)"
    return None


def draw_file_dialog(state: FileDialogState, recent: list[str] = ()) -> Optional[str]:
    """Call every frame; returns a path when the user confirms."""
    if not state.open:
        return None
    chosen = None
    imgui.open_popup(state.title)
    imgui.set_next_window_size(imgui.ImVec2(640, 460), imgui.Cond_.first_use_ever)
    opened, _ = imgui.begin_popup_modal(state.title, None)
    if not opened:
        return None
    changed, folder = imgui.input_text("Folder", state.folder)
    if changed:
        state.folder = folder
    folder_path = Path(state.folder).expanduser()
    if imgui.button("Up") and folder_path.parent != folder_path:
        state.folder = str(folder_path.parent)
    if recent:
        imgui.same_line()
        if imgui.begin_combo("##recent", "Recent…"):
            for r in recent:
                if imgui.selectable(r, False)[0]:
                    chosen = r
            imgui.end_combo()
    imgui.begin_child("entries", imgui.ImVec2(0, -70), imgui.ChildFlags_.borders)
    try:
        entries = sorted(os.scandir(folder_path), key=lambda e: (not e.is_dir(), e.name.lower()))
    except OSError as exc:
        entries = []
        imgui.text_colored(imgui.ImVec4(1, 0.4, 0.4, 1), f"cannot list this folder: {exc.strerror}")
    for e in entries:
        if e.name.startswith("."):
            continue
        is_dir = e.is_dir()
        if not is_dir and state.extensions and Path(e.name).suffix.lower() not in state.extensions:
            continue
        label = f"[{e.name}]" if is_dir else e.name
        clicked = imgui.selectable(label, e.name == state.name, imgui.SelectableFlags_.allow_double_click)[0]
        if clicked:
            if is_dir and imgui.is_mouse_double_clicked(0):
                state.folder, state.name = str(Path(e.path)), ""
            else:
                state.name = e.name
                if not is_dir and imgui.is_mouse_double_clicked(0):
                    chosen = str(folder_path / e.name)
    imgui.end_child()
    changed, name = imgui.input_text("Name", state.name)
    if changed:
        state.name = name
    if state.error:
        imgui.text_colored(imgui.ImVec4(1, 0.4, 0.4, 1), state.error)
    confirm = imgui.button("OK", imgui.ImVec2(90, 0))
    confirm |= imgui.is_key_pressed(imgui.Key.enter) or imgui.is_key_pressed(imgui.Key.keypad_enter)
    if confirm:
        if state.name or state.pick_folder:
            chosen = str(folder_path / state.name) if state.name else str(folder_path)
        else:
            state.error = "type or pick a name"
    if chosen is not None:
        problem = check_choice(state.purpose, chosen)
        if problem:                            # say so before the dialog closes, not after
            state.error, chosen = problem, None
    imgui.same_line()
    if imgui.button("Cancel", imgui.ImVec2(90, 0)) or imgui.is_key_pressed(imgui.Key.escape):
        state.open = False
        imgui.close_current_popup()
    if chosen is not None:
        state.open = False
        imgui.close_current_popup()
    imgui.end_popup()
    return chosen
