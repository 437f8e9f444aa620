"""A file dialog drawn with imgui (works on any display, Xvfb included, with no desktop portal): a folder
you can walk, the files it holds that match, a name box for saving. Returns the chosen path once."""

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
    if imgui.button("OK", imgui.ImVec2(90, 0)):
        if state.name or state.pick_folder:
            chosen = str(folder_path / state.name) if state.name else str(folder_path)
        else:
            state.error = "type or pick a name"
    imgui.same_line()
    if imgui.button("Cancel", imgui.ImVec2(90, 0)) or imgui.is_key_pressed(imgui.Key.escape):
        state.open = False
        imgui.close_current_popup()
    if chosen is not None:
        state.open = False
        imgui.close_current_popup()
    imgui.end_popup()
    return chosen
