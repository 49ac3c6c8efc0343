"""Scenario keys for the arms users bring: robot.armature, armature_in_model, gravity, plant.source,
trajectory kind sum_of_sines and end_condition."""

from __future__ import annotations

import numpy as np
import pytest

import closed_form as cf
from afcontrol.errors import ConfigError
from afcontrol.model.planar import planar_arm_urdf
from afcontrol.scenario import build, load_scenario, scenario_from_dict
from afcontrol.scenario.build import build_plant, build_robot, build_trajectory
from afcontrol.trajectories import Spline, SumOfSines

from conftest import TWO_LINK_URDF, raises_exactly

Q = np.array([0.4, -1.1])


def two_link(**sections) -> dict:
    data = {"robot": {"source": str(TWO_LINK_URDF)}, "trajectory": {"kind": "paper"}, "timing": {"duration": 0.2}}
    for key, value in sections.items():
        data.setdefault(key, {}).update(value)
    return data


@pytest.mark.parametrize("in_model", [True, False])
def test_armature_in_the_plant_and_optionally_in_the_model(in_model):
    sc = scenario_from_dict(two_link(robot={"armature": [0.1, 0.3], "armature_in_model": in_model}))
    robot = build_robot(sc)
    plant = build_plant(sc, robot)
    A = np.diag([0.1, 0.3])
    np.testing.assert_allclose(plant.mass_matrix(Q), cf.mass_matrix(Q) + A, rtol=0, atol=1e-13)
    np.testing.assert_allclose(robot.mass_matrix(Q), cf.mass_matrix(Q) + (A if in_model else 0), rtol=0, atol=1e-13)
    assert plant.base_is_nominal is in_model


def test_armature_with_a_scale_error_is_not_scaled():
    sc = scenario_from_dict(two_link(robot={"armature": 0.2}, plant={"error": {"kind": "scale", "p": 0.5}}))
    robot = build_robot(sc)
    np.testing.assert_allclose(build_plant(sc, robot).mass_matrix(Q), 1.5 * cf.mass_matrix(Q) + 0.2 * np.eye(2),
                               atol=1e-13)


def test_wrong_armature_length_names_the_key():
    sc = scenario_from_dict(two_link(robot={"armature": [0.1, 0.2, 0.3]}))
    with raises_exactly(ConfigError, "<scenario>: robot.armature must be a number or a list of 2 numbers (one per "
                                     "controlled joint), got 3 values"):
        build(sc)


def test_gravity_goes_to_model_and_plant():
    sc = scenario_from_dict(two_link(robot={"gravity": [0.0, 0.0, -9.41]}, plant={"error": {"kind": "scale", "p": 0.2}}))
    robot = build_robot(sc)
    plant = build_plant(sc, robot)
    np.testing.assert_allclose(robot.gravity(Q), cf.gravity(Q, g=9.41), rtol=1e-12)
    np.testing.assert_allclose(plant.bias(Q, np.zeros(2)), 1.2 * cf.gravity(Q, g=9.41), rtol=1e-12)
    with raises_exactly(ConfigError, "<scenario>: robot.gravity must be 3 numbers (m/s², world frame), got [0, -9.81]"):
        build(scenario_from_dict(two_link(robot={"gravity": [0, -9.81]})))


def test_plant_source_is_the_true_robot_relative_to_the_scenario_file(tmp_path):
    (tmp_path / "identified.urdf").write_text(planar_arm_urdf(2, [1.0, 1.0], [1.5, 0.7], name="two_link"))
    path = tmp_path / "s.toml"
    path.write_text(f'[robot]\nsource = "{TWO_LINK_URDF}"\n[plant]\nsource = "identified.urdf"\n'
                    f'[plant.error]\nkind = "scale"\np = 0.1\n[trajectory]\nkind = "paper"\n')
    setup = build(load_scenario(path))
    np.testing.assert_allclose(setup.robot.mass_matrix(Q), cf.mass_matrix(Q), rtol=1e-12)
    np.testing.assert_allclose(setup.plant.mass_matrix(Q), 1.1 * cf.mass_matrix(Q, m1=1.5, m2=0.7), rtol=1e-12)
    np.testing.assert_allclose(setup.plant.bias(Q, np.zeros(2)), 1.1 * cf.gravity(Q, m1=1.5, m2=0.7), rtol=1e-12)


def test_plant_source_with_other_joint_names_is_refused(tmp_path):
    other = tmp_path / "other.urdf"
    other.write_text(TWO_LINK_URDF.read_text().replace('"joint2"', '"elbow"'))
    sc = scenario_from_dict(two_link(plant={"source": str(other)}))
    with raises_exactly(ConfigError, f"<scenario>: plant.source {str(other)!r} does not have the joints of two_link: "
                                     f"joint 2 is named 'elbow', expected 'joint2'"):
        build(sc)


def test_plant_source_of_another_arm_is_refused():
    sc = scenario_from_dict(two_link(plant={"source": "panda"}))
    with raises_exactly(ConfigError, "<scenario>: plant.source 'panda' does not have the joints of two_link: "
                                     "it has 9 movable joints, expected 2 (joint1, joint2)"):
        build(sc)


def test_sum_of_sines_kind():
    tr = {"kind": "sum_of_sines", "amplitude": [[0.5, 0.2], 0.3], "frequency": [[0.4, 1.1], 0.7],
          "phase": [[0.0, 1.0], 0.5], "offset": [0.1, -0.2]}
    sc = scenario_from_dict(two_link(trajectory=tr))
    got = build_trajectory(sc, build_robot(sc))
    want = SumOfSines([[0.5, 0.2], 0.3], [[0.4, 1.1], 0.7], [[0.0, 1.0], 0.5], [0.1, -0.2])
    ts = np.linspace(0, 3, 31)
    for a, b in zip(got.sample(ts), want.sample(ts)):
        np.testing.assert_array_equal(a, b)
    bad = scenario_from_dict(two_link(trajectory={**tr, "amplitude": 0.5}))
    with raises_exactly(ConfigError, "<scenario>: trajectory.amplitude of kind 'sum_of_sines' must be a list of 2 "
                                     "entries (one per joint, each a number or a list of numbers)"):
        build(bad)
    uneven = scenario_from_dict(two_link(trajectory={**tr, "frequency": [[0.4], 0.7]}))
    with raises_exactly(ConfigError, "<scenario>: trajectory: SumOfSines: joint 1 has 2 amplitude(s) but 1 frequencies"):
        build(uneven)


def test_spline_end_condition():
    times, points = [0.0, 1.0, 2.0, 3.0], [[0.0, 0.0], [0.3, 0.1], [0.1, 0.4], [0.2, 0.2]]
    sc = scenario_from_dict(two_link(trajectory={"kind": "spline", "times": times, "waypoints": points,
                                                 "end_condition": "not-a-knot", "check_limits": False}))
    got = build_trajectory(sc, build_robot(sc))
    np.testing.assert_array_equal(got.sample([0.0, 1.3]).vd, Spline(times, points, end="not-a-knot").sample([0.0, 1.3]).vd)
    assert np.any(got.evaluate(0.0).vd != 0.0)
    quintic = scenario_from_dict(two_link(trajectory={"kind": "spline", "times": times, "waypoints": points,
                                                      "degree": 5, "end_condition": "not-a-knot"}))
    with raises_exactly(ConfigError, "<scenario>: trajectory: Spline: end = 'not-a-knot' is for the cubic spline "
                                     "(degree 3), got degree 5"):
        build(quintic)


def test_robot_source_is_a_path_by_the_loaders_rule_relative_to_the_scenario(tmp_path, monkeypatch):
    """``ARM.URDF`` (upper-case suffix) next to the scenario is that file, run from any folder."""
    (tmp_path / "models").mkdir()
    (tmp_path / "models" / "ARM.URDF").write_text(TWO_LINK_URDF.read_text())
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    monkeypatch.chdir(elsewhere)
    path = tmp_path / "models" / "s.toml"
    path.write_text('[robot]\nsource = "ARM.URDF"\n[trajectory]\nkind = "paper"\n[timing]\nduration = 0.2\n')
    robot = build_robot(load_scenario(path))  # was taken for a robot name: "unknown robot 'ARM.URDF'"
    assert robot.nv == 2 and robot.name == "two_link"
