"""No code from a file ever runs and nothing outside a folder is read through it: pickle payloads planted
wherever a checkpoint or weights are read, model cards that name files outside their folder, and project
files that refer to files outside their own folder."""

import json
import os
import pickle
import subprocess
import sys
from pathlib import Path

import pytest

from conftest import ROOT


class _Payload:
    """Unpickling this creates the sentinel file: proof that a pickle was loaded."""

    def __init__(self, sentinel: Path):
        self.sentinel = sentinel

    def __reduce__(self):
        return (os.system, (f"touch {self.sentinel}",))


def _plant_pickle(path: Path, sentinel: Path) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    import torch
    torch.save({"model": _Payload(sentinel)}, path)      # a real torch zip pickle, as an attacker would plant


def _cli(*args, cwd=ROOT, timeout=120):
    return subprocess.run([sys.executable, "-m", "app.cli", *args], cwd=cwd, capture_output=True, text=True,
                          timeout=timeout)


def test_pickle_payload_is_well_formed(tmp_path):
    """The payload really runs when unpickled, so the tests below would notice a pickle load."""
    sentinel = tmp_path / "ran"
    pickle.loads(pickle.dumps(_Payload(sentinel)))
    assert sentinel.exists()


@pytest.mark.slow
def test_resume_never_unpickles_a_checkpoint(tmp_path):
    run, sentinel = tmp_path / "run", tmp_path / "ran"
    _plant_pickle(run / "checkpoint.pt", sentinel)
    r = _cli("train", "texture", "--data", str(tmp_path / "no-data"), "--out", str(run), "--resume")
    assert not sentinel.exists()
    assert r.returncode != 0 and "Traceback" not in r.stderr
    assert "never loaded" in r.stderr


def test_a_pickle_named_like_a_safetensors_checkpoint_is_refused(tmp_path):
    from inference.compact.checkpoint import CheckpointError, load_checkpoint
    path, sentinel = tmp_path / "checkpoint.safetensors", tmp_path / "ran"
    _plant_pickle(path, sentinel)
    with pytest.raises(CheckpointError, match="not a readable checkpoint"):
        load_checkpoint(path)
    assert not sentinel.exists()


def test_init_from_a_pickle_is_refused(tmp_path):
    from inference.compact.training import TrainConfig, train
    sentinel = tmp_path / "ran"
    for name in ("model.safetensors", "model.pt"):
        _plant_pickle(tmp_path / "source" / name, sentinel)
        cfg = TrainConfig(kind="pbr", steps=1, init_from=str(tmp_path / "source" / name), threads=1,
                          model={"widths": [8, 8, 8]})
        with pytest.raises(ValueError, match="safetensors"):
            train(cfg, tmp_path / "no-data", tmp_path / f"run-{name}", print_fn=lambda m: None)
    assert not sentinel.exists()


def _model_folder(tmp_path: Path, card: dict, weights_name="pbr_estimator.safetensors", sentinel=None) -> Path:
    folder = tmp_path / "models"
    folder.mkdir(exist_ok=True)
    if sentinel is not None:
        _plant_pickle(folder / weights_name, sentinel)
    (folder / "pbr_estimator.json").write_text(json.dumps(card))
    return folder


def test_compact_loader_refuses_a_pickle_with_a_matching_checksum(tmp_path):
    from inference.backends.compact import load_compact
    from inference.compact.weights import sha256
    from inference.extraction import ExtractionError
    sentinel = tmp_path / "ran"
    folder = _model_folder(tmp_path, {}, sentinel=sentinel)
    card = {"kind": "pbr", "model": {}, "weights": "pbr_estimator.safetensors",
            "sha256": sha256(folder / "pbr_estimator.safetensors")}
    (folder / "pbr_estimator.json").write_text(json.dumps(card))
    with pytest.raises(ExtractionError, match="not a readable safetensors"):
        load_compact("pbr", folder)
    assert not sentinel.exists()


@pytest.mark.parametrize("weights", ["../secret.safetensors", "/etc/passwd", "../../etc/passwd", "sub/x.safetensors",
                                     "pbr_estimator.pt", "", 7, None])
def test_model_card_cannot_name_a_file_outside_its_folder(tmp_path, weights, monkeypatch):
    from inference.backends.compact import load_compact
    from inference.compact import weights as weights_module
    from inference.extraction import ExtractionError
    (tmp_path / "secret.safetensors").write_bytes(b"secret")
    folder = _model_folder(tmp_path, {"kind": "pbr", "model": {}, "weights": weights, "sha256": "0" * 64})
    read = []
    monkeypatch.setattr(weights_module, "sha256", lambda p: read.append(p) or "0" * 64)
    with pytest.raises(ExtractionError, match="'weights' must be the name of a .safetensors file"):
        load_compact("pbr", folder)
    assert read == []                    # refused before a byte was read


def test_model_card_weights_link_out_of_the_folder_is_refused(tmp_path):
    from inference.backends.compact import load_compact
    from inference.extraction import ExtractionError
    (tmp_path / "secret.safetensors").write_bytes(b"secret")
    folder = _model_folder(tmp_path, {"kind": "pbr", "model": {}, "weights": "w.safetensors", "sha256": "0" * 64})
    (folder / "w.safetensors").symlink_to(tmp_path / "secret.safetensors")
    with pytest.raises(ExtractionError, match="link to a file outside"):
        load_compact("pbr", folder)


@pytest.mark.parametrize("card", ["[1, 2]", '"text"', "{", "[" * 5000 + "]" * 5000, '{"kind": "pbr", "model": 3}'])
def test_damaged_model_cards_are_one_line_messages(tmp_path, card):
    from inference.backends.compact import load_compact
    from inference.extraction import ExtractionError
    folder = tmp_path / "models"
    folder.mkdir()
    (folder / "pbr_estimator.json").write_text(card)
    with pytest.raises(ExtractionError) as info:
        load_compact("pbr", folder)
    assert "\n" not in str(info.value)


@pytest.mark.slow
def test_extract_checkpoint_card_that_is_a_list_is_a_message(tmp_path):
    folder = tmp_path / "models"
    folder.mkdir()
    (folder / "model_card.json").write_text("[]")
    photo = ROOT / "assets/photos/sample_tee_check.png"
    r = _cli("extract", str(photo), "--box", "460,620,200,200", "--backend", "compact", "--checkpoint", str(folder),
             "-o", str(tmp_path / "out"))
    assert r.returncode != 0 and "Traceback" not in r.stderr, r.stderr[-2000:]


# ---- project files refer only to files inside their folder ----------------------------------------------

def _saved_project(tmp_path: Path) -> Path:
    from app.document import Document
    from app.project_files import save_project
    from app.results import ResultStore
    from common.image_io import write_image
    import numpy as np
    photo = tmp_path / "mine" / "photo_in.png"
    write_image(photo, np.full((8, 8, 3), 0.5, np.float32))
    return save_project(tmp_path / "proj", Document(photo=str(photo)), ResultStore())


def _edit_document(folder: Path, **fields) -> None:
    meta = json.loads((folder / "project.json").read_text())
    meta["document"].update(fields)
    (folder / "project.json").write_text(json.dumps(meta))


@pytest.mark.parametrize("field,value", [
    ("photo", "/etc/passwd"), ("photo", "../secret.txt"), ("photo", "runs/../../secret.txt"), ("photo", "~/x"),
    ("garment", "/etc/passwd"), ("garment", "../secret.txt"),
    ("photos", [{"id": "a", "path": "/etc/passwd"}]), ("photos", [{"id": "a", "path": "../secret.txt"}]),
    ("photos", [{"id": "a", "path": "photo.png"}, {"id": "b", "path": "runs/../../secret.txt"}]),
])
def test_project_references_outside_the_folder_are_refused(tmp_path, field, value):
    from app.project_files import ProjectError, open_project, save_project
    folder = _saved_project(tmp_path)
    (tmp_path / "secret.txt").write_text("secret")
    _edit_document(folder, **{field: value})
    with pytest.raises(ProjectError, match="outside the project folder"):
        open_project(folder)
    # Save of a document that carries the reference (as a crafted autosave would) refuses it too.
    from app.document import Document
    from app.results import ResultStore
    absolute = (value if isinstance(value, str) else value[-1]["path"]).startswith("/")
    doc = Document(**{field: value}) if not absolute else None
    if doc is not None:
        with pytest.raises(ProjectError):
            save_project(tmp_path / "resaved", doc, ResultStore(), photo_base=folder)
        assert not (tmp_path / "resaved").exists()


@pytest.mark.parametrize("target", ["secret", "inside"])
def test_project_photo_that_is_a_symlink_is_refused(tmp_path, target):
    from app.project_files import ProjectError, open_project
    folder = _saved_project(tmp_path)
    (tmp_path / "secret.txt").write_text("secret")
    (folder / "photo.png").unlink()
    (folder / "photo.png").symlink_to(tmp_path / "secret.txt" if target == "secret" else folder / "project.json")
    with pytest.raises(ProjectError, match="symbolic link"):
        open_project(folder)


def test_run_file_that_links_out_is_not_read_or_copied(tmp_path):
    """A run whose image is a symlink comes back failed; re-saving copies nothing from outside."""
    import numpy as np
    from app.document import Document
    from app.project_files import open_project, save_project
    from app.results import ResultStore, RunResult
    from common.image_io import write_image
    photo = tmp_path / "mine" / "p.png"
    write_image(photo, np.full((8, 8, 3), 0.5, np.float32))
    doc = Document(photo=str(photo), next_run=2)
    c = doc.new_capture("texture", [[0, 0], [4, 0], [4, 4], [0, 4]], quad=False)
    c.run, c.status = 1, "done"
    store = ResultStore()
    store.put(1, RunResult(kind="texture", candidates=[np.zeros((8, 8, 3), np.float32)], info={}))
    folder = save_project(tmp_path / "proj", doc, store)
    secret = tmp_path / "secret.png"
    write_image(secret, np.full((8, 8, 3), 0.9, np.float32))
    (folder / "runs/1/candidate_0.png").unlink()
    (folder / "runs/1/candidate_0.png").symlink_to(secret)
    opened, opened_store = open_project(folder)
    assert opened.captures[0].status == "failed" and "symbolic link" in opened.captures[0].message
    assert opened_store.get(1) is None
    resaved = save_project(tmp_path / "resaved", opened, opened_store, photo_base=folder)
    assert not any(p.is_symlink() for p in resaved.rglob("*"))
    assert not (resaved / "runs").exists() or not any((resaved / "runs").rglob("*.png"))


def test_environment_in_a_project_is_a_bundled_name(tmp_path):
    from app.project_files import ProjectError, open_project
    folder = _saved_project(tmp_path)
    meta = json.loads((folder / "project.json").read_text())
    meta["document"]["view"] = {"environment": "/etc/passwd"}
    (folder / "project.json").write_text(json.dumps(meta))
    with pytest.raises(ProjectError, match="bundled environment"):
        open_project(folder)


@pytest.mark.slow
def test_extract_writes_only_into_its_output_folder(tmp_path):
    """strace of a whole `extract`: every file it creates, opens for writing, renames or removes lies in the
    folder beside its output (where the output and its staging folder live) or in its own temporary folder."""
    import re
    import shutil as sh
    if sh.which("strace") is None:
        pytest.skip("machine: strace is not installed")
    work, tmp = tmp_path / "work", tmp_path / "tmp"
    work.mkdir()
    tmp.mkdir()
    log = tmp_path / "strace.log"
    env = {**os.environ, "HOME": str(tmp_path / "home"), "TMPDIR": str(tmp), "PYTHONDONTWRITEBYTECODE": "1",
           "XDG_CACHE_HOME": str(tmp_path / "home" / ".cache")}
    photo = ROOT / "assets/photos/sample_tee_check.png"
    r = subprocess.run(["strace", "-f", "-qq", "-o", str(log), "-e", "trace=openat,creat,mkdir,mkdirat,rename,renameat,"
                        "renameat2,unlink,unlinkat,rmdir,link,linkat,symlink,symlinkat", sys.executable, "-m", "app.cli",
                        "extract", str(photo), "--box", "460,620,200,200", "--pbr-estimator", "analytic",
                        "-o", str(work / "out")], cwd=work, env=env, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr[-2000:]
    writes = []
    for line in log.read_text().splitlines():
        if "= -1" in line:
            continue                             # failed calls change nothing
        call = line.split("(", 1)[0].split()[-1]
        if call == "openat" and not re.search(r"O_WRONLY|O_RDWR|O_CREAT|O_TRUNC", line):
            continue
        writes += re.findall(r'"([^"]+)"', line)
    allowed = (str(work), str(tmp), str(tmp_path / "home"), "/dev/", "/proc/", "/sys/")
    outside = sorted({p for p in writes if p.startswith("/") and not p.startswith(allowed)})
    assert not outside, outside
