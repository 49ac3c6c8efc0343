"""Batched simulation: B rollouts advanced together equal B single runs.

Checked: for the adaptive fuzzy, robust and computed-torque controllers, with
per-member parameter errors p, initial states, gains, switching functions,
disturbances, friction and torque limits, every logged array of every member
of a batch equals :func:`afcontrol.simulation.simulate` on that member alone
to 1e-9 (absolute, relative beyond 1; measured: about 1e-12), through each
ABA route; a diverging member
stops with the single run's message while the others go on; unsupported
configurations are refused with exact messages.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import pinocchio as pin

from afcontrol.batch import PlantBatch, fused, run_batch, run_setups_batched, simulate_batch
from afcontrol.simulation.aba import TreeModel
from afcontrol.controllers import ComputedTorque, PDGravity
from afcontrol.errors import SimulationError
from afcontrol.plant import PaperDisturbance, Payload, Plant, RandomError, ScaleError
from afcontrol.scenario import build, load_scenario, run_setup
from afcontrol.simulation import JOINT_FIELDS, Timing
from afcontrol.trajectories import PaperTrajectory
from conftest import raises_exactly

SCENARIOS = Path(__file__).resolve().parents[1] / "scripts" / "scenarios"
TOL = 1e-9


def _max_diff(a, b) -> float:
    """Largest |a − b| / max(1, |b|) over t, every joint field and every diagnostic (shapes must match).

    An absolute difference for values up to 1, a relative one beyond (a diverging run reaches 1e5).
    """
    def d(x, y):
        assert x.shape == y.shape
        return float((np.abs(x - y) / np.maximum(1.0, np.abs(y))).max()) if x.size else 0.0

    worst = d(a.t, b.t)
    for name in JOINT_FIELDS:
        worst = max(worst, d(getattr(a, name), getattr(b, name)))
    assert set(a.diagnostics) == set(b.diagnostics)
    for key in a.diagnostics:
        worst = max(worst, d(a.diagnostics[key], b.diagnostics[key]))
    return worst


def _members(name: str, B: int, extra=lambda i: {}):
    rng = np.random.default_rng(7)
    base = load_scenario(SCENARIOS / f"{name}.toml", overrides={"timing.duration": 0.4})
    return [base.with_overrides({"plant.error.p": float(p), "initial.q": rng.uniform(-0.1, 0.1, 2).tolist(),
                                 **extra(i)})
            for i, p in enumerate(np.linspace(0.0, 0.5, B))]


@pytest.mark.parametrize("name, extra", [
    ("paper_afc_20", lambda i: {"controller.params.alpha": 80.0 + 5 * i, "controller.params.eta1": 0.1 * (1 + i)}),
    ("paper_afc_20", lambda i: {"controller.params.switching": ["sign", "sat", "tanh"][i % 3],
                                **({"controller.params.mu": 0.01 * (1 + i)} if i % 3 else {})}),
    ("paper_afc_20", lambda i: {"controller.params.qd_source": "reference",
                                "controller.params.qdd_source": ["reference", "backward_difference"][i % 2],
                                "controller.params.adapt": i != 4}),
    ("paper_robust_20", lambda i: {"controller.params.rho": 5.0 + i}),
    ("paper_ct_20", lambda i: {"controller.params.beta": 50.0 + 10 * i}),
], ids=["adaptive_fuzzy-gains", "adaptive_fuzzy-switching", "adaptive_fuzzy-sources", "robust", "computed_torque"])
@pytest.mark.parametrize("dynamics", ["lanes"])
def test_batched_runs_equal_single_runs(name, extra, dynamics):
    scenarios = _members(name, 11, extra)
    batched = run_batch(scenarios, dynamics=dynamics, progress=False)
    assert len(batched) == 11
    worst = 0.0
    for sc, rb in zip(scenarios, batched):
        rs = run_setup(build(sc), progress=False)
        assert rb.success and rs.success
        assert rb.message == rs.message
        worst = max(worst, _max_diff(rb, rs))
        assert rb.metadata["controller"] == rs.metadata["controller"]
        assert rb.metadata["plant"] == rs.metadata["plant"]
        assert rb.metadata["scenario"] == rs.metadata["scenario"]
        assert rb.metadata["batch"]["dynamics"] == dynamics
    assert worst < TOL


def test_mixed_plants_disturbances_friction_and_limits():
    """RandomError plants (one model each), noise disturbances with their own seeds, friction, saturation."""
    base = load_scenario(SCENARIOS / "paper_afc_20.toml", overrides={
        "timing.duration": 0.3, "plant.error": {"kind": "random", "mass": 0.3, "com": 0.01, "inertia": 0.3},
        "plant.friction": {"source": "params", "viscous": 0.2, "coulomb": 0.1, "smoothing": 0.05},
        "plant.torque_limit": [40.0, 15.0],
        "plant.disturbance": [{"kind": "paper"}, {"kind": "noise", "std": 0.3, "cutoff": 5.0}]})
    scenarios = [base.with_overrides({"seed": s}) for s in range(5)]
    setups = [build(sc) for sc in scenarios]
    batched = run_setups_batched(setups, progress=False)
    assert batched[0].metadata["batch"]["dynamics"] == "lanes"
    tau_d = [r.tau_d for r in batched]
    assert not np.allclose(tau_d[0], tau_d[1])  # the members' noises differ
    for sc, rb in zip(scenarios, batched):
        rs = run_setup(build(sc), progress=False)
        assert _max_diff(rb, rs) < TOL


@pytest.mark.parametrize("name", ["paper_afc_20", "paper_ct_20"])
def test_euler_substeps_and_log_decimation(name):
    """Semi-implicit Euler, two integration steps per control period, every other control step logged."""
    scenarios = _members(name, 3, lambda i: {"timing.integrator": "euler", "timing.dt_sim": 0.0005,
                                             "timing.dt_control": 0.001, "timing.log_every": 2})
    batched = run_batch(scenarios, progress=False)
    for sc, rb in zip(scenarios, batched):
        rs = run_setup(build(sc), progress=False)
        assert rb.t.size == rs.t.size == 200
        assert _max_diff(rb, rs) < TOL


#: A branching tree with prismatic and unaligned joints (joint 3 hangs from joint 1, not from joint 2).
TREE_URDF = """<robot name="tree">
  <link name="base"/>
  <link name="a"><inertial><origin xyz="0.1 0.0 0.2" rpy="0.1 0.2 0.3"/><mass value="2.0"/>
    <inertia ixx="0.05" ixy="0.001" ixz="0.002" iyy="0.04" iyz="0.003" izz="0.03"/></inertial></link>
  <link name="b"><inertial><origin xyz="0.0 0.3 0.0" rpy="0 0 0"/><mass value="1.0"/>
    <inertia ixx="0.02" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.02"/></inertial></link>
  <link name="c"><inertial><origin xyz="0.2 0.0 -0.1" rpy="0.3 0 0"/><mass value="0.5"/>
    <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.005"/></inertial></link>
  <link name="d"><inertial><origin xyz="0.0 0.0 0.1" rpy="0 0 0"/><mass value="0.7"/>
    <inertia ixx="0.003" ixy="0" ixz="0" iyy="0.004" iyz="0" izz="0.005"/></inertial></link>
  <joint name="j1" type="revolute"><parent link="base"/><child link="a"/><origin xyz="0 0 0.5" rpy="0 0.4 0"/>
    <axis xyz="0 0 1"/><limit lower="-3" upper="3" effort="100" velocity="10"/></joint>
  <joint name="j2" type="prismatic"><parent link="a"/><child link="b"/><origin xyz="0.3 0 0" rpy="0.2 0 0"/>
    <axis xyz="0.6 0 0.8"/><limit lower="-1" upper="1" effort="100" velocity="10"/></joint>
  <joint name="j3" type="revolute"><parent link="a"/><child link="c"/><origin xyz="0 0.2 0.1" rpy="0 0 0.5"/>
    <axis xyz="0 -1 0"/><limit lower="-3" upper="3" effort="100" velocity="10"/></joint>
  <joint name="j4" type="prismatic"><parent link="c"/><child link="d"/><origin xyz="0.1 0 0" rpy="0 0 0"/>
    <axis xyz="1 0 0"/><limit lower="-1" upper="1" effort="100" velocity="10"/></joint>
</robot>"""


def test_lanes_aba_equals_pinocchio(two_link, panda):
    """The members-innermost ABA against pin.aba, per member with its own random inertias."""
    tree = pin.buildModelFromXML(TREE_URDF)
    assert list(tree.parents) == [0, 0, 1, 1, 3]
    assert {j.shortname() for j in tree.joints[1:]} == {"JointModelRZ", "JointModelPrismaticUnaligned",
                                                        "JointModelRevoluteUnaligned", "JointModelPX"}
    rng = np.random.default_rng(3)
    for model in (two_link.model, panda.model, tree):
        n, B = model.nv, 13
        err = RandomError(0.3, 0.02, 0.3)
        models = [err.apply(model, np.random.default_rng(b)) for b in range(B)]
        Q, V, T = rng.uniform(-1, 1, (B, n)), rng.uniform(-2, 2, (B, n)), rng.uniform(-5, 5, (B, n))
        A = np.zeros((B, n))
        tree_model = TreeModel(model, models)
        tree_model.aba_into(Q, V, T, A)
        ref = np.stack([pin.aba(m, m.createData(), Q[b], V[b], T[b]) for b, m in enumerate(models)])
        assert np.abs(A - ref).max() <= 1e-12 * np.abs(ref).max()
        sub, A_sub = tree_model.select(3, 8), np.zeros((5, n))  # members 3..7 alone: the same numbers
        sub.aba_into(Q[3:8], V[3:8], T[3:8], A_sub)
        assert sub.B == 5 and np.array_equal(A_sub, A[3:8])


def test_lanes_rnea_equals_pinocchio(two_link, panda):
    """τ = M q̈ + h by the members-innermost RNEA against pin.rnea, armature included."""
    tree = pin.buildModelFromXML(TREE_URDF)
    rng = np.random.default_rng(5)
    for model in (two_link.model, panda.model, tree):
        model = model.copy()
        model.armature[:] = np.linspace(0.1, 0.4, model.nv)
        n, B = model.nv, 9
        Q, V, A = rng.uniform(-1, 1, (B, n)), rng.uniform(-2, 2, (B, n)), rng.uniform(-5, 5, (B, n))
        T = np.zeros((B, n))
        TreeModel(model, [model] * B).rnea_into(Q, V, A, T)
        data = model.createData()
        ref = np.stack([pin.rnea(model, data, Q[b], V[b], A[b]) for b in range(B)])
        assert np.abs(T - ref).max() <= 1e-12 * np.abs(ref).max()


@pytest.mark.parametrize("name", ["paper_afc_20", "paper_robust_20"])
def test_tiles_and_threads_do_not_change_results(name, monkeypatch):
    """Tiles of 4 members (the last one of 3), advanced in blocks of 64 steps, on 1 and 2 threads: the same numbers."""
    scenarios = _members(name, 11)
    whole = run_batch(scenarios, progress=False)
    monkeypatch.setattr(fused, "TILE", 4)
    monkeypatch.setattr(fused, "BLOCK", 64)
    for threads in (1, 2):
        tiled = run_batch(scenarios, threads=threads, progress=False)
        for a, b in zip(tiled, whole):
            for field in JOINT_FIELDS:
                assert np.array_equal(getattr(a, field), getattr(b, field))
            for key in a.diagnostics:
                assert np.array_equal(a.diagnostics[key], b.diagnostics[key])
    rs = run_setup(build(scenarios[-1]), progress=False)
    assert _max_diff(tiled[-1], rs) < TOL


def test_non_finite_torque_stops_the_member_with_the_single_runs_message():
    scenarios = _members("paper_ct_20", 3, lambda i: {"controller.params.beta": 1e308 if i == 1 else 100.0,
                                                      "initial.q": [1.0, -1.0] if i == 1 else [0.05, 0.0]})
    for dynamics in ("lanes",):
        batched = run_batch(scenarios, dynamics=dynamics, progress=False)
        for i, (sc, rb) in enumerate(zip(scenarios, batched)):
            rs = run_setup(build(sc), progress=False)
            assert (rb.success, rb.message, rb.t.size) == (rs.success, rs.message, rs.t.size)
        assert batched[1].message == "controller returned a non-finite torque at t = 0.0000 s on joint 'joint1'"
        assert batched[1].t.size == 0 and batched[0].t.size == 400


def test_identical_disturbances_share_one_table(two_link):
    plants = [Plant(two_link, error=ScaleError(0.2), disturbance=PaperDisturbance()) for _ in range(3)]
    pb = PlantBatch(two_link, plants)
    assert (pb.route, pb.n_disturbances) == ("lanes", 1)


def test_diverging_member_stops_alone():
    scenarios = _members("paper_ct_20", 4, lambda i: {"controller.params.alpha": 1e5 if i == 2 else 100.0})
    batched = run_batch(scenarios, progress=False)
    for i, (sc, rb) in enumerate(zip(scenarios, batched)):
        rs = run_setup(build(sc), progress=False)
        assert rb.success is rs.success is (i != 2)
        assert rb.message == rs.message
        assert rb.t.size == rs.t.size
        assert _max_diff(rb, rs) < TOL
    assert batched[2].message.startswith("simulation diverged at t = 0.0020 s: joint 'joint1' velocity reached")
    assert batched[2].t.size == 2 and batched[0].t.size == 400


@pytest.mark.parametrize("tile", [64, 1])
def test_controllers_hold_their_final_state(tile, monkeypatch):
    """θ, τ and diagnostics after the batch are the single runs' final ones, for a member that diverged too."""
    monkeypatch.setattr(fused, "TILE", tile)
    scenarios = _members("paper_afc_20", 3, lambda i: {"controller.params.alpha": 1e5 if i == 1 else 100.0})
    setups = [build(sc) for sc in scenarios]
    batched = run_setups_batched(setups, progress=False)
    assert [r.success for r in batched] == [True, False, True]
    singles = [build(sc) for sc in scenarios]
    for s in singles:
        run_setup(s, progress=False)
    for a, b in zip(setups, singles):
        for name in ("theta1", "theta2", "tau", "diag"):
            x, y = getattr(a.controller, name), getattr(b.controller, name)
            assert np.all(np.isfinite(x)) and np.abs(x - y).max() <= TOL * max(1.0, np.abs(y).max())
        assert np.abs(a.controller.theta1).max() > 0


def test_rule_bases_are_checked_over_the_whole_batch_not_per_tile(monkeypatch):
    monkeypatch.setattr(fused, "TILE", 2)
    scenarios = _members("paper_afc_20", 4, lambda i: {"controller.params.layout": "per_joint" if i == 3 else "full"})
    with raises_exactly(SimulationError, "batched adaptive fuzzy controllers need the same rule-base structure; "
                                         "member 3 has F1 layout 'per_joint' with levels [5, 5, 5, 5], member 0 "
                                         "has 'full' with [5, 5, 5, 5]"):
        run_batch(scenarios, progress=False)


class PythonLaw(ComputedTorque):
    """A plugin-like controller: its law is Python, not one of the compiled laws."""

    law = None


def test_unsupported_configurations(two_link, pendulum_continuous):
    timing = Timing(0.01, 0.001)
    traj = PaperTrajectory()
    plants = [Plant(two_link), Plant(two_link)]
    with raises_exactly(SimulationError, "batched simulation does not support PythonLaw; supported: "
                                         "AdaptiveFuzzyController, ComputedTorque, PDGravity, RobustController, SlotineLi"):
        simulate_batch(two_link, plants, [PythonLaw(two_link, 0.001)] * 2, traj, timing)
    with raises_exactly(SimulationError, "a batch needs controllers of one class, got ComputedTorque, PDGravity"):
        simulate_batch(two_link, plants, [ComputedTorque(two_link, 0.001), PDGravity(two_link, 0.001)], traj,
                       timing)
    with raises_exactly(SimulationError, "a batch needs one controller per plant, got 1 for 2 plants"):
        simulate_batch(two_link, plants, [ComputedTorque(two_link, 0.001)], traj, timing)
    with raises_exactly(SimulationError, "batched simulation supports vector-space joints only (revolute/prismatic); "
                                         "double_pendulum_continuous has nq = 4, nv = 2"):
        simulate_batch(pendulum_continuous, [Plant(pendulum_continuous)],
                       [ComputedTorque(pendulum_continuous, 0.001)], traj, timing)
    payload = Plant(two_link, payloads=[Payload("link2", 0.5, t_on=0.005)])
    with raises_exactly(SimulationError, "batched simulation does not support payload events (plant 1 has 1); "
                                         "simulate that member alone"):
        simulate_batch(two_link, [Plant(two_link), payload], lambda b: ComputedTorque(two_link, 0.001), traj,
                       timing)
    with raises_exactly(SimulationError, "dynamics must be one of 'auto', 'lanes', got 'scaled'"):
        simulate_batch(two_link, [Plant(two_link, error=RandomError(), rng=np.random.default_rng(0))],
                       [ComputedTorque(two_link, 0.001)], traj, timing, dynamics="scaled")
    with raises_exactly(SimulationError, "member 1's plant differs from the nominal model in more than its inertias"):
        TreeModel(two_link.model, [two_link.model, pin.buildModelFromXML(TREE_URDF)])
    with raises_exactly(SimulationError, "the batched ABA handles revolute and prismatic joints only; joint "
                                         "'joint1' is JointModelRUBX"):
        TreeModel(pendulum_continuous.model, [pendulum_continuous.model])
    with raises_exactly(SimulationError, "q0s must be 2 x 2 finite numbers (one row per member), got shape (3,)"):
        simulate_batch(two_link, plants, lambda b: ComputedTorque(two_link, 0.001), traj, timing, q0s=[0, 0, 0])
