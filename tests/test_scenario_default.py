"""The default scenario of a robot alone (``afcontrol run ROBOT``) and the TOML writer it is written with."""

from __future__ import annotations

import math
import tomllib

import numpy as np
import pytest

from afcontrol.scenario import build
from afcontrol.scenario.build import build_robot, build_trajectory
from afcontrol.scenario.default import default_scenario, names_a_robot
from afcontrol.scenario.toml_text import dumps

from conftest import TWO_LINK_URDF

#: A hand-written arm with a revolute and a prismatic joint, tight limits, neither containing the neutral pose.
SLIDER_URDF = """<?xml version="1.0"?>
<robot name="slider arm">
  <link name="base"/>
  <link name="arm">
    <inertial><origin xyz="0.2 0 0"/><mass value="2.0"/><inertia ixx="0.01" ixy="0" ixz="0" iyy="0.03" iyz="0" izz="0.03"/></inertial>
  </link>
  <link name="carriage">
    <inertial><origin xyz="0 0 0"/><mass value="0.5"/><inertia ixx="0.001" ixy="0" ixz="0" iyy="0.001" iyz="0" izz="0.001"/></inertial>
  </link>
  <joint name="shoulder" type="revolute">
    <parent link="base"/><child link="arm"/><axis xyz="0 0 1"/>
    <limit lower="0.3" upper="0.9" velocity="0.3" effort="50"/>
    <dynamics damping="0.1" friction="0.05"/>
  </joint>
  <joint name="slide" type="prismatic">
    <parent link="arm"/><child link="carriage"/><origin xyz="0.4 0 0"/><axis xyz="1 0 0"/>
    <limit lower="0.01" upper="0.1" velocity="0.05" effort="100"/>
  </joint>
</robot>
"""


@pytest.fixture(scope="module")
def slider(tmp_path_factory):
    path = tmp_path_factory.mktemp("slider") / "slider.urdf"
    path.write_text(SLIDER_URDF)
    return str(path)


@pytest.mark.parametrize("source", ["two_link", "panda", "kinova", "slider"])
def test_the_reference_stays_inside_position_and_velocity_limits(source, slider, tmp_path):
    src = {"two_link": str(TWO_LINK_URDF), "slider": slider}.get(source, source)
    generated = default_scenario(src)
    sc = generated.scenario(tmp_path / "scenario.toml")
    robot = build_robot(sc)
    tr = sc.trajectory
    A, f = np.array(tr.amplitude), np.array(tr.frequency)
    pose = robot.coordinates(robot.q_ref)
    np.testing.assert_allclose(pose, [sc.robot.pose[j] for j in robot.joint_names], atol=0)
    # closed-form extremes of o + A sin(2π f t + φ): o ± A, and of its speed: 2π f A
    assert np.all(pose - A >= robot.lower) and np.all(pose + A <= robot.upper)
    assert np.all(2 * math.pi * f * A <= 0.5 * robot.velocity_limit)
    assert np.all(A > 0) and np.all(f > 0)
    continuous = [i for i, j in enumerate(robot.joints) if j.continuous]
    assert np.all(A[continuous] == 0.25)
    s = build_trajectory(sc, robot).sample(np.linspace(0.0, sc.timing.duration, 4001))
    assert np.all(s.qd >= robot.lower) and np.all(s.qd <= robot.upper)
    assert np.all(np.abs(s.vd) <= robot.velocity_limit)
    assert tomllib.loads(generated.text) == generated.data


def test_the_slider_arm_in_numbers(slider, tmp_path):
    sc = default_scenario(slider).scenario(tmp_path / "scenario.toml")
    assert sc.name == "slider" and sc.robot.source == slider
    assert sc.robot.pose == {"shoulder": 0.6, "slide": 0.055}  # the neutral pose 0 is outside both ranges: mid-range
    assert sc.trajectory.amplitude == [0.15, 0.0225]  # half the room to the nearer limit
    # f = min(0.2 + 0.05 i, 0.5 v_max / (2π A)), rounded down: 0.5 · 0.3 / (2π · 0.15), 0.5 · 0.05 / (2π · 0.0225)
    assert sc.trajectory.frequency == [0.1591, 0.1768]
    assert sc.controller.params == {"preset": "tuned", "alpha": 200.0, "beta": 200.0}  # 0.2/dt_control
    assert (sc.plant.error.kind, sc.plant.error.p, sc.plant.friction.source) == ("scale", 0.2, "urdf")
    assert sc.plant.disturbance_scale == "inertia"


def test_panda_starts_at_its_srdf_pose_and_kinova_at_mid_range(tmp_path):
    panda = default_scenario("panda").scenario(tmp_path / "p.toml")
    assert panda.robot.pose["panda_joint4"] == -2.35619  # the SRDF "default" pose (rounded to 1e-6)
    kinova = default_scenario("kinova").scenario(tmp_path / "k.toml")
    robot = build_robot(kinova)
    assert kinova.robot.pose["j2s6s200_joint_2"] == 2.618  # its SRDF pose, inside [0.82, 5.46]
    j3 = robot.joint_names.index("j2s6s200_joint_3")  # SRDF pose -1.5707 is outside [0.33, 5.95]: mid-range
    assert kinova.robot.pose["j2s6s200_joint_3"] == round(0.5 * (robot.lower[j3] + robot.upper[j3]), 6)


def test_overrides_are_in_the_text(tmp_path):
    generated = default_scenario(str(TWO_LINK_URDF), overrides={"timing.duration": 0.5, "plant.error.p": 0.4})
    assert "duration = 0.5\n" in generated.text and "p = 0.4\n" in generated.text
    setup = build(generated.scenario(tmp_path / "scenario.toml"))
    assert setup.timing.duration == 0.5 and setup.plant.error.p == 0.4


@pytest.mark.parametrize("argument, robot", [
    ("panda", True), ("arm.urdf", True), ("models/arm.XML", True), ("s.toml", False), ("missing/s.toml", False),
])
def test_names_a_robot(argument, robot):
    assert names_a_robot(argument) is robot


def test_an_existing_file_is_a_scenario_whatever_its_suffix(tmp_path):
    p = tmp_path / "scenario.txt"
    p.write_text("")
    assert not names_a_robot(str(p))


def test_toml_writer_round_trips_values_bit_for_bit():
    data = {"name": 'quote " back\\slash\nnew line é', "x": 0.1 + 0.2, "tiny": 1e-05, "big": 1.5e300, "neg": -0.0,
            "n": 3, "flag": False, "list": [1, 2.5, "a"], "mixed": [{"a": 1}, 2],
            "table": {"weird key.with dot": 1.0, "sub": {"deep": [[1.0, 2.0], [3.0]]}},
            "rows": [{"kind": "a", "v": [1.0]}, {"kind": "b", "inner": {"k": 2}}]}
    text = dumps(data, {"table": "a comment\non two lines", "x": "x"}, header="head")
    back = tomllib.loads(text)
    assert back == data and math.copysign(1.0, back["neg"]) == -1.0
    assert text.startswith("# head\n") and "# a comment\n# on two lines\n[table]\n" in text
    with pytest.raises(ValueError, match="^TOML scenarios hold finite numbers only, got inf$"):
        dumps({"x": float("inf")})


def test_an_srdf_with_rotor_parameters_gives_the_armature(tmp_path):
    talos = default_scenario("talos_arm")
    assert talos.data["robot"]["armature"] == "srdf"
    np.testing.assert_allclose(build_robot(talos.scenario(tmp_path / "t.toml")).model.armature, np.full(6, 0.1))
    assert "armature" not in default_scenario("panda").data["robot"]  # panda's SRDF has none


def test_a_urdf_without_srdf_starts_at_mid_range(tmp_path):
    xml = TWO_LINK_URDF.read_text().replace('lower="-6.283185307179586" upper="6.283185307179586"',
                                            'lower="-0.5" upper="3.0"', 1)
    path = tmp_path / "asym.urdf"
    path.write_text(xml)
    sc = default_scenario(str(path)).scenario(tmp_path / "scenario.toml")
    assert sc.robot.pose == {"joint1": 1.25, "joint2": 0.0}  # 0 lies inside [-0.5, 3] but there is no SRDF pose
    assert sc.trajectory.amplitude == [0.25, 0.25]


def test_the_reference_starts_at_rest_and_every_controller_gets_the_same_gains(slider, tmp_path):
    sc = default_scenario(slider).scenario(tmp_path / "scenario.toml")
    robot = build_robot(sc)
    s = build_trajectory(sc, robot).sample(np.array([0.0]))
    pose = robot.coordinates(robot.q_ref)
    np.testing.assert_allclose(s.vd[0], 0.0, atol=1e-15)  # no kick ė(0) = −q̇_d(0) at the start
    np.testing.assert_allclose(s.qd[0], pose + np.array(sc.trajectory.amplitude), rtol=0, atol=1e-15)
    gains = {"alpha": 200.0, "beta": 200.0}
    assert sc.controller.baselines == {"robust": {"preset": "paper", **gains},
                                       "computed_torque": {"preset": "paper", **gains}}
    setups = {name: build(sc, controller=name) for name in ("adaptive_fuzzy", "robust", "computed_torque")}
    for name, setup in setups.items():
        np.testing.assert_array_equal(np.diag(np.atleast_2d(setup.controller.params()["alpha"])) if
                                      np.ndim(setup.controller.params()["alpha"]) == 2 else
                                      np.broadcast_to(setup.controller.params()["alpha"], (2,)), [200.0, 200.0])
