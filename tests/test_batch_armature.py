"""Batched runs equal single runs with armature set (in the model, or in the plant only) and with plant.source."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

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


@pytest.mark.parametrize("extra, route", [
    ({"robot.armature": [0.3, 0.1]}, "lanes"),
    ({"robot.armature": [0.3, 0.1], "robot.armature_in_model": False}, "grouped"),
], ids=["in-model", "plant-only"])
def test_batched_equals_single_with_armature(extra, route):
    scenarios = _members(extra)
    setups = [build(sc) for sc in scenarios]
    assert all(s.plant.model.armature.tolist() == [0.3, 0.1] for s in setups)
    assert setups[0].robot.model.armature.tolist() == ([0.3, 0.1] if route == "lanes" else [0.0, 0.0])
    batched = run_batch(scenarios, progress=False)
    assert batched[0].metadata["batch"]["dynamics"] == route
    for sc, rb in zip(scenarios, batched):
        rs = run_setup(build(sc), progress=False)
        assert rb.success and rs.success
        assert _worst(rb, rs) < 1e-9


def test_a_plant_of_its_own_never_takes_the_scaling_route(tmp_path):
    truth = tmp_path / "identified.urdf"
    truth.write_text(planar_arm_urdf(2, [1.0, 1.0], [1.3, 0.8], name="two_link"))
    for extra in ({"robot.armature": 0.2, "robot.armature_in_model": False}, {"plant.source": str(truth)}):
        with raises_exactly(SimulationError, "dynamics='scaled' needs plants that differ from the nominal model by "
                                             "a ScaleError only (and no armature)"):
            run_batch(_members(extra, B=2), dynamics="scaled", progress=False)
