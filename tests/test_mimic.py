"""Mimic joints (afcontrol.model.mimic): a follower moves with its leader and is not a controlled joint."""

from __future__ import annotations

import json
import re

import numpy as np
import pinocchio as pin
import pytest

import closed_form as cf
from afcontrol import load_robot
from afcontrol.cli.main import main
from afcontrol.controllers import make_controller
from afcontrol.errors import MimicError, ModelError
from afcontrol.model.mimic import MimicJoint, mass_matrix, mimic_aba
from afcontrol.model.structure import joint_mismatch
from afcontrol.plant import Plant, ScaleError
from afcontrol.simulation import Result, Timing, simulate
from afcontrol.trajectories import Sinusoid

from conftest import REPO, TWO_LINK_URDF

MIMIC_ARM = REPO / "urdf" / "mimic_arm.urdf"
#: The mimic law of urdf/mimic_arm.urdf: q2 = K q1 + C.
K, C = 0.5, 0.2
#: urdf/mimic_arm.urdf's links (m) and tip masses (kg).
LENGTHS, MASSES = [0.6, 0.6, 0.6], [1.0, 1.0, 1.0]
#: Its mimic Jacobian: q̇_full = G q̇.
G = np.array([[1.0, 0.0], [K, 0.0], [0.0, 1.0]])


def two_link_mimic(k: float, c: float) -> str:
    """urdf/two_link.urdf with joint2 a mimic of joint1: q2 = k q1 + c."""
    text = TWO_LINK_URDF.read_text()
    j2 = text.index('<joint name="joint2"')
    end = text.index("</joint>", j2)
    return text[:end] + f'<mimic joint="joint1" multiplier="{k!r}" offset="{c!r}"/>\n  ' + text[end:]


def full_q(q):
    """mimic_arm's configuration of all three joints, (3,), for its coordinates (2,)."""
    return np.array([q[0], K * q[0] + C, q[1]])


def planar_m(q):
    """Closed-form M0 (2, 2) of mimic_arm: Gᵀ M_planar(q_full) G."""
    return G.T @ cf.planar_mass_matrix(full_q(q), LENGTHS, MASSES) @ G


# -- M0 and h0 against closed forms -----------------------------------------------------------
@pytest.mark.parametrize("k, c", [(0.5, 0.2), (-0.7, 0.3), (2.0, -1.0)])
def test_two_link_with_a_mimic_joint_has_the_hand_derived_m_and_h(k, c):
    robot = load_robot(two_link_mimic(k, c))
    assert (robot.nq, robot.nv, robot.joint_names) == (1, 1, ("joint1",))
    assert robot.mimic == (MimicJoint("joint2", "joint1", k, c, "revolute", -2 * np.pi, 2 * np.pi, 100.0),)
    rng = np.random.default_rng(3)
    for _ in range(20):
        q, v, u = rng.uniform(-3, 3, 3)
        M = robot.mass_matrix([q])
        np.testing.assert_allclose(M, [[cf.mimic_mass(q, k, c)]], rtol=1e-13, atol=1e-13)
        np.testing.assert_allclose(robot.bias([q], [v]), [cf.mimic_bias(q, v, k, c)], rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(robot.gravity([q]), [cf.mimic_bias(q, 0.0, k, c)], rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(robot.feedback_torque([q], [v], [u]),
                                   [cf.mimic_mass(q, k, c) * u + cf.mimic_bias(q, v, k, c)], rtol=1e-12, atol=1e-12)


def test_mimic_arm_m0_and_h0_are_the_three_link_closed_form_through_the_mimic_jacobian():
    robot = load_robot(MIMIC_ARM)
    assert (robot.nq, robot.nv, robot.joint_names) == (2, 2, ("joint1", "joint3"))
    assert [(m.name, m.leader, m.multiplier, m.offset) for m in robot.mimic] == [("joint2", "joint1", K, C)]
    assert robot.total_mass == 3.0  # link 2 still moves, and weighs
    rng = np.random.default_rng(7)
    eps = 1e-6
    for _ in range(10):
        q, v = rng.uniform(-2, 2, 2), rng.uniform(-2, 2, 2)
        M = planar_m(q)
        np.testing.assert_allclose(robot.mass_matrix(q), M, rtol=1e-13, atol=1e-13)
        g = G.T @ cf.planar_gravity(full_q(q), LENGTHS, MASSES)
        np.testing.assert_allclose(robot.gravity(q), g, rtol=1e-12, atol=1e-12)
        # C(q, q̇) q̇ = Ṁ q̇ − ½ ∂(q̇ᵀ M q̇)/∂q, from the closed-form M by central differences
        dM = [(planar_m(q + eps * e) - planar_m(q - eps * e)) / (2 * eps) for e in np.eye(2)]
        Mdot = sum(dM[i] * v[i] for i in range(2))
        cv = Mdot @ v - 0.5 * np.array([v @ dM[i] @ v for i in range(2)])
        np.testing.assert_allclose(robot.bias(q, v), cv + g, rtol=0, atol=1e-8)


def test_pinocchio_local_crba_drifts_with_mimic_joints_and_mass_matrix_does_not():
    # Why afcontrol.model.mimic.mass_matrix uses the WORLD convention: Pinocchio 4.1's default (LOCAL)
    # CRBA re-adds the mimic coupling at every call on one Data. If this starts failing, Pinocchio fixed it.
    model = load_robot(MIMIC_ARM).model
    data, q = model.createData(), np.array([0.3, -0.2])
    first, second = pin.crba(model, data, q).copy(), pin.crba(model, data, q).copy()
    assert abs(second[0, 1] - first[0, 1]) > 0.1
    for _ in range(3):
        np.testing.assert_allclose(mass_matrix(model, data, q), planar_m(q), rtol=1e-13, atol=1e-13)


def test_the_plant_is_forward_dynamics_of_the_same_arm():
    robot = load_robot(MIMIC_ARM)
    plant = Plant(robot)
    rng = np.random.default_rng(2)
    for _ in range(5):
        q, v, a = rng.uniform(-2, 2, (3, 2))
        np.testing.assert_allclose(plant.acceleration(q, v, robot.feedback_torque(q, v, a)), a, rtol=0, atol=1e-12)
    heavy = Plant(robot, error=ScaleError(0.2))  # the follower's link is part of the arm: it gets heavier too
    np.testing.assert_allclose(heavy.mass_matrix(q), 1.2 * planar_m(q), rtol=1e-13)
    np.testing.assert_allclose(heavy.bias(q, v), 1.2 * robot.bias(q, v), rtol=1e-13)
    np.testing.assert_allclose(mimic_aba(robot.model, robot.model.createData(), q, v, np.zeros(2)),
                               -np.linalg.solve(planar_m(q), robot.bias(q, v)), rtol=1e-12)


def test_computed_torque_on_the_exact_mimic_arm_tracks_like_the_three_link_arm():
    # computed torque on an exact model follows ë + αė + βe = 0 whatever the arm: the same error, from the
    # same start (at rest on a reference that starts moving), on every joint of both arms, up to the zero-order
    # hold (τ held over dt_control: 0.3 % here; a plant that is not the nominal arm is off by 100 times more)
    errors = {}
    for path in (MIMIC_ARM, REPO / "urdf" / "three_link.urdf"):
        robot = load_robot(path)
        n = robot.nv
        ref = Sinusoid(amplitude=[0.25] * n, frequency=[0.2] * n, phase=[0.0] * n, offset=[0.0] * n)
        res = simulate(robot, Plant(robot), make_controller("computed_torque", robot, dt=1e-3), ref,
                       Timing(duration=1.0, dt_sim=1e-3), progress=False)
        assert res.success
        errors[path.name] = res.q - res.q_d
    assert np.abs(errors["mimic_arm.urdf"]).max() > 1e-3  # not trivially zero
    np.testing.assert_allclose(errors["mimic_arm.urdf"], errors["three_link.urdf"][:, :2], rtol=0,
                               atol=0.01 * np.abs(errors["three_link.urdf"]).max())


# -- locking, joints, pose ---------------------------------------------------------------------
def test_locking_a_leader_holds_its_follower_where_the_leader_puts_it():
    robot = load_robot(MIMIC_ARM, locked=["joint1"], pose={"joint1": 0.4})
    assert robot.joint_names == ("joint3",) and robot.mimic == ()
    assert robot.locked == {"joint1": 0.4, "joint2": pytest.approx(K * 0.4 + C, abs=1e-15)}
    q = np.array([0.7])
    M_full = cf.planar_mass_matrix(np.array([0.4, K * 0.4 + C, 0.7]), LENGTHS, MASSES)
    np.testing.assert_allclose(robot.mass_matrix(q), M_full[2:, 2:], rtol=1e-13)
    # a leader left out of `joints` is locked, and its follower with it
    assert load_robot(MIMIC_ARM, joints=["joint3"]).locked == {"joint1": 0.0, "joint2": C}


def test_a_follower_posed_where_its_leader_puts_it_is_accepted_and_q_ref_follows_the_leader():
    robot = load_robot(MIMIC_ARM, pose={"joint1": 0.4, "joint2": K * 0.4 + C, "joint3": -0.1})
    np.testing.assert_allclose(robot.q_ref, [0.4, -0.1])
    assert load_robot(MIMIC_ARM, joints=["joint1"]).locked == {"joint3": 0.0}


@pytest.mark.parametrize("kwargs, message", [
    ({"joints": ["joint2", "joint3"]},
     "joint 'joint2' mimics 'joint1' (q = 0.5·q_joint1 + 0.2): it moves with its leader and is not a controlled "
     "joint; control 'joint1' instead"),
    ({"locked": ["joint2"]},
     "joint 'joint2' mimics 'joint1' (q = 0.5·q_joint1 + 0.2) and cannot be locked on its own; lock 'joint1', "
     "which holds its followers with it"),
    ({"pose": {"joint1": 0.4, "joint2": 0.0}},
     "pose of joint 'joint2' is 0, but it mimics 'joint1' (q = 0.5·q_joint1 + 0.2) and sits at 0.4; give its "
     "leader's pose only"),
])
def test_naming_a_follower_where_only_its_leader_may_be_is_refused(kwargs, message):
    with pytest.raises(MimicError, match=f"^{re.escape(message)}$"):
        load_robot(MIMIC_ARM, **kwargs)


def _edited(old: str, new: str) -> str:
    text = MIMIC_ARM.read_text()
    assert old in text
    return text.replace(old, new, 1)


MIMIC_TAG = '<mimic joint="joint1" multiplier="0.5" offset="0.2"/>'


@pytest.mark.parametrize("xml, message", [
    (_edited(MIMIC_TAG, '<mimic joint="jointX"/>'),
     "<string>: joint 'joint2' mimics 'jointX', which is not a joint of the URDF"),
    (_edited(MIMIC_TAG, '<mimic joint="joint2"/>'), "<string>: joint 'joint2' mimics itself"),
    (_edited(MIMIC_TAG, "<mimic/>"), "<string>: the <mimic> of joint 'joint2' names no leader (joint=...)"),
    (_edited('<joint name="joint1" type="revolute">', '<joint name="joint1" type="continuous">'),
     "<string>: joint 'joint1' (leader of mimic joint 'joint2') is continuous; a mimic joint and its leader must "
     "be revolute or prismatic"),
    (_edited('<joint name="joint3" type="revolute">', '<joint name="joint3" type="revolute">\n'
             '    <mimic joint="joint2"/>'),
     "<string>: joint 'joint3' mimics 'joint2', which itself mimics 'joint1'; a leader must not be a mimic joint"),
    (_edited(MIMIC_TAG, '<mimic joint="joint3"/>'),
     "<string>: joint 'joint2' mimics 'joint3', which comes after it in Pinocchio's joint order (depth-first "
     "over the tree); Pinocchio needs a leader before its followers"),
])
def test_a_mimic_that_cannot_be_modelled_is_refused_naming_the_joint(xml, message):
    with pytest.raises(MimicError, match=f"^{re.escape(message)}$"):
        load_robot(xml)


def test_a_mimic_on_a_fixed_joint_is_ignored_as_urdfdom_does():
    xml = _edited('<joint name="tool_joint" type="fixed">', '<joint name="tool_joint" type="fixed">\n'
                  '    <mimic joint="joint3" multiplier="2"/>')
    robot = load_robot(xml)
    assert robot.joint_names == ("joint1", "joint3") and [m.name for m in robot.mimic] == ["joint2"]


def test_a_non_numeric_multiplier_is_a_model_error():
    with pytest.raises(ModelError, match=re.escape("<mimic multiplier='half'> of joint 'joint2' is not a number")):
        load_robot(_edited('multiplier="0.5"', 'multiplier="half"'))


def test_panda_fingers_are_one_mimic_pair():
    free = load_robot("panda", locked=[])
    assert free.nv == 8 and free.joint_names[-1] == "panda_finger_joint1"
    (m,) = free.mimic
    assert (m.name, m.leader, m.multiplier, m.offset, m.kind) == ("panda_finger_joint2", "panda_finger_joint1",
                                                                  1.0, 0.0, "prismatic")
    # the follower's damping acts on the leader through q̇_f = k q̇_l: k² b_f (both fingers: 0.3 N·s/m each)
    assert free.joints[-1].damping == pytest.approx(0.6)
    # the viewer opens both fingers when finger 1 moves: they are 2 q_finger1 apart
    from afcontrol.viz.scene import geometry_placements

    gm = free.visual_model
    left, right = [i for i, g in enumerate(gm.geometryObjects) if g.name in ("panda_leftfinger_0",
                                                                          "panda_rightfinger_0")]
    for opening in (0.01, 0.03):
        q = free.q_ref.copy()
        q[-1] = opening
        poses = geometry_placements(free.model, free.model.createData(), gm, gm.createData(), q)
        assert np.linalg.norm(poses[left][:3, 3] - poses[right][:3, 3]) == pytest.approx(2 * opening, abs=1e-12)
    panda = load_robot("panda")  # default: finger 1 locked, and finger 2 with it, where finger 1 puts it
    assert panda.locked["panda_finger_joint2"] == panda.locked["panda_finger_joint1"]


# -- parts that cannot model mimic joints refuse, naming the joint --------------------------------
def test_the_batch_lanes_aba_refuses_a_mimic_joint():
    from afcontrol.batch import TreeModel

    robot = load_robot(MIMIC_ARM)
    with pytest.raises(MimicError, match="^" + re.escape("the batch's lanes ABA does not handle mimic joints: joint "
                                                         "'joint2' mimics 'joint1'; run these scenarios one by one")
                       + "$"):
        TreeModel(robot.model, [robot.model])


def test_slotine_li_refuses_a_mimic_joint():
    robot = load_robot(MIMIC_ARM)
    message = ("SlotineLi does not handle mimic joints: joint 'joint2' mimics 'joint1'; Pinocchio's joint torque "
               "regressor refuses them; use another controller, or lock the leader")
    with pytest.raises(MimicError, match=f"^{re.escape(message)}$"):
        make_controller("slotine_li", robot, dt=1e-3, lam=1.0, kd=1.0, gamma=1.0)
    from afcontrol.controllers.slotine_li import slotine_li_gains

    with pytest.raises(MimicError, match="^" + re.escape(message.replace("SlotineLi", "slotine_li_gains")) + "$"):
        slotine_li_gains(robot, 1e-3)


def test_a_plant_base_with_another_mimic_law_is_refused():
    robot = load_robot(MIMIC_ARM)
    other = load_robot(_edited('multiplier="0.5"', 'multiplier="0.4"'))
    assert joint_mismatch(robot.model, other.model) == ("joint 'joint2' mimics 'joint1' with multiplier 0.4 and "
                                                        "offset 0.2, expected 'joint1', 0.5 and 0.2")
    assert joint_mismatch(robot.model, load_robot(MIMIC_ARM).model) == ""
    plain = load_robot(REPO / "urdf" / "three_link.urdf")
    assert joint_mismatch(robot.model, plain.model) == "joint 'joint2' is revolute, expected mimic"


# -- viewer, export, inspect, CLI ------------------------------------------------------------------
def test_the_viewer_places_the_follower_link_from_its_leader():
    from afcontrol.viz.scene import geometry_placements, scene_geometry

    robot = load_robot(MIMIC_ARM)
    gm = scene_geometry(robot).geometry_model
    q = np.array([0.4, -0.3])
    poses = geometry_placements(robot.model, robot.model.createData(), gm, gm.createData(), q)
    (i,) = [k for k, g in enumerate(gm.geometryObjects) if g.name == "link2_0"]  # link 2's rod (a cylinder)
    phi = 0.4 + (K * 0.4 + C)  # link 2's absolute angle: q1 + q2
    tip = cf.planar_tips(full_q(q), LENGTHS)
    # link 2's rod is centred half-way between the tips of links 1 and 2
    np.testing.assert_allclose(poses[i][[0, 2], 3], 0.5 * (tip[0] + tip[1]), atol=1e-12)
    axis = poses[i][:3, :3] @ np.array([0.0, 0.0, 1.0])  # the cylinder's axis lies along the link
    np.testing.assert_allclose(abs(axis @ [np.cos(phi), 0.0, np.sin(phi)]), 1.0, atol=1e-12)


def test_the_exported_plant_of_a_mimic_arm_loads_back_with_its_dynamics(tmp_path):
    from afcontrol.plant import export_plant_urdf

    robot = load_robot(MIMIC_ARM)
    plant = Plant(robot, error=ScaleError(0.3))
    back = load_robot(export_plant_urdf(plant, robot, tmp_path / "true.urdf"))
    assert [(m.name, m.leader, m.multiplier, m.offset) for m in back.mimic] == [("joint2", "joint1", K, C)]
    q, v = np.array([0.3, -0.5]), np.array([1.0, -2.0])
    np.testing.assert_allclose(back.mass_matrix(q), plant.mass_matrix(q), rtol=1e-12)
    np.testing.assert_allclose(back.bias(q, v), plant.bias(q, v), rtol=1e-12)


def test_inspect_lists_the_mimic_joints(capsys):
    assert main(["inspect", str(MIMIC_ARM)]) == 0
    out = capsys.readouterr().out
    assert "controlled joints: 2 (nq = 2, nv = 2)" in out
    assert "mimic joints (not controlled, each moves with its leader): 1\n  joint2 " in out
    assert re.search(r"joint2 +revolute +q = 0\.5·q_joint1 \+ 0\.2 +limits \[-6\.283, 6\.283\] mass 1\.000 kg", out)


def test_run_a_mimic_urdf_from_the_command_line(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["run", str(MIMIC_ARM), "--out", str(out), "--set", "timing.duration=2", "--no-plots",
                 "--no-report"]) == 0
    res = Result.load(out / "result.npz")
    assert res.success and res.joint_names == ("joint1", "joint3")
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["status"] == "completed"
    assert max(np.abs(res.q - res.q_d)[-500:].max(axis=0)) < 0.01  # it tracks (rad)


def test_a_batch_of_mimic_arm_scenarios_is_refused_naming_the_joint():
    from afcontrol.batch import run_batch
    from afcontrol.scenario import scenario_from_dict

    sc = scenario_from_dict({"robot": {"source": str(MIMIC_ARM)}, "controller": {"name": "computed_torque"},
                             "trajectory": {"kind": "sinusoid", "amplitude": 0.1, "frequency": 0.5},
                             "timing": {"duration": 0.01}})
    with pytest.raises(MimicError, match="^" + re.escape("the batch's lanes ABA does not handle mimic joints: joint "
                                                         "'joint2' mimics 'joint1'; run these scenarios one by one")
                       + "$"):
        run_batch([sc, sc])
