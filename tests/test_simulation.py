"""The simulator: call count and zero-order hold, RK4 order, closed-loop mathematics, results.

Mathematics checked: the controller is called exactly T/dt_control times at
t_k = k·dt_control and its torque is held over the substeps; RK4 conserves
the energy of a frictionless pendulum up to an error that shrinks as dt⁴;
computed torque on the exact plant follows the closed-form solution of
ë + αė + βe = 0 (eq. 9) up to the zero-order-hold error, which is first order
in dt_control; the logged lumped uncertainty of a ScaleError(p) plant is
f = −p (q̈ + M0⁻¹ h0) (eqs. 3, 6); on a continuous-joint arm the error is
Pinocchio's difference and the run equals the same arm with plain revolute
joints.
"""

from __future__ import annotations

import json
import math
import re

import numpy as np
import pinocchio as pin
import pytest

from afcontrol.controllers import AdaptiveFuzzyController, ComputedTorque, Controller
from afcontrol.errors import ConfigError, SimulationError
from afcontrol.plant import Disturbance, PaperDisturbance, Payload, Plant, ScaleError
from afcontrol.simulation import JOINT_FIELDS, Result, Timing, simulate
from afcontrol.simulation import kernels as sk
from afcontrol.simulation import simulator
from afcontrol.trajectories import PaperTrajectory, Sinusoid
from conftest import raises_exactly


class Spy(Controller):
    """Counts its calls; returns zero torque, gravity compensation, [t, −t, ...], or ``law(t, q, v, q_d)``."""

    name = "spy"

    def __init__(self, robot, dt, mode="zero", law=None):
        super().__init__(robot, dt)
        self.mode, self.law = mode, law
        self.calls = []
        self.resets = 0
        self._set_layout({"t": (), "e": (self.n,)})

    def reset(self):
        self.resets += 1
        self.calls = []

    def compute(self, t, q, v, q_d, v_d, a_d):
        self.calls.append((t, q.copy(), v.copy(), q_d.copy(), v_d.copy(), a_d.copy()))
        self.diag[0] = t
        self.diag[1:] = q - q_d
        if self.mode == "zero":
            self.tau[:] = 0.0
        elif self.mode == "gravity":
            self.tau[:] = self.robot.gravity(q)
        elif self.mode == "time":
            self.tau[:] = t * (-1.0) ** np.arange(self.n)
        else:
            self.tau[:] = self.law(t, q, v, q_d)
        return self.tau

    def params(self):
        return {"mode": self.mode}


class TimeDisturbance(Disturbance):
    """τ_d(t) = [t, 2t, ...]: shows at which times the simulator samples the disturbance."""

    def __init__(self, n):
        self.n = n

    def sample(self, times):
        t = np.atleast_1d(np.asarray(times, dtype=float))
        return t[:, None] * np.arange(1, self.n + 1)

    def to_dict(self):
        return {"kind": "time"}


def record_plant_calls(monkeypatch):
    """Record (τ, τ_d) of every plant evaluation.

    The simulator evaluates the plant as ABA on the total torque
    sat(τ) + τ_d − τ_f(q̇) that its kernels leave in the state table before
    each evaluation, from the held torque (row TAU) and the disturbance row
    ``trow`` of the stage-time table (``trow < 0``: no further evaluation in
    the period). This records those τ and τ_d, in evaluation order.
    """
    calls = []

    def spy(name, *, trow_at, done):
        inner = getattr(simulator, name)

        def wrapped(*args):
            result = inner(*args)
            S, td, trow = args[trow_at - 2], args[trow_at - 1], args[trow_at]
            if trow >= 0 and done(result):
                calls.append((S[sk.TAU].copy(), td[trow].copy()))
            return result

        monkeypatch.setattr(simulator, name, wrapped)

    spy("begin_period", trow_at=3, done=lambda bad: bad < 0)  # (τ, S, td, trow): not after a non-finite τ
    spy("rk4_stage", trow_at=4, done=lambda _: True)  # (stage, acc, S, td, trow)
    spy("euler_stage", trow_at=3, done=lambda _: True)  # (acc, S, td, trow)
    return calls


STILL = Sinusoid(amplitude=[0.0, 0.0], frequency=0.0)


def closed_form_error(alpha, beta, e0, de0, t):
    """Solution of ë + α ė + β e = 0 (eq. 9), scalar gains, for e(0) = e0, ė(0) = de0."""
    w = math.sqrt(beta)
    z = alpha / (2 * w)
    if abs(z - 1) < 1e-12:  # critically damped
        return (e0 + (de0 + w * e0) * t) * np.exp(-w * t)
    if z < 1:  # underdamped
        wd = w * math.sqrt(1 - z * z)
        return np.exp(-z * w * t) * (e0 * np.cos(wd * t) + (de0 + z * w * e0) / wd * np.sin(wd * t))
    s = w * math.sqrt(z * z - 1)  # overdamped
    r1, r2 = -z * w + s, -z * w - s
    c2 = (de0 - r1 * e0) / (r2 - r1)
    return (e0 - c2) * np.exp(r1 * t) + c2 * np.exp(r2 * t)


# -- call count, times, zero-order hold -------------------------------------------------------
def test_spy_is_called_once_per_control_period(two_link):
    timing = Timing(0.1, 0.001, 0.005)
    assert timing.substeps == 5 and timing.control_steps == 20
    spy = Spy(two_link, timing.dt_control, mode="gravity")
    traj = PaperTrajectory()
    q0 = np.array([0.3, -0.4])
    res = simulate(two_link, Plant(two_link), spy, traj, timing, q0=q0)
    assert res.success and res.message == "completed"
    assert spy.resets == 1
    assert len(spy.calls) == 20
    times = np.array([c[0] for c in spy.calls])
    np.testing.assert_allclose(times, 0.005 * np.arange(20), rtol=0, atol=1e-15)
    np.testing.assert_allclose(res.t, times, rtol=0, atol=0)
    # it sees the state at t_k and the reference at t_k
    for k, (t, q, v, qd, vd, ad) in enumerate(spy.calls):
        np.testing.assert_array_equal(q, res.q[k])
        np.testing.assert_array_equal(v, res.v[k])
        ref = traj.evaluate(t)
        np.testing.assert_array_equal(qd, ref.qd)
        np.testing.assert_array_equal(vd, ref.vd)
        np.testing.assert_array_equal(ad, ref.ad)
    # gravity compensation on the exact plant: the arm stays where it starts
    np.testing.assert_allclose(res.q, np.tile(q0, (20, 1)), rtol=0, atol=1e-12)
    np.testing.assert_allclose(res.v, 0.0, atol=1e-11)
    np.testing.assert_allclose(res.a, 0.0, atol=1e-10)
    np.testing.assert_array_equal(res.diagnostics["t"], times)
    assert res.metadata["timing"]["control_steps_done"] == 20


@pytest.mark.parametrize("integrator, stages", [("rk4", (0.0, 0.5, 0.5, 1.0)), ("euler", (0.0,))])
def test_zero_order_hold_and_stage_times(two_link, integrator, stages, monkeypatch):
    h, substeps = 0.001, 5
    timing = Timing(0.05, h, substeps * h)
    plant = Plant(two_link, disturbance=TimeDisturbance(2))
    calls = record_plant_calls(monkeypatch)
    spy = Spy(two_link, timing.dt_control, mode="time")
    res = simulate(two_link, plant, spy, STILL, timing, integrator=integrator)
    N = timing.control_steps
    assert len(spy.calls) == N == 10
    assert len(calls) == N * substeps * len(stages)
    for k in range(N):
        t_k = k * timing.dt_control
        held = t_k * np.array([1.0, -1.0])
        for s in range(substeps):
            for j, c in enumerate(stages):
                tau, tau_d = calls[(k * substeps + s) * len(stages) + j]
                np.testing.assert_array_equal(tau, held)  # held over every substep and stage
                np.testing.assert_allclose(tau_d, (t_k + (s + c) * h) * np.array([1.0, 2.0]), rtol=1e-12,
                                           atol=1e-15)
    # the logged torque is the held one, the logged disturbance the one at t_k
    np.testing.assert_array_equal(res.tau, res.t[:, None] * np.array([1.0, -1.0]))
    np.testing.assert_allclose(res.tau_d, res.t[:, None] * np.array([1.0, 2.0]), rtol=1e-12, atol=1e-15)


def test_disturbance_table_across_chunks(two_link, monkeypatch):
    """The disturbance is tabulated 2048 control periods at a time; the stage times stay right across chunks."""
    plant = Plant(two_link, disturbance=TimeDisturbance(2))
    calls = record_plant_calls(monkeypatch)
    res = simulate(two_link, plant, Spy(two_link, 0.002, mode="gravity"), STILL, Timing(4.2, 0.001, 0.002))
    assert res.t.size == 2100 > 2048
    np.testing.assert_allclose(res.tau_d, res.t[:, None] * [1.0, 2.0], rtol=1e-13, atol=1e-15)
    stage_times = (0.001 * np.arange(4200)[:, None] + [0.0, 0.0005, 0.0005, 0.001]).ravel()
    np.testing.assert_allclose([c[1][0] for c in calls], stage_times, rtol=1e-13, atol=1e-15)


def test_one_rk4_step_by_hand(two_link):
    """q, v after one step equal the classical RK4 combination of four plant accelerations."""
    plant = Plant(two_link, error=ScaleError(0.1), disturbance=PaperDisturbance())
    tau = np.array([3.0, -2.0])
    law = lambda t, q, v, qd: tau  # noqa: E731
    h = 0.01
    res = simulate(two_link, plant, Spy(two_link, h, mode="law", law=law), STILL, Timing(2 * h, h),
                   q0=[0.4, -0.3], v0=[1.0, -0.5])
    q, v = res.q[0], res.v[0]

    def acc(t, q, v):
        return plant.acceleration(q, v, tau, PaperDisturbance().sample(t)[0])

    a1 = acc(0, q, v)
    q2, v2 = q + h / 2 * v, v + h / 2 * a1
    a2 = acc(h / 2, q2, v2)
    q3, v3 = q + h / 2 * v2, v + h / 2 * a2
    a3 = acc(h / 2, q3, v3)
    q4, v4 = q + h * v3, v + h * a3
    a4 = acc(h, q4, v4)
    np.testing.assert_allclose(res.a[0], a1, rtol=1e-14)
    np.testing.assert_allclose(res.q[1], q + h / 6 * (v + 2 * v2 + 2 * v3 + v4), rtol=1e-13)
    np.testing.assert_allclose(res.v[1], v + h / 6 * (a1 + 2 * a2 + 2 * a3 + a4), rtol=1e-13)


def test_one_semi_implicit_euler_step_by_hand(two_link):
    """v ← v + h q̈(q, v), then q ← q + h v (the new velocity)."""
    h = 0.01
    res = simulate(two_link, Plant(two_link), Spy(two_link, h), STILL, Timing(2 * h, h), q0=[0.4, -0.3],
                   v0=[1.0, -0.5], integrator="euler")
    v1 = res.v[0] + h * res.a[0]
    np.testing.assert_allclose(res.v[1], v1, rtol=1e-15)
    np.testing.assert_allclose(res.q[1], res.q[0] + h * v1, rtol=1e-15)
    assert np.abs(res.q[1] - (res.q[0] + h * res.v[0])).max() > 1e-4  # not explicit Euler


def test_logged_acceleration_and_lumped_uncertainty_are_consistent(two_link):
    plant = Plant(two_link, error=ScaleError(0.25), disturbance=PaperDisturbance(), torque_limit=[40.0, 8.0])
    ctrl = ComputedTorque(two_link, 0.001)
    res = simulate(two_link, plant, ctrl, PaperTrajectory(), Timing(0.5, 0.001), q0=[0.2, -0.1])
    assert np.abs(res.tau).max(axis=0)[1] > 8.0  # the limit is active
    for k in range(0, 500, 37):
        q, v, tau, tau_d = res.q[k], res.v[k], res.tau[k], res.tau_d[k]
        np.testing.assert_allclose(res.a[k], plant.acceleration(q, v, tau, tau_d), rtol=1e-10, atol=1e-10)
        M0 = two_link.mass_matrix(q)
        u = np.linalg.solve(M0, plant.applied_torque(tau) - two_link.bias(q, v))
        d = np.linalg.solve(M0, tau_d)
        np.testing.assert_allclose(res.f[k], res.a[k] - u - d, rtol=1e-9, atol=1e-9)  # eq. (6)
    np.testing.assert_allclose(res.tau_d, PaperDisturbance().sample(res.t), rtol=1e-15, atol=1e-15)


@pytest.mark.parametrize("p", [0.2, -0.3])
def test_lumped_uncertainty_of_a_scale_error(two_link, p):
    """M = (1+p) M0, h = (1+p) h0 ⇒ f = q̈ − M0⁻¹(τ + τ_d − h0) = −p (q̈ + M0⁻¹ h0), whatever τ and τ_d are."""
    plant = Plant(two_link, error=ScaleError(p), disturbance=PaperDisturbance())
    res = simulate(two_link, plant, AdaptiveFuzzyController(two_link, 0.001), PaperTrajectory(), Timing(1.0, 0.001))
    assert res.success
    assert np.abs(res.f).max() > 1.0
    for k in range(0, 1000, 50):
        q, v = res.q[k], res.v[k]
        expected = -p * (res.a[k] + np.linalg.solve(two_link.mass_matrix(q), two_link.bias(q, v)))
        np.testing.assert_allclose(res.f[k], expected, rtol=1e-9, atol=1e-9)
    # on the exact plant f = 0
    exact = simulate(two_link, Plant(two_link, disturbance=PaperDisturbance()), ComputedTorque(two_link, 0.001),
                     PaperTrajectory(), Timing(0.2, 0.001))
    np.testing.assert_allclose(exact.f, 0.0, atol=1e-10)


# -- integration accuracy ---------------------------------------------------------------------
def energy_drift(robot, dt, integrator):
    plant = Plant(robot)
    res = simulate(robot, plant, Spy(robot, dt), STILL, Timing(2.0, dt), q0=[0.3, -0.5], v0=[0.5, 1.0],
                   integrator=integrator)
    data = plant.model.createData()
    energy = np.array([0.5 * v @ plant.mass_matrix(q) @ v + pin.computePotentialEnergy(plant.model, data, q)
                       for q, v in zip(res.q, res.v)])
    return np.abs(energy - energy[0]).max()


def test_rk4_energy_error_is_fourth_order(two_link):
    """A frictionless double pendulum under zero torque: E = ½ vᵀMv + V(q) is constant; RK4's drift ∝ dt⁴."""
    coarse, fine = energy_drift(two_link, 0.005, "rk4"), energy_drift(two_link, 0.0025, "rk4")
    assert coarse < 1e-5  # the total energy swings by tens of J along the motion
    assert 10.0 < coarse / fine < 22.0, (coarse, fine)


def test_euler_energy_error_is_first_order(two_link):
    coarse, fine = energy_drift(two_link, 0.005, "euler"), energy_drift(two_link, 0.0025, "euler")
    assert 1.6 < coarse / fine < 2.5, (coarse, fine)


# -- computed torque on the exact plant: eq. (9) ------------------------------------------------
#: Bound on |e − e_closed form| / |S(0)| at dt_control = dt_sim = 1 ms (see the test below).
ZOH_TOL = 1e-3


def ct_against_closed_form(robot, traj, alpha, beta, e0, dt, duration):
    ctrl = ComputedTorque(robot, dt, alpha=alpha, beta=beta)
    ref0 = traj.evaluate(0.0)
    res = simulate(robot, Plant(robot), ctrl, traj, Timing(duration, dt), q0=ref0.qd + e0)
    assert res.success
    de0 = -ref0.vd  # v0 = 0
    expected = np.stack([closed_form_error(alpha[i], beta[i], e0[i], de0[i], res.t) for i in range(robot.nv)], axis=1)
    return np.abs(res.e - expected).max(), np.abs(np.r_[e0, de0]).max(), res


def test_computed_torque_follows_eq_9_on_the_exact_plant(two_link):
    """ë + αė + βe = 0 in closed form: joint 1 underdamped (ζ = 0.5), joint 2 critically damped (ζ = 1).

    Tolerance: the controller's acceleration command u_k is held for
    dt_control, so within each period the plant's acceleration drifts from u_k
    (the state and q̈_d move) by O(dt), and the error differs from the
    continuous solution of eq. (9) by O(dt_control), not by RK4's O(dt⁴).
    Measured at 1 kHz: 3.5e-4 |S(0)| here, 5.6e-4 |S(0)| on the Panda,
    8.5e-4 |S(0)| on the continuous pendulum; hence the bound ZOH_TOL |S(0)|,
    and the proof that nothing else contributes: the difference halves when
    dt_control halves. A wrong law (not τ = h0 + M0 u) would leave an O(1)
    difference that does not shrink with dt.
    """
    alpha, beta = np.array([10.0, 20.0]), np.array([100.0, 100.0])
    e0 = np.array([0.1, -0.05])
    err_1k, scale, res = ct_against_closed_form(two_link, PaperTrajectory(), alpha, beta, e0, 0.001, 2.0)
    err_2k, _, _ = ct_against_closed_form(two_link, PaperTrajectory(), alpha, beta, e0, 0.0005, 2.0)
    assert err_1k < ZOH_TOL * scale, err_1k
    assert 1.8 < err_1k / err_2k < 2.2, (err_1k, err_2k)  # first order in dt_control: the ZOH, nothing else
    assert np.abs(res.e[0] - e0).max() == pytest.approx(0.0, abs=1e-15)
    # the error really moved: joint 1 (underdamped) overshoots below zero, joint 2 (ζ = 1) does not
    assert res.e[:, 0].min() < -0.02
    assert res.e[:, 1].max() < 1e-3


def test_computed_torque_follows_eq_9_on_panda(panda):
    """Seven joints, under-, critically and over-damped gains at once."""
    alpha = np.array([10.0, 20.0, 30.0, 10.0, 20.0, 30.0, 15.0])
    beta = np.full(7, 100.0)
    traj = Sinusoid(amplitude=0.2, frequency=0.5, offset=panda.coordinates(panda.q_ref), n=7)
    e0 = np.linspace(-0.05, 0.05, 7)
    err, scale, _ = ct_against_closed_form(panda, traj, alpha, beta, e0, 0.001, 1.0)
    assert err < ZOH_TOL * scale, err


# -- continuous joints -------------------------------------------------------------------------
def test_continuous_joints_track_and_match_the_revolute_arm(pendulum_continuous):
    """The reference crosses +π on joint 1; the error is Pinocchio's difference, never a 2π jump."""
    from afcontrol import load_robot

    revolute = load_robot("double_pendulum")  # the same arm with revolute joints (nq = nv = 2)
    traj = Sinusoid(amplitude=[1.0, 0.5], frequency=[0.2, 0.3], offset=[2.6, 0.0])
    assert traj.sample(np.linspace(0, 3, 31)).qd[:, 0].max() > np.pi
    e0 = np.array([0.05, -0.05])
    runs = {}
    for robot in (pendulum_continuous, revolute):
        plant = Plant(robot, error=ScaleError(0.1))
        runs[robot.nq] = simulate(robot, plant, ComputedTorque(robot, 0.001, alpha=40.0, beta=400.0), traj,
                                  Timing(3.0, 0.001), q0=traj.evaluate(0.0).qd + e0)
    cont, rev = runs[4], runs[2]
    assert cont.success and rev.success
    np.testing.assert_allclose(cont.q, rev.q, rtol=0, atol=1e-10)
    np.testing.assert_allclose(cont.v, rev.v, rtol=0, atol=1e-10)
    np.testing.assert_allclose(cont.e, cont.diagnostics["e"], rtol=0, atol=1e-12)
    assert np.abs(np.diff(cont.e, axis=0)).max() < 1e-2  # no wrap jumps
    # it tracks: ë + αė + βe = f (eq. 14 with f̂ = 0, d = 0); for ζ = 1 the impulse response is >= 0,
    # so once the initial error has decayed |e| <= sup|f| / β
    late = cont.t >= 1.0
    bound = np.abs(cont.f).max(axis=0) / 400.0
    assert np.all(np.abs(cont.e[late]).max(axis=0) <= 1.02 * bound + 1e-4), (np.abs(cont.e[late]).max(axis=0), bound)
    assert np.abs(cont.e[late]).max() < 0.03


def test_continuous_joints_on_the_exact_plant_follow_eq_9(pendulum_continuous):
    traj = Sinusoid(amplitude=[1.0, 0.5], frequency=[0.2, 0.3], offset=[2.6, 0.0])
    alpha, beta = np.array([10.0, 20.0]), np.array([100.0, 100.0])
    e0 = np.array([0.1, -0.1])
    err, scale, res = ct_against_closed_form(pendulum_continuous, traj, alpha, beta, e0, 0.001, 2.0)
    err_2k, _, _ = ct_against_closed_form(pendulum_continuous, traj, alpha, beta, e0, 0.0005, 2.0)
    assert err < ZOH_TOL * scale, err
    assert 1.8 < err / err_2k < 2.2, (err, err_2k)
    assert res.q[:, 0].max() > np.pi  # logged as q_d + (q ⊖ q_d): continuous across the wrap


# -- Timing ------------------------------------------------------------------------------------
@pytest.mark.parametrize("args, kwargs, message", [
    ((1.0, 0.001, 0.0025), {}, "dt_control = 0.0025 s must be an integer multiple of dt_sim = 0.001 s (ratio 2.5)"),
    ((1.0, 0.001, 0.0005), {}, "dt_control = 0.0005 s must be an integer multiple of dt_sim = 0.001 s (ratio 0.5)"),
    ((-1.0, 0.001), {}, "duration must be a positive number of seconds, got -1.0"),
    ((1.0, 0.0), {}, "dt_sim must be a positive number of seconds, got 0.0"),
    ((1.0, 0.001, -0.005), {}, "dt_control must be a positive number of seconds, got -0.005"),
    ((1.0, 0.001), {"log_every": 0}, "log_every must be an integer >= 1, got 0"),
    ((1.0, 0.001), {"log_every": 2.0}, "log_every must be an integer >= 1, got 2.0"),
    ((1.0005, 0.001), {}, "duration = 1.0005 s must be a whole number of control periods dt_control = 0.001 s"),
    # a long run: 1e6 + 0.4 periods used to pass and silently run 1000 s (2000.0009 s ran 2000.001 s)
    ((1000.0004, 0.001), {}, "duration = 1000.0004 s must be a whole number of control periods dt_control = 0.001 s"),
    ((2000.0009, 0.001), {}, "duration = 2000.0009 s must be a whole number of control periods dt_control = 0.001 s"),
])
def test_timing_errors(args, kwargs, message):
    with raises_exactly(SimulationError, message):
        Timing(*args, **kwargs)


def test_timing_accepts_float_multiples():
    t = Timing(1.0, 0.001, 0.005)  # 0.005 / 0.001 = 5.000000000000001
    assert (t.substeps, t.control_steps, t.dt_control) == (5, 200, 0.005)
    assert Timing(2.0, 0.01).dt_control == 0.01
    # durations that are whole numbers of periods up to float rounding (0.3 / 0.1 = 2.9999999999999996)
    assert Timing(0.3, 0.1).control_steps == 3
    assert Timing(1000.0, 0.001).control_steps == 1_000_000
    assert Timing(4321.123, 0.001).control_steps == 4_321_123


def test_timing_counts_logged_rows():
    t = Timing(1.0, 0.001, log_every=3)  # steps 0, 3, 6, ... are logged
    assert [t.logged_before(k) for k in (0, 1, 3, 4, 999, 1000)] == [0, 1, 1, 2, 333, 334]
    assert Timing(1.0, 0.001).logged_before(1000) == 1000


def test_simulate_argument_errors(two_link, panda):
    ctrl, plant = ComputedTorque(two_link, 0.001), Plant(two_link)
    timing = Timing(0.01, 0.001)
    with raises_exactly(SimulationError, "integrator must be one of auto, rk4, euler, implicit, got 'rk45'"):
        simulate(two_link, plant, ctrl, STILL, timing, integrator="rk45")
    with raises_exactly(SimulationError, "trajectory has 7 joints, the robot has 2"):
        simulate(two_link, plant, ctrl, Sinusoid(amplitude=0.1, frequency=1.0, n=7), timing)
    with raises_exactly(SimulationError, "controller (7) and plant (2) joint counts must equal the robot's (2)"):
        simulate(two_link, plant, ComputedTorque(panda, 0.001), STILL, timing)
    with raises_exactly(SimulationError, "q0 must be 2 finite joint coordinates, got [0.0]"):
        simulate(two_link, plant, ctrl, STILL, timing, q0=[0.0])
    with raises_exactly(SimulationError, "v0 must be 2 finite joint velocities, got [0.0, nan]"):
        simulate(two_link, plant, ctrl, STILL, timing, v0=[0.0, np.nan])


# -- divergence --------------------------------------------------------------------------------
def test_runaway_velocity_stops_the_run(two_link):
    """Zero torque: the horizontal arm falls; with a 1 rad/s limit the run stops early and keeps its rows."""
    res = simulate(two_link, Plant(two_link), Spy(two_link, 0.001), STILL, Timing(1.0, 0.001), runaway_velocity=1.0)
    assert not res.success
    m = re.fullmatch(r"simulation diverged at t = (\d+\.\d{4}) s: joint '(joint[12])' velocity reached "
                     r"(-?[0-9.e+-]+) rad/s \(runaway limit 1 rad/s\)", res.message)
    assert m, res.message
    K = res.t.size
    assert 10 < K < 1000
    assert float(m.group(1)) == pytest.approx(K * 0.001, abs=1e-9)  # the end of the last completed step
    assert abs(float(m.group(3))) > 1.0
    np.testing.assert_allclose(res.t, 0.001 * np.arange(K), atol=1e-12)
    assert np.abs(res.v).max() <= 1.0 and np.all(np.isfinite(res.q))
    for name in JOINT_FIELDS:
        assert getattr(res, name).shape == (K, 2)
    assert res.diagnostics["t"].shape == (K,)
    assert res.metadata["timing"]["control_steps_done"] == K
    assert "FAILED" in repr(res)


def test_positive_feedback_diverges(two_link):
    law = lambda t, q, v, qd: 1e6 * (q - qd + 0.01)  # noqa: E731
    res = simulate(two_link, Plant(two_link), Spy(two_link, 0.001, mode="law", law=law), STILL, Timing(1.0, 0.001))
    assert not res.success
    assert re.fullmatch(r"simulation diverged at t = 0\.\d{4} s: joint 'joint[12]' velocity (reached -?[0-9.e+]+ "
                        r"rad/s|is not finite) \(runaway limit 10000 rad/s\)", res.message), res.message
    assert 0 < res.t.size < 100 and np.all(np.isfinite(res.q)) and np.all(np.isfinite(res.tau))


def test_non_finite_torque_stops_the_run(two_link):
    law = lambda t, q, v, qd: np.array([0.0, np.nan]) if t >= 0.05 - 1e-12 else np.zeros(2)  # noqa: E731
    res = simulate(two_link, Plant(two_link), Spy(two_link, 0.001, mode="law", law=law), STILL, Timing(1.0, 0.001))
    assert not res.success
    assert res.message == "controller returned a non-finite torque at t = 0.0500 s on joint 'joint2'"
    assert res.t.size == 50 and np.all(np.isfinite(res.tau))


def test_overflowing_torque_gives_a_non_finite_velocity(two_link):
    law = lambda t, q, v, qd: np.full(2, 1e308)  # noqa: E731
    with np.errstate(all="ignore"):
        res = simulate(two_link, Plant(two_link), Spy(two_link, 0.001, mode="law", law=law), STILL,
                       Timing(1.0, 0.001))
    assert not res.success
    assert res.message == ("simulation diverged at t = 0.0010 s: joint 'joint1' velocity is not finite "
                           "(runaway limit 10000 rad/s)")
    assert res.t.size == 1


# -- logging -----------------------------------------------------------------------------------
@pytest.mark.parametrize("log_every, K", [(10, 20), (7, 29), (1, 200)])
def test_log_decimation(two_link, log_every, K):
    def run(every):
        plant = Plant(two_link, error=ScaleError(0.2), disturbance=PaperDisturbance())
        return simulate(two_link, plant, AdaptiveFuzzyController(two_link, 0.002), PaperTrajectory(),
                        Timing(0.4, 0.001, 0.002, log_every=every))

    full, dec = run(1), run(log_every)
    assert dec.t.size == K
    np.testing.assert_allclose(dec.t, 0.002 * log_every * np.arange(K), rtol=0, atol=1e-12)
    for name in ("t", *JOINT_FIELDS):
        np.testing.assert_array_equal(getattr(dec, name), getattr(full, name)[::log_every])
    for key, value in dec.diagnostics.items():
        np.testing.assert_array_equal(value, full.diagnostics[key][::log_every])
    assert dec.metadata["timing"]["control_steps_done"] == 200


def test_runs_are_repeatable_and_events_are_logged(two_link):
    plant = Plant(two_link, error=ScaleError(0.3), payloads=[Payload("link2", 0.5, t_on=0.05)])
    ctrl = AdaptiveFuzzyController(two_link, 0.001)
    a = simulate(two_link, plant, ctrl, PaperTrajectory(), Timing(0.1, 0.001))
    b = simulate(two_link, plant, ctrl, PaperTrajectory(), Timing(0.1, 0.001))  # plant and controller are reset
    for name in ("t", *JOINT_FIELDS):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
    assert a.metadata["events"] == ["payload of 0.5 kg attached to 'link2' at t = 0.050 s"]
    # the payload changes the plant from t = 0.05 s on: f is no longer −p (q̈ + M0⁻¹ h0)
    def scale_f(k):
        q, v = a.q[k], a.v[k]
        return -0.3 * (a.a[k] + np.linalg.solve(two_link.mass_matrix(q), two_link.bias(q, v)))

    np.testing.assert_allclose(a.f[49], scale_f(49), rtol=1e-9, atol=1e-9)
    assert np.abs(a.f[50] - scale_f(50)).max() > 0.1


# -- results -----------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def adaptive_result(two_link):
    plant = Plant(two_link, error=ScaleError(0.2), disturbance=PaperDisturbance())
    return simulate(two_link, plant, AdaptiveFuzzyController(two_link, 0.001), PaperTrajectory(),
                    Timing(0.5, 0.001, log_every=5), metadata={"seed": 7, "note": "round trip"})


def test_result_save_load_round_trip(adaptive_result, tmp_path):
    res = adaptive_result
    path = res.save(tmp_path / "run.npz")
    assert path == tmp_path / "run.npz" and not list(tmp_path.glob("*.part*"))
    with np.load(path, allow_pickle=False) as z:  # no object arrays anywhere
        assert all(z[k].dtype != object for k in z.files)
    back = Result.load(path)
    for name in ("t", *JOINT_FIELDS):
        np.testing.assert_array_equal(getattr(back, name), getattr(res, name))
        assert getattr(back, name).dtype == np.float64
    assert set(back.diagnostics) == set(res.diagnostics)
    for key, value in res.diagnostics.items():
        assert back.diagnostics[key].shape == value.shape
        np.testing.assert_array_equal(back.diagnostics[key], value)
    assert back.joint_names == res.joint_names == ("joint1", "joint2")
    assert (back.success, back.message) == (res.success, res.message) == (True, "completed")
    assert back.metadata == json.loads(json.dumps(res.metadata))
    assert back.metadata["seed"] == 7 and back.metadata["controller"]["name"] == "adaptive_fuzzy"
    assert res.diagnostics["theta1_norm"].shape == (100,)


def test_result_files_are_stored_uncompressed(adaptive_result, tmp_path):
    """Deflate saves about 20 % of a run's floats at ten times the write time: members are stored as they are."""
    import zipfile

    path = adaptive_result.save(tmp_path / "run.npz")
    with zipfile.ZipFile(path) as z:
        infos = z.infolist()
    assert infos and {i.compress_type for i in infos} == {zipfile.ZIP_STORED}
    assert path.stat().st_size >= sum(i.file_size for i in infos)


def test_result_file_errors(adaptive_result, tmp_path):
    with raises_exactly(ConfigError, f"result files end in .npz, got {str(tmp_path / 'run.csv')!r}"):
        adaptive_result.save(tmp_path / "run.csv")
    with raises_exactly(ConfigError, f"result file not found: {str(tmp_path / 'nope.npz')!r}"):
        Result.load(tmp_path / "nope.npz")
    np.savez(tmp_path / "other.npz", x=np.zeros(3))
    with pytest.raises(ConfigError, match=r"is not an afcontrol result file"):
        Result.load(tmp_path / "other.npz")


def test_result_to_csv(adaptive_result, tmp_path):
    res = adaptive_result
    path = res.to_csv(tmp_path / "run.csv")
    lines = path.read_text().splitlines()
    header = ["t"] + [f"{f}[{j}]" for f in JOINT_FIELDS for j in ("joint1", "joint2")]
    assert lines[0] == ",".join(header)
    assert len(lines) == 1 + res.t.size == 101
    data = np.loadtxt(path, delimiter=",", skiprows=1)
    assert data.shape == (100, 1 + 2 * len(JOINT_FIELDS))
    np.testing.assert_allclose(data[:, 0], res.t, rtol=1e-9, atol=1e-12)
    for i, name in enumerate(JOINT_FIELDS):
        np.testing.assert_allclose(data[:, 1 + 2 * i:3 + 2 * i], getattr(res, name), rtol=1e-9, atol=1e-12)


def test_result_window_and_properties(adaptive_result):
    res = adaptive_result
    assert res.n == 2
    mask = res.window(0.1, 0.2)
    np.testing.assert_allclose(res.t[mask], np.arange(0.1, 0.2 + 1e-9, 0.005), atol=1e-12)
    np.testing.assert_array_equal(res.e, res.q - res.q_d)
    np.testing.assert_allclose(res.e, res.diagnostics["e"], rtol=0, atol=1e-15)
    assert repr(res).startswith("Result(adaptive_fuzzy, n=2, K=100")


# ---------------------------------------------------------------- budgets: refused before any work

@pytest.mark.parametrize("duration, dt_sim, dt_control, steps", [
    (1e9, 1e-3, None, "1e+12"), (99999999999999999999999999, 1e-3, None, "1e+29"), (10.0, 1e-300, None, "1e+301"),
    (1e308, 1e-300, None, "inf"), (2e7, 1e-3, 1e-3, "2e+10")])
def test_a_run_beyond_the_step_limit_is_refused(duration, dt_sim, dt_control, steps):
    with raises_exactly(SimulationError, f"duration = {duration:g} s at dt_sim = {dt_sim:g} s is {steps} integration "
                                         f"steps, more than the 1e+10 a run may take (about a day at 1e5 steps/s); "
                                         f"shorten the duration or raise dt_sim"):
        Timing(duration, dt_sim, dt_control)
    assert Timing(1e4, 1e-3, log_every=1000).control_steps == 10**7  # the limit itself is far from real runs


def test_the_log_estimate_and_its_fix():
    timing = Timing(20000.0, 1e-3)
    assert timing.check_log(19, budget=2**40) == 20_000_000 * 19 * 8
    with raises_exactly(SimulationError, "the log of this run would take 2.83 GiB (20000000 rows of 19 numbers), "
                                         "more than the 2 GiB allowed; log every k-th control step with log_every "
                                         ">= 2, or shorten the run (duration = 20000 s at dt_control = 0.001 s)"):
        timing.check_log(19, budget=2 * 2**30)
    # the suggested log_every fits, one less does not
    fits = Timing(20000.0, 1e-3, log_every=2)
    assert fits.check_log(19) <= 2 * 2**30
    with raises_exactly(SimulationError, "the log of this run would take 1.46 TiB (10000000000 rows of 20 numbers), "
                                         "more than the 2 GiB allowed; log every k-th control step with log_every "
                                         ">= 746, or shorten the run (duration = 1e+07 s at dt_control = 0.001 s)"):
        Timing(1e7, 1e-3).check_log(20)
    assert Timing(1e7, 1e-3, log_every=746).check_log(20) <= 2 * 2**30 < Timing(1e7, 1e-3, log_every=745).check_log(
        20, budget=2**62)


def test_simulate_refuses_a_log_beyond_its_budget_before_it_starts(two_link):
    calls = []

    class Spy(ComputedTorque):
        def compute(self, *args):
            calls.append(1)
            return super().compute(*args)

    plant = Plant(two_link)
    ctrl = Spy(two_link, 1e-3)
    row = simulator.log_row_size(2, 2, ctrl.diag.size)
    assert row == 19 + ctrl.diag.size
    assert row == 25  # 9 fields x 2 joints, t, and computed torque's e, de, u
    with raises_exactly(SimulationError, "the log of this run would take 19.5 KiB (100 rows of 25 numbers), more "
                                         "than the 1000 B allowed; log every k-th control step with log_every >= 20, "
                                         "or shorten the run (duration = 0.1 s at dt_control = 0.001 s)"):
        simulate(two_link, plant, ctrl, PaperTrajectory(), Timing(0.1, 1e-3), log_budget=1000)
    assert calls == []


# ---------------------------------------------------------------- result files from elsewhere

def _tampered(adaptive_result, tmp_path, name, **change):
    path = adaptive_result.save(tmp_path / "good.npz")
    with np.load(path, allow_pickle=False) as z:
        arrays = {k: z[k] for k in z.files}
    header = json.loads(str(arrays["header"]))
    for key, value in change.items():
        if key.startswith("header_"):
            if value is None:
                del header[key[7:]]
            else:
                header[key[7:]] = value
        else:
            arrays[key] = value
    arrays["header"] = np.array(json.dumps(header) + change.get("pad", ""))
    arrays.pop("pad", None)
    out = tmp_path / f"{name}.npz"
    np.savez_compressed(out, **arrays)
    return out


def _q(res, fn):
    return fn(res.q.copy())


HOSTILE_RESULTS = [
    ("reversed_t", lambda r: {"t": r.t[::-1].copy()}, "'t' must increase, but t[1] = 0.49 follows t[0] = 0.495"),
    ("no_metadata", lambda r: {"header_metadata": None}, "its header has no 'metadata'"),
    ("metadata_list", lambda r: {"header_metadata": [1, 2]}, "header 'metadata' must be a JSON object, got list"),
    ("string_q", lambda r: {"q": np.full(r.q.shape, "a")}, "'q' must hold real numbers, got dtype <U1"),
    ("nan_q", lambda r: {"q": np.where(np.arange(100)[:, None] == 7, np.nan, r.q)}, "'q' is not finite in row 7"),
    ("complex_q", lambda r: {"q": r.q + 1j}, "'q' must hold real numbers, got dtype complex128"),
    ("one_joint_header", lambda r: {"header_joint_names": ["joint1"]},
     "'q' must have shape (100, 1) for 100 times and the header's 1 joint name, got (100, 2)"),
    ("truncated_q", lambda r: {"q": r.q[:-3]},
     "'q' must have shape (100, 2) for 100 times and the header's 2 joint names, got (97, 2)"),
    ("short_diagnostic", lambda r: {"diag__e": r.diagnostics["e"][:5]},
     "diagnostic 'e' must have 100 rows, got shape (5, 2)"),
    ("success_string", lambda r: {"header_success": "yes"}, "header 'success' must be true or false, got str"),
    ("newer_format", lambda r: {"header_format": 2}, "format 2 (this afcontrol reads format 1)"),
    ("header_of_spaces", lambda r: {"pad": " " * (30 * 2**20)},
     "its header inflates to 120 MiB, more than the 64 MiB allowed"),
]


@pytest.mark.parametrize("case", HOSTILE_RESULTS, ids=[c[0] for c in HOSTILE_RESULTS])
def test_hostile_result_files_are_refused_with_one_line(adaptive_result, tmp_path, case):
    name, change, message = case
    path = _tampered(adaptive_result, tmp_path, name, **change(adaptive_result))
    with raises_exactly(ConfigError, f"{str(path)!r} is not an afcontrol result file: {message}"):
        Result.load(path)


def test_a_result_whose_arrays_inflate_beyond_the_log_budget_is_refused(tmp_path, monkeypatch, adaptive_result):
    from afcontrol.simulation import result as result_module

    path = adaptive_result.save(tmp_path / "run.npz")
    monkeypatch.setattr(result_module, "LOG_BUDGET", 1000)
    with pytest.raises(ConfigError, match=r"^'.*run\.npz' is not an afcontrol result file: its arrays inflate to "
                                          r"[0-9.]+ KiB, more than the 1000 B a run may log$"):
        Result.load(path)


def test_a_result_whose_array_header_declares_more_than_it_holds_is_refused(adaptive_result, tmp_path):
    import io
    import zipfile

    good = adaptive_result.save(tmp_path / "good.npz")
    bomb = tmp_path / "bomb.npz"
    with zipfile.ZipFile(good) as src, zipfile.ZipFile(bomb, "w", zipfile.ZIP_DEFLATED) as out:
        for info in src.infolist():
            data = src.read(info)
            if info.filename == "q.npy":  # 14.6 TiB declared, np.load would allocate it before reading
                buf = io.BytesIO()
                np.lib.format.write_array_header_1_0(buf, {"descr": "<f8", "fortran_order": False,
                                                           "shape": (10**12, 2)})
                data = buf.getvalue()
            out.writestr(info.filename, data)
    with raises_exactly(ConfigError, f"{str(bomb)!r} is not an afcontrol result file: 'q.npy' declares 14.6 TiB of "
                                     f"data but holds 128 B"):
        Result.load(bomb)
