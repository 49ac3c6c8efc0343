"""The model layer: nominal dynamics against closed forms, loading, locking, meshes.

Mathematics checked: on the paper's two-link arm (section 4, as the point-mass
double pendulum of ``tests/closed_form.py``) Pinocchio's M0(q) and h0(q, q̇)
equal the closed form, M0 is symmetric positive definite and the feedback
torque is τ = h0 + M0 u (paper eq. 4). The planar n-link generator matches the
point-mass chain M = Σ_k m_k J_kᵀ J_k.
"""

from __future__ import annotations

import math
import re
import time
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

import afcontrol
import closed_form as cf
from afcontrol.errors import MeshNotFoundError, ModelError
from afcontrol.model import ARMS, load_robot
from afcontrol.model.planar import POSITION_LIMIT, export_urdf, planar_arm_urdf
from conftest import margin, raises_exactly

REPO = Path(__file__).resolve().parents[1]
TWO_LINK = REPO / "urdf" / "two_link.urdf"
THREE_LINK = REPO / "urdf" / "three_link.urdf"
N_STATES = 200
TOL = 1e-9


def random_states(seed: int, n: int, count: int = N_STATES):
    """``count`` (q, v, u) triples: angles in [-2π, 2π] rad, velocities and accelerations in [-5, 5]."""
    rng = np.random.default_rng(seed)
    for _ in range(count):
        yield rng.uniform(-2 * np.pi, 2 * np.pi, n), rng.uniform(-5, 5, n), rng.uniform(-5, 5, n)


@pytest.fixture(scope="module")
def two_link():
    return load_robot(TWO_LINK)


@pytest.fixture(scope="module")
def panda():
    return load_robot("panda")


# -- the paper's two-link arm ----------------------------------------------------------------
def test_two_link_file_describes_the_paper_arm(two_link):
    assert two_link.nq == two_link.nv == 2
    assert two_link.joint_names == ("joint1", "joint2")
    assert two_link.total_mass == pytest.approx(2.0, abs=1e-15)
    assert two_link.link_masses() == {"joint1": 1.0, "joint2": 1.0}
    np.testing.assert_array_equal(two_link.model.gravity.linear, [0.0, 0.0, -9.81])
    np.testing.assert_array_equal(two_link.lower, [-POSITION_LIMIT] * 2)
    np.testing.assert_array_equal(two_link.upper, [POSITION_LIMIT] * 2)
    np.testing.assert_array_equal(two_link.effort_limit, [1000.0] * 2)
    np.testing.assert_array_equal(two_link.velocity_limit, [100.0] * 2)
    assert two_link.is_vector_space
    # Point masses: each body's inertia about its centre of mass is zero, the COM at the tip.
    for jid in (1, 2):
        np.testing.assert_array_equal(two_link.model.inertias[jid].inertia, np.zeros((3, 3)))
        np.testing.assert_array_equal(two_link.model.inertias[jid].lever, [1.0, 0.0, 0.0])
    # Visuals: base box, and a rod and a sphere per link; no meshes.
    assert two_link.visual_model.ngeoms == 5
    assert not two_link.has_visual_meshes


def test_two_link_geometry_q0_horizontal_positive_q_raises(two_link):
    m, d = two_link.model, two_link.model.createData()
    tool = m.getFrameId("tool")
    pin.framesForwardKinematics(m, d, np.zeros(2))
    np.testing.assert_allclose(d.oMf[tool].translation, [2.0, 0.0, 0.0], atol=1e-15)
    q = np.array([0.4, 0.9])
    pin.framesForwardKinematics(m, d, q)
    np.testing.assert_allclose(d.oMf[tool].translation[[0, 2]], cf.planar_tips(q, [1.0, 1.0])[-1], atol=1e-14)
    assert d.oMf[tool].translation[1] == pytest.approx(0.0, abs=1e-15)  # stays in the x-z plane


def test_two_link_mass_matrix_and_bias_equal_closed_form(two_link):
    worst_m = worst_h = worst_g = 0.0
    for q, v, _ in random_states(0, 2):
        worst_m = max(worst_m, np.abs(two_link.mass_matrix(q) - cf.mass_matrix(q)).max())
        worst_h = max(worst_h, np.abs(two_link.bias(q, v) - cf.bias(q, v)).max())
        worst_g = max(worst_g, np.abs(two_link.gravity(q) - cf.gravity(q)).max())
    assert worst_m < TOL
    assert worst_h < TOL
    assert worst_g < TOL


def test_two_link_closed_form_values_at_known_states(two_link):
    # q = 0 (horizontal), at rest: M = [[5, 2], [2, 1]], h = g (3, 1).
    np.testing.assert_allclose(two_link.mass_matrix([0.0, 0.0]), [[5.0, 2.0], [2.0, 1.0]], atol=1e-14)
    np.testing.assert_allclose(two_link.bias([0.0, 0.0], [0.0, 0.0]), [3 * 9.81, 9.81], atol=1e-12)
    # Hanging straight down: no gravity torque.
    np.testing.assert_allclose(two_link.gravity([-np.pi / 2, 0.0]), [0.0, 0.0], atol=1e-12)
    # Elbow at 90°, q̇ = (1, 0): h = (0, m2 l1 l2 q̇1²) + g(q).
    q = np.array([0.0, np.pi / 2])
    np.testing.assert_allclose(two_link.mass_matrix(q), [[3.0, 1.0], [1.0, 1.0]], atol=1e-14)
    np.testing.assert_allclose(two_link.bias(q, [1.0, 0.0]), [2 * 9.81, 1.0], atol=1e-12)


def test_mass_matrix_symmetric_positive_definite(two_link):
    smallest = np.inf
    for q, _, _ in random_states(1, 2):
        M = two_link.mass_matrix(q)
        np.testing.assert_array_equal(M, M.T)
        smallest = min(smallest, np.linalg.eigvalsh(M)[0])
    # det M = m2 l1² l2² (m1 + m2 sin² q2) >= 1, trace <= 8: the eigenvalues stay above 1/8.
    assert smallest > 0.12


def test_feedback_torque_is_bias_plus_mass_matrix_times_u(two_link):
    worst = 0.0
    for q, v, u in random_states(2, 2):
        tau = two_link.feedback_torque(q, v, u)
        worst = max(worst, np.abs(tau - (two_link.bias(q, v) + two_link.mass_matrix(q) @ u)).max())
        worst = max(worst, np.abs(tau - (cf.bias(q, v) + cf.mass_matrix(q) @ u)).max())
    assert worst < TOL


def test_feedback_torque_on_panda(panda):
    for q, v, u in random_states(3, 7, count=20):
        q = np.clip(q, panda.lower, panda.upper)
        np.testing.assert_allclose(panda.feedback_torque(q, v, u), panda.bias(q, v) + panda.mass_matrix(q) @ u,
                                   atol=1e-9)


# -- the planar generator --------------------------------------------------------------------
@pytest.mark.parametrize("lengths, masses", [(1.0, 1.0), ((0.8, 0.5), (1.5, 0.7))])
def test_generated_two_link_reproduces_closed_form(lengths, masses):
    robot = load_robot(planar_arm_urdf(2, lengths=lengths, masses=masses))
    l1, l2 = np.broadcast_to(lengths, 2)
    m1, m2 = np.broadcast_to(masses, 2)
    worst = 0.0
    for q, v, _ in random_states(4, 2):
        worst = max(worst, np.abs(robot.mass_matrix(q) - cf.mass_matrix(q, m1, m2, l1, l2)).max(),
                    np.abs(robot.bias(q, v) - cf.bias(q, v, m1, m2, l1, l2)).max())
    assert worst < TOL


def test_two_link_file_equals_generator_dynamically(two_link):
    generated = load_robot(planar_arm_urdf(2, name="two_link"))
    assert generated.joint_names == two_link.joint_names
    assert generated.total_mass == two_link.total_mass
    for attr in ("lower", "upper", "effort_limit", "velocity_limit"):
        np.testing.assert_array_equal(getattr(generated, attr), getattr(two_link, attr))
    for jid in (1, 2):
        np.testing.assert_array_equal(generated.model.jointPlacements[jid].homogeneous,
                                      two_link.model.jointPlacements[jid].homogeneous)
        np.testing.assert_array_equal(generated.model.inertias[jid].toDynamicParameters(),
                                      two_link.model.inertias[jid].toDynamicParameters())
    worst = 0.0
    for q, v, _ in random_states(5, 2):
        worst = max(worst, np.abs(generated.mass_matrix(q) - two_link.mass_matrix(q)).max(),
                    np.abs(generated.bias(q, v) - two_link.bias(q, v)).max())
    assert worst < 1e-12
    assert generated.visual_model.ngeoms == two_link.visual_model.ngeoms == 5


@pytest.mark.parametrize("n, masses", [(1, [2.5]), (3, [1.0, 2.0, 0.5]), (5, [0.3, 0.7, 1.1, 1.3, 1.7])])
def test_generated_n_link_loads_with_n_joints_and_its_masses(n, masses):
    lengths = np.linspace(0.4, 1.0, n)
    robot = load_robot(planar_arm_urdf(n, lengths=lengths, masses=masses))
    assert robot.name == f"planar_{n}_link"
    assert robot.nq == robot.nv == n
    assert robot.joint_names == tuple(f"joint{i}" for i in range(1, n + 1))
    assert robot.total_mass == pytest.approx(sum(masses), rel=1e-15)
    assert list(robot.link_masses().values()) == pytest.approx(masses, rel=1e-15)
    assert robot.visual_model.ngeoms == 1 + 2 * n
    worst = 0.0
    for q, v, _ in random_states(6, n, count=50):
        worst = max(worst, np.abs(robot.mass_matrix(q) - cf.planar_mass_matrix(q, lengths, masses)).max(),
                    np.abs(robot.bias(q, np.zeros(n)) - cf.planar_gravity(q, lengths, masses)).max())
    assert worst < TOL


def test_generated_distributed_mass_link():
    # One uniform solid cylinder (m, l, r) about its end: I = m l²/3 + m r²/4.
    m, ln, r = 2.0, 0.8, 0.05
    robot = load_robot(planar_arm_urdf(1, lengths=ln, masses=m, point_masses=False, link_radius=r))
    expected = m * ln**2 / 3 + m * r**2 / 4
    for q in (0.0, 1.0, -2.0):
        assert robot.mass_matrix([q])[0, 0] == pytest.approx(expected, rel=1e-14)
        assert robot.gravity([q])[0] == pytest.approx(m * 9.81 * ln / 2 * math.cos(q), rel=1e-12, abs=1e-14)
    assert robot.visual_model.ngeoms == 2  # base and rod, no sphere


def test_three_link_file_is_the_generator_output():
    # urdf/three_link.urdf was made with `scripts/make_planar_urdf.py 3 urdf/three_link.urdf
    # --length 0.6 --mass 1 --name three_link`; it must stay in sync with the generator.
    assert THREE_LINK.read_text(encoding="utf-8") == planar_arm_urdf(3, lengths=0.6, masses=1.0, name="three_link")
    robot = load_robot(THREE_LINK)
    assert (robot.name, robot.nv, robot.total_mass) == ("three_link", 3, 3.0)
    q = np.zeros(3)
    np.testing.assert_allclose(robot.mass_matrix(q), cf.planar_mass_matrix(q, [0.6] * 3, [1.0] * 3), atol=1e-14)
    # Horizontal at rest: g1 = g (0.6 + 1.2 + 1.8), g2 = g (0.6 + 1.2), g3 = 0.6 g.
    np.testing.assert_allclose(robot.gravity(q), 9.81 * np.array([3.6, 1.8, 0.6]), rtol=1e-14)


def test_make_planar_urdf_script_writes_the_generator_output(tmp_path):
    import runpy

    script = runpy.run_path(str(REPO / "scripts" / "make_planar_urdf.py"))
    out = tmp_path / "arm.urdf"
    assert script["main"]([ "2", str(out), "--length", "0.7", "0.4", "--mass", "2"]) == 0
    assert out.read_text() == planar_arm_urdf(2, lengths=[0.7, 0.4], masses=2.0)
    robot = load_robot(out)
    assert robot.total_mass == 4.0
    np.testing.assert_allclose(robot.mass_matrix([0.2, 0.3]), cf.mass_matrix([0.2, 0.3], 2.0, 2.0, 0.7, 0.4),
                               atol=1e-12)


def test_export_urdf_round_trips(tmp_path):
    xml = planar_arm_urdf(2)
    path = export_urdf(xml, tmp_path / "x.urdf")
    assert path == tmp_path / "x.urdf"
    assert path.read_text() == xml


# -- loading from strings, names, locking ----------------------------------------------------
def test_urdf_given_as_xml_string_loads(two_link):
    robot = load_robot(TWO_LINK.read_text())
    assert robot.origin == "<string>"
    assert robot.name == "two_link"
    q = np.array([0.7, -1.1])
    np.testing.assert_array_equal(robot.mass_matrix(q), two_link.mass_matrix(q))
    assert afcontrol.load_robot(TWO_LINK).nv == 2  # the top-level entry point


def test_panda_fingers_are_locked_by_default(panda):
    assert panda.nq == panda.nv == 7
    assert panda.joint_names == tuple(f"panda_joint{i}" for i in range(1, 8))
    assert set(panda.locked) == {"panda_finger_joint1", "panda_finger_joint2"}
    # The fingers' mass is merged into link 7, not lost.
    full = load_robot("panda", locked=[])
    assert full.nv == 8  # finger 2 mimics finger 1 (issue 15.3): it is not a controlled joint
    assert panda.total_mass == pytest.approx(full.total_mass, rel=1e-12)
    # The SRDF default pose respects the joint limits (the all-zero pose does not).
    assert np.all(panda.q_ref >= panda.lower) and np.all(panda.q_ref <= panda.upper)
    M = panda.mass_matrix(panda.q_ref)
    np.testing.assert_allclose(M, M.T, atol=1e-15)
    assert np.linalg.eigvalsh(M)[0] > 0


def test_panda_with_three_controlled_joints_and_pose(panda):
    names = ["panda_joint1", "panda_joint2", "panda_joint4"]
    three = load_robot("panda", joints=names)
    assert three.nv == 3 and three.joint_names == tuple(names)
    assert set(three.locked) == {"panda_joint3", "panda_joint5", "panda_joint6", "panda_joint7",
                                 "panda_finger_joint1", "panda_finger_joint2"}
    assert three.locked["panda_joint3"] == pytest.approx(panda.q_ref[2])
    np.testing.assert_allclose(three.q_ref, panda.q_ref[[0, 1, 3]])
    # Held at the reference pose, the 3-joint model is the 7-joint model restricted to those joints.
    np.testing.assert_allclose(three.mass_matrix(three.q_ref),
                               panda.mass_matrix(panda.q_ref)[np.ix_([0, 1, 3], [0, 1, 3])], atol=1e-12)

    posed = load_robot("panda", joints=names, pose={"panda_joint3": 0.5})
    assert posed.locked["panda_joint3"] == 0.5
    assert np.abs(posed.mass_matrix(posed.q_ref) - three.mass_matrix(three.q_ref)).max() > 1e-2
    q7 = panda.q_ref.copy()
    q7[2] = 0.5
    np.testing.assert_allclose(posed.mass_matrix(posed.q_ref),
                               panda.mass_matrix(q7)[np.ix_([0, 1, 3], [0, 1, 3])], atol=1e-12)


# -- continuous joints -----------------------------------------------------------------------
@pytest.fixture(scope="module")
def pendulum_continuous():
    return load_robot("double_pendulum_continuous")


def test_continuous_joint_model_loads(pendulum_continuous):
    robot = pendulum_continuous
    assert (robot.nq, robot.nv) == (4, 2)
    assert all(j.continuous for j in robot.joints)
    assert not robot.is_vector_space
    np.testing.assert_array_equal(robot.lower, [-np.inf, -np.inf])
    np.testing.assert_array_equal(robot.configuration([0.3, -2.0]),
                                  [math.cos(0.3), math.sin(0.3), math.cos(-2.0), math.sin(-2.0)])


def test_continuous_error_wraps_across_pi(pendulum_continuous):
    robot = pendulum_continuous
    q = robot.configuration([3.1, 0.5])
    q_d = robot.configuration([-3.1, 0.5])
    e = robot.error(q, q_d)  # 3.1 ⊖ (-3.1) = 6.2 - 2π, not 6.2
    np.testing.assert_allclose(e, [6.2 - 2 * np.pi, 0.0], atol=1e-12)
    np.testing.assert_allclose(robot.error(q_d, q), [2 * np.pi - 6.2, 0.0], atol=1e-12)
    np.testing.assert_allclose(e, pin.difference(robot.model, q_d, q), atol=0)
    np.testing.assert_allclose(robot.integrate(q_d, e), q, atol=1e-12)


def test_continuous_coordinates_invert_configuration(pendulum_continuous):
    robot = pendulum_continuous
    rng = np.random.default_rng(7)
    worst = 0.0
    for _ in range(N_STATES):
        x = rng.uniform(-np.pi + 1e-9, np.pi - 1e-9, 2)
        worst = max(worst, np.abs(robot.coordinates(robot.configuration(x)) - x).max())
    assert worst < 1e-12


def test_continuous_pose_and_locking():
    robot = load_robot("double_pendulum_continuous", joints=["joint2"], pose={"joint1": 1.0})
    assert (robot.nq, robot.nv) == (2, 1)
    assert robot.locked == {"joint1": pytest.approx(1.0, abs=1e-15)}


# -- meshes ----------------------------------------------------------------------------------
def _write_stl(path: Path) -> Path:
    import trimesh

    path.parent.mkdir(parents=True, exist_ok=True)
    trimesh.creation.box(extents=(0.1, 0.1, 0.1)).export(path)
    return path


def _with_mesh(filename: str) -> str:
    """two_link.urdf with each tip sphere replaced by a mesh."""
    return TWO_LINK.read_text().replace('<sphere radius="0.075"/>', f'<mesh filename="{filename}"/>')


def _mesh_paths(robot) -> list[str]:
    return [g.meshPath for g in robot.visual_model.geometryObjects if g.meshPath.endswith(".stl")]


def test_relative_mesh_paths_resolve_from_the_urdf_folder(tmp_path, monkeypatch):
    stl = _write_stl(tmp_path / "meshes" / "ball.stl")
    urdf = tmp_path / "arm.urdf"
    urdf.write_text(_with_mesh("meshes/ball.stl"))
    monkeypatch.chdir(REPO)  # not the URDF's folder
    robot = load_robot(urdf)
    assert robot.has_visual_meshes
    assert robot.visual_model.ngeoms == 5
    assert _mesh_paths(robot) == [str(stl.resolve())] * 2
    assert f'filename="{stl.resolve()}"' in robot.urdf_xml
    # An XML string resolves relative meshes against base_dir.
    robot = load_robot(_with_mesh("meshes/ball.stl"), base_dir=tmp_path)
    assert _mesh_paths(robot) == [str(stl.resolve())] * 2


def test_package_mesh_paths_resolve_with_package_dirs(tmp_path):
    stl = _write_stl(tmp_path / "share" / "my_arm" / "meshes" / "ball.stl")
    xml = _with_mesh("package://my_arm/meshes/ball.stl")
    with pytest.raises(MeshNotFoundError):
        load_robot(xml)
    for dirs in ([tmp_path / "share"], [str(tmp_path / "share")], str(tmp_path / "share"),
                 [tmp_path / "elsewhere", tmp_path / "share"], [tmp_path / "share" / "my_arm"]):
        robot = load_robot(xml, package_dirs=dirs)
        assert robot.has_visual_meshes
        assert robot.visual_model.ngeoms == 5
        assert _mesh_paths(robot) == [str(stl.resolve())] * 2


def test_package_dirs_adds_a_search_directory_to_a_named_robot(tmp_path):
    # An extra folder does not hide example-robot-data's own package directory.
    robot = load_robot("double_pendulum", package_dirs=[tmp_path])
    assert robot.has_visual_meshes
    assert robot.visual_model.ngeoms == 3
    assert tmp_path.as_posix() in robot.package_dirs


def test_missing_mesh_skip_drops_it_and_records_it(tmp_path):
    urdf = tmp_path / "arm.urdf"
    urdf.write_text(_with_mesh("meshes/ball.stl"))
    robot = load_robot(urdf, missing_meshes="skip")
    where = str(tmp_path.resolve() / "meshes" / "ball.stl")
    assert robot.missing_meshes == (("meshes/ball.stl", (where,)), ("meshes/ball.stl", (where,)))
    assert robot.visual_model.ngeoms == 3  # base and the two rods
    assert robot.nv == 2 and robot.total_mass == 2.0  # dynamics untouched


# -- example-robot-data arms -----------------------------------------------------------------
def test_every_listed_arm_loads():
    timings = {}
    for name, info in ARMS.items():
        start = time.perf_counter()
        robot = load_robot(name)
        timings[name] = time.perf_counter() - start
        # The one-line description (shown by `afcontrol robots`) states the joint count.
        stated = re.search(r"(\d+) (?:arm )?joints|nv = (\d+)", info.description)
        assert stated, f"ARMS[{name!r}].description does not state its joint count"
        assert robot.nv == int(stated.group(1) or stated.group(2)), name
        assert set(robot.locked) == set(info.locked), name
        assert robot.total_mass > 0, name
        assert robot.visual_model.ngeoms > 0, name
        M = robot.mass_matrix(robot.q_ref)
        np.testing.assert_allclose(M, M.T, atol=1e-12, err_msg=name)
        assert np.linalg.eigvalsh(M)[0] > 0, name
    assert sum(timings.values()) < margin(30.0), timings


# -- package lookup, bad and missing meshes, shared names ------------------------------------
def _ros_package(root: Path) -> Path:
    """A ROS description package: root/my_robot_description/{urdf/robot.urdf, meshes/ball.stl}."""
    pkg = root / "my_robot_description"
    _write_stl(pkg / "meshes" / "ball.stl")
    urdf = pkg / "urdf" / "robot.urdf"
    urdf.parent.mkdir(parents=True)
    urdf.write_text(_with_mesh("package://my_robot_description/meshes/ball.stl"))
    return urdf


def test_package_meshes_are_found_in_the_urdfs_own_package(tmp_path, monkeypatch):
    urdf = _ros_package(tmp_path / "src")
    monkeypatch.delenv("ROS_PACKAGE_PATH", raising=False)
    monkeypatch.delenv("AMENT_PREFIX_PATH", raising=False)
    monkeypatch.chdir(tmp_path)
    robot = load_robot(urdf)  # no flag: the package is an ancestor of the URDF
    stl = (tmp_path / "src" / "my_robot_description" / "meshes" / "ball.stl").resolve()
    assert _mesh_paths(robot) == [str(stl)] * 2 and robot.missing_meshes == ()


def test_package_meshes_are_found_through_ros_package_path_and_ament_prefix_path(tmp_path, monkeypatch):
    xml = _with_mesh("package://my_arm/meshes/ball.stl")
    monkeypatch.delenv("ROS_PACKAGE_PATH", raising=False)
    monkeypatch.delenv("AMENT_PREFIX_PATH", raising=False)
    ros1 = _write_stl(tmp_path / "ws" / "src" / "my_arm" / "meshes" / "ball.stl")
    ros2 = _write_stl(tmp_path / "install" / "my_arm" / "share" / "my_arm" / "meshes" / "ball.stl")
    with pytest.raises(MeshNotFoundError):
        load_robot(xml, base_dir=tmp_path)
    monkeypatch.setenv("AMENT_PREFIX_PATH", f"{tmp_path / 'nowhere'}:{tmp_path / 'install' / 'my_arm'}")
    assert _mesh_paths(load_robot(xml, base_dir=tmp_path)) == [str(ros2.resolve())] * 2
    # ROS_PACKAGE_PATH comes before AMENT_PREFIX_PATH, and a folder given comes first of all
    monkeypatch.setenv("ROS_PACKAGE_PATH", str(tmp_path / "ws" / "src"))
    assert _mesh_paths(load_robot(xml, base_dir=tmp_path)) == [str(ros1.resolve())] * 2
    mine = _write_stl(tmp_path / "mine" / "my_arm" / "meshes" / "ball.stl")
    assert _mesh_paths(load_robot(xml, base_dir=tmp_path, package_dirs=[tmp_path / "mine"])) == \
        [str(mine.resolve())] * 2


def test_a_local_file_that_is_not_a_mesh_is_refused(tmp_path):
    (tmp_path / "secret").mkdir()
    (tmp_path / "secret" / "token.obj").write_text("TOKEN=hunter2-do-not-leak\n")
    (tmp_path / "secret" / "id_rsa").write_text("-----BEGIN KEY-----\n")
    urdf = tmp_path / "a" / "b" / "arm.urdf"
    urdf.parent.mkdir(parents=True)
    urdf.write_text(TWO_LINK.read_text().replace('<sphere radius="0.075"/>', '<mesh filename="../../secret/token.obj"/>', 1)
                    .replace('<sphere radius="0.075"/>', f'<mesh filename="file://{tmp_path}/secret/id_rsa"/>', 1))
    token = (tmp_path / "secret" / "token.obj").resolve()
    with raises_exactly(ModelError, f"mesh '../../secret/token.obj' of link 'link1' (visual) is not a mesh file: "
                                    f"{token} (no vertex and face lines: not a Wavefront OBJ); also missing or not "
                                    f"a mesh: 'file://{tmp_path}/secret/id_rsa'"):
        load_robot(urdf)
    robot = load_robot(urdf, missing_meshes="skip")
    assert robot.rejected_meshes == (("../../secret/token.obj", "(no vertex and face lines: not a Wavefront OBJ)"),
                                     (f"file://{tmp_path}/secret/id_rsa",
                                      "(no extension; allowed: .dae, .stl, .obj, .ply)"))
    assert "hunter2" not in robot.urdf_xml and "id_rsa" not in robot.urdf_xml  # the geometry is gone
    assert robot.visual_model.ngeoms == 3 and robot.nv == 2


def test_a_file_that_looks_like_a_mesh_but_does_not_load_is_dropped(tmp_path):
    stl = tmp_path / "meshes" / "ball.stl"
    stl.parent.mkdir()
    stl.write_bytes(b"solid x\n facet normal 0 0 1\n garbage\nendsolid\n")
    urdf = tmp_path / "arm.urdf"
    urdf.write_text(_with_mesh("meshes/ball.stl"))
    with pytest.raises(ModelError, match=re.escape(f"{urdf}: mesh {stl.resolve()} is not a mesh file (the mesh loader cannot")):
        load_robot(urdf)
    robot = load_robot(urdf, missing_meshes="skip")
    assert robot.rejected_meshes == ((str(stl.resolve()), "(the mesh loader cannot read it)"),)
    assert robot.visual_model.ngeoms == 3


def test_missing_meshes_warn_names_all_of_them_once(tmp_path, caplog):
    import logging

    _write_stl(tmp_path / "meshes" / "ok.stl")
    urdf = tmp_path / "arm.urdf"
    urdf.write_text(TWO_LINK.read_text().replace('<sphere radius="0.075"/>', '<mesh filename="meshes/a.stl"/>', 1)
                    .replace('<sphere radius="0.075"/>', '<mesh filename="meshes/b.stl"/>', 1))
    with pytest.raises(MeshNotFoundError, match=re.escape("; also missing or not a mesh: 'meshes/b.stl'")):
        load_robot(urdf)
    with caplog.at_level(logging.WARNING, logger="afcontrol.model"):
        robot = load_robot(urdf, missing_meshes="warn")
    assert [r.getMessage() for r in caplog.records] == [
        f"{urdf}: 2 meshes not found ('meshes/a.stl', 'meshes/b.stl'); going on without them (dynamics need no "
        f"meshes; a viewer draws simple geometry)"]
    assert robot.nv == 2 and robot.total_mass == 2.0
    caplog.clear()
    with caplog.at_level(logging.WARNING, logger="afcontrol.model"):
        load_robot(urdf, missing_meshes="skip")
    assert caplog.records == []


SHARED_NAMES_URDF = """<robot name="shared">
  <link name="base"/>
  <joint name="arm" type="revolute"><parent link="base"/><child link="arm"/><axis xyz="0 0 1"/>
    <limit lower="-3" upper="3" effort="10" velocity="1"/></joint>
  <link name="arm"><inertial><origin xyz="0.5 0 0"/><mass value="1"/>
    <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial></link>
  <joint name="fore" type="revolute"><parent link="arm"/><child link="fore"/><origin xyz="1 0 0"/>
    <axis xyz="0 0 1"/><limit lower="-3" upper="3" effort="10" velocity="1"/></joint>
  <link name="fore"><inertial><origin xyz="0.5 0 0"/><mass value="2"/>
    <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial>
    <visual><geometry><box size="0.1 0.1 0.1"/></geometry></visual></link>
</robot>"""


def test_a_link_and_a_joint_may_share_a_name():
    """Legal URDF; Pinocchio's buildReducedModel failed with 'Several frames match the filter'."""
    for kwargs in ({"locked": ["arm"]}, {"joints": ["fore"]}, {"locked": ["arm"], "pose": {"arm": 0.3}}):
        robot = load_robot(SHARED_NAMES_URDF, **kwargs)
        assert robot.joint_names == ("fore",), kwargs
        frames = [(f.name, f.type) for f in robot.model.frames]
        assert ("arm", pin.FrameType.BODY) in frames and ("arm", pin.FrameType.FIXED_JOINT) in frames
    assert robot.locked == {"arm": pytest.approx(0.3)}
    robot = load_robot(SHARED_NAMES_URDF, locked=["fore"])
    assert robot.joint_names == ("arm",) and robot.visual_model.ngeoms == 1
    # a payload names a link: it finds the link, not the joint of the same name
    from afcontrol.plant import Payload

    jid, inertia = Payload("arm", 1.0).joint_and_inertia(load_robot(SHARED_NAMES_URDF).model)
    assert jid == 1 and inertia.mass == 1.0


def test_one_rule_tells_a_robot_path_from_a_robot_name(tmp_path, monkeypatch):
    from afcontrol.model import is_robot_path

    monkeypatch.chdir(tmp_path)
    (tmp_path / "panda").mkdir()  # a folder named like a robot is not a URDF file
    (tmp_path / "myarm").write_text((REPO / "urdf" / "two_link.urdf").read_text())  # a file without suffix is one
    sources = ("panda", "ur5", "arm.URDF", "arm.xml", "sub/arm", "myarm")
    assert [is_robot_path(s) for s in sources] == [False, False, True, True, True, True]
    assert is_robot_path("myarm", base_dir=tmp_path / "panda") is False  # relative to the given folder
    assert load_robot("panda").nv == 7  # was taken for a path (the folder 'panda' exists here) and refused
    assert load_robot("myarm").nv == 2
