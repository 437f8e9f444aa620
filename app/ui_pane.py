"""Beginning a dockable pane.

A docked pane paints no background of its own. The window behind the panes is cleared to the same colour
(AppWindow.end_frame), so the screen looks the same, and on software GL every imgui draw is blended: a
pane's background is a blended pass over its whole area, about a fifth of an idle frame for the four panes.
A floating pane keeps its background. Whether a pane is docked is known only once it has begun, so the
pane's state from the frame before decides.
"""

from __future__ import annotations

from imgui_bundle import imgui

from .ui_state import UiState


def begin_pane(ui: UiState, name: str, flags: int = 0) -> bool:
    """imgui.begin(name) for a pane that docks; returns whether its contents are visible.
    ui.panes_without_background[name] says whether this frame's pane paints no background."""
    docked = ui.docked_panes.get(name, False)
    ui.panes_without_background[name] = docked
    if docked:
        bg = imgui.get_style().color_(imgui.Col_.window_bg)
        imgui.push_style_color(imgui.Col_.window_bg, imgui.ImVec4(bg.x, bg.y, bg.z, 0.0))
    visible, _ = imgui.begin(name, None, flags)
    if docked:
        imgui.pop_style_color()
    ui.docked_panes[name] = imgui.is_window_docked()
    return visible
