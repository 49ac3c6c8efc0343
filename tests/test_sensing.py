"""The measurement and actuation model (afcontrol.simulation.sensing): encoders, velocity estimate, delay, actuator.

Checked: readings on the encoder's exact grid; the filtered difference's step
response against 1 − exp(−2π f_c t); a delay of d periods shifts what the
plant receives by exactly d periods (a spy controller), and the controller's
input is the state of its own instant; the actuator's lag against
u (1 − exp(−2π f_b t)); seeds reproduce the noise and differ across draws;
defaults give today's results bit for bit; batched = single with every option
on; metrics from the true state; save/load; exact error messages.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from afcontrol.batch import run_batch, simulate_batch
from afcontrol.controllers import Controller
from afcontrol.errors import ConfigError
from afcontrol.metrics import compute_metrics
from afcontrol.plant import Plant
from afcontrol.scenario import build, load_scenario, run_setup
from afcontrol.simulation import JOINT_FIELDS, Result, Timing, simulate
from afcontrol.simulation import sensing as se
from afcontrol.simulation.result import SENSING_FIELDS
from afcontrol.simulation import kernels as sk
from afcontrol.simulation import simulator
from afcontrol.simulation.sensing import Sensing
from afcontrol.trajectories import PaperTrajectory
from conftest import raises_exactly

SCENARIOS = Path(__file__).resolve().parents[1] / "scripts" / "scenarios"
EVERYTHING = {"sensing.encoder_bits": 14, "sensing.position_noise": 2e-5, "sensing.velocity": "difference",
              "sensing.velocity_cutoff": 150.0, "sensing.velocity_noise": 1e-3, "sensing.delay": 2,
              "actuation.bandwidth": 80.0, "actuation.torque_resolution": 0.05}


class Spy(Controller):
    """Records its inputs; returns ``law(t)`` (open loop) or PD + gravity on what it sees."""

    name = "spy"

    def __init__(self, robot, dt, law=None):
        super().__init__(robot, dt)
        self.law = law
        self.calls = []
        self._set_layout({"t": ()})

    def reset(self):
        self.calls = []

    def compute(self, t, q, v, q_d, v_d, a_d):
        self.calls.append((t, q.copy(), v.copy()))
        self.diag[0] = t
        if self.law is None:
            self.tau[:] = self.robot.gravity(q) - 400.0 * (q - q_d) - 40.0 * (v - v_d)
        else:
            self.tau[:] = self.law(t)
        return self.tau

    def params(self):
        return {}


def _run(robot, sensing, law=None, duration=0.2, plant=None, dt_sim=0.001):
    timing = Timing(duration, dt_sim, 0.001)
    spy = Spy(robot, 0.001, law)
    r = simulate(robot, plant or Plant(robot), spy, PaperTrajectory(), timing, sensing=sensing, progress=False)
    return r, spy


def _scenario(overrides, duration=0.3, name="tuned_two_link_50"):
    return load_scenario(SCENARIOS / f"{name}.toml", overrides={"timing.duration": duration, **overrides})


def test_readings_lie_on_the_encoders_exact_grid(two_link):
    step = 2 * math.pi / 2 ** 10
    r, spy = _run(two_link, Sensing(2, position_resolution=step))
    assert np.array_equal(r.q_measured, step * np.rint(r.q / step))
    assert np.all(np.abs(r.q_measured - r.q) <= 0.5 * step * (1 + 1e-12))
    assert np.array_equal(np.stack([c[1] for c in spy.calls]), r.q_measured)  # what the controller saw
    assert np.array_equal(r.v_measured, r.v)  # velocity = "true"
    assert len(np.unique(r.q_measured[:, 0])) < len(np.unique(r.q[:, 0]))
    sc = _scenario({"sensing.encoder_bits": [12, 16]})
    assert np.array_equal(build(sc).sensing.position_resolution, [2 * math.pi / 4096, 2 * math.pi / 65536])


def test_filtered_difference_step_response_is_the_closed_form():
    """A ramp q = t gives the difference 1 from k = 1 on: z_k = 1 − exp(−2π f_c t_k), exactly at the samples."""
    T, fc = 0.001, 40.0
    X = Sensing(1, velocity="difference", velocity_cutoff=fc).state(T, T, [0.0])
    W = np.zeros((1, 2, 1))
    qm, vm = np.zeros(1), np.zeros(1)
    out = []
    for k in range(200):
        se.measure_into(k, 0, np.array([k * T]), np.array([123.0]), W, X, qm, vm)
        out.append(vm[0])
    t = T * np.arange(200)
    assert np.max(np.abs(np.array(out) - (1 - np.exp(-2 * np.pi * fc * t)))) < 1e-12
    X = Sensing(1, velocity="difference").state(T, T, [0.5])  # no filter: the difference itself
    se.measure_into(0, 0, np.array([0.0]), np.array([9.0]), W, X, qm, vm)
    assert vm[0] == 0.5  # starts at the initial velocity
    se.measure_into(1, 0, np.array([0.003]), np.array([9.0]), W, X, qm, vm)
    assert vm[0] == 0.003 / T


@pytest.mark.parametrize("d", [1, 3])
def test_delay_shifts_what_the_plant_receives_by_exactly_d_periods(two_link, d):
    f = lambda k: np.array([10.0 + 0.1 * k, -5.0 + 5e-5 * k * k]) if k >= 0 else np.zeros(2)  # noqa: E731
    law = lambda t: f(round(t / 0.001))  # noqa: E731 - open loop, by control step
    ideal, _ = _run(two_link, None, law)
    late, spy = _run(two_link, Sensing(2, delay=d), law)
    shifted, _ = _run(two_link, None, lambda t: f(round(t / 0.001) - d))
    assert np.array_equal(late.tau, ideal.tau)  # the controller's commands, at their own instants
    assert np.array_equal(late.tau_applied[d:], late.tau[:-d]) and not late.tau_applied[:d].any()
    assert np.array_equal(late.q, shifted.q) and np.array_equal(late.v, shifted.v)
    # the controller's input is the state of its own instant; it acts d periods later
    assert np.array_equal(np.stack([c[1] for c in spy.calls]), late.q)
    assert [c[0] for c in spy.calls] == pytest.approx(list(late.t), abs=0)


def test_actuator_lag_is_the_first_order_closed_form(two_link):
    fb, u = 50.0, np.array([3.0, -2.0])
    r, _ = _run(two_link, Sensing(2, bandwidth=fb), lambda t: u)
    expected = u * (1 - np.exp(-2 * np.pi * fb * r.t))[:, None]
    assert np.max(np.abs(r.tau_applied - expected)) < 1e-12
    X = Sensing(2, bandwidth=fb).state(0.001, 0.00025, np.zeros(2))
    tc, ta = np.zeros(2), np.zeros(2)
    se.actuate_into(u, X, 4, tc, ta)  # stage times t_0 + j h / 2 of 4 substeps of h = 0.25 ms
    for j in range(9):
        se.lag_into(X, j, ta)
        assert np.max(np.abs(ta - u * (1 - np.exp(-2 * np.pi * fb * j * 0.000125)))) < 1e-15
    # the plant integrates the lag: slower response than the ideal actuator, same end
    ideal, _ = _run(two_link, None, lambda t: u)
    assert not np.array_equal(r.q, ideal.q)


@pytest.mark.parametrize("integrator, per_period", [("rk4", 1 + 4 * 4 - 1), ("euler", 1 + 4 - 1)])
def test_the_stage_kernels_give_the_plant_the_lagging_torque_at_every_stage_time(two_link, monkeypatch, integrator,
                                                                                 per_period):
    """The single simulator's stage kernels apply the actuator's lag themselves: the held torque behind every plant
    evaluation is u (1 − exp(−2π f_b t)) at that evaluation's time t (a constant command from τ_a(0) = 0; t read
    from the τ_d = [t, 2t] row the evaluation uses), 4 substeps per period."""
    from test_simulation import TimeDisturbance

    fb, u = 50.0, np.array([3.0, -2.0])
    seen = []  # (t, τ held) of each plant evaluation, in order

    def spy(module, name, at):  # at: positions of (S, td, trow) in the kernel's arguments
        inner = getattr(module, name)

        def wrapped(*args):
            result = inner(*args)
            S, td, trow = (args[i] for i in at)
            if trow >= 0:
                seen.append((td[trow, 0], S[sk.TAU].copy()))
            return result

        monkeypatch.setattr(module, name, wrapped)

    spy(sk, "actuate", (1, 4, 5))  # (τ, S, M, n_sub, td, trow, log, row): the period's first evaluation
    spy(simulator, "rk4_stage", (2, 3, 4))  # (stage, acc, S, td, trow)
    spy(simulator, "euler_stage", (1, 2, 3))  # (acc, S, td, trow)
    timing = Timing(0.02, 0.00025, 0.001)
    r = simulate(two_link, Plant(two_link, disturbance=TimeDisturbance(2)), Spy(two_link, 0.001, lambda t: u),
                 PaperTrajectory(), timing, integrator=integrator, sensing=Sensing(2, bandwidth=fb), progress=False)
    assert r.success and len(seen) == 20 * per_period
    t = np.array([x[0] for x in seen])
    held = np.stack([x[1] for x in seen])
    assert np.max(np.abs(held - u * (1 - np.exp(-2 * np.pi * fb * t))[:, None])) < 1e-12
    # every stage time met: t_k + j h / 2 (RK4, to the run's end) or t_k + s h (Euler)
    assert len(np.unique(np.round(t / 0.000125))) == (161 if integrator == "rk4" else 80)


def test_torque_quantization_and_limits_apply_to_the_applied_torque(two_link):
    plant = Plant(two_link, torque_limit=[5.0, 5.0])
    r, _ = _run(two_link, Sensing(2, torque_resolution=0.5), lambda t: np.array([1.3, 7.76]), plant=plant)
    assert np.array_equal(r.tau_applied, np.tile([1.5, 8.0], (r.t.size, 1)))
    m = compute_metrics(r)
    assert m.saturated_fraction.tolist() == [0.0, 1.0] and m.peak_applied_torque.tolist() == [1.5, 5.0]


def test_seeds_reproduce_the_noise_and_differ_across_draws(two_link):
    s = dict(position_noise=1e-3, velocity_noise=0.01)
    a, _ = _run(two_link, Sensing(2, seed=4, **s))
    b, _ = _run(two_link, Sensing(2, seed=4, **s))
    c, _ = _run(two_link, Sensing(2, seed=5, **s))
    assert np.array_equal(a.q_measured, b.q_measured) and np.array_equal(a.v_measured, b.v_measured)
    assert not np.allclose(a.q_measured, c.q_measured)
    w = (a.q_measured - a.q) / 1e-3
    assert abs(w.std() - 1.0) < 0.1 and abs(w.mean()) < 0.1
    assert abs(np.corrcoef(w[:-1, 0], w[1:, 0])[0, 1]) < 0.2  # white: successive draws differ
    seeds = [build(_scenario({"seed": k, "sensing.position_noise": 1e-4})).sensing.seed for k in (0, 1)]
    assert seeds[0] != seeds[1]


def test_defaults_take_todays_path_bit_for_bit(two_link):
    law = lambda t: np.array([np.sin(5 * t), 3.0])  # noqa: E731
    a, _ = _run(two_link, None, law)
    b, _ = _run(two_link, Sensing(2), law)  # every option at its default: the ideal run
    for name in ("t", *JOINT_FIELDS):
        assert np.array_equal(getattr(a, name), getattr(b, name))
    assert all(getattr(b, f) is None for f in SENSING_FIELDS) and "sensing" not in b.metadata
    explicit = {"sensing": {"position_noise": 0.0, "velocity": "true", "velocity_cutoff": 0.0, "delay": 0},
                "actuation": {"bandwidth": 0.0, "torque_resolution": 0.0}}
    s0, s1 = build(_scenario({})), build(_scenario(explicit))
    assert s1.sensing is None
    r0, r1 = run_setup(s0, progress=False), run_setup(s1, progress=False)
    for name in ("t", *JOINT_FIELDS):
        assert np.array_equal(getattr(r0, name), getattr(r1, name))
    for key in r0.diagnostics:
        assert np.array_equal(r0.diagnostics[key], r1.diagnostics[key])


def test_batched_equals_single_with_every_option_on():
    scenarios = [_scenario(EVERYTHING, 0.4), _scenario({**EVERYTHING, "sensing.delay": 0, "seed": 3}, 0.4),
                 _scenario({"sensing.velocity": "difference", "plant.torque_limit": [60.0, 20.0]}, 0.4),
                 _scenario({}, 0.4)]
    batched = run_batch(scenarios, progress=False)
    for sc, rb in zip(scenarios, batched):
        rs = run_setup(build(sc), progress=False)
        assert rb.success and rs.success
        for name in ("t", *JOINT_FIELDS, *SENSING_FIELDS):
            x, y = getattr(rb, name), getattr(rs, name)
            assert (x is None) == (y is None), name
            if x is not None:
                assert np.max(np.abs(x - y) / np.maximum(1.0, np.abs(y))) < 1e-9, name
        for key in rs.diagnostics:
            assert np.max(np.abs(rb.diagnostics[key] - rs.diagnostics[key])) < 1e-9
        assert rb.metadata.get("sensing") == rs.metadata.get("sensing")
    ideal_alone = run_batch(scenarios[3:], progress=False)[0]
    for name in ("t", *JOINT_FIELDS):  # an ideal member of a batch with sensing: bit for bit
        assert np.array_equal(getattr(ideal_alone, name), getattr(batched[3], name))


def test_metrics_track_the_true_state_and_report_the_measurement_error(two_link, tmp_path):
    r = run_setup(build(_scenario(EVERYTHING, 0.4)), progress=False)
    m = compute_metrics(r)
    mask = r.window()
    half = r.t >= 0.2 - 1e-12
    assert np.allclose(m.rms_error_window, np.sqrt(np.mean((r.q - r.q_d)[half] ** 2, axis=0)), rtol=1e-14)
    assert not np.allclose(r.diagnostics["e"], r.q - r.q_d)  # the controller's e is the measured one
    assert np.allclose(m.measurement_error_q, np.sqrt(np.mean((r.q_measured - r.q)[half & mask] ** 2, axis=0)))
    assert m.measurement_error_v.shape == (2,) and np.all(m.measurement_error_v > 0)
    assert m.to_dict()["measurement_error_q"] == pytest.approx(m.measurement_error_q.tolist())
    assert compute_metrics(run_setup(build(_scenario({}, 0.2)), progress=False)).measurement_error_q is None
    back = Result.load(r.save(tmp_path / "r.npz"))
    for name in SENSING_FIELDS:
        assert np.array_equal(getattr(back, name), getattr(r, name))
    assert back.metadata["sensing"]["delay"] == 2
    old = Result(**{k: getattr(r, k) for k in ("t", *JOINT_FIELDS)}, joint_names=r.joint_names)
    assert Result.load(old.save(tmp_path / "old.npz")).q_measured is None


@pytest.mark.parametrize("overrides, message", [
    ({"sensing.encoder_bits": -3}, "sensing.encoder_bits must be a whole number of bits from 1 to 62, or a list of "
                                   "2 (one per joint), got -3 (a number)"),
    ({"sensing.encoder_bits": 16, "sensing.position_resolution": 1e-4},
     "sensing.encoder_bits and sensing.position_resolution both set the encoder resolution; give one"),
    ({"sensing.delay": 1.5}, "sensing.delay must be a whole number of control periods (0, 1, 2, ...), got 1.5"),
    ({"sensing.delay": -1}, "sensing.delay must be a whole number of control periods from 0 to 1000, got -1"),
    ({"sensing.velocity": "difference", "sensing.velocity_cutoff": 600.0},
     "sensing.velocity_cutoff = 600 Hz must be below the Nyquist frequency 500 Hz of the control rate "
     "(dt_control = 0.001 s)"),
    ({"sensing.velocity_cutoff": 100.0},
     "sensing.velocity_cutoff filters the difference velocity: it needs velocity = 'difference', not 'true'"),
    ({"sensing.position_noise": -1e-3}, "sensing.position_noise must be a standard deviation >= 0, got -0.001"),
    ({"sensing.velocity_noise": [0.1, 0.1, 0.1]},
     "sensing.velocity_noise must be a number or a list of 2 numbers (one per joint), a standard deviation >= 0; "
     "got [0.1, 0.1, 0.1]"),
    ({"actuation.bandwidth": -5.0}, "actuation.bandwidth must be a frequency >= 0 Hz (0 = ideal actuator), got -5.0"),
    ({"actuation.torque_resolution": -0.1},
     "actuation.torque_resolution must be a resolution >= 0 (N·m or N; 0 = none), got -0.1"),
])
def test_bad_values_get_one_line_errors(overrides, message):
    with raises_exactly(ConfigError, f"{SCENARIOS / 'tuned_two_link_50.toml'}: {message}"):
        build(_scenario(overrides))


def test_keys_of_the_wrong_section_are_named():
    origin = SCENARIOS / "tuned_two_link_50.toml"
    with raises_exactly(ConfigError, f"{origin}: sensing.bandwidth is a key of [actuation], not of [sensing]; allowed "
                                     f"keys in [sensing]: encoder_bits, position_resolution, position_noise, velocity, "
                                     f"velocity_cutoff, velocity_noise, delay"):
        _scenario({"sensing.bandwidth": 100.0})
    with raises_exactly(ConfigError, f"{origin}: actuation.delay is a key of [sensing], not of [actuation]; allowed "
                                     f"keys in [actuation]: bandwidth, torque_resolution"):
        _scenario({"actuation.delay": 1})
    with raises_exactly(ConfigError, f"{origin}: sensing.velocity must be one of 'true', 'difference', got "
                                     f"'estimate' (a string)"):
        _scenario({"sensing.velocity": "estimate"})


def test_simulate_refuses_sensing_of_another_size(two_link):
    from afcontrol.errors import SimulationError

    with raises_exactly(SimulationError, "sensing is for 3 joints, the robot has 2"):
        _run(two_link, Sensing(3, delay=1))
    with raises_exactly(SimulationError, "sensings must be one per plant, got 2 for 1 plants"):
        su = build(_scenario({}))
        simulate_batch(su.robot, [su.plant], [su.controller], su.trajectory, su.timing, sensings=[None, None])


def test_every_sensing_and_actuation_key_is_in_the_readme_table():
    import dataclasses
    import re

    from afcontrol.scenario.schema import ActuationSection, SensingSection
    from test_readme import scenario_table

    table = scenario_table()
    missing = [f"{section}.{f.name}" for section, cls in (("sensing", SensingSection), ("actuation", ActuationSection))
               for f in dataclasses.fields(cls) if not re.search(rf"`[^`]*\b{re.escape(f.name)}\b[^`]*`", table)]
    assert missing == []


def test_continuous_joints_are_read_as_angles_and_their_difference_wrapped(pendulum_continuous):
    """A free double pendulum spinning through ±π: the difference velocity has no 2π / T jump."""
    robot = pendulum_continuous
    step = 2 * math.pi / 2 ** 14
    timing = Timing(0.5, 0.001, 0.001)
    spy = Spy(robot, 0.001, lambda t: np.zeros(2))
    q0 = robot.configuration(np.array([3.0, -3.0]))
    r = simulate(robot, Plant(robot), spy, PaperTrajectory(), timing, q0=robot.coordinates(q0), v0=[6.0, -6.0],
                 sensing=Sensing(2, position_resolution=step, velocity="difference"), progress=False)
    assert r.success
    wrapped = lambda x: (x + np.pi) % (2 * np.pi) - np.pi  # noqa: E731
    assert np.max(np.abs(wrapped(r.q_measured - r.q))) <= 0.5 * step * (1 + 1e-9)
    angles = np.stack([robot.coordinates(c[1]) for c in spy.calls])  # what the controller got: configurations
    assert np.allclose(angles / step, np.rint(angles / step), atol=1e-6)
    assert np.ptp(angles[:, 0]) > 6.0  # it did cross ±π
    # one encoder step per period (0.38 rad/s) plus the mean-vs-end lag; without the wrap: 2π / T = 6283 rad/s
    assert np.max(np.abs(r.v_measured[1:] - r.v[1:])) < 2.0


def test_the_tuned_preset_derives_its_loop_damping_from_the_measurement_lag():
    from afcontrol.scenario.sensing import measurement_lag

    ideal = build(_scenario({}))
    assert ideal.tuning.numbers["delta_damping_K"] == 0.4 / 0.001 and "measurement_lag" not in ideal.tuning.numbers
    sensed = _scenario({"sensing.velocity": "difference", "sensing.velocity_cutoff": 100.0, "sensing.delay": 1,
                        "actuation.bandwidth": 200.0})
    a = math.exp(-2 * math.pi * 100.0 * 0.001)  # the filtered difference lags T/2 + aT/(1 - a), not T/2 + 1/(2π f_c)
    lag = 0.001 + 0.0005 + a * 0.001 / (1 - a) + 1 / (2 * math.pi * 200.0)
    assert measurement_lag(sensed) == pytest.approx(lag, rel=1e-15)
    tuning = build(sensed).tuning
    assert tuning.numbers["measurement_lag"] == pytest.approx(lag, rel=1e-15)
    assert tuning.numbers["delta_damping_K"] == pytest.approx(0.4 / (0.001 + 2 * lag), rel=1e-15)


@pytest.mark.parametrize("fc", [0.0, 100.0, 200.0])
def test_the_difference_velocity_lags_a_ramp_by_exactly_the_lag_the_tuned_preset_uses(fc):
    """q = t²/2 (q̇ = t): the measured velocity settles at t_k − (T/2 + aT/(1 − a)), the lag measurement_lag counts."""
    from afcontrol.scenario.sensing import difference_lag

    T = 0.001
    X = Sensing(1, velocity="difference", velocity_cutoff=fc).state(T, T, [0.0])
    W = np.zeros((1, 2, 1))
    qm, vm = np.zeros(1), np.zeros(1)
    for k in range(300):
        se.measure_into(k, 0, np.array([0.5 * (k * T) ** 2]), np.array([k * T]), W, X, qm, vm)
    assert 299 * T - vm[0] == pytest.approx(difference_lag(T, fc), rel=1e-9)
    if fc:  # the old count, T/2 + 1/(2π f_c), was 0.40–0.45 ms too late at these cutoffs
        assert 0.39e-3 < 0.5 * T + 1 / (2 * math.pi * fc) - difference_lag(T, fc) < 0.46e-3


def test_the_sensing_sweep_varies_bits_delay_and_bandwidth():
    from afcontrol.sweep.schema import load_sweep

    sweep = load_sweep(Path(__file__).resolve().parents[1] / "scripts" / "sweeps" / "sensing.toml")
    assert len(sweep.members) == 5 * 4 * 4 * 3
    grid = {k: sorted({m.params[k] for m in sweep.members}) for k in ("sensing.encoder_bits", "sensing.delay",
                                                                     "actuation.bandwidth")}
    assert grid == {"sensing.encoder_bits": [12, 14, 16, 18, 20], "sensing.delay": [0, 1, 2, 3],
                    "actuation.bandwidth": [0.0, 50.0, 100.0, 200.0]}


def test_beyond_the_paper_shows_the_with_sensors_rows():
    from types import SimpleNamespace

    from afcontrol.reproduce.beyond import SENSOR_RUNS, sensors_markdown

    def run(rms):
        return SimpleNamespace(numbers={"rms_late": rms, "chattering": [1.0, 2.0], "chattering_vs_ct": [1.0, 1.0],
                                        "measurement_error_q": [7e-6, 7e-6], "status": "completed"})

    runs = {label: run([1.2e-5, 4.8e-5] if label == "tuned AFC" else [1e-2, 2e-2]) for label in SENSOR_RUNS}
    text = "\n".join(sensors_markdown({"two_link": {0.5: runs}, "arms": {}}))
    assert "| tuned AFC | 1.20e-05, 4.80e-05 | 1, 2 | 1.00, 1.00 | 7.00e-06, 7.00e-06 | completed |" in text
    assert "the tuned RMS error is joint 1 0.5×, joint 2 2× the encoder step 2.40e-05 rad" in text
    assert sensors_markdown(None) == []
