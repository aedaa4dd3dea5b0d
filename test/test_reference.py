"""The benchmarks' exact reference (bench/reference.py) reproduces the shared labels."""

from __future__ import annotations

import sys

import pytest

from .conftest import REPO

sys.path.insert(0, str(REPO / "bench"))

from reference import label_scenario  # noqa: E402

SUBSET = ["s101_0000_ur5_normal", "s101_0001_panda_normal", "s101_0002_ur5_time_shift", "s101_0004_ur5_standing",
          "s101_0005_panda_static_robot", "s101_0021_panda_time_shift", "s101_0014_ur5_static_robot"]


@pytest.mark.parametrize("name", SUBSET)
def test_reference_reproduces_the_labels(name, labels):
    from .conftest import SCENARIOS

    got_name, got = label_scenario(str(SCENARIOS / f"{name}.yaml"))
    assert got_name == name
    for mine, theirs in zip(got, labels[name], strict=True):
        assert mine["id"] == theirs["id"]
        assert mine["collision"] == theirs["collision"]
        assert mine["min_distance"] == pytest.approx(theirs["min_distance"], abs=0.005)
        if theirs["collision"]:
            assert mine["first_collision_time"] == pytest.approx(theirs["first_collision_time"], abs=0.0041)
            assert mine["at_risk_segments"] == theirs["at_risk_segments"]


def test_generator_is_seeded_and_labels_with_the_reference(tmp_path):
    from generate import generate

    first = generate(tmp_path / "a", 3, seed=7)
    second = generate(tmp_path / "b", 3, seed=7)
    assert first == second
    assert sorted(p.name for p in (tmp_path / "a").iterdir()) == sorted(p.name for p in (tmp_path / "b").iterdir())
    assert all(set(o) == {"id", "collision", "first_collision_time", "at_risk_segments", "min_distance"}
               for labels in first.values() for o in labels)
