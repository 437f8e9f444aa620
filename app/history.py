"""Undo and redo for every edit, as whole-document snapshots.

Why snapshots rather than commands: the document is a small dict (pixels live in the ResultStore and are
never changed, a capture only names its run), so storing Document.to_dict() after each edit is cheap and
cannot drift out of step with the code that made the edit. Edits that arrive as a stream (a slider drag,
a corner drag) pass a merge key and become one undo step.
"""

from __future__ import annotations

import copy
import time
from dataclasses import dataclass
from typing import Callable, Optional

from .document import Document

MERGE_WINDOW_S = 1.0   # commits with the same merge key closer than this join one step


@dataclass
class _Step:
    state: dict                   # Document.to_dict() after the edit
    label: str                    # what the edit was, for "Undo <label>"
    merge_key: Optional[str]
    time: float                   # when the step last absorbed a commit (monotonic seconds)


class History:
    """The states a document went through; `_index` is the one the document is in now."""

    def __init__(self, doc_dict: dict, limit: int = 200):
        if limit < 1:
            raise ValueError(f"history limit must be at least 1 (got {limit})")
        self.limit = int(limit)
        self._steps: list[_Step] = []
        self._index = 0
        self._saved_state: Optional[dict] = None
        self._merge_open = False
        self._edits = 0
        self._reset_to(copy.deepcopy(doc_dict))

    # ---- recording -----------------------------------------------------------------------------------

    def commit(self, doc: Document, label: str, merge_key: str | None = None, now: float | None = None) -> bool:
        """Record the document's state after an edit. False when nothing changed (no step is added).

        A commit with the same non-None merge_key as the step before it, within MERGE_WINDOW_S of that
        step's last commit, updates that step instead of adding one; an undo, redo or save closes the step.
        """
        now = time.monotonic() if now is None else float(now)
        state = doc.to_dict()
        if state == self._steps[self._index].state:
            return False
        self._edits += 1
        del self._steps[self._index + 1:]
        top = self._steps[self._index]
        if (merge_key is not None and self._merge_open and self._index > 0 and top.merge_key == merge_key
                and now - top.time <= MERGE_WINDOW_S):
            top.state, top.label, top.time = state, label, now
            if state == self._steps[self._index - 1].state:
                # the drag came back to where it started: the step undoes nothing, so drop it
                del self._steps[self._index]
                self._index -= 1
                self._merge_open = False
            return True
        self._steps.append(_Step(state, label, merge_key, now))
        self._index += 1
        self._merge_open = merge_key is not None
        overflow = len(self._steps) - (self.limit + 1)
        if overflow > 0:
            del self._steps[:overflow]
            self._index -= overflow
        return True

    def rewrite(self, patch: Callable[[dict], Optional[dict]]) -> None:
        """Apply patch to every stored state (it edits the dict in place, or returns a replacement).

        For facts that are not edits, such as a job's result arriving for a capture: they must hold in every
        state undo or redo can reach, and must not become an undo step of their own. The saved state is left
        alone, so the document reads as changed until it is saved again.
        """
        for step in self._steps:
            replaced = patch(step.state)
            if replaced is not None:
                step.state = replaced
        self._merge_open = False

    def reset(self, doc: Document) -> None:
        """Forget every step (a project was opened or a new one started); the document counts as saved."""
        self._reset_to(doc.to_dict())

    def mark_unsaved(self) -> None:
        """The current state is on no disk (a recovered autosave): dirty until saved."""
        self._saved_state = None
        self._merge_open = False

    @property
    def edits(self) -> int:
        """How many times the document's state was changed by an edit, an undo, a redo or a reset (a rewrite,
        which records a fact rather than an edit, does not count): equal counts mean no edit in between."""
        return self._edits

    def mark_saved(self) -> None:
        """The current state is what is on disk now."""
        self._saved_state = copy.deepcopy(self._steps[self._index].state)
        self._merge_open = False

    # ---- moving ----------------------------------------------------------------------------------------

    def undo(self) -> Optional[Document]:
        """The document as it was before the last edit, or None when there is nothing to undo."""
        if not self.can_undo:
            return None
        self._index -= 1
        self._merge_open = False
        self._edits += 1
        return self._document_at(self._index)

    def redo(self) -> Optional[Document]:
        if not self.can_redo:
            return None
        self._index += 1
        self._merge_open = False
        self._edits += 1
        return self._document_at(self._index)

    # ---- what the UI shows -----------------------------------------------------------------------------

    @property
    def can_undo(self) -> bool:
        return self._index > 0

    @property
    def can_redo(self) -> bool:
        return self._index < len(self._steps) - 1

    @property
    def undo_label(self) -> str:
        """The edit undo would take back ('' when none)."""
        return self._steps[self._index].label if self.can_undo else ""

    @property
    def redo_label(self) -> str:
        return self._steps[self._index + 1].label if self.can_redo else ""

    @property
    def dirty(self) -> bool:
        """The current state differs from the last saved one (undoing back to it makes this False again)."""
        return self._steps[self._index].state != self._saved_state

    def referenced_runs(self) -> set[int]:
        """Every run number a capture holds in any state undo or redo can reach: ResultStore.keep_only(this)
        frees the pixels of everything else."""
        runs = set()
        for step in self._steps:
            for capture in step.state.get("captures", []):
                run = int(capture.get("run", 0) or 0)
                if run:
                    runs.add(run)
        return runs

    def __len__(self) -> int:
        """Number of states kept, the current one included."""
        return len(self._steps)

    # ---- internals -------------------------------------------------------------------------------------

    def _reset_to(self, state: dict) -> None:
        self._steps = [_Step(state, "", None, float("-inf"))]
        self._index = 0
        self._edits += 1
        self._saved_state = copy.deepcopy(state)
        self._merge_open = False

    def _document_at(self, index: int) -> Document:
        # from_dict keeps the lists it is given, so hand it a copy: edits to the returned document must not
        # reach into the stored snapshot
        return Document.from_dict(copy.deepcopy(self._steps[index].state))
