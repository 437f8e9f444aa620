"""Undo/redo: order, redo cleared by a new edit, slider drags as one step, the limit, labels, the runs the
history still needs, and the unsaved-changes flag; the previews a run brings for the Materials pane."""

import numpy as np

from app.document import CaptureSettings, Document
from app.history import MERGE_WINDOW_S, History


def _doc_with_capture(run: int = 0) -> Document:
    doc = Document(photo="photo.jpg")
    c = doc.new_capture("texture", [[0, 0], [10, 0], [10, 10], [0, 10]], quad=False)
    c.run = run
    return doc


def test_undo_redo_walk_back_and_forth_in_order():
    doc = Document()
    h = History(doc.to_dict())
    assert not h.can_undo and not h.can_redo and h.undo() is None and h.redo() is None
    for exposure in (1.0, 2.0, 3.0):
        doc.view.exposure = exposure
        assert h.commit(doc, f"exposure {exposure}")
    assert [h.undo().view.exposure for _ in range(3)] == [2.0, 1.0, 0.0]
    assert h.undo() is None and not h.can_undo
    assert [h.redo().view.exposure for _ in range(3)] == [1.0, 2.0, 3.0]
    assert h.redo() is None and not h.can_redo


def test_commit_without_change_adds_no_step():
    doc = Document()
    h = History(doc.to_dict())
    assert not h.commit(doc, "nothing")
    assert not h.can_undo and len(h) == 1


def test_new_edit_after_undo_clears_redo():
    doc = Document()
    h = History(doc.to_dict())
    doc.view.exposure = 1.0
    h.commit(doc, "a")
    doc.view.exposure = 2.0
    h.commit(doc, "b")
    doc = h.undo()
    doc.view.rotation_deg = 45.0
    assert h.commit(doc, "c")
    assert not h.can_redo and h.redo() is None
    assert h.undo().view.rotation_deg == 0.0 and h.undo().view.exposure == 0.0


def test_returned_documents_do_not_alias_the_snapshots():
    doc = _doc_with_capture()
    h = History(doc.to_dict())
    doc.captures[0].corners[0][0] = 5.0
    h.commit(doc, "move corner")
    back = h.undo()
    back.captures[0].corners[0][0] = 99.0      # editing what undo gave must not rewrite history
    assert h.redo().captures[0].corners[0][0] == 5.0
    assert h.undo().captures[0].corners[0][0] == 0.0


def test_slider_drag_with_one_merge_key_is_one_step():
    doc = Document()
    h = History(doc.to_dict())
    for i in range(1, 11):
        doc.view.exposure = i / 10
        assert h.commit(doc, "Exposure", merge_key="view.exposure", now=100.0 + i * 0.05)
    assert len(h) == 2 and h.undo_label == "Exposure"
    assert h.undo().view.exposure == 0.0
    assert h.redo().view.exposure == 1.0


def test_merge_breaks_on_pause_other_key_undo_and_save():
    doc = Document()
    h = History(doc.to_dict())
    doc.view.exposure = 1.0
    h.commit(doc, "Exposure", merge_key="exp", now=0.0)
    doc.view.exposure = 2.0
    h.commit(doc, "Exposure", merge_key="exp", now=MERGE_WINDOW_S + 0.5)   # a pause: a new step
    assert len(h) == 3
    doc.view.rotation_deg = 10.0
    h.commit(doc, "Rotate", merge_key="rot", now=MERGE_WINDOW_S + 0.6)      # another control
    assert len(h) == 4
    doc = h.undo()
    doc.view.rotation_deg = 20.0
    h.commit(doc, "Rotate", merge_key="rot", now=MERGE_WINDOW_S + 0.7)      # after undo: never merged back
    assert len(h) == 4 and h.undo().view.rotation_deg == 0.0
    doc = h.redo()
    h.mark_saved()
    doc.view.rotation_deg = 30.0
    h.commit(doc, "Rotate", merge_key="rot", now=MERGE_WINDOW_S + 0.8)      # after a save: a new step
    assert len(h) == 5 and h.undo().view.rotation_deg == 20.0


def test_merge_ending_where_it_started_removes_the_step():
    doc = Document()
    h = History(doc.to_dict())
    doc.view.exposure = 0.5
    h.commit(doc, "Exposure", merge_key="exp", now=0.0)
    doc.view.exposure = 0.0
    assert h.commit(doc, "Exposure", merge_key="exp", now=0.1)
    assert not h.can_undo and len(h) == 1


def test_limit_keeps_the_newest_steps():
    doc = Document()
    h = History(doc.to_dict(), limit=5)
    for i in range(1, 21):
        doc.view.rotation_deg = float(i)
        h.commit(doc, f"rotate {i}")
    assert len(h) == 6
    seen = []
    while (d := h.undo()) is not None:
        seen.append(d.view.rotation_deg)
    assert seen == [19.0, 18.0, 17.0, 16.0, 15.0]


def test_labels_name_the_step_undo_and_redo_would_take():
    doc = Document()
    h = History(doc.to_dict())
    assert h.undo_label == "" and h.redo_label == ""
    doc.view.exposure = 1.0
    h.commit(doc, "Exposure")
    doc.new_capture("print", [[0, 0], [1, 0], [1, 1], [0, 1]], quad=True, settings=CaptureSettings(seed=3))
    h.commit(doc, "Add print")
    assert h.undo_label == "Add print" and h.redo_label == ""
    h.undo()
    assert h.undo_label == "Exposure" and h.redo_label == "Add print"


def test_referenced_runs_cover_every_reachable_state():
    doc = _doc_with_capture(run=0)
    h = History(doc.to_dict())
    for run in (1, 2, 3):
        doc.captures[0].run = run
        h.commit(doc, f"run {run}")
    doc.remove_capture(doc.captures[0].id)
    h.commit(doc, "remove")
    assert h.referenced_runs() == {1, 2, 3}
    h.undo()
    h.undo()
    doc = h.undo()                                  # back at run 1: runs 2 and 3 are redo targets
    assert h.referenced_runs() == {1, 2, 3}
    doc.captures[0].run = 7
    h.commit(doc, "run 7")                          # redo is gone, and with it runs 2 and 3
    assert h.referenced_runs() == {1, 7}


def test_dirty_follows_the_saved_state():
    doc = Document()
    h = History(doc.to_dict())
    assert not h.dirty
    doc.view.exposure = 1.0
    h.commit(doc, "Exposure")
    assert h.dirty
    h.mark_saved()
    assert not h.dirty
    h.undo()
    assert h.dirty
    h.redo()
    assert not h.dirty
    h.reset(Document(garment="dress.obj"))
    assert not h.dirty and not h.can_undo and not h.can_redo


def test_rewrite_patches_every_state_without_adding_a_step():
    doc = _doc_with_capture()
    doc.captures[0].status = "queued"
    h = History(doc.to_dict())
    doc.view.exposure = 1.0
    h.commit(doc, "Exposure")

    def arrived(state):
        for cd in state["captures"]:
            cd.update(status="done", run=4)

    h.rewrite(arrived)
    assert len(h) == 2 and h.referenced_runs() == {4}
    assert h.undo().captures[0].status == "done"


def test_a_runs_previews_are_8_bit_at_the_size_they_are_shown_and_handed_out_once():
    from app.results import CANDIDATE_PREVIEW_PX, PBR_PREVIEW_PX, THUMBNAIL_PX, RunResult
    from inference.extraction import PBRMaps
    rng = np.random.default_rng(0)
    cands = [rng.random((300, 200, 3)).astype(np.float32) for _ in range(3)]
    maps = PBRMaps(cands[1], cands[1], cands[1][..., 0], cands[1][..., 0])
    r = RunResult("texture", cands, pbr={1: maps})
    r.make_previews(1)
    assert sorted(r.previews) == sorted([("cand", 0), ("cand", 1), ("cand", 2), ("thumb", 1), ("tiled3", 1)]
                                        + [("pbr", 1, n) for n in ("albedo", "normal", "roughness", "metallic")])
    assert all(p.dtype == np.uint8 and p.shape[2] == 4 for p in r.previews.values())
    assert r.previews[("cand", 0)].shape[:2] == (CANDIDATE_PREVIEW_PX, round(200 * CANDIDATE_PREVIEW_PX / 300))
    assert max(r.previews[("thumb", 1)].shape[:2]) == THUMBNAIL_PX
    assert max(r.previews[("pbr", 1, "normal")].shape[:2]) == PBR_PREVIEW_PX
    assert r.previews[("tiled3", 1)].shape[0] == 3 * CANDIDATE_PREVIEW_PX
    first = r.take_preview(("cand", 2), lambda: None)
    assert first is not None and r.take_preview(("cand", 2), lambda: "made again") == "made again"
