"""Exporting the true plant as a URDF: loading it back gives the plant's dynamics."""

from __future__ import annotations

import numpy as np
import pytest

from afcontrol import load_robot
from afcontrol.cli.main import main
from afcontrol.plant import Payload, Plant, RandomError, ScaleError, export_plant_urdf

from conftest import REPO, random_state

FINGERS = ["panda_finger_joint1", "panda_finger_joint2"]


@pytest.mark.parametrize("error", [ScaleError(0.5), RandomError(0.4, 0.02, 0.4)], ids=["scale", "random"])
def test_exported_panda_plant_has_the_plant_dynamics(panda, error, tmp_path):
    plant = Plant(panda, error=error, rng=np.random.default_rng(11), payloads=[Payload("panda_hand", 0.7)])
    path = export_plant_urdf(plant, panda, tmp_path / "true.urdf")
    back = load_robot(path, locked=FINGERS, pose=panda.locked)
    assert back.joint_names == panda.joint_names
    rng = np.random.default_rng(5)
    for _ in range(20):
        q, v = random_state(panda, rng)
        np.testing.assert_allclose(back.mass_matrix(q), plant.mass_matrix(q), rtol=0, atol=1e-12)
        np.testing.assert_allclose(back.bias(q, v), plant.bias(q, v), rtol=0, atol=1e-11)
    assert back.total_mass == pytest.approx(sum(plant.model.inertias[i].mass for i in range(1, 8)), abs=1e-12)
    assert back.has_visual_meshes and back.visual_model.ngeoms == panda.visual_model.ngeoms
    # the nominal model is untouched
    assert panda.total_mass == pytest.approx(load_robot("panda").total_mass, abs=1e-15)


def test_exported_two_link_scale_plant_is_the_heavier_closed_form(two_link, tmp_path):
    plant = Plant(two_link, error=ScaleError(0.2))
    back = load_robot(export_plant_urdf(plant, two_link, tmp_path / "p.urdf"))
    q, v = np.array([0.3, -0.4]), np.array([1.0, 2.0])
    np.testing.assert_allclose(back.mass_matrix(q), 1.2 * two_link.mass_matrix(q), rtol=1e-12)
    np.testing.assert_allclose(back.bias(q, v), 1.2 * two_link.bias(q, v), rtol=1e-12)


def test_run_export_plant_option(tmp_path, capsys):
    sc = REPO / "scripts" / "scenarios" / "paper_afc_50.toml"
    out, urdf = tmp_path / "o", tmp_path / "true.urdf"
    assert main(["run", str(sc), "--out", str(out), "--no-plots", "--set", "timing.duration=0.1",
                 "--export-plant", str(urdf)]) == 0
    assert f"wrote the true plant to {urdf}" in capsys.readouterr().out
    two = load_robot(REPO / "urdf" / "two_link.urdf")
    np.testing.assert_allclose(load_robot(urdf).mass_matrix([0.1, 0.2]), 1.5 * two.mass_matrix([0.1, 0.2]), rtol=1e-12)
