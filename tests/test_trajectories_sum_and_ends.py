"""SumOfSines against its closed form; spline ends: not-a-knot reproduces a cubic, CSV velocity columns."""

from __future__ import annotations

import numpy as np
import pytest

from afcontrol.errors import ConfigError, DimensionError, TrajectoryError
from afcontrol.trajectories import CsvTrajectory, Spline, SumOfSines

from conftest import raises_exactly


def test_sum_of_sines_equals_its_closed_form_and_derivatives():
    amp = [[0.5, 0.2, 0.05], [0.3]]
    freq = [[0.4, 1.1, 2.5 / (2 * np.pi)], [0.7]]
    phase = [[0.0, 1.0, -0.5], 0.25]
    tr = SumOfSines(amp, freq, phase, offset=[0.1, -0.2])
    ts = np.linspace(0.0, 7.0, 57)
    s = tr.sample(ts)
    for i, (a_i, f_i) in enumerate(zip(amp, freq)):
        p_i = np.broadcast_to(phase[i], (len(a_i),))
        q = np.full_like(ts, [0.1, -0.2][i])
        v = np.zeros_like(ts)
        a = np.zeros_like(ts)
        for A, f, ph in zip(a_i, f_i, p_i):
            w = 2 * np.pi * f
            q += A * np.sin(w * ts + ph)
            v += A * w * np.cos(w * ts + ph)
            a -= A * w * w * np.sin(w * ts + ph)
        np.testing.assert_allclose(s.qd[:, i], q, rtol=0, atol=1e-14)
        np.testing.assert_allclose(s.vd[:, i], v, rtol=0, atol=1e-13)
        np.testing.assert_allclose(s.ad[:, i], a, rtol=0, atol=1e-12)
    # the derivatives are the derivatives: central differences agree
    h = 1e-5
    mid = tr.sample(ts[1:-1])
    np.testing.assert_allclose((tr.sample(ts[1:-1] + h).qd - tr.sample(ts[1:-1] - h).qd) / (2 * h), mid.vd, atol=1e-8)
    assert tr.terms == (3, 1)
    assert tr.to_dict()["amplitude"] == [[0.5, 0.2, 0.05], [0.3]]
    assert list(SumOfSines.keys) == ["amplitude", "frequency", "phase", "offset"] and SumOfSines.kind == "sum_of_sines"


@pytest.mark.parametrize("args, message", [
    (([[0.5, 0.2], [0.3]], [[0.4], [0.7]]), "SumOfSines: joint 1 has 2 amplitude(s) but 1 frequencies"),
    (([[0.5], [0.3]], [[0.4]]), "SumOfSines: frequencies has 1 entries but amplitude has 2 (one per joint)"),
    (([[0.5], [0.3]], 0.4), "SumOfSines: frequencies must be a list with one entry per joint (2), got 0.4"),
    ((0.5, [0.4]), "SumOfSines: amplitude must be a list with one entry per joint, got 0.5"),
])
def test_sum_of_sines_layout_errors(args, message):
    with raises_exactly(DimensionError, message):
        SumOfSines(*args)


def test_not_a_knot_reproduces_a_cubic_exactly():
    def cubic(t):
        return np.stack([1.0 - 0.5 * t + 0.3 * t ** 2 - 0.07 * t ** 3, 0.2 * t ** 3 - t], axis=1)

    knots = np.array([0.0, 0.7, 1.5, 2.2, 3.0, 4.1])
    tr = Spline(knots, cubic(knots), end="not-a-knot")
    ts = np.linspace(0.0, 4.1, 83)
    s = tr.sample(ts)
    np.testing.assert_allclose(s.qd, cubic(ts), atol=1e-12)
    np.testing.assert_allclose(s.vd[:, 0], -0.5 + 0.6 * ts - 0.21 * ts ** 2, atol=1e-11)
    np.testing.assert_allclose(s.ad[:, 1], 1.2 * ts, atol=1e-10)
    clamped = Spline(knots, cubic(knots)).sample(ts)
    assert np.abs(clamped.qd - cubic(ts)).max() > 1e-3  # the rest-to-rest spline does not
    with raises_exactly(ConfigError, "Spline: end = 'not-a-knot' is for the cubic spline (degree 3), got degree 5"):
        Spline(knots, cubic(knots), degree=5, end="not-a-knot")
    with raises_exactly(ConfigError, "Spline: end must be one of 'clamped', 'not-a-knot', got 'natural'"):
        Spline(knots, cubic(knots), end="natural")


def test_csv_velocity_columns_give_the_end_velocities(tmp_path):
    path = tmp_path / "ref.csv"
    path.write_text("t,a,b,qd_b,qd_a\n0,0.0,1.0,-0.5,2.5\n0.5,1.0,0.8,0.0,1.0\n1.0,1.2,0.7,0.3,-0.4\n")
    tr = CsvTrajectory.from_file(path)
    assert tr.joint_names == ("a", "b")
    np.testing.assert_array_equal(tr.evaluate(0.0).vd, [2.5, -0.5])  # 2.5 rad/s at the start, as given
    np.testing.assert_allclose(tr.evaluate(1.0).vd, [-0.4, 0.3], atol=1e-14)
    np.testing.assert_allclose(tr.evaluate(0.5).qd, [1.0, 0.8], atol=1e-15)
    np.testing.assert_allclose(tr.evaluate(0.5).vd, [1.0, 0.0], atol=1e-14)
    out = tmp_path / "back.csv"
    tr.to_file(out)
    again = CsvTrajectory.from_file(out)
    np.testing.assert_array_equal(again.velocities, tr.velocities)
    assert tr.to_dict()["velocities"] == [[2.5, -0.5], [1.0, 0.0], [-0.4, 0.3]]


@pytest.mark.parametrize("header, message", [
    ("t,a,b,qd_a", "velocity columns must be given for every joint or none; missing 'qd_b'"),
    ("t,a,b,qd_c", "velocity column 'qd_c' names no position column (joints: a, b)"),
])
def test_csv_velocity_column_errors(tmp_path, header, message):
    path = tmp_path / "ref.csv"
    path.write_text(header + "\n0,0,0,0\n1,1,1,1\n")
    with raises_exactly(TrajectoryError, f"trajectory CSV '{path}', row 1: {message}"):
        CsvTrajectory.from_file(path)


def test_csv_not_a_knot_leaves_the_ends_free(tmp_path):
    path = tmp_path / "ref.csv"
    ts = np.array([0.0, 0.5, 1.0, 1.5, 2.0])
    path.write_text("t,a\n" + "".join(f"{float(t)!r},{2.5 * float(t)!r}\n" for t in ts))  # a ramp at 2.5 rad/s
    np.testing.assert_allclose(CsvTrajectory.from_file(path, end="not-a-knot").evaluate(0.0).vd, [2.5], atol=1e-12)
    np.testing.assert_array_equal(CsvTrajectory.from_file(path).evaluate(0.0).vd, [0.0])
