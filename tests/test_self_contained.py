"""The checkout is the whole product: nothing in it reads the development data beside the checkout
(../shared), and the bundled data is all CC0 / MIT / public domain and small."""

import re
import subprocess

from conftest import ROOT, SYNTH_DATA

TEXT_SUFFIXES = {".py", ".md", ".json", ".toml", ".sh", ".glsl", ".txt", ".cfg", ".ini", ".yml", ".yaml", ""}
# A path that leaves the checkout for its sibling data folder, however it is spelt.
OUTSIDE = re.compile(r"\.\./shared|/shared/data|[\"']shared[\"']\s*/|parents\[3\]|ROOT\.parent\b|\.\.[/\\]\.\.[/\\]data")
MAX_BINARY_BYTES = 40_000_000


def _tracked_files():
    out = subprocess.run(["git", "ls-files", "-co", "--exclude-standard"], cwd=ROOT, capture_output=True,
                         text=True, check=True).stdout.split("\n")
    return [ROOT / f for f in out if f and (ROOT / f).is_file()]


def test_nothing_reads_the_data_beside_the_checkout():
    me = __file__
    hits = []
    for path in _tracked_files():
        if str(path) == me or path.suffix.lower() not in TEXT_SUFFIXES:
            continue
        try:
            text = path.read_text(encoding="utf-8")
        except (UnicodeDecodeError, OSError):
            continue
        for n, line in enumerate(text.splitlines(), 1):
            if OUTSIDE.search(line):
                hits.append(f"{path.relative_to(ROOT)}:{n}: {line.strip()[:100]}")
    assert not hits, "paths outside the checkout:\n" + "\n".join(hits)


def test_the_synth_default_is_the_bundled_root():
    from inference.synth.splits import DEFAULT_DATA_ROOT, load_split
    assert DEFAULT_DATA_ROOT.resolve() == SYNTH_DATA.resolve()
    assert ROOT.resolve() in DEFAULT_DATA_ROOT.resolve().parents
    for name in ("train", "test"):
        split = load_split(name)
        assert split.garments and split.pbr_materials and split.environments


def test_bundled_binary_data_is_small_and_licensed():
    binary = [p for p in _tracked_files() if p.suffix.lower() not in TEXT_SUFFIXES | {".obj", ".mtl"}]
    total = sum(p.stat().st_size for p in binary) + sum(p.stat().st_size for p in _tracked_files()
                                                         if p.suffix.lower() in (".obj", ".mtl"))
    assert total <= MAX_BINARY_BYTES, f"{total / 1e6:.1f} MB of data in the tree"
    for folder in ("assets", "tests/data"):
        for path in (ROOT / folder).rglob("*"):
            if path.is_file() and path.suffix.lower() in {".png", ".jpg", ".exr", ".hdr", ".obj"}:
                licensed = any(any(p.name.startswith("LICENSE") for p in parent.iterdir())
                               for parent in path.parents if ROOT / folder in (parent, *parent.parents))
                assert licensed, f"{path.relative_to(ROOT)} has no licence file beside it or above it"
