"""Synthetic pairs: splits never overlap, crops lie on the garment, x and x0 show the same fabric, the
builder is deterministic, resumes after being killed and leaves no half-written shard."""

import json
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from conftest import ROOT, SYNTH_DATA

pytestmark = pytest.mark.slow          # renders, trains, or runs the CLI and the app: make test-fast leaves it out



@pytest.fixture(scope="module")
def pair_renderer(gl_ctx):
    from inference.synth.pair_renderer import PairConfig, PairRenderer
    from inference.synth.splits import load_split
    r = PairRenderer(gl_ctx, load_split("train", SYNTH_DATA), PairConfig(crop_background=(1.0, 0.0, 1.0)))
    yield r
    r.release()


def test_splits_share_nothing():
    from inference.synth.splits import SplitError, check_disjoint, load_split, SPLITS_FILE
    train, test = load_split("train", SYNTH_DATA), load_split("test", SYNTH_DATA)
    assert not {g.path for g in train.garments} & {g.path for g in test.garments}
    assert not set(train.pbr_materials) & set(test.pbr_materials)
    assert not set(train.albedo_only) & set(test.albedo_only)
    assert not set(train.environments) & set(test.environments)
    assert train.procedural_seeds[1] <= test.procedural_seeds[0]
    assert train.print_seeds[1] <= test.print_seeds[0]
    table = json.loads(SPLITS_FILE.read_text())
    table["environments"]["test"].append(table["environments"]["train"][0])
    with pytest.raises(SplitError, match="share environments"):
        check_disjoint(table)


def test_crops_lie_on_the_garment(pair_renderer):
    """Every chosen crop is covered by garment, facing the camera; the rendered crop shows no background
    (the crop background is magenta here)."""
    from renderer.material import Material, PanelLook
    rng = np.random.default_rng(7)
    cfg = pair_renderer.config
    for _ in range(6):
        setup = pair_renderer._garment_setup(rng, PanelLook(Material.solid("grey", (0.5, 0.5, 0.5))), 6.0)
        gb = setup["gbuffer"]
        box = pair_renderer._find_crop(rng, setup["layout"], 6.0, [])
        assert box is not None, setup["meta"]
        x0, y0, side = box
        region = (slice(int(np.floor(y0)), int(np.ceil(y0 + side))), slice(int(np.floor(x0)), int(np.ceil(x0 + side))))
        assert gb.coverage[region].all() and (gb.facing[region] >= cfg.min_facing).all()
        x, _, _ = pair_renderer._render_crop(rng, setup, box)
        magenta = (x[:, :, 0] > 0.8) & (x[:, :, 1] < 0.2) & (x[:, :, 2] > 0.8)
        assert magenta.mean() < 0.002


def test_x_and_x0_show_the_same_fabric(pair_renderer):
    """Each pair's metadata names the target's material, and its colours match its own x0 better than
    another scene's."""
    rng = np.random.default_rng(11)
    scenes = [pair_renderer.texture_scene(rng, f"s{i}") for i in range(6)]
    scenes = [s for s in scenes if s.pairs]
    assert len(scenes) >= 4

    def chroma(image):
        a = image.reshape(-1, 3).astype(np.float64) + 1e-3
        return (a / a.sum(axis=1, keepdims=True)).mean(axis=0)

    wins = 0
    total = 0
    for i, s in enumerate(scenes):
        for p in s.pairs:
            assert p.target_key == s.target.key
            assert p.meta["material_id"] == s.target.meta["material_id"]
            assert p.x.shape == (256, 256, 3) and s.target.images["x0"].shape == (256, 256, 3)
            own = np.linalg.norm(chroma(p.x) - chroma(s.target.images["x0"]))
            others = [np.linalg.norm(chroma(p.x) - chroma(o.target.images["x0"])) for o in scenes if o is not s]
            wins += own <= np.median(others)
            total += 1
    assert wins / total >= 0.8, (wins, total)


def test_print_pairs_target_the_art(pair_renderer):
    rng = np.random.default_rng(3)
    made = 0
    for i in range(4):
        scene = pair_renderer.print_scene(rng, f"p{i}")
        target = scene.target.images["print"]
        assert target.shape == (256, 256, 4)
        assert 0.0 <= target.min() and target.max() <= 1.0
        assert target[:, :, 3].max() > 0.9 and target[0, :, 3].max() < 0.05
        np.testing.assert_allclose(scene.target.images["print_on_black"], target[:, :, :3] * target[:, :, 3:], atol=1e-6)
        for p in scene.pairs:
            lo, hi = pair_renderer.split.print_seeds
            assert lo <= p.meta["print_seed"] < hi
            assert 0.4 <= p.meta["print_roughness"] <= 0.7 and 0.0 <= p.meta["print_metallic"] <= 0.3
            made += 1
    assert made >= 3


def test_deformation_is_deterministic_and_keeps_uvs():
    from inference.synth.deformation import deform_garment
    from renderer.assets import DEFAULT_GARMENT
    from renderer.garment import load_garment
    g = load_garment(DEFAULT_GARMENT)
    a, b = deform_garment(g, 5), deform_garment(g, 5)
    np.testing.assert_array_equal(a.positions, b.positions)
    np.testing.assert_array_equal(a.uvs, g.uvs)
    moved = np.linalg.norm(a.positions - g.positions, axis=1)
    assert 0.002 < moved.mean() and moved.max() < 0.2
    np.testing.assert_allclose(deform_garment(g, 5, strength=0.0).positions, g.positions, atol=1e-6)
    assert not np.allclose(deform_garment(g, 6).positions, a.positions)


def _shard_bytes(folder):
    return {p.name: p.read_bytes() for p in sorted(folder.glob("shard-*.tar"))}


def test_builder_is_deterministic_resumes_after_kill(tmp_path):
    """A run killed with SIGKILL mid-way resumes to exactly the shards of an uninterrupted run (also built
    with a different number of workers), and leaves no temporary files."""
    from inference.synth.builder import build
    from inference.synth.shards import iter_pairs, read_index
    common = dict(pairs=9, kind="texture", split="train", seed=4, data_root=SYNTH_DATA, pairs_per_shard=3,
                  show_progress=False)
    clean = tmp_path / "clean"
    build(clean, workers=2, **common)
    assert (clean / "contact_sheet.png").is_file()
    records = list(iter_pairs(clean))
    assert len(records) == 9
    assert all(r.x.shape == (256, 256, 3) and set(r.target) >= {"x0", "albedo", "normal", "roughness", "metallic"}
               for r in records)

    killed = tmp_path / "killed"
    cmd = [sys.executable, "-m", "app.cli", "synth", "--out", str(killed), "--pairs", "9", "--seed", "4",
           "--workers", "1", "--pairs-per-shard", "3", "--data-root", str(SYNTH_DATA)]
    proc = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.time() + 120
    while time.time() < deadline:
        index = read_index(killed) if (killed / "index.json").is_file() else None
        if index and len(index["shards"]) >= 1:
            break
        time.sleep(0.05)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    (killed / ".shard-00002.tar.tmp-99999999-0a1b2c3d").write_bytes(b"half a shard")   # a kill mid-write leaves
    (killed / ".shard-00002.tar.tmp-99999999").write_bytes(b"half a shard")            # an older version's name
    assert len(read_index(killed)["shards"]) < 3
    build(killed, workers=1, **common)
    assert not list(killed.glob(".*tmp*"))
    assert _shard_bytes(killed) == _shard_bytes(clean)
    assert sorted(read_index(killed)["shards"]) == sorted(read_index(clean)["shards"])


def test_builder_refuses_a_folder_built_differently(tmp_path):
    from inference.synth.builder import SynthError, build
    build(tmp_path, pairs=1, seed=1, data_root=SYNTH_DATA, workers=1, pairs_per_shard=1, show_progress=False,
          contact_sheet=False)
    with pytest.raises(SynthError, match="seed"):
        build(tmp_path, pairs=1, seed=2, data_root=SYNTH_DATA, workers=1, pairs_per_shard=1, show_progress=False)
