"""Batched runs equal single runs with armature set (in the model, or in the plant only) and with plant.source."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from afcontrol.batch import run_batch
from afcontrol.errors import SimulationError
from afcontrol.model.planar import planar_arm_urdf
from afcontrol.scenario import build, load_scenario, run_setup
from afcontrol.simulation import JOINT_FIELDS

from conftest import raises_exactly

SCENARIOS = Path(__file__).resolve().parents[1] / "scripts" / "scenarios"


def _members(extra: dict, B: int = 4):
    base = load_scenario(SCENARIOS / "paper_afc_20.toml", overrides={"timing.duration": 0.3, **extra})
    return [base.with_overrides({"plant.error.p": float(p)}) for p in np.linspace(0.0, 0.4, B)]


def _worst(a, b) -> float:
    return max(float(np.abs(getattr(a, f) - getattr(b, f)).max()) for f in JOINT_FIELDS)


def test_batched_equals_single_with_armature():
    scenarios = _members({"robot.armature": [0.3, 0.1]})
    setups = [build(sc) for sc in scenarios]
    assert all(s.plant.model.armature.tolist() == [0.3, 0.1] for s in setups)
    assert setups[0].robot.model.armature.tolist() == [0.3, 0.1]
    batched = run_batch(scenarios, progress=False)
    assert batched[0].metadata["batch"]["dynamics"] == "lanes"
    for sc, rb in zip(scenarios, batched):
        rs = run_setup(build(sc), progress=False)
        assert rb.success and rs.success
        assert _worst(rb, rs) < 1e-9


def test_an_armature_only_the_plant_has_is_refused_by_the_batch():
    scenarios = _members({"robot.armature": [0.3, 0.1], "robot.armature_in_model": False})
    with raises_exactly(SimulationError, "member 0's plant has another armature ([0.3, 0.1]) than the nominal model "
                                         "([0.0, 0.0]): the batch needs them equal (robot.armature_in_model = true), "
                                         "or run it on its own"):
        run_batch(scenarios, progress=False)


def test_a_plant_with_a_urdf_of_its_own_batches_like_single_runs(tmp_path):
    truth = tmp_path / "identified.urdf"
    truth.write_text(planar_arm_urdf(2, [1.0, 1.0], [1.3, 0.8], name="two_link"))
    scenarios = _members({"plant.source": str(truth)}, B=2)
    for sc, rb in zip(scenarios, run_batch(scenarios, progress=False)):
        rs = run_setup(build(sc), progress=False)
        assert rb.success and rs.success and _worst(rb, rs) < 1e-9
    with raises_exactly(SimulationError, "dynamics must be one of 'auto', 'lanes', got 'scaled'"):
        run_batch(_members({}, B=2), dynamics="scaled", progress=False)
