"""Tests of afcontrol.trajectories: derivatives, known values, CSV input, limits, messages."""

from __future__ import annotations

import json
import math
import re
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.interpolate import CubicSpline, make_interp_spline

from afcontrol.errors import ConfigError, DimensionError, TrajectoryError
from afcontrol.trajectories import (
    CsvTrajectory,
    PaperTrajectory,
    Quintic,
    Sinusoid,
    Spline,
    Trajectory,
    check_limits,
)

EPS = np.finfo(float).eps
H = 1e-4  # Finite-difference step, s.

SPLINE_TIMES = np.array([0.0, 0.7, 1.5, 2.0, 3.1])
SPLINE_POINTS = np.array(
    [[0.0, 0.5, -1.0], [0.4, -0.2, -0.6], [1.1, 0.3, 0.2], [0.9, 0.8, 0.1], [0.2, 0.1, -0.4]]
)


def smooth_table(times: np.ndarray) -> np.ndarray:
    """Rest-to-rest test function on [0, 2] s, shape (K, 2), and its 4th-derivative bound."""
    return np.column_stack(
        [0.3 * (1.0 - np.cos(np.pi * times)), -0.5 + 0.8 * np.sin(0.5 * np.pi * times) ** 2]
    )


SMOOTH_M4 = 0.4 * np.pi**4  # max |q''''| of smooth_table: 0.3 π⁴ and 0.4 π⁴.


# ---------------------------------------------------------------- finite differences


def fd_errors(trajectory: Trajectory, times: np.ndarray, h: float):
    """Largest |FD(q) − q̇|, |FD(q̇) − q̈| over ``times`` (step h), and rounding bounds."""
    now = trajectory.sample(times)
    ahead = trajectory.sample(times + h)
    behind = trajectory.sample(times - h)
    v_error = np.abs((ahead.qd - behind.qd) / (2 * h) - now.vd).max()
    a_error = np.abs((ahead.vd - behind.vd) / (2 * h) - now.ad).max()
    # Rounding: eps·|q| in each value and eps·|t| in each shifted instant, over 2h.
    t_max = np.abs(times).max() + h
    q, v, a = (np.abs(x).max() + 1.0 for x in now)
    v_rounding = 8 * EPS * (q + t_max * v) / h
    a_rounding = 8 * EPS * (v + t_max * a) / h
    return v_error, a_error, v_rounding, a_rounding


def away_from(times: np.ndarray, kinks, margin: float) -> np.ndarray:
    """Drop the times closer than ``margin`` to a point where a derivative jumps."""
    keep = np.ones(times.shape, bool)
    for kink in kinks:
        keep &= np.abs(times - kink) > margin
    return times[keep]


# Irregularly spaced instants, some before the start and after the end of each kind.
FD_TIMES = np.sort(np.random.default_rng(7).uniform(-0.5, 4.0, 300))


def derivative_cases():
    """(trajectory, jerk bound J, snap bound S, kinks) for every kind.

    Away from kinks, central differences err by at most h²/6 · sup|q'''| for
    q̇ and h²/6 · sup|q''''| for q̈; rounding adds about eps · |q| / h.
    """
    amp = np.array([0.5, 1.2, -0.3])
    omega = 2 * np.pi * np.array([0.3, 1.1, 2.0])
    sinusoid = Sinusoid(amp, omega / (2 * np.pi), phase=[0.1, -1.0, 2.0], offset=[0.2, 0.0, -1.0])
    delta = np.abs(np.array([1.0, -2.0]))
    quintic = Quintic([0.5, 1.0], [1.5, -1.0], duration=1.5, t_start=0.5)
    cubic = CubicSpline(SPLINE_TIMES, SPLINE_POINTS, bc_type="clamped")
    jerk_cubic = 6 * np.abs(cubic.c[0]).max()
    quintic_spline = make_interp_spline(
        SPLINE_TIMES, SPLINE_POINTS, k=5, bc_type=([(1, np.zeros(3)), (2, np.zeros(3))],) * 2
    )
    fine = np.linspace(SPLINE_TIMES[0], SPLINE_TIMES[-1], 20001)
    jerk5 = 1.1 * np.abs(quintic_spline(fine, nu=3)).max()
    snap5 = 1.1 * np.abs(quintic_spline(fine, nu=4)).max()
    csv_times = np.linspace(0.0, 2.0, 41)
    csv_table = smooth_table(csv_times)
    jerk_csv = 6 * np.abs(CubicSpline(csv_times, csv_table, bc_type="clamped").c[0]).max()
    return {
        "paper": (PaperTrajectory(), 2.0, 2.0, []),
        "sinusoid": (sinusoid, np.max(np.abs(amp) * omega**3), np.max(np.abs(amp) * omega**4), []),
        "quintic": (quintic, delta.max() * 60 / 1.5**3, delta.max() * 360 / 1.5**4, [0.5, 2.0]),
        # Cubic pieces: q''' is constant on each piece, so FD(q̇) is exact away from knots.
        "spline3": (Spline(SPLINE_TIMES, SPLINE_POINTS), jerk_cubic, 0.0, SPLINE_TIMES),
        "spline5": (Spline(SPLINE_TIMES, SPLINE_POINTS, degree=5), jerk5, snap5, SPLINE_TIMES),
        "csv": (CsvTrajectory(csv_times, csv_table, ["a", "b"]), jerk_csv, 0.0, csv_times),
    }


CASES = derivative_cases()


@pytest.mark.parametrize("kind", sorted(CASES))
def test_derivatives_match_central_differences(kind):
    trajectory, jerk, snap, kinks = CASES[kind]
    times = away_from(FD_TIMES, kinks, 2 * H)
    assert times.size > 200
    v_error, a_error, v_rounding, a_rounding = fd_errors(trajectory, times, H)
    v_tol = H**2 / 6 * jerk + v_rounding
    a_tol = H**2 / 6 * snap + a_rounding
    assert v_error <= v_tol, (v_error, v_tol)
    assert a_error <= a_tol, (a_error, a_tol)


@pytest.mark.parametrize("kind", sorted(CASES))
def test_fd_error_shrinks_quadratically_with_step(kind):
    # Guards the test above against vacuous tolerances: halving h cuts the error ~4×.
    trajectory, _, _, kinks = CASES[kind]
    times = away_from(FD_TIMES, kinks, 0.011)  # Both steps stay inside one piece.
    big = fd_errors(trajectory, times, 1e-2)[0]
    small = fd_errors(trajectory, times, 5e-3)[0]
    assert small < 0.3 * big


# ---------------------------------------------------------------- known values


def test_paper_trajectory_at_half_pi():
    qd, vd, ad = PaperTrajectory().evaluate(np.pi / 2)
    np.testing.assert_allclose(qd, [1.0, 2.0], rtol=0, atol=1e-15)
    np.testing.assert_allclose(vd, [0.0, 0.0], rtol=0, atol=1e-15)
    np.testing.assert_allclose(ad, [-1.0, -2.0], rtol=0, atol=1e-15)


def test_paper_trajectory_is_the_closed_form_and_the_equivalent_sinusoid():
    times = np.linspace(-3.0, 20.0, 301)
    paper = PaperTrajectory().sample(times)
    s, c = np.sin(times)[:, None], np.cos(times)[:, None]
    amp = np.array([1.0, 2.0])
    np.testing.assert_allclose(paper.qd, amp * s, rtol=0, atol=1e-14)
    np.testing.assert_allclose(paper.vd, amp * c, rtol=0, atol=1e-14)
    np.testing.assert_allclose(paper.ad, -amp * s, rtol=0, atol=1e-14)
    general = Sinusoid(amplitude=[1, 2], frequency=1 / (2 * np.pi)).sample(times)
    for a, b in zip(paper, general):
        np.testing.assert_array_equal(a, b)
    assert PaperTrajectory().n == 2


def test_sinusoid_formula_with_offset_phase_and_broadcast():
    trajectory = Sinusoid(
        amplitude=0.5, frequency=[0.25, 2.0], phase=np.pi / 6, offset=[1.0, -1.0], n=2
    )
    t = 0.8
    omega = 2 * np.pi * np.array([0.25, 2.0])
    qd, vd, ad = trajectory.evaluate(t)
    np.testing.assert_allclose(qd, [1.0, -1.0] + 0.5 * np.sin(omega * t + np.pi / 6), atol=1e-15)
    np.testing.assert_allclose(vd, 0.5 * omega * np.cos(omega * t + np.pi / 6), atol=1e-14)
    np.testing.assert_allclose(ad, -0.5 * omega**2 * np.sin(omega * t + np.pi / 6), atol=1e-13)
    np.testing.assert_array_equal(trajectory.amplitude, [0.5, 0.5])


def test_quintic_rest_to_rest_and_midpoint():
    q0, q1, T, t0 = np.array([0.3, -1.0, 2.0]), np.array([1.3, 0.5, 2.0]), 2.5, 0.4
    quintic = Quintic(q0, q1, duration=T, t_start=t0)
    for t, pose in [(t0, q0), (t0 + T, q1), (t0 - 3.0, q0), (t0 + T + 7.0, q1)]:
        qd, vd, ad = quintic.evaluate(t)
        np.testing.assert_array_equal(qd, pose)
        np.testing.assert_array_equal(vd, np.zeros(3))
        np.testing.assert_array_equal(ad, np.zeros(3))
    qd, vd, ad = quintic.evaluate(t0 + T / 2)
    np.testing.assert_allclose(qd, (q0 + q1) / 2, rtol=0, atol=1e-15)
    np.testing.assert_allclose(vd, (q1 - q0) * 15 / (8 * T), rtol=0, atol=1e-15)  # peak speed
    np.testing.assert_allclose(ad, np.zeros(3), rtol=0, atol=1e-15)
    assert quintic.t_end == t0 + T


@settings(max_examples=40, deadline=None)
@given(
    k=st.integers(2, 8),
    n=st.integers(1, 4),
    seed=st.integers(0, 2**32 - 1),
    degree=st.sampled_from([3, 5]),
)
def test_spline_passes_through_waypoints_and_rests_at_the_ends(k, n, seed, degree):
    rng = np.random.default_rng(seed)
    times = np.cumsum(rng.uniform(0.2, 2.0, k)) - 1.0
    points = rng.uniform(-2.0, 2.0, (k, n))
    spline = Spline(times, points, degree=degree)
    samples = spline.sample(times)
    np.testing.assert_allclose(samples.qd, points, rtol=0, atol=1e-11)
    np.testing.assert_allclose(samples.vd[[0, -1]], 0.0, rtol=0, atol=1e-10)
    if degree == 5:
        np.testing.assert_allclose(samples.ad[[0, -1]], 0.0, rtol=0, atol=1e-8)
    # Held outside the knot interval.
    before, after = spline.evaluate(times[0] - 1.0), spline.evaluate(times[-1] + 1.0)
    np.testing.assert_array_equal(before.qd, points[0])
    np.testing.assert_array_equal(after.qd, points[-1])
    np.testing.assert_array_equal(np.concatenate([before.vd, before.ad, after.vd, after.ad]), 0.0)


def test_cubic_spline_equals_scipy_clamped_spline():
    reference = CubicSpline(SPLINE_TIMES, SPLINE_POINTS, bc_type="clamped")
    times = np.linspace(SPLINE_TIMES[0], SPLINE_TIMES[-1], 257)
    qd, vd, ad = Spline(SPLINE_TIMES, SPLINE_POINTS).sample(times)
    np.testing.assert_allclose(qd, reference(times), rtol=0, atol=1e-13)
    np.testing.assert_allclose(vd, reference(times, 1), rtol=0, atol=1e-12)
    np.testing.assert_allclose(ad, reference(times, 2), rtol=0, atol=1e-11)


def test_quintic_spline_through_two_waypoints_is_the_quintic():
    spline = Spline([1.0, 3.5], [[0.0, 2.0], [1.0, -1.0]], degree=5)
    quintic = Quintic([0.0, 2.0], [1.0, -1.0], duration=2.5, t_start=1.0)
    times = np.linspace(0.0, 4.0, 81)
    for a, b in zip(spline.sample(times), quintic.sample(times)):
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-13)


# ---------------------------------------------------------------- CSV


def write_csv(path: Path, times: np.ndarray, table: np.ndarray, names) -> None:
    lines = [",".join(["t", *names])]
    lines += [",".join(repr(float(x)) for x in (t, *row)) for t, row in zip(times, table)]
    path.write_text("\n".join(lines) + "\n")


def test_csv_round_trip_reproduces_a_smooth_function(tmp_path):
    step = 0.01
    times = np.arange(201) * step  # [0, 2] s
    path = tmp_path / "reference.csv"
    write_csv(path, times, smooth_table(times), ["shoulder", "elbow"])
    trajectory = CsvTrajectory.from_file(path)
    assert trajectory.joint_names == ("shoulder", "elbow")
    assert trajectory.path == path
    assert trajectory.n == 2

    # Off-grid instants; exact derivatives of smooth_table.
    t = np.linspace(0.0, 2.0, 997)
    qd, vd, ad = trajectory.sample(t)
    w = np.pi
    exact_v = np.column_stack([0.3 * w * np.sin(w * t), 0.4 * w * np.sin(w * t)])
    exact_a = np.column_stack([0.3 * w**2 * np.cos(w * t), 0.4 * w**2 * np.cos(w * t)])
    # Clamped cubic interpolation error (Hall & Meyer 1976), exact end slopes:
    # |e| <= 5/384 h⁴ M4, |e'| <= 1/24 h³ M4, |e''| <= 3/8 h² M4.
    assert np.abs(qd - smooth_table(t)).max() <= 5 / 384 * step**4 * SMOOTH_M4 + 1e-14
    assert np.abs(vd - exact_v).max() <= 1 / 24 * step**3 * SMOOTH_M4 + 1e-12
    assert np.abs(ad - exact_a).max() <= 3 / 8 * step**2 * SMOOTH_M4 + 1e-10

    # Writing and reading back is exact.
    copy_path = tmp_path / "copy.csv"
    trajectory.to_file(copy_path)
    copy = CsvTrajectory.from_file(copy_path)
    np.testing.assert_array_equal(copy.times, trajectory.times)
    np.testing.assert_array_equal(copy.positions, trajectory.positions)
    assert copy.joint_names == trajectory.joint_names


def test_csv_tolerates_spaces_blank_lines_and_a_bom(tmp_path):
    path = tmp_path / "spaced.csv"
    path.write_bytes("\ufeff t , j1\n\n0, 1.0\n 1 , 2.0 \n\n".encode("utf-8"))
    trajectory = CsvTrajectory.from_file(path)
    assert trajectory.joint_names == ("j1",)
    np.testing.assert_array_equal(trajectory.times, [0.0, 1.0])
    np.testing.assert_array_equal(trajectory.positions, [[1.0], [2.0]])


@pytest.mark.parametrize(
    ("content", "message"),
    [
        ("", "file is empty, expected a header row 't,<joint names>'"),
        (
            "0.0,1.0,2.0\n1.0,1.5,2.5\n",
            "row 1: expected a header row starting with 't' (e.g. 't,joint1,joint2'), "
            "got '0.0,1.0,2.0'",
        ),
        ("t\n0\n1\n", "row 1: the header names no joint column after 't'"),
        ("t,a,,b\n0,1,2,3\n1,1,2,3\n", "row 1: column 3 has an empty name"),
        ("t,a,a\n0,1,2\n1,1,2\n", "row 1: joint name 'a' appears more than once"),
        ("t,q1,q2\n0.0,0.1,0.2\n", "needs at least 2 data rows after the header, got 1"),
        (
            "t,q1,q2\n0.0,0.1,0.2\n0.5,0.1,abc\n1.0,0,0\n",
            "row 3, column 'q2': 'abc' is not a number",
        ),
        ("t,q1,q2\n0.0,0.1,0.2\n0.5,nan,0.3\n", "row 3, column 'q1': 'nan' is not finite"),
        ("t,q1,q2\n0.0,0.1,0.2\n0.5,0.1\n", "row 3: expected 3 cells (t and 2 joints), got 2"),
        (
            "t,q1\n0.0,0.1\n0.5,0.2\n0.5,0.3\n",
            "row 4: time 0.5 s is not greater than 0.5 s on row 3",
        ),
        (
            "t,q1\n0.0,0.1\n\n0.5,0.2\n0.2,0.3\n",
            "row 5: time 0.2 s is not greater than 0.5 s on row 4",
        ),
    ],
)
def test_bad_csv_messages(tmp_path, content, message):
    path = tmp_path / "bad.csv"
    path.write_text(content)
    with pytest.raises(TrajectoryError) as info:
        CsvTrajectory.from_file(path)
    separator = ": " if not message.startswith("row") else ", "
    assert str(info.value) == f"trajectory CSV '{path}'{separator}{message}"


def test_missing_csv_message(tmp_path):
    path = tmp_path / "nope.csv"
    with pytest.raises(TrajectoryError) as info:
        CsvTrajectory.from_file(path)
    assert str(info.value) == f"trajectory CSV '{path}': file not found"


# ---------------------------------------------------------------- evaluate_into / sample


@pytest.mark.parametrize("kind", sorted(CASES))
def test_evaluate_into_and_sample_agree_with_evaluate(kind):
    trajectory = CASES[kind][0]
    times = np.concatenate([FD_TIMES[::10], [-10.0, 0.0, 1.5, 100.0]])
    samples = trajectory.sample(times)
    buffers = tuple(np.full(trajectory.n, np.nan) for _ in range(3))
    qd, vd, ad = buffers
    for k, t in enumerate(times):
        point = trajectory.evaluate(t)
        assert trajectory.evaluate_into(float(t), qd, vd, ad) is None
        assert all(a is b for a, b in zip((qd, vd, ad), buffers))
        for field in range(3):
            np.testing.assert_array_equal(buffers[field], point[field])
            np.testing.assert_array_equal(samples[field][k], point[field])
    assert all(s.shape == (times.size, trajectory.n) for s in samples)
    assert samples.qd is samples[0] and samples.ad is samples[2]


# ---------------------------------------------------------------- to_dict and repr


def rebuild(data: dict) -> Trajectory:
    """Rebuild a trajectory from its to_dict() output, as stored metadata would be used."""
    data = dict(data)
    kind, n = data.pop("kind"), data.pop("n")
    if kind == "paper":
        return PaperTrajectory()
    if kind == "sinusoid":
        return Sinusoid(**data, n=n)
    if kind == "quintic":
        return Quintic(**data)
    if kind == "spline":
        return Spline(data["times"], data["waypoints"], degree=data["degree"])
    return CsvTrajectory(data["times"], data["positions"], data["joint_names"], path=data["path"])


@pytest.mark.parametrize("kind", sorted(CASES))
def test_to_dict_is_json_and_rebuilds_the_same_reference(kind):
    trajectory = CASES[kind][0]
    data = json.loads(json.dumps(trajectory.to_dict()))
    assert data == trajectory.to_dict()
    copy = rebuild(data)
    times = np.linspace(-1.0, 4.0, 53)
    for a, b in zip(copy.sample(times), trajectory.sample(times)):
        np.testing.assert_array_equal(a, b)


def test_reprs():
    assert repr(PaperTrajectory()) == "PaperTrajectory()"
    assert repr(Sinusoid([1.0, 2.0], 0.5, phase=[0.0, 0.25])) == (
        "Sinusoid(amplitude=[1, 2], frequency=[0.5, 0.5], phase=[0, 0.25], offset=[0, 0])"
    )
    assert repr(Quintic([0.0, 1.0], [1.0, 2.5], 2.0, t_start=0.5)) == (
        "Quintic(q_start=[0, 1], q_goal=[1, 2.5], duration=2, t_start=0.5)"
    )
    assert repr(Spline(SPLINE_TIMES, SPLINE_POINTS)) == (
        "Spline(n=3, 5 waypoints, t in [0, 3.1] s, degree=3)"
    )
    assert repr(CsvTrajectory([0.0, 2.0], [[0.0], [1.0]], ["j1"])) == (
        "CsvTrajectory(arrays, joints=['j1'], 2 rows, t in [0, 2] s)"
    )


def test_parameters_are_read_only():
    sinusoid = Sinusoid([1.0, 2.0], 0.5)
    with pytest.raises(ValueError):
        sinusoid.amplitude[0] = 3.0
    spline = Spline(SPLINE_TIMES, SPLINE_POINTS)
    with pytest.raises(ValueError):
        spline.waypoints[0, 0] = 3.0
    source = np.array([0.0, 1.0])
    quintic = Quintic(source, [1.0, 1.0], 1.0)
    source[0] = 5.0  # The trajectory keeps its own copy.
    np.testing.assert_array_equal(quintic.q_start, [0.0, 1.0])


# ---------------------------------------------------------------- check_limits

PAPER_LIMITS = dict(
    lower=[-1.5, -2.5], upper=[1.5, 2.5], velocity_limit=[1.5, 2.5], joint_names=["q1", "q2"]
)


def test_check_limits_passes_inside():
    assert check_limits(PaperTrajectory(), 10.0, **PAPER_LIMITS) is None


def test_check_limits_ignores_infinite_limits():
    wild = Sinusoid([100.0, 1.0], [3.0, 0.1])
    check_limits(wild, 5.0, [-np.inf, -1.0], [np.inf, 1.0], [np.inf, 1.0], ["continuous", "j2"])


@pytest.mark.parametrize(
    ("trajectory", "duration", "limits", "message"),
    [
        (  # Position, at the first sample (panda's zero pose violates joint 4).
            Quintic([0.0, -0.012], [0.0, -1.0], 2.0),
            2.0,
            dict(
                lower=[-2.8973, -3.0718],
                upper=[2.8973, -0.0698],
                velocity_limit=[2.175, 2.175],
                joint_names=["panda_joint1", "panda_joint4"],
            ),
            "reference leaves the position limits: joint 'panda_joint4' reaches -0.012 rad "
            "at t = 0.000 s, limits [-3.072, -0.070]",
        ),
        (  # Position, later: 2 sin t > 1.9 from t = asin(0.95) = 1.2532 s; next sample 1.255 s.
            PaperTrajectory(),
            4.0,
            {**PAPER_LIMITS, "upper": [1.5, 1.9]},
            "reference leaves the position limits: joint 'q2' reaches 1.901 rad "
            "at t = 1.255 s, limits [-2.500, 1.900]",
        ),
        (  # A violation too small for 3 decimals is printed with more.
            PaperTrajectory(),
            4.0,
            {**PAPER_LIMITS, "upper": [1.5, 1.9999]},
            "reference leaves the position limits: joint 'q2' reaches 2.0000 rad "
            "at t = 1.565 s, limits [-2.5000, 1.9999]",
        ),
        (  # Velocity, at t = 0: q̇_d2 = 2 cos 0 = 2.
            PaperTrajectory(),
            4.0,
            {**PAPER_LIMITS, "velocity_limit": [1.5, 1.9]},
            "reference leaves the velocity limits: joint 'q2' reaches 2.000 rad/s "
            "at t = 0.000 s, limits [-1.900, 1.900]",
        ),
        (  # Velocity, later: 30 s²(1−s)² > 1.8 from s = 0.4289; next sample 0.430 s.
            Quintic([0.0, 0.0], [0.0, 1.0], 1.0),
            1.0,
            dict(lower=[-1, -1], upper=[1, 2], velocity_limit=[1, 1.8], joint_names=["a", "b"]),
            "reference leaves the velocity limits: joint 'b' reaches 1.802 rad/s "
            "at t = 0.430 s, limits [-1.800, 1.800]",
        ),
        (  # Negative velocity: −π sin(π t) < −3 from t = 0.4047 s.
            Sinusoid([0.5, 1.0], [0.25, 0.5], phase=[0.0, np.pi / 2]),
            3.0,
            dict(
                lower=[-1, -1],
                upper=[1, 1],
                velocity_limit=[10, 3.0],
                joint_names=["shoulder", "elbow"],
            ),
            "reference leaves the velocity limits: joint 'elbow' reaches -3.003 rad/s "
            "at t = 0.405 s, limits [-3.000, 3.000]",
        ),
        (  # Position and velocity at the same instant: the position is reported.
            PaperTrajectory(),
            1.0,
            {**PAPER_LIMITS, "lower": [0.1, -2.5], "velocity_limit": [0.5, 2.5]},
            "reference leaves the position limits: joint 'q1' reaches 0.000 rad "
            "at t = 0.000 s, limits [0.100, 1.500]",
        ),
    ],
)
def test_check_limits_messages(trajectory, duration, limits, message):
    with pytest.raises(TrajectoryError) as info:
        check_limits(trajectory, duration, **limits)
    assert str(info.value) == message
    # The reported value is the reference at the reported time.
    t = re.search(r"t = ([-\d.]+) s", message).group(1)
    value = re.search(r"reaches ([-\d.]+)", message).group(1)
    point = trajectory.evaluate(float(t))
    field = point.qd if "position" in message else point.vd
    assert np.isclose(field, float(value), atol=10 ** -(len(value.split(".")[1]))).any()


def test_check_limits_sampling_includes_both_ends():
    # Only the last instant (t = duration = 1.234 s, not a multiple of 1/200 s) is outside.
    quintic = Quintic([0.0], [1.0], duration=1.234)
    with pytest.raises(TrajectoryError) as info:
        check_limits(quintic, 1.234, [-1.0], [1.0 - 1e-9], [np.inf], ["j"])
    assert str(info.value) == (
        "reference leaves the position limits: joint 'j' reaches 1.000000000 rad "
        "at t = 1.234 s, limits [-1.000000000, 0.999999999]"
    )


@pytest.mark.parametrize(
    ("change", "error", "message"),
    [
        ({"lower": [-1.0]}, DimensionError,
         "check_limits: lower must have shape (2,) for a trajectory with n = 2 joints, got shape "
         "(1,)"),
        ({"upper": [1.5, np.nan]}, TrajectoryError,
         "check_limits: upper[1] is nan; use ±inf for no limit"),
        ({"lower": [2.0, -2.5]}, TrajectoryError,
         "check_limits: joint 'q1' has lower limit 2.0 above upper limit 1.5"),
        ({"velocity_limit": [1.5, -1.0]}, TrajectoryError,
         "check_limits: joint 'q2' has a negative velocity limit -1.0"),
        ({"joint_names": ["q1"]}, DimensionError,
         "check_limits: joint_names has 1 names but the trajectory has n = 2 joints"),
        ({"duration": 0.0}, ConfigError, "check_limits: duration must be positive, got 0.0"),
        ({"samples_per_second": -5}, ConfigError,
         "check_limits: samples_per_second must be positive, got -5.0"),
    ],
)
def test_check_limits_bad_arguments(change, error, message):
    arguments = {"duration": 1.0, **PAPER_LIMITS, **change}
    with pytest.raises(error) as info:
        check_limits(PaperTrajectory(), **arguments)
    assert str(info.value) == message


# ---------------------------------------------------------------- constructor messages


@pytest.mark.parametrize(
    ("build", "error", "message"),
    [
        (lambda: Sinusoid([1, 2, 3], [1, 2]), DimensionError,
         "Sinusoid: amplitude has shape (3,) but frequency has shape (2,)"),
        (lambda: Sinusoid([1, 2], 1.0, offset=[0, 0, 0]), DimensionError,
         "Sinusoid: amplitude has shape (2,) but offset has shape (3,)"),
        (lambda: Sinusoid(1.0, 1.0), DimensionError,
         "Sinusoid: amplitude is a scalar, so the number of joints is unknown; "
         "pass n= or an amplitude of shape (n,)"),
        (lambda: Sinusoid([1, 2], 1.0, n=3), DimensionError,
         "Sinusoid: amplitude has shape (2,) but n = 3 requires shape (3,) or a scalar"),
        (lambda: Sinusoid([[1, 2]], 1.0), DimensionError,
         "Sinusoid: amplitude must be a scalar or have shape (n,), got shape (1, 2)"),
        (lambda: Sinusoid([], 1.0), DimensionError,
         "Sinusoid: amplitude must have at least one joint, got shape (0,)"),
        (lambda: Sinusoid([1, np.inf], 1.0), TrajectoryError,
         "Sinusoid: amplitude must be finite, but amplitude[1] = inf"),
        (lambda: Sinusoid([1, 2], np.nan), TrajectoryError,
         "Sinusoid: frequency must be finite, got nan"),
        (lambda: Sinusoid("abc", 1.0), TrajectoryError,
         "Sinusoid: amplitude must be numeric, got 'abc'"),
        (lambda: Sinusoid(1.0, 1.0, n=0), ConfigError,
         "Sinusoid: n must be a positive integer, got 0"),
        (lambda: Sinusoid(1.0, 1.0, n=2.5), ConfigError,
         "Sinusoid: n must be a positive integer, got 2.5"),
        (lambda: Quintic([0, 0], [1, 1], -1.0), TrajectoryError,
         "Quintic: duration must be positive, got -1.0"),
        (lambda: Quintic([0, 0], [1, 1], np.inf), TrajectoryError,
         "Quintic: duration must be finite, got inf"),
        (lambda: Quintic([0, 0], [1, 1, 1], 1.0), DimensionError,
         "Quintic: q_start has shape (2,) but q_goal has shape (3,)"),
        (lambda: Quintic(0.0, 1.0, 1.0), DimensionError,
         "Quintic: q_start must have shape (n,), got shape ()"),
        (lambda: Quintic([0, 0], [1, np.nan], 1.0), TrajectoryError,
         "Quintic: q_goal must be finite, but q_goal[1] = nan"),
        (lambda: Quintic([0, 0], [1, 1], 1.0, t_start=[0.0]), DimensionError,
         "Quintic: t_start must be a scalar, got shape (1,)"),
        (lambda: Spline([0.0, 1.0, 1.0], np.zeros((3, 2))), TrajectoryError,
         "Spline: times must be strictly increasing, but times[2] = 1.0 is not greater than "
         "times[1] = 1.0"),
        (lambda: Spline([0.0], np.zeros((1, 2))), TrajectoryError,
         "Spline: times needs at least 2 entries, got 1"),
        (lambda: Spline([[0.0, 1.0]], np.zeros((2, 2))), DimensionError,
         "Spline: times must have shape (K,), got shape (1, 2)"),
        (lambda: Spline([0.0, 1.0, 2.0], np.zeros(3)), DimensionError,
         "Spline: times has shape (3,) so waypoints must have shape (3, n) with n >= 1, got shape "
         "(3,)"),
        (lambda: Spline([0.0, 1.0, 2.0], np.zeros((2, 2))), DimensionError,
         "Spline: times has shape (3,) so waypoints must have shape (3, n) with n >= 1, got shape "
         "(2, 2)"),
        (lambda: Spline([0.0, 1.0], [[0.0, 1.0], [np.nan, 0.0]]), TrajectoryError,
         "Spline: waypoints must be finite, but waypoints[1, 0] = nan"),
        (lambda: Spline([0.0, np.inf], np.zeros((2, 1))), TrajectoryError,
         "Spline: times must be finite, but times[1] = inf"),
        (lambda: Spline([0.0, 1.0], np.zeros((2, 1)), degree=4), ConfigError,
         "Spline: degree must be 3 or 5, got 4"),
        (lambda: CsvTrajectory([0.0, 1.0], np.zeros((2, 2)), ["a"]), DimensionError,
         "CsvTrajectory: joint_names has 1 names but the trajectory has n = 2 joints"),
        (lambda: CsvTrajectory([0.0, 1.0], np.zeros((2, 2)), ["a", "a"]), ConfigError,
         "CsvTrajectory: joint name 'a' appears more than once"),
        (lambda: CsvTrajectory([0.0, 1.0], np.zeros((2, 1)), [""]), ConfigError,
         "CsvTrajectory: joint_names[0] must be a non-empty string, got ''"),
        (lambda: CsvTrajectory([0.0, 1.0], np.zeros((2, 1)), [0.5]), ConfigError,
         "CsvTrajectory: joint_names[0] must be a non-empty string, got 0.5"),
        (lambda: CsvTrajectory([1.0, 0.0], np.zeros((2, 1)), ["a"]), TrajectoryError,
         "CsvTrajectory: times must be strictly increasing, but times[1] = 0.0 is not greater "
         "than times[0] = 1.0"),
        (lambda: CsvTrajectory([0.0, 1.0], np.zeros(2), ["a"]), DimensionError,
         "CsvTrajectory: times has shape (2,) so positions must have shape (2, n) with n >= 1, "
         "got shape (2,)"),
        (lambda: PaperTrajectory().evaluate(math.nan), TrajectoryError,
         "evaluate: t must be finite, got nan"),
        (lambda: PaperTrajectory().evaluate("0.5"), TrajectoryError,
         "evaluate: t must be a number, got '0.5'"),
        (lambda: PaperTrajectory().sample([[0.0, 1.0]]), DimensionError,
         "sample: times must have shape (K,), got shape (1, 2)"),
        (lambda: PaperTrajectory().sample([0.0, np.inf]), TrajectoryError,
         "sample: times must be finite, but times[1] = inf"),
    ],
)
def test_constructor_messages(build, error, message):
    with pytest.raises(error) as info:
        build()
    assert str(info.value) == message


# ---------------------------------------------------------------- check_limits: bounded memory for any duration


def test_check_limits_of_a_huge_duration_stops_at_the_first_violating_chunk():
    # the reference leaves [-1.5, 1.5] at t = asin(0.75) = 0.848 s; sampling 1e9 s at once would need 1.46 TiB
    ref = Sinusoid(amplitude=[2.0], frequency=1.0 / (2.0 * np.pi))
    with pytest.raises(TrajectoryError, match=re.escape("reference leaves the position limits: joint 'j' reaches "
                                                        "1.503 rad at t = 0.850 s, limits [-1.500, 1.500]")):
        check_limits(ref, 1e9, [-1.5], [1.5], [np.inf], ["j"])


def test_check_limits_finds_a_violation_in_a_later_chunk_at_the_same_instant():
    from afcontrol.trajectories import checks

    # a quintic that starts moving at t = 1000 s: the first violation lies past the first chunk (65536 samples)
    ref = Quintic([0.0], [2.0], duration=1.0, t_start=1000.0)
    count = math.ceil(1200.0 * 200.0) + 1
    assert count > 3 * checks.CHUNK
    times = np.linspace(0.0, 1200.0, count)
    first = int(np.argmax(ref.sample(times).qd[:, 0] > 1.0))
    with pytest.raises(TrajectoryError, match=re.escape(f"at t = {times[first]:.3f} s, limits [-1.000, 1.000]")):
        check_limits(ref, 1200.0, [-1.0], [1.0], [np.inf], ["j"])
    check_limits(ref, 1200.0, [-1.0], [2.0], [np.inf], ["j"])  # the goal itself, at the last sample, is inside


def test_scipy_interpolate_loads_only_for_a_spline():
    """Importing the trajectories (and the scenario layer) does not load scipy.interpolate; building a spline does."""
    import subprocess
    import sys

    code = ("import sys; import afcontrol.scenario, afcontrol.trajectories as tr; "
            "before = 'scipy.interpolate' in sys.modules; "
            "tr.Spline([0.0, 1.0, 2.0], [[0.0], [1.0], [0.5]]); "
            "print(before, 'scipy.interpolate' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.split() == ["False", "True"]
