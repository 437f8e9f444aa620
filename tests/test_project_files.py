"""Project folders: save/open round trip, saves cut short at every stage, bad folders, autosave and crash
recovery, and the recent-projects list. Images are 8x8 so the whole file runs in a few seconds."""

import json
import os
import shutil
from pathlib import Path

import numpy as np
import pytest

import app.project_files as pf
from app.document import Document, PhotoRef, PrintPlacement
import app.autosave as autosave
from app.autosave import Autosaver, discard_recoverable, find_recoverable, recover
from app.project_files import ProjectError, open_project, save_project
from app.recent_files import RecentFiles
from app.results import ResultStore, RunResult
from inference.extraction import PBRMaps
from common.image_io import read_image_info, write_image

DEAD_PID = 99_999_999          # above any pid_max: no such process
Q8, Q16 = 0.5 / 255 + 1e-6, 0.5 / 65535 + 1e-6


@pytest.fixture(autouse=True)
def fresh_module_state(monkeypatch):
    """Each test starts like a new process: no files known to be written, no project opened."""
    monkeypatch.setattr(pf, "_registry", pf._FileRegistry())
    monkeypatch.setattr(pf, "_last_project", pf._LastProject())


def _rng_image(rng, *shape):
    return rng.random(shape, dtype=np.float32)


def _texture_run(rng) -> RunResult:
    result = RunResult(kind="texture", candidates=[_rng_image(rng, 8, 8, 3) for _ in range(2)],
                       crop=_rng_image(rng, 6, 10, 3), info={"backend": "analytic", "timings": {"pbr": 0.25}})
    for k in range(2):
        result.pbr[k] = PBRMaps(albedo=_rng_image(rng, 8, 8, 3), normal=_rng_image(rng, 8, 8, 3),
                                roughness=_rng_image(rng, 8, 8), metallic=_rng_image(rng, 8, 8),
                                height=_rng_image(rng, 8, 8) if k == 1 else None)
    return result


def _print_run(rng) -> RunResult:
    result = RunResult(kind="print", candidates=[_rng_image(rng, 8, 8, 3) for _ in range(2)],
                       info={"backend": "analytic"})
    for k in range(2):
        result.prints[k] = _rng_image(rng, 8, 8, 4)
    return result


@pytest.fixture()
def project(tmp_path):
    """(doc, store, photo path): a texture capture on run 1 (PBR for both candidates), a print on run 2."""
    rng = np.random.default_rng(7)
    photo = tmp_path / "photos" / "Shirt.PNG"
    write_image(photo, _rng_image(rng, 12, 16, 3))
    mesh = tmp_path / "photos" / "tshirt.obj"
    mesh.write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\nvt 1 0\nvt 0 1\nf 1/1 2/2 3/3\n")
    doc = Document(garment=str(mesh), next_run=3)
    doc.show_photo(PhotoRef(pf.file_identity(photo), str(photo)))
    fabric = doc.new_capture("texture", [[1, 1], [7, 1], [7, 6], [1, 6]], quad=False)
    fabric.run, fabric.status, fabric.chosen, fabric.scale_cm = 1, "done", 1, [8.0, 8.0, 0.5]
    logo = doc.new_capture("print", [[8, 2], [14, 2], [14, 9], [8, 9]], quad=True)
    logo.run, logo.status = 2, "done"
    doc.panel("front").material = fabric.id
    doc.panel("front").prints.append(PrintPlacement(capture_id=logo.id, center_cm=[1.0, 2.0], width_cm=9.0))
    doc.view.exposure = 0.5
    store = ResultStore()
    store.put(1, _texture_run(rng))
    store.put(2, _print_run(rng))
    return doc, store, photo


def _expected_dict(doc: Document, photo_name: str) -> dict:
    d = json.loads(json.dumps(doc.to_dict()))
    for ref in d["photos"]:
        if ref["path"] == d["photo"]:
            ref["path"] = photo_name
    d["photo"] = photo_name
    d["garment"] = "garment.obj" if d["garment"] else ""
    return d


def _snapshot(folder: Path) -> dict:
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


def _assert_runs_close(store_a: ResultStore, store_b: ResultStore):
    runs_a, runs_b = store_a.runs(), store_b.runs()
    assert sorted(runs_a) == sorted(runs_b)
    for run, a in runs_a.items():
        b = runs_b[run]
        assert (a.kind, a.info, sorted(a.pbr), sorted(a.prints)) == (b.kind, b.info, sorted(b.pbr), sorted(b.prints))
        pairs = [(x, y, Q8) for x, y in zip(a.candidates, b.candidates, strict=True)]
        if a.crop is not None:
            pairs.append((a.crop, b.crop, Q8))
        for k, m in a.pbr.items():
            n = b.pbr[k]
            pairs += [(m.albedo, n.albedo, Q8), (m.normal, n.normal, Q16), (m.roughness, n.roughness, Q16),
                      (m.metallic, n.metallic, Q8)]
            assert (m.height is None) == (n.height is None)
            if m.height is not None:
                pairs.append((m.height, n.height, Q16))
        pairs += [(p, b.prints[k], Q8) for k, p in a.prints.items()]
        for x, y, tol in pairs:
            assert x.shape == y.shape and y.dtype == np.float32
            assert np.abs(x - y).max() <= tol


# ---- round trip ---------------------------------------------------------------------------------------

def test_round_trip_keeps_document_and_pixels(project, tmp_path):
    doc, store, photo = project
    folder = save_project(tmp_path / "My Shirt", doc, store)
    assert folder == (tmp_path / "My Shirt").absolute()
    assert doc.photo == str(photo)                              # the caller's document is left alone
    run1 = folder / "runs" / "1"
    assert sorted(p.name for p in run1.iterdir()) == sorted(
        ["candidate_0.png", "candidate_1.png", "crop.png", "info.json"]
        + [f"pbr_{k}_{m}.png" for k in (0, 1) for m in ("albedo", "normal", "roughness", "metallic")]
        + ["pbr_1_height.png"])
    assert sorted(p.name for p in (folder / "runs" / "2").iterdir()) == [
        "candidate_0.png", "candidate_1.png", "info.json", "print_0.png", "print_1.png"]
    assert read_image_info(run1 / "pbr_0_normal.png").format == "uint16"
    assert read_image_info(run1 / "pbr_0_roughness.png").format == "uint16"
    assert read_image_info(folder / "runs" / "2" / "print_0.png").channels == 4
    assert (folder / "photo.png").read_bytes() == photo.read_bytes()
    meta = json.loads((folder / "project.json").read_text())
    assert meta["format"] == pf.FORMAT and meta["version"] == pf.FORMAT_VERSION
    assert sorted(meta["runs"]) == ["1", "2"] and meta["document"]["photo"] == "photo.png"

    opened, opened_store = open_project(folder)
    assert opened.to_dict() == _expected_dict(doc, "photo.png")
    _assert_runs_close(store, opened_store)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["My Shirt", "photos"]   # nothing left beside it


def test_runs_argument_and_runs_missing_from_the_store(project, tmp_path):
    doc, store, _ = project
    store.put(9, _print_run(np.random.default_rng(1)))          # only an undo step still points at run 9
    folder = save_project(tmp_path / "p", doc, store, runs={1, 2, 9})
    assert sorted(open_project(folder)[1].runs()) == [1, 2, 9]
    doc.captures[1].run = 5                                     # a run the store does not hold
    opened, opened_store = open_project(save_project(folder, doc, store))
    assert sorted(opened_store.runs()) == [1]
    assert opened.captures[1].status == "failed" and opened.captures[1].run == 0
    assert "not saved" in opened.captures[1].message


def test_saving_again_links_unchanged_runs_instead_of_encoding(project, tmp_path, monkeypatch):
    doc, store, _ = project
    folder = save_project(tmp_path / "p", doc, store)
    inode = (folder / "runs" / "1" / "candidate_0.png").stat().st_ino
    encoded = []
    real_encode = pf._encode
    monkeypatch.setattr(pf, "_encode", lambda path, *a: (encoded.append(Path(path).name), real_encode(path, *a)))
    doc.view.exposure = 2.0
    save_project(folder, doc, store)
    assert encoded == []
    assert (folder / "runs" / "1" / "candidate_0.png").stat().st_ino == inode

    rng = np.random.default_rng(3)
    store.add_pbr(1, 0, PBRMaps(_rng_image(rng, 8, 8, 3), _rng_image(rng, 8, 8, 3), _rng_image(rng, 8, 8),
                                _rng_image(rng, 8, 8)))
    save_project(folder, doc, store)                            # only the replaced maps are encoded
    assert sorted(encoded) == ["pbr_0_albedo.png", "pbr_0_metallic.png", "pbr_0_normal.png",
                               "pbr_0_roughness.png"]

    monkeypatch.setattr(pf, "_registry", pf._FileRegistry())    # a new session opens the project
    opened, opened_store = open_project(folder)
    encoded.clear()
    save_project(tmp_path / "copy", opened, opened_store)      # Save As: links from the opened project
    assert encoded == []
    _assert_runs_close(store, open_project(tmp_path / "copy")[1])
    assert open_project(tmp_path / "copy")[0].photo == "photo.png"


def test_photo_copy_survives_the_original_being_deleted(project, tmp_path):
    doc, store, photo = project
    folder = save_project(tmp_path / "p", doc, store)
    original = photo.read_bytes()
    photo.unlink()
    save_project(folder, doc, store)                            # doc.photo still names the deleted original
    assert (folder / "photo.png").read_bytes() == original
    doc.photo = "photo.png"                                     # what the app keeps after a save
    save_project(folder, doc, store)
    assert (folder / "photo.png").read_bytes() == original


def test_open_marks_unfinished_captures_cancelled(project, tmp_path):
    doc, store, _ = project
    doc.captures[0].status = "running"
    doc.captures[1].status, doc.captures[1].run = "queued", 7
    opened, _ = open_project(save_project(tmp_path / "p", doc, store))
    assert [(c.status, c.run) for c in opened.captures] == [("cancelled", 1), ("cancelled", 0)]



def test_read_project_leaves_relative_photos_to_the_current_project(project, tmp_path):
    """A background open reads with read_project while the current document stays in use: until
    project_opened, saving that document still finds its relative photo in its own folder."""
    doc, store, _ = project
    other_photo = tmp_path / "photos" / "other.png"
    write_image(other_photo, _rng_image(np.random.default_rng(11), 12, 16, 3))
    other = save_project(tmp_path / "other", Document(photo=str(other_photo)), ResultStore())
    current, current_store = open_project(save_project(tmp_path / "current", doc, store))
    assert current.photo == "photo.png"
    read, _ = pf.read_project(other)
    assert read.photo == "photo.png"
    save_project(tmp_path / "saved", current, current_store)
    assert (tmp_path / "saved" / "photo.png").read_bytes() == (tmp_path / "current" / "photo.png").read_bytes()
    pf.project_opened(other)
    save_project(tmp_path / "saved", read, ResultStore())
    assert (tmp_path / "saved" / "photo.png").read_bytes() == other_photo.read_bytes()

# ---- saves cut short ------------------------------------------------------------------------------------

class Boom(OSError):
    pass


def _fail_on_call(real, n, and_after=False):
    """real, except that call n (counting from 0), and every later one with and_after, raises."""
    calls = []

    def fake(*args, **kwargs):
        calls.append(args)
        if len(calls) - 1 == n or (and_after and len(calls) - 1 > n):
            raise Boom(f"injected failure in call {len(calls)}")
        return real(*args, **kwargs)
    return fake


# encode -1 is the last image of the edited project; rename 0 moves the old project aside, rename 1 moves the
# new one in, and "rename_in_and_back" also fails the rename that would put the old project back
STAGES = [("encode", 0), ("encode", 3), ("encode", -1), ("photo_copy", 0), ("info_json", 0),
          ("project_json", 0), ("rename", 0), ("rename", 1), ("rename_in_and_back", 1)]


@pytest.mark.parametrize("stage,n", STAGES, ids=[f"{s}-{n}" for s, n in STAGES])
def test_interrupted_save_leaves_the_previous_project(project, tmp_path, monkeypatch, stage, n):
    doc, store, _ = project
    folder = save_project(tmp_path / "p", doc, store)
    before = _snapshot(folder)
    expected = _expected_dict(doc, "photo.png")

    rng = np.random.default_rng(11)                             # an edit that needs every kind of write
    new_photo = tmp_path / "photos" / "other.png"
    write_image(new_photo, _rng_image(rng, 5, 5, 3))
    doc.photo = str(new_photo)
    c = doc.new_capture("texture", [[0, 0], [4, 0], [4, 4], [0, 4]], quad=False)
    c.run, c.status = 3, "done"
    store.put(3, _texture_run(rng))
    monkeypatch.setattr(pf, "_registry", pf._FileRegistry())    # so run 1 and 2 are encoded again too

    with monkeypatch.context() as m:
        if stage == "encode":
            images = sum(len(pf._run_images(r)) for r in store.runs().values())
            m.setattr(pf, "_encode", _fail_on_call(pf._encode, n % images))
        elif stage == "photo_copy":
            m.setattr(shutil, "copyfile", _fail_on_call(shutil.copyfile, n))
        elif stage in ("info_json", "project_json"):
            real = pf._write_json_atomic

            def fake(path, *a, **k):
                if Path(path).name == ("info.json" if stage == "info_json" else "project.json"):
                    raise Boom("injected")
                return real(path, *a, **k)
            m.setattr(pf, "_write_json_atomic", fake)
        else:
            m.setattr(os, "rename", _fail_on_call(os.rename, n, and_after=stage == "rename_in_and_back"))
        with pytest.raises(ProjectError, match="could not save"):
            save_project(folder, doc, store)
    if stage == "rename_in_and_back":           # the old project waits beside the folder, whole
        assert not folder.exists() and open_project(folder)[0].to_dict() == expected
    assert _snapshot(folder) == before
    assert sorted(p.name for p in folder.parent.iterdir()) == ["p", "photos"]
    assert open_project(folder)[0].to_dict() == expected


def test_failed_first_save_leaves_nothing(project, tmp_path, monkeypatch):
    doc, store, _ = project
    monkeypatch.setattr(pf, "_encode", _fail_on_call(pf._encode, 2))
    with pytest.raises(ProjectError):
        save_project(tmp_path / "new", doc, store)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["photos"]


def test_failed_cleanup_after_the_swap_still_saves(project, tmp_path, monkeypatch):
    doc, store, _ = project
    folder = save_project(tmp_path / "p", doc, store)
    doc.view.exposure = 3.0
    real_rmtree = shutil.rmtree

    def fake_rmtree(path, *a, **k):
        if ".old-" in str(path):
            raise Boom("injected")
        return real_rmtree(path, *a, **k)
    with monkeypatch.context() as m:
        m.setattr(shutil, "rmtree", fake_rmtree)
        save_project(folder, doc, store)
    assert any(".p.old-" in p.name for p in tmp_path.iterdir())
    assert open_project(folder)[0].view.exposure == 3.0
    assert sorted(p.name for p in tmp_path.iterdir()) == ["p", "photos"]       # open tidied up


def _crash_between_renames(tmp_path, doc, store, new_complete: bool) -> Path:
    """The state a crash between the two renames of a save leaves: the old project and the new one both
    beside the (missing) folder, named by a process that is gone."""
    folder = save_project(tmp_path / "p", doc, store)
    doc.view.exposure = 4.0
    staged = save_project(tmp_path / "staged", doc, store)
    if not new_complete:
        (staged / "project.json").unlink()
    os.rename(folder, tmp_path / f".p.old-{DEAD_PID}-aaaa1111")
    os.rename(staged, tmp_path / f".p.new-{DEAD_PID}-bbbb2222")
    return folder


@pytest.mark.parametrize("new_complete,exposure", [(True, 4.0), (False, 0.5)])
def test_crash_between_renames_opens_one_whole_project(project, tmp_path, new_complete, exposure):
    doc, store, _ = project
    folder = _crash_between_renames(tmp_path, doc, store, new_complete)
    opened, opened_store = open_project(folder)
    assert opened.view.exposure == exposure
    _assert_runs_close(store, opened_store)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["p", "photos"]


# ---- bad input -------------------------------------------------------------------------------------------

def _saved(project, tmp_path) -> Path:
    doc, store, _ = project
    return save_project(tmp_path / "p", doc, store)


def _edit_meta(folder: Path, edit) -> None:
    meta = json.loads((folder / "project.json").read_text())
    edit(meta)
    (folder / "project.json").write_text(json.dumps(meta))


def test_open_errors_say_what_is_wrong(project, tmp_path):
    with pytest.raises(ProjectError, match="no such project folder"):
        open_project(tmp_path / "nowhere")
    (tmp_path / "file.txt").write_text("x")
    with pytest.raises(ProjectError, match="is a file"):
        open_project(tmp_path / "file.txt")
    (tmp_path / "empty").mkdir()
    with pytest.raises(ProjectError, match="project.json is missing"):
        open_project(tmp_path / "empty")

    folder = _saved(project, tmp_path)
    good = (folder / "project.json").read_text()
    (folder / "project.json").write_text(good[: len(good) // 2])
    with pytest.raises(ProjectError, match="damaged"):
        open_project(folder)
    (folder / "project.json").write_text(json.dumps({"hello": 1}))
    with pytest.raises(ProjectError, match="not a FabricDiffusion project"):
        open_project(folder)
    (folder / "project.json").write_text(good)
    _edit_meta(folder, lambda m: m.update(version=pf.FORMAT_VERSION + 1))
    with pytest.raises(ProjectError, match="newer FabricDiffusion"):
        open_project(folder)
    (folder / "project.json").write_text(good)
    _edit_meta(folder, lambda m: m["document"].update(captures=[1, 2]))
    with pytest.raises(ProjectError, match="document .* is damaged"):
        open_project(folder)
    (folder / "project.json").write_text(good)
    (folder / "photo.png").unlink()
    with pytest.raises(ProjectError, match="photo 'photo.png' is missing"):
        open_project(folder)


def test_missing_or_damaged_run_files_fail_only_their_capture(project, tmp_path):
    folder = _saved(project, tmp_path)
    (folder / "runs" / "1" / "pbr_1_normal.png").unlink()
    (folder / "runs" / "2" / "print_1.png").write_bytes(b"\x89PNG\r\n\x1a\n truncated")
    doc, store = open_project(folder)
    assert store.runs() == {}
    fabric, logo = doc.captures
    assert (fabric.status, fabric.run) == ("failed", 0) and "runs/1/: pbr_1_normal.png" in fabric.message
    assert (logo.status, logo.run) == ("failed", 0) and "runs/2/print_1.png is damaged" in logo.message
    assert doc.panels["front"].material == fabric.id            # the rest of the document is intact

    _edit_meta(folder, lambda m: m["runs"].update({"1": {"kind": "texture"}}))
    doc, _ = open_project(folder)
    assert "record of run 1 is damaged" in doc.captures[0].message


def test_save_errors_say_what_is_wrong(project, tmp_path):
    doc, store, photo = project
    (tmp_path / "notes").mkdir()
    (tmp_path / "notes" / "todo.txt").write_text("keep me")
    with pytest.raises(ProjectError, match="not empty and is not a FabricDiffusion project"):
        save_project(tmp_path / "notes", doc, store)
    assert (tmp_path / "notes" / "todo.txt").read_text() == "keep me"
    doc.photo = str(tmp_path / "gone.jpg")
    with pytest.raises(ProjectError, match="gone.jpg is missing"):
        save_project(tmp_path / "p", doc, store)
    assert not (tmp_path / "p").exists()


# ---- autosave and recovery -------------------------------------------------------------------------------

def _pretend_dead(session: Path) -> None:
    lock = json.loads((session / autosave.LOCK_JSON).read_text())
    lock["pid"] = DEAD_PID
    (session / autosave.LOCK_JSON).write_text(json.dumps(lock))


def test_autosave_waits_for_the_interval_and_a_change(project, tmp_path):
    doc, store, _ = project
    saver = Autosaver(tmp_path / "auto" / "s1", interval_s=30)
    assert not saver.maybe_save(Document(), store, now=0.0)     # an untouched new document is not kept
    assert saver.maybe_save(doc, store, now=1.0)
    assert open_project(saver.project_folder)[0].view.exposure == 0.5
    doc.view.exposure = 1.0
    assert not saver.maybe_save(doc, store, now=20.0)           # too soon
    assert saver.maybe_save(doc, store, now=31.0)
    assert not saver.maybe_save(doc, store, now=70.0)           # nothing changed
    store.add_pbr(2, 0, store.get(1).pbr[0])                    # the store changed under the same document
    assert saver.maybe_save(doc, store, now=71.0)
    assert saver.saves == 3 and saver.last_error == ""
    saver.mark_saved(doc, store)                                # the user saved: the autosave is redundant
    assert not saver.project_folder.exists() and not saver.maybe_save(doc, store, now=200.0)


def test_background_autosave_works_on_a_copy(project, tmp_path):
    doc, store, _ = project
    saver = Autosaver(tmp_path / "auto" / "s1", interval_s=0, save_in_background=True)
    assert saver.maybe_save(doc, store, now=0.0)
    doc.view.exposure = 9.0                                     # edits while the thread saves
    doc.captures[0].corners[0][0] = 99.0
    saver.wait(10)
    assert not saver.busy and saver.last_error == "" and saver.saves == 1
    saved = open_project(saver.project_folder)[0]
    assert saved.view.exposure == 0.5 and saved.captures[0].corners[0][0] == 1.0


def test_autosave_failure_is_reported_not_raised(project, tmp_path):
    doc, store, _ = project
    saver = Autosaver(tmp_path / "auto" / "s1", interval_s=0)
    doc.photo = str(tmp_path / "gone.jpg")
    assert saver.maybe_save(doc, store, now=0.0)
    assert "gone.jpg is missing" in saver.last_error and saver.saves == 0


def test_recovery_of_a_dead_session(project, tmp_path):
    doc, store, photo = project
    root = tmp_path / "auto"
    crashed = Autosaver(root / "s-old", interval_s=0)
    crashed.maybe_save(doc, store, now=0.0)
    doc.view.exposure = 2.0
    newer = Autosaver(root / "s-new", interval_s=0)
    newer.maybe_save(doc, store, now=0.0)
    alive = Autosaver(root / "s-alive", interval_s=0)           # this process: still running
    alive.maybe_save(doc, store, now=0.0)
    empty = Autosaver(root / "s-empty")                         # crashed before its first autosave
    for session in ("s-old", "s-new", "s-empty"):
        _pretend_dead(root / session)
    _edit_meta(root / "s-old" / "project", lambda m: m.update(saved_at=m["saved_at"] - 60))

    found = find_recoverable(root)
    assert [c.session_folder.name for c in found] == ["s-new", "s-old"]
    assert found[0].photo_name == "Shirt.PNG" and found[0].captures == 2 and found[0].pid == DEAD_PID
    assert not empty.folder.exists()                            # nothing to recover: tidied away

    recovered, recovered_store = recover(found[0])
    assert recovered.photo == str(photo)                        # the original is still there
    assert _expected_dict(recovered, "x") == _expected_dict(doc, "x")
    _assert_runs_close(store, recovered_store)
    photo.unlink()
    recovered, _ = recover(found[1])
    assert recovered.photo == str(found[1].project_folder / "photo.png") and Path(recovered.photo).is_file()
    assert recovered.view.exposure == 0.5

    discard_recoverable(found[1])
    assert [c.session_folder.name for c in find_recoverable(root)] == ["s-new"]
    alive.clear()                                               # a clean exit leaves nothing to recover
    assert not alive.folder.exists()
    assert not alive.maybe_save(doc, store, now=99.0)
    assert sorted(p.name for p in root.iterdir()) == ["s-new"]


def test_reused_pid_is_not_taken_for_the_crashed_session(project, tmp_path):
    doc, store, _ = project
    saver = Autosaver(tmp_path / "auto" / "s1", interval_s=0)
    saver.maybe_save(doc, store, now=0.0)
    assert find_recoverable(tmp_path / "auto") == []
    lock = json.loads((saver.folder / autosave.LOCK_JSON).read_text())
    lock["process_start"] = "1"                                 # our pid, but a process started earlier
    (saver.folder / autosave.LOCK_JSON).write_text(json.dumps(lock))
    assert len(find_recoverable(tmp_path / "auto")) == 1
    assert find_recoverable(tmp_path / "no-such-root") == []


# ---- recent files ----------------------------------------------------------------------------------------

def test_recent_files_order_dedup_limit_and_missing_folders(tmp_path):
    folders = [tmp_path / f"p{i}" for i in range(5)]
    for f in folders:
        f.mkdir()
    recent = RecentFiles(tmp_path / "state" / "recent.json", limit=3)
    assert recent.items() == []
    for f in folders[:3]:
        recent.add(f)
    recent.add(str(folders[0]) + "/")                           # the same folder again moves to the front
    assert recent.items() == [folders[0], folders[2], folders[1]]
    recent.add(folders[3])
    assert recent.items() == [folders[3], folders[0], folders[2]]
    shutil.rmtree(folders[0])
    assert recent.items() == [folders[3], folders[2]]
    assert RecentFiles(tmp_path / "state" / "recent.json", limit=3).items() == [folders[3], folders[2]]
    assert sorted(p.name for p in (tmp_path / "state").iterdir()) == ["recent.json"]   # no temp files left
    (tmp_path / "state" / "recent.json").write_text("{not json")
    assert recent.items() == []
    recent.add(folders[4])
    assert recent.items() == [folders[4]]


# ---- damaged documents: one message naming the field, never a crash or a hang ---------------------------

@pytest.mark.parametrize("edit,field", [
    (lambda d: d["captures"][0].update(run="1"), "captures[0].run"),
    (lambda d: d["captures"][0].update(corners="0,0,1,1"), "captures[0].corners"),
    (lambda d: d.update(strokes={"strokes": "x"}), "strokes.strokes"),
    (lambda d: d["captures"][0].update(kind="velvet"), "captures[0].kind"),
    (lambda d: d["captures"][0].update(status=3), "captures[0].status"),
    (lambda d: d["panels"]["front"]["tiling"].update(width_cm=float("nan")), "panels['front'].tiling.width_cm"),
    (lambda d: d["panels"]["front"]["tiling"].update(angle_deg=float("inf")), "panels['front'].tiling.angle_deg"),
    (lambda d: d["captures"][0]["settings"].update(samples=10_000_000), "captures[0].settings.samples"),
    (lambda d: d["captures"][0].update(corners=[[0, 0]] * 4 + [[1, 1]]), "captures[0].corners"),
    (lambda d: d.update(captures=[{}] * 5000), "captures"),
    (lambda d: d["view"].update(white_balance=[1.0, 0.0, 1.0]), "view.white_balance[1]"),
    (lambda d: d["view"].update(white_balance="warm"), "view.white_balance"),
    (lambda d: d["photos"][0].update(neutral=[0.5, "x", 0.5]), "photos[0].neutral[1]"),
    (lambda d: d["photos"][0].update(neutral=[0.5, 0.5]), "photos[0].neutral"),
    (lambda d: d["photos"][0].update(neutral=[0.5, 0.5, 3.0]), "photos[0].neutral[2]"),
    (lambda d: d["view"].update(white_balance=None), "view.white_balance"),
])
def test_damaged_document_fields_are_named(project, tmp_path, edit, field):
    doc, store, _ = project
    folder = save_project(tmp_path / "p", doc, store)
    meta = json.loads((folder / "project.json").read_text())
    edit(meta["document"])
    (folder / "project.json").write_text(json.dumps(meta))
    with pytest.raises(ProjectError) as info:
        open_project(folder)
    assert field in str(info.value) and "\n" not in str(info.value)


def test_deeply_nested_and_huge_run_indexes_are_refused_quickly(project, tmp_path):
    import time
    doc, store, _ = project
    folder = save_project(tmp_path / "p", doc, store)
    meta_text = (folder / "project.json").read_text()
    (folder / "project.json").write_text(meta_text[:-1] + ', "x": ' + "[" * 100_000 + "]" * 100_000 + "}")
    with pytest.raises(ProjectError, match="damaged"):
        open_project(folder)
    meta = json.loads(meta_text)
    meta["runs"]["1"]["candidates"] = 10_000_000
    (folder / "project.json").write_text(json.dumps(meta))
    t = time.perf_counter()
    opened, _ = open_project(folder)
    assert time.perf_counter() - t < 5
    assert opened.captures[0].status == "failed" and "damaged" in opened.captures[0].message


def test_every_photo_of_the_project_is_kept(project, tmp_path):
    """Photos of the same name from two folders become photo.png and photo-2.png; each capture keeps its
    photo through save, reopen, re-save and an autosave recovery; a removed photo leaves with its captures."""
    doc, store, photo = project
    rng = np.random.default_rng(5)
    second = tmp_path / "other" / photo.name
    second.parent.mkdir()
    write_image(second, _rng_image(rng, 9, 11, 3))
    first_id = doc.photo_id
    doc.strokes.strokes = [{"points": [[1.0, 1.0]], "radius": 2.0, "foreground": True}]
    doc.show_photo(PhotoRef(pf.file_identity(second), str(second)))
    on_second = doc.new_capture("texture", [[1, 1], [5, 1], [5, 5], [1, 5]], quad=False)
    assert doc.strokes.strokes == [] and doc.photo_ref(first_id).strokes[0]["radius"] == 2.0
    folder = save_project(tmp_path / "p", doc, store)
    assert (folder / "photo.png").read_bytes() == photo.read_bytes()
    assert (folder / "photo-2.png").read_bytes() == second.read_bytes()
    opened, _ = open_project(folder)
    assert [p.path for p in opened.photos] == ["photo.png", "photo-2.png"] and opened.photo == "photo-2.png"
    assert opened.capture(on_second.id).photo_id == opened.photo_id != first_id
    opened.show_photo(opened.photo_ref(first_id))                # back to the first: its strokes come back
    assert opened.photo == "photo.png" and opened.strokes.strokes[0]["radius"] == 2.0
    saver = Autosaver(tmp_path / "autosave" / "s", interval_s=0, save_in_background=False)
    saver.maybe_save(doc, store, now=0.0)
    _pretend_dead(tmp_path / "autosave" / "s")
    second.unlink()
    again = save_project(folder, opened, store)                  # the copies are linked, the originals unneeded
    assert (again / "photo-2.png").is_file() and sorted(open_project(again)[0].to_dict()["photos"][1]) == [
        "id", "neutral", "path", "strokes"]
    found = find_recoverable(tmp_path / "autosave")[0]
    recovered, _ = recover(found)
    assert recovered.photos[0].path == str(photo)                # the original, still there
    assert recovered.photos[1].path == str(found.project_folder / "photo-2.png")   # its original is gone

    opened.remove_photo(first_id)
    assert [p.path for p in opened.photos] == ["photo-2.png"] and opened.photo == "photo-2.png"
    assert all(c.photo_id != first_id for c in opened.captures)
    assert all(p.material == "" or opened.capture(p.material) for p in opened.panels.values())


def test_spilled_runs_wait_on_disk_and_save_by_link(project, tmp_path):
    """Runs nothing shows go to the spill (project files on disk) and come back when asked for, as a saved
    project would give them back; a save links their files instead of encoding them."""
    from app.results import SpilledRun
    from app.run_spill import RunSpill
    doc, store, _ = project
    rng = np.random.default_rng(3)
    for run in range(3, 15):
        store.put(run, _texture_run(rng))
    originals = store.runs()
    store.use_spill(RunSpill(tmp_path / "spill"))
    assert store.spill_cold(keep={1}, hot=2) == 11            # 13 cold runs, the 2 most recent stay
    store.wait_spilled()
    held = store.runs()
    assert store.in_memory() == 3 and isinstance(held[1], RunResult) and isinstance(held[2], SpilledRun)
    assert not isinstance(held[14], SpilledRun) and not isinstance(held[13], SpilledRun)   # the most recent
    back = store.get(2)                                          # read back, and kept in memory again
    assert isinstance(store.runs()[2], RunResult)
    single = ResultStore()
    single.put(2, originals[2])
    _assert_runs_close(single, _one_run_store(2, back))
    folder = save_project(tmp_path / "p", doc, store)            # runs 1 and 2: 2 links its spilled files
    spilled_file = held[2].folder / held[2].rel_dir / "candidate_0.png"
    assert (folder / "runs" / "2" / "candidate_0.png").stat().st_ino == spilled_file.stat().st_ino
    doc.captures[0].run = 5                                      # a run that is still spilled
    again = save_project(tmp_path / "p", doc, store)
    assert (again / "runs" / "5" / "pbr_1_height.png").stat().st_ino == (
        held[5].folder / held[5].rel_dir / "pbr_1_height.png").stat().st_ino
    _assert_runs_close(_one_run_store(5, originals[5]), _one_run_store(5, open_project(again)[1].get(5)))
    maps = originals[4].pbr[0]
    store.add_pbr(6, 3, maps)                                    # new maps: back in memory, whole
    assert isinstance(store.runs()[6], RunResult) and sorted(store.get(6).pbr) == [0, 1, 3]


def _one_run_store(run, result):
    s = ResultStore()
    s.put(run, result)
    return s


def test_a_document_from_before_photo_ids_ties_its_captures_to_its_photo():
    """An old file: its photo has no id and neither do its captures. Claimed with the photo's hash, the
    captures belong to that photo and no longer show over another one."""
    doc = Document.from_dict({"photo": "photo.png", "captures": [
        {"id": "c1", "name": "Fabric 1", "corners": [[0, 0], [4, 0], [4, 4], [0, 4]]}]})
    assert doc.photos[0].id == "" and doc.on_current_photo(doc.captures[0])
    doc.claim_unassigned("abc123")
    assert doc.photo_id == doc.photos[0].id == doc.captures[0].photo_id == "abc123"
    doc.show_photo(PhotoRef("def456", "/elsewhere/other.png"))
    assert not doc.on_current_photo(doc.captures[0])
