"""A seeded subset of the fuzz suite (`make fuzz` runs all of it): bad inputs of every category, each in a
forked subprocess with a timeout, must give a clean message or a correct result; and kill -9 during the
writes that replace an output leaves the previous output or the new one, and no stray files."""

import random
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent / "fuzz"))

pytestmark = pytest.mark.slow          # forks a process per case: make test-fast leaves it out


def test_a_seeded_subset_of_bad_inputs_is_handled():
    import fuzz
    from cases import CATEGORIES, all_cases
    fuzz.prepare_parent()
    every = all_cases(seed=11, scale=0.3)
    rng = random.Random(11)
    subset = []
    for category in CATEGORIES:              # five of each category, the named cases of the issue first
        pool = [c for c in every if c.category == category]
        subset += pool[:2] + rng.sample(pool[2:], 3)
    result = fuzz.run(subset, timeout_s=60, print_fn=lambda m: None)
    assert not result["failures"], "\n".join(f"{c} / {n}: {o}: {d[:300]}" for c, n, o, d in result["failures"])
    assert sum(sum(v.values()) for v in result["table"].values()) == len(subset)


@pytest.mark.parametrize("operation", ["GLB export", "texture-set export", "extraction output"])
def test_kill_during_a_write_leaves_the_old_or_the_new_output(operation):
    import kill
    assert kill.check_operation(operation, points=3, seed=5, print_fn=lambda m: None) == []
