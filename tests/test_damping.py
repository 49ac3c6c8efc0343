"""Stiff joint damping: the implicit-damping step, the "auto" choice, the divergence's named cause.

Checked: one implicit step solves M (q̇⁺ − q̇)/h = τ − h(q, q̇) − B q̇⁺ (a direct linear solve, 1e-12);
a non-stiff two-link run with the implicit step stays within 1.5e-3 rad of RK4 at dt/100 over 2 s and
halves that error at half the step (first order; measured 8.6e-4 rad at 1 ms); a light joint with huge damping (h λ = 20 at 1 ms) settles at τ/b under the
implicit step and diverges under RK4 with the cause named; xarm7's default scenario at 1 ms (h λ ≈ 12)
completes under the tuned preset, robust and computed torque; a batch with per-member damping equals the
single runs to 1e-9; "auto" keeps RK4 on every shipped scenario.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from afcontrol.batch import simulate_batch
from afcontrol.controllers import ComputedTorque
from afcontrol.errors import ConfigError, SimulationError
from afcontrol.model import load_robot
from afcontrol.plant import Friction, Payload, Plant
from afcontrol.scenario import build, load_scenario, run_setup, scenario_from_dict
from afcontrol.scenario.default import default_scenario
from afcontrol.simulation import JOINT_FIELDS, Timing, simulate
from afcontrol.simulation.damping import (RK4_LIMIT, STIFF, damped_model, resolve_integrator, stiffness,
                                          time_constants)
from afcontrol.trajectories import Sinusoid
from conftest import raises_exactly

SCENARIOS = Path(__file__).resolve().parents[1] / "scripts" / "scenarios"


def light_arm_urdf(izz: float = 1e-4) -> str:
    """Two joints about the vertical (no gravity torque): a heavy first link, a light second one (izz kg·m²)."""
    return f"""<robot name="light">
  <link name="base"/>
  <link name="l1"><inertial><mass value="1"/><origin xyz="0.1 0 0"/>
    <inertia ixx="10" iyy="10" izz="10" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <link name="l2"><inertial><mass value="1e-6"/><origin xyz="0 0 0"/>
    <inertia ixx="{izz}" iyy="{izz}" izz="{izz}" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <joint name="j1" type="revolute"><parent link="base"/><child link="l1"/><axis xyz="0 0 1"/>
    <limit lower="-3" upper="3" effort="100" velocity="10"/><dynamics damping="0.01"/></joint>
  <joint name="j2" type="revolute"><parent link="l1"/><child link="l2"/><origin xyz="0.2 0 0"/>
    <axis xyz="0 0 1"/><limit lower="-3" upper="3" effort="100" velocity="10"/><dynamics damping="2"/></joint>
</robot>"""


@pytest.fixture(scope="module")
def light():
    return load_robot(light_arm_urdf())


class Constant:
    """A controller holding a constant torque (N·m)."""

    name = "constant"

    def __init__(self, tau):
        self.tau = np.asarray(tau, dtype=float)
        self.n = self.tau.size
        self.diag = np.zeros(0)
        self.diag_layout = {}

    def reset(self):
        pass

    def compute(self, t, q, v, qd, vd, ad):
        return self.tau

    def params(self):
        return {}


def test_implicit_step_solves_the_damping_at_the_new_velocity(two_link):
    rng = np.random.default_rng(3)
    b, h = np.array([3.0, 0.7]), 1e-3
    model = damped_model(two_link.model, b, h)
    for _ in range(20):
        q, v, tau = rng.uniform(-2, 2, 2), rng.uniform(-3, 3, 2), rng.uniform(-5, 5, 2)
        a = pin.aba(model, model.createData(), q, v, tau - b * v)  # what the simulator's step computes
        data = two_link.model.createData()
        M = pin.crba(two_link.model, data, q)
        M = np.triu(M) + np.triu(M, 1).T
        bias = pin.nonLinearEffects(two_link.model, data, q, v)
        # M (v⁺ − v)/h = τ − h − B v⁺  ⇔  (M + hB) v⁺ = M v + h (τ − h)
        v_new = np.linalg.solve(M + h * np.diag(b), M @ v + h * (tau - bias))
        np.testing.assert_allclose(v + h * a, v_new, rtol=0, atol=1e-12)


def test_implicit_matches_fine_rk4_on_a_non_stiff_arm(two_link):
    friction = Friction(viscous=[0.8, 0.4], coulomb=[0.0, 0.0])
    traj = Sinusoid(amplitude=[0.5, 0.4], frequency=[0.5, 0.7], n=2)
    runs = {}
    for integrator, dt in (("implicit", 1e-3), ("implicit", 5e-4), ("rk4", 1e-5)):
        plant = Plant(two_link, friction=friction)
        ctrl = ComputedTorque(two_link, 1e-3)
        runs[integrator, dt] = simulate(two_link, plant, ctrl, traj, Timing(2.0, dt, 1e-3), integrator=integrator,
                                        progress=False)
    fine = runs["rk4", 1e-5]
    assert all(r.success for r in runs.values()) and runs["implicit", 1e-3].metadata["timing"]["integrator"] == "implicit"
    err = {dt: np.abs(runs["implicit", dt].q - fine.q).max() for dt in (1e-3, 5e-4)}
    assert err[1e-3] < 1.5e-3  # rad, over 2 s of a 0.5 rad motion (measured 8.6e-4)
    assert 1.8 < err[1e-3] / err[5e-4] < 2.2  # first order: half the step, half the error
    assert stiffness(two_link.model, two_link.configuration(np.zeros(2)), friction.viscous, 1e-3) < STIFF


def test_stiffness_and_time_constants_of_a_light_joint(light):
    q = light.configuration(np.zeros(2))
    taus = time_constants(light.model, q, [0.01, 2.0])
    # j2's articulated inertia (j1 free): M22 − M12²/M11 with M22 = M12 = izz (its COM on its axis) and
    # M11 = 10 + 1 · 0.1² + izz + 1e-6 · 0.2²; T = that / b
    M11 = 10 + 0.01 + 1e-4 + 1e-6 * 0.04
    assert taus[1] == pytest.approx((1e-4 - 1e-8 / M11) / 2.0, rel=1e-9)
    assert stiffness(light.model, q, [0.01, 2.0], 1e-3) > 1e-3 / taus[1]  # λ_max ≥ every diagonal rate
    assert np.all(np.isinf(time_constants(light.model, q, [0.0, 0.0])))
    assert stiffness(light.model, q, [0.0, 0.0], 1e-3) == 0.0


def test_auto_choice():
    assert resolve_integrator("auto", [0.3, STIFF]) == "rk4"
    assert resolve_integrator("auto", [0.3, 1.0001 * STIFF]) == "implicit"
    assert resolve_integrator("auto", []) == "rk4"
    assert resolve_integrator("euler", [50.0]) == "euler"  # an explicit choice is kept
    assert STIFF < RK4_LIMIT
    with raises_exactly(SimulationError, "integrator must be one of auto, rk4, euler, implicit, got 'rk45'"):
        resolve_integrator("rk45", [])


def test_huge_damping_settles_at_torque_over_damping_and_rk4_names_the_cause(light):
    plant_args = dict(friction=Friction.from_urdf(light))
    timing = Timing(0.2, 1e-3)
    tau = [0.0, 0.02]
    res = simulate(light, Plant(light, **plant_args), Constant(tau), Sinusoid(amplitude=[0, 0], frequency=[1, 1],
                   n=2), timing, progress=False)
    assert res.success and res.metadata["timing"]["integrator"] == "implicit"
    assert res.metadata["timing"]["damping_stiffness"] > 19.0
    # the light joint's velocity is τ/b after a few time constants (5e-5 s), as in the continuous system
    np.testing.assert_allclose(res.v[-1, 1], 0.02 / 2.0, rtol=1e-3)
    bad = simulate(light, Plant(light, **plant_args), Constant(tau), Sinusoid(amplitude=[0, 0], frequency=[1, 1],
                   n=2), timing, integrator="rk4", progress=False)
    assert not bad.success
    head, cause = bad.message.split("; likely cause: ")
    assert head.startswith("simulation diverged at t = ") and "joint 'j2' velocity" in head
    assert cause == ("joint 'j2': damping/inertia time constant 5e-05 s is shorter than dt_sim = 0.001 s "
                     "(integrator 'rk4' is explicit in the damping; 'implicit' or 'auto' integrates it stably)")
    # the batch stops with the same message
    moving = Sinusoid(amplitude=[0.1, 0.1], frequency=[1, 1], n=2)
    [member] = simulate_batch(light, [Plant(light, **plant_args)], [ComputedTorque(light, 1e-3)], moving, timing,
                              integrator="rk4", progress=False)
    single = simulate(light, Plant(light, **plant_args), ComputedTorque(light, 1e-3), moving, timing,
                      integrator="rk4", progress=False)
    assert member.message == single.message and "; likely cause: joint 'j2'" in single.message


def test_batch_equals_single_with_the_implicit_step_and_per_member_damping(light):
    traj = Sinusoid(amplitude=[0.3, 0.2], frequency=[0.5, 0.8], n=2)
    timing = Timing(0.5, 1e-3)
    frictions = [Friction(viscous=[0.01, b], coulomb=[0.0, 0.05], smoothing=0.01) for b in (0.5, 2.0, 8.0)]
    plants = [Plant(light, friction=f) for f in frictions]
    batch = simulate_batch(light, plants, [ComputedTorque(light, 1e-3) for _ in plants], traj, timing,
                           progress=False)
    for f, member in zip(frictions, batch):
        single = simulate(light, Plant(light, friction=f), ComputedTorque(light, 1e-3), traj, timing,
                          progress=False)
        assert single.metadata["timing"]["integrator"] == member.metadata["timing"]["integrator"] == "implicit"
        assert single.success and member.success
        for name in JOINT_FIELDS:
            np.testing.assert_allclose(getattr(member, name), getattr(single, name), rtol=0, atol=1e-9)


@pytest.mark.parametrize("controller", ["adaptive_fuzzy", "robust", "computed_torque"])
def test_xarm7_at_1_ms_is_stable(controller):
    sc = default_scenario("xarm7", overrides={"timing.duration": 2.0}).scenario("xarm7/scenario.toml")
    res = run_setup(build(sc, controller=controller), progress=False)
    assert res.success, res.message
    assert res.metadata["timing"]["integrator"] == "implicit"
    assert np.all(np.isfinite(res.q)) and np.abs(res.v).max() < 20.0  # no numerical blow-up


def test_auto_keeps_rk4_on_every_shipped_scenario():
    for path in sorted(SCENARIOS.glob("*.toml")):
        setup = build(load_scenario(path))
        plant = setup.plant
        h = stiffness(plant.model, setup.robot.configuration(setup.q0), plant.friction.viscous, setup.timing.dt_sim)
        assert resolve_integrator(setup.integrator, [h]) == "rk4", path.name


def test_scenario_integrator_key(two_link_dict=None):
    data = {"robot": {"source": str(Path(__file__).resolve().parents[1] / "urdf" / "two_link.urdf")}}
    for value in ("auto", "rk4", "euler", "implicit"):
        assert scenario_from_dict({**data, "timing": {"integrator": value}}).timing.integrator == value
    assert scenario_from_dict(data).timing.integrator == "auto"
    with pytest.raises(ConfigError) as info:
        scenario_from_dict({**data, "timing": {"integrator": "rk45"}})
    assert "\n" not in str(info.value)
    assert "'auto', 'rk4', 'euler', 'implicit'" in str(info.value) and "'rk45'" in str(info.value)


def test_a_payload_during_an_implicit_run_enters_the_damped_model(light):
    traj = Sinusoid(amplitude=[0.3, 0.2], frequency=[0.5, 0.8], n=2)
    timing = Timing(0.3, 1e-3)
    friction = Friction.from_urdf(light)
    runs = [simulate(light, Plant(light, friction=friction, payloads=payloads), ComputedTorque(light, 1e-3), traj,
                     timing, progress=False, step="python")  # a payload's run takes the Python loop: both do
            for payloads in ((), (Payload("l2", 0.01, offset=(0.05, 0.0, 0.0), t_on=0.15),))]
    assert all(r.metadata["timing"]["integrator"] == "implicit" and r.success for r in runs)
    before, after = runs[0].t < 0.15, runs[0].t > 0.16
    np.testing.assert_array_equal(runs[0].q[before], runs[1].q[before])
    # without the damped copy rebuilt at the event the two runs would be equal bit for bit (measured 5e-4 rad/s²)
    assert np.abs(runs[0].a[after] - runs[1].a[after]).max() > 1e-4
