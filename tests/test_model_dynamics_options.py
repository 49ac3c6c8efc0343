"""load_robot's armature and gravity, and the joint comparison of two models (afcontrol.model.structure)."""

from __future__ import annotations

import numpy as np
import pytest

from afcontrol.errors import ModelError
from afcontrol.model import load_robot
from afcontrol.model.planar import planar_arm_urdf
from afcontrol.model.structure import joint_mismatch

from conftest import TWO_LINK_URDF, raises_exactly


@pytest.mark.parametrize("armature", [0.05, [0.1, 0.3]])
def test_armature_adds_exactly_its_diagonal_to_M(two_link, armature):
    with_rotors = load_robot(TWO_LINK_URDF, armature=armature)
    rng = np.random.default_rng(3)
    for _ in range(5):
        q = rng.uniform(-np.pi, np.pi, 2)
        np.testing.assert_allclose(with_rotors.mass_matrix(q) - two_link.mass_matrix(q),
                                   np.diag(np.broadcast_to(armature, (2,))), rtol=0, atol=1e-14)
        v = rng.uniform(-2, 2, 2)
        np.testing.assert_allclose(with_rotors.bias(q, v), two_link.bias(q, v), rtol=0, atol=1e-12)
    assert not np.any(two_link.model.armature)  # the fixture is not touched


def test_armature_from_the_srdf_rotor_parameters():
    talos = load_robot("talos_arm", armature="srdf")
    # talos.srdf: rotor inertia 1e-5 kg·m², gear ratio 100 on every arm joint -> 1e-5 · 100² = 0.1
    np.testing.assert_allclose(talos.model.armature, np.full(6, 0.1), rtol=1e-12)


@pytest.mark.parametrize("source, armature, message", [
    (TWO_LINK_URDF, [0.1, 0.2, 0.3],
     "armature must be a number or a list of 2 numbers (one per controlled joint), got 3 values"),
    (TWO_LINK_URDF, -0.1, "armature must be finite and >= 0 (kg·m² or kg), got [-0.1, -0.1]"),
    (TWO_LINK_URDF, "rotors", "armature must be a number, a list of 2 numbers or 'srdf', got 'rotors'"),
    (TWO_LINK_URDF, "srdf", f"armature = 'srdf' but {TWO_LINK_URDF} comes with no SRDF "
                            f"(only example-robot-data robots do)"),
])
def test_bad_armature(source, armature, message):
    with raises_exactly(ModelError, message):
        load_robot(source, armature=armature)


def test_srdf_without_rotor_parameters_is_refused():
    with pytest.raises(ModelError, match=r"^armature = 'srdf' but .*panda\.srdf gives no rotor parameters "
                                         r"for the controlled joints$"):
        load_robot("panda", armature="srdf")


@pytest.mark.parametrize("g", [(0.0, 0.0, -9.41), (-3.0, 0.0, 0.0), (2.0, 0.0, -1.5)])
def test_gravity_of_a_one_link_pendulum_is_m_g_l_closed_form(g):
    m, l = 1.7, 0.8
    robot = load_robot(planar_arm_urdf(1, [l], [m]), gravity=g)
    gx, _, gz = g
    for q in np.linspace(-3.0, 3.0, 13):
        # tip at (l cos q, 0, l sin q); τ_g = ∂U/∂q with U = −m g·p
        expected = m * l * (gx * np.sin(q) - gz * np.cos(q))
        np.testing.assert_allclose(robot.gravity(np.array([q])), [expected], rtol=1e-12, atol=1e-12)
    np.testing.assert_array_equal(robot.model.gravity.linear, g)


def test_bad_gravity():
    with raises_exactly(ModelError, "gravity must be 3 finite numbers (m/s², world frame), got [0.0, -9.81]"):
        load_robot(TWO_LINK_URDF, gravity=[0.0, -9.81])


def test_joint_mismatch_names_the_first_difference(two_link, panda):
    assert joint_mismatch(two_link.model, load_robot(planar_arm_urdf(2, [0.5, 2.0], [3.0, 0.1])).model) == ""
    assert joint_mismatch(two_link.model, panda.model) == \
        "it has 7 movable joints, expected 2 (joint1, joint2)"
    renamed = load_robot(TWO_LINK_URDF.read_text().replace('"joint2"', '"elbow"'))
    assert joint_mismatch(two_link.model, renamed.model) == "joint 2 is named 'elbow', expected 'joint2'"
    xml = TWO_LINK_URDF.read_text()
    flipped = load_robot(xml.replace('<axis xyz="0 -1 0"/>', '<axis xyz="0 0 1"/>', 1))
    assert joint_mismatch(two_link.model, flipped.model) == \
        "joint 'joint1' has axis [0.0, 0.0, 1.0], expected [0.0, -1.0, 0.0]"
    sliding = load_robot(xml.replace('type="revolute"', 'type="prismatic"', 1))
    assert joint_mismatch(two_link.model, sliding.model) == "joint 'joint1' is prismatic, expected revolute"
