"""scripts/arms_targets.py: the tuned preset's two targets per arm, through the one-command path."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest
from conftest import load_script


@pytest.fixture(scope="module")
def at():
    return load_script("arms_targets")


def _m(rms, chattering, names=("a", "b")):
    return SimpleNamespace(rms_error_window=None if rms is None else np.array(rms), chattering=np.array(chattering),
                           joint_names=names)


def test_targets_take_the_better_baseline_per_joint_and_the_mean_chattering(at):
    tuned = _m([1e-4, 1e-3], [1.0, 2.0])
    robust = _m([2e-3, 5e-3], [1.0, 1.0])
    ct = _m([5e-3, 9e-3], [1.0, 1.0])
    # joint b: min(5e-3, 9e-3) / 1e-3 = 5x < 10x; chattering 1.5 / 1.0
    assert at.targets({"adaptive_fuzzy": tuned, "robust": robust, "computed_torque": ct}) == ("fail (5x, b)",
                                                                                              "pass (1.5x)")
    tuned = _m([1e-4, 1e-4], [1.0, 2.2])
    assert at.targets({"adaptive_fuzzy": tuned, "robust": robust, "computed_torque": ct}) == ("pass (20x, a)",
                                                                                              "fail (1.6x)")


def test_a_diverged_run_fails_its_targets(at):
    ok = _m([1e-4, 1e-4], [1.0, 1.0])
    assert at.targets({"adaptive_fuzzy": _m(None, [1.0, 1.0]), "robust": ok, "computed_torque": ok}) == \
        ("fail (tuned adaptive fuzzy diverged)", "fail")
    precision, chattering = at.targets({"adaptive_fuzzy": ok, "robust": _m(None, [1.0, 1.0]), "computed_torque": ok})
    assert precision == "fail (robust diverged)" and chattering == "pass (1x)"


def test_a_small_arm_through_the_one_command_path(at, capsys):
    assert at.main(["asr_twodof"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0] == at.HEADER.splitlines()[0] and len(lines) == 2 + 3
    first = lines[2].split(" | ")
    assert first[0] == "| asr_twodof" and first[2] == "tuned adaptive fuzzy" and first[6] == "completed"
    assert first[7].startswith("pass (") and first[8].startswith("pass (")
    assert [ln.split(" | ")[2] for ln in lines[3:]] == ["robust", "computed torque"]
