"""Tests of afcontrol.metrics: closed forms on synthetic results, windows, R², serialization, messages."""

from __future__ import annotations

import dataclasses
import json
import math
import os
import subprocess
import sys
import warnings

import numpy as np
import pytest
from conftest import margin

from afcontrol.errors import ConfigError, DimensionError
from afcontrol.metrics import (
    Metrics,
    compute_metrics,
    metrics_json,
    metrics_table,
    r2_score,
    tracking_error,
    window_rms,
)
from afcontrol.simulation import Result

H = 1e-3  # Control period of the synthetic results, s.
M = 250  # Samples per half period of the test sine: ω = π / (M H) = 4π rad/s.
K = 2000  # Logged rows: 8 half periods, t = 0 .. 1.999 s.
OMEGA = math.pi / (M * H)
A1, A2 = 0.3, 0.05  # Amplitudes, rad.


def make_result(t, *, e=None, q=None, q_d=None, tau=None, f=None, diagnostics=None, dt_control=H, log_every=1,
                controller="pd_gravity", metadata=None) -> Result:
    """A Result with the given arrays (K, n); the others are zeros. ``e`` sets q = e, q_d = 0."""
    t = np.asarray(t, dtype=float)
    ref = next(x for x in (e, q, tau, f) if x is not None)
    zeros = np.zeros_like(np.asarray(ref, dtype=float))
    if e is not None:
        q, q_d = np.asarray(e, dtype=float), zeros
    meta = {"timing": {"dt_control": dt_control, "log_every": log_every}, "controller": {"name": controller},
            "wall_time": 0.25, "real_time_factor": 8.0}
    meta.update(metadata or {})
    return Result(t=t, q=zeros if q is None else q, v=zeros, a=zeros, q_d=zeros if q_d is None else q_d,
                  v_d=zeros, a_d=zeros, tau=zeros if tau is None else tau, tau_d=zeros,
                  f=zeros if f is None else f, diagnostics=diagnostics or {},
                  joint_names=tuple(f"j{k + 1}" for k in range(zeros.shape[1])), metadata=meta)


def sine_result(**kwargs) -> Result:
    """e1 = A1 sin(ωt), e2 = A2 sin(2ωt) on K rows spaced H."""
    t = np.arange(K) * H
    e = np.column_stack([A1 * np.sin(OMEGA * t), A2 * np.sin(2 * OMEGA * t)])
    return make_result(t, e=e, **kwargs)


def rectangle_iae(amplitude: float, samples_per_half_period: int, rows: int, h: float) -> float:
    """Σ_k |A sin(πk/m)| h over whole half periods: (rows/m) A h cot(π/(2m))."""
    m = samples_per_half_period
    return rows / m * amplitude * h / math.tan(math.pi / (2 * m))


# ---------------------------------------------------------------- tracking error closed forms


def test_sine_error_rms_max_iae_match_closed_forms():
    m = compute_metrics(sine_result())
    # Whole periods: the sampled mean of sin² is exactly 1/2.
    np.testing.assert_allclose(m.rms_error, [A1 / math.sqrt(2), A2 / math.sqrt(2)], rtol=1e-12)
    # Joint 1's peak (k = M/2) is a sample; joint 2's (k = M/4 = 62.5) falls between two samples.
    assert m.max_error[0] == pytest.approx(A1, rel=1e-12)
    assert m.max_error[1] == pytest.approx(A2 * np.abs(np.sin(2 * OMEGA * np.arange(K) * H)).max(), rel=1e-12)
    assert m.max_error[1] == pytest.approx(A2, rel=1e-4)  # nearest sample is π/250 rad from the peak
    expected = [rectangle_iae(A1, M, K, H), rectangle_iae(A2, M // 2, K, H)]
    np.testing.assert_allclose(m.iae, expected, rtol=1e-12)
    # ... and tends to the integral 2A/π · T, T = K H: cot(x)·x = 1 − x²/3 + ..., x = π/(2m).
    integral = np.array([2 * A1 / math.pi * K * H, 2 * A2 / math.pi * K * H])
    np.testing.assert_allclose(m.iae / integral, 1 - (math.pi / (2 * np.array([M, M // 2]))) ** 2 / 3, rtol=1e-8)


def test_default_window_is_second_half_of_the_run():
    t = np.arange(K) * H
    c1, c2 = np.array([0.4, -0.2]), np.array([-0.01, 0.003])
    e = np.where((t < 1.0)[:, None], c1, c2)
    m = compute_metrics(make_result(t, e=e))
    T = t[-1]
    assert m.window == pytest.approx((T / 2, T))
    # Rows with t >= 0.9995 s: exactly the K/2 rows of the second half, where e = c2.
    np.testing.assert_allclose(m.rms_error_window, np.abs(c2), rtol=1e-12)
    np.testing.assert_allclose(m.max_error_window, np.abs(c2), rtol=1e-12)
    np.testing.assert_allclose(m.rms_error, np.sqrt((c1**2 + c2**2) / 2), rtol=1e-12)
    np.testing.assert_allclose(m.max_error, np.abs(c1), rtol=1e-12)


def test_explicit_window_and_window_rms_select_rows_inclusively():
    res = sine_result()
    # Rows k = 500 .. 999 (t = 0.5 .. 0.999 s): one whole period of joint 1, two of joint 2.
    m = compute_metrics(res, window=(0.5, 0.9995))
    np.testing.assert_allclose(m.rms_error_window, [A1 / math.sqrt(2), A2 / math.sqrt(2)], rtol=1e-12)
    np.testing.assert_allclose(window_rms(res, 0.5, 0.9995), m.rms_error_window, rtol=0, atol=0)
    # Both ends inclusive: [0.25, 0.25] hits the single row t = 0.25 s, e1 = A1 sin(π) = 0... use 0.125 s.
    one = window_rms(res, 0.125 - 1e-9, 0.125 + 1e-9)
    np.testing.assert_allclose(one, [A1 * math.sin(OMEGA * 0.125), A2 * abs(math.sin(2 * OMEGA * 0.125))],
                               atol=1e-15)
    # A window reaching the end of the last hold interval (t_K−1 + dt_log = 2 s) is accepted.
    assert compute_metrics(res, window=(1.0, 2.0)).window == (1.0, 2.0)


def test_iae_uses_logged_spacing_with_decimation():
    t = np.arange(100) * 4 * H  # log_every = 4 at dt_control = H
    e = np.tile([0.02, -0.5], (100, 1))
    m = compute_metrics(make_result(t, e=e, log_every=4))
    assert m.dt_log == pytest.approx(4 * H, rel=1e-15)
    np.testing.assert_allclose(m.iae, [100 * 0.02 * 4 * H, 100 * 0.5 * 4 * H], rtol=1e-12)


def test_iae_without_timing_metadata_uses_row_spacing():
    t = np.arange(50) * 0.01
    res = make_result(t, e=np.ones((50, 1)))
    res = dataclasses.replace(res, metadata={})
    m = compute_metrics(res)
    assert m.dt_log == pytest.approx(0.01, rel=1e-12)
    assert m.iae[0] == pytest.approx(0.5, rel=1e-12)
    assert m.controller == "unknown" and math.isnan(m.wall_time) and math.isnan(m.real_time_factor)


def test_diagnostics_error_takes_precedence_over_q_minus_qd():
    # A continuous joint one turn ahead of its reference: q − q_d = 2π, the wrapped error is 1 mrad.
    t = np.arange(10) * H
    q = np.full((10, 1), 2 * math.pi + 1e-3)
    res = make_result(t, q=q, q_d=np.zeros((10, 1)), diagnostics={"e": np.full((10, 1), 1e-3)})
    np.testing.assert_allclose(tracking_error(res), 1e-3, rtol=0, atol=0)
    assert compute_metrics(res).rms_error[0] == pytest.approx(1e-3, rel=1e-12)
    no_diag = dataclasses.replace(res, diagnostics={})
    assert compute_metrics(no_diag).rms_error[0] == pytest.approx(2 * math.pi + 1e-3, rel=1e-12)


# ---------------------------------------------------------------- torque and chattering


@pytest.mark.parametrize("log_every", [1, 5])
def test_square_wave_torque_chattering_and_total_variation(log_every):
    rows = 1001
    k = np.arange(rows)
    c1, c2 = 3.0, 0.5
    tau1 = np.where((k // 10) % 2 == 0, c1, -c1)  # switches every 10 rows: 100 jumps of 2 c1
    tau2 = np.where(k % 2 == 0, c2, -c2)  # switches every row: 1000 jumps of 2 c2
    tau = np.column_stack([tau1, tau2])
    res = make_result(k * H * log_every, tau=tau, log_every=log_every)
    m = compute_metrics(res)
    np.testing.assert_allclose(m.total_variation, [100 * 2 * c1, 1000 * 2 * c2], rtol=1e-12)
    np.testing.assert_allclose(m.chattering, [200 * c1 / (1000 * log_every), 2 * c2 / log_every], rtol=1e-12)
    np.testing.assert_allclose(m.rms_torque, [c1, c2], rtol=1e-12)
    np.testing.assert_allclose(m.peak_torque, [c1, c2], rtol=1e-12)


def test_sine_torque_rms_and_peak():
    t = np.arange(K) * H
    tau = np.column_stack([7.0 * np.sin(OMEGA * t), -2.0 + 0 * t])
    m = compute_metrics(make_result(t, tau=tau))
    np.testing.assert_allclose(m.rms_torque, [7.0 / math.sqrt(2), 2.0], rtol=1e-12)
    np.testing.assert_allclose(m.peak_torque, [7.0, 2.0], rtol=1e-12)
    # Constant torque: no variation at all.
    assert m.total_variation[1] == 0.0 and m.chattering[1] == 0.0


def test_single_row_result():
    m = compute_metrics(make_result([0.0], e=[[0.1, -0.2]], tau=[[1.0, 2.0]]))
    np.testing.assert_allclose(m.rms_error_window, [0.1, 0.2], rtol=1e-15)
    np.testing.assert_allclose(m.total_variation, [0.0, 0.0])
    assert np.isnan(m.chattering).all()
    assert m.to_dict()["chattering"] == [None, None]


# ---------------------------------------------------------------- R² of the estimate


def adaptive_result(fhat_of_f) -> Result:
    """f = (2 sin ωt, 0.5 sin 2ωt); f̂ = fhat_of_f(f); diagnostics as the adaptive controller's."""
    t = np.arange(K) * H
    f = np.column_stack([2.0 * np.sin(OMEGA * t), 0.5 * np.sin(2 * OMEGA * t)])
    diags = {"e": np.zeros_like(f), "fhat": fhat_of_f(f), "theta1_norm": np.ones(K), "theta2_norm": np.ones(K)}
    return make_result(t, f=f, diagnostics=diags, controller="adaptive_fuzzy")


def test_r2_of_perfect_estimate_is_one():
    m = compute_metrics(adaptive_result(lambda f: f.copy()))
    np.testing.assert_array_equal(m.r2_window, [1.0, 1.0])


def test_r2_of_the_window_mean_is_zero():
    half = slice(K // 2, K)  # the default window's rows
    m = compute_metrics(adaptive_result(lambda f: np.broadcast_to(f[half].mean(axis=0), f.shape).copy()))
    np.testing.assert_allclose(m.r2_window, [0.0, 0.0], atol=1e-14)


@pytest.mark.parametrize(("a", "b"), [(0.8, 0.0), (1.2, 0.1), (0.0, 0.0), (0.5, -0.3)])
def test_r2_of_linear_mismatch_matches_closed_form(a, b):
    # f = A sin over whole periods (zero mean, Σf² = m A²/2):  R² = 1 − (1 − a)² − 2 b² / A².
    m = compute_metrics(adaptive_result(lambda f: a * f + b))
    expected = [1 - (1 - a) ** 2 - 2 * b**2 / 2.0**2, 1 - (1 - a) ** 2 - 2 * b**2 / 0.5**2]
    np.testing.assert_allclose(m.r2_window, expected, rtol=1e-12, atol=1e-13)


def test_r2_only_uses_the_window():
    # f̂ is wrong in the first half only: the default window sees a perfect estimate.
    first_half = (np.arange(K) < K // 2)[:, None]
    m = compute_metrics(adaptive_result(lambda f: np.where(first_half, -f, f)))
    np.testing.assert_array_equal(m.r2_window, [1.0, 1.0])
    whole = compute_metrics(adaptive_result(lambda f: np.where(first_half, -f, f)), window=(0, 1.999))
    # Half the rows have residual (2f)²: R² = 1 − (4 · Σf²/2) / Σf² = −1.
    np.testing.assert_allclose(whole.r2_window, [-1.0, -1.0], rtol=1e-12)


def test_r2_score_function():
    y = np.array([1.0, 2.0, 3.0, 4.0])
    assert r2_score(y, y) == 1.0
    assert r2_score(y, np.full(4, 2.5)) == 0.0
    # Σ(y − ŷ)² = 4 · 0.25 = 1, Σ(y − ȳ)² = 5.
    assert r2_score(y, y + 0.5) == pytest.approx(1 - 1 / 5, rel=1e-15)
    np.testing.assert_allclose(r2_score(np.column_stack([y, -y]), np.column_stack([y, -y + 0.5])), [1.0, 0.8])
    # Constant truth: exact prediction → 1, anything else → NaN; non-finite data → NaN.
    c = np.full(5, 0.1 + 0.2)  # a constant whose mean is not exactly representable
    assert r2_score(c, c) == 1.0
    assert math.isnan(r2_score(c, c + 1e-3))
    assert math.isnan(r2_score(np.array([1.0, np.nan]), np.array([1.0, 2.0])))


def test_r2_score_messages():
    with pytest.raises(DimensionError) as err:
        r2_score(np.zeros(3), np.zeros(4))
    assert str(err.value) == "r2_score expects y_true and y_pred of the same shape, got (3,) and (4,)"
    with pytest.raises(DimensionError) as err:
        r2_score(np.zeros(0), np.zeros(0))
    assert str(err.value) == "r2_score needs at least one sample, got shape (0,)"
    with pytest.raises(DimensionError) as err:
        r2_score(np.zeros((2, 2, 2)), np.zeros((2, 2, 2)))
    assert str(err.value) == "r2_score expects arrays of shape (m,) or (m, n), got (2, 2, 2)"


def test_constant_truth_in_window_gives_nan_and_json_null():
    t = np.arange(100) * H
    f = np.column_stack([np.full(100, 1.5), np.linspace(0, 1, 100)])
    res = make_result(t, f=f, diagnostics={"fhat": f + [0.1, 0.0]}, controller="adaptive_fuzzy")
    m = compute_metrics(res)
    assert math.isnan(m.r2_window[0]) and m.r2_window[1] == 1.0
    assert m.to_dict()["r2_window"] == [None, 1.0]


def test_non_adaptive_result_has_no_r2():
    m = compute_metrics(sine_result())
    assert m.r2_window is None
    assert m.to_dict()["r2_window"] is None


# ---------------------------------------------------------------- dataclass, table, JSON


def test_metrics_is_frozen_and_read_only():
    m = compute_metrics(sine_result())
    with pytest.raises(dataclasses.FrozenInstanceError):
        m.rms_error = np.zeros(2)
    with pytest.raises(ValueError):
        m.rms_error[0] = 0.0
    assert m.n == 2 and m.joint_names == ("j1", "j2")


def test_metadata_fields_are_copied():
    m = compute_metrics(sine_result(controller="robust"))
    assert (m.controller, m.wall_time, m.real_time_factor, m.success, m.message) == (
        "robust", 0.25, 8.0, True, "completed")
    failed = dataclasses.replace(sine_result(), success=False, message="simulation diverged at t = 1 s")
    d = compute_metrics(failed).to_dict()
    assert d["success"] is False and d["message"] == "simulation diverged at t = 1 s"


def test_json_is_strict_and_has_no_nan():
    rows = {"adaptive": compute_metrics(adaptive_result(lambda f: 0.9 * f)),
            "pd": compute_metrics(make_result([0.0], e=[[0.1, 0.2]])),  # NaN chattering
            "rtf inf": compute_metrics(sine_result(metadata={"real_time_factor": float("inf")}))}
    data = metrics_json(rows)
    text = json.dumps(data, allow_nan=False)  # raises on NaN or inf
    back = json.loads(text)
    assert list(back) == ["adaptive", "pd", "rtf inf"]
    assert back["pd"]["chattering"] == [None, None]
    assert back["rtf inf"]["real_time_factor"] is None
    np.testing.assert_allclose(back["adaptive"]["r2_window"], [0.99, 0.99], rtol=1e-12)
    assert back["adaptive"]["rms_error"] == [0.0, 0.0]
    assert set(back["adaptive"]) >= {"rms_error", "max_error", "rms_error_window", "max_error_window", "iae",
                                     "rms_torque", "peak_torque", "chattering", "total_variation", "r2_window",
                                     "wall_time", "real_time_factor", "success", "message", "controller",
                                     "joint_names", "window"}
    assert all(isinstance(x, float) for x in back["adaptive"]["iae"])


def test_metrics_table_layout_and_values():
    rows = {"AF | 20 %": compute_metrics(adaptive_result(lambda f: 0.9 * f)),
            "robust": compute_metrics(sine_result(controller="robust"))}
    text = metrics_table(rows)
    lines = text.splitlines()
    assert text.endswith("\n")
    assert lines[0] == ("| run | joint | RMS e, window (rad) | max abs e, window (rad) | RMS τ (N·m) "
                        "| chattering (N·m/step) | R² of f̂, window | status |")
    assert lines[1] == "|:---|:---|---:|---:|---:|---:|---:|:---|"
    assert len(lines) == 2 + 2 + 2  # one line per (run, joint)
    assert lines[2] == "| AF \\| 20 % | j1 | 0.000e+00 | 0.000e+00 | 0 | 0 | 0.9900 | completed |"
    rms = A1 / math.sqrt(2)
    # a 0.3 rad error around a reference that does not move does not track
    assert lines[4] == f"| robust | j1 | {rms:.3e} | {A1:.3e} | 0 | 0 | n/a | completed, NOT TRACKING |"
    custom = metrics_table(rows, fields=("iae",)).splitlines()
    assert custom[0] == "| run | joint | IAE (rad·s) | status |"
    assert custom[4] == f"| robust | j1 | {rectangle_iae(A1, M, K, H):.3e} | completed, NOT TRACKING |"


def test_metrics_table_and_json_messages():
    m = compute_metrics(sine_result())
    with pytest.raises(ConfigError) as err:
        metrics_table({"a": m}, fields=("rms_error", "speed"))
    assert str(err.value).startswith("unknown metrics field(s) 'speed'; choose from rms_error, max_error, ")
    with pytest.raises(ConfigError) as err:
        metrics_table({})
    assert str(err.value) == "expected a non-empty dict {label: Metrics}"
    with pytest.raises(ConfigError) as err:
        metrics_json({"a": {"rms_error": 1.0}})
    assert str(err.value) == "row 'a' is a dict, expected Metrics"


# ---------------------------------------------------------------- bad input


@pytest.mark.parametrize(("window", "message"), [
    ((1.0, 1.0), "window must have t0 < t1, got (1, 1) s"),
    ((1.5, 0.5), "window must have t0 < t1, got (1.5, 0.5) s"),
    ((0.5, 3.0), "window (0.5, 3) s is not within the run, which covers [0, 2] s"),
    ((-0.1, 1.0), "window (-0.1, 1) s is not within the run, which covers [0, 2] s"),
    ((2.5, 3.0), "window (2.5, 3) s is not within the run, which covers [0, 2] s"),
    ((0.0, math.inf), "window must be a pair (t0, t1) of finite times in s, got (0, inf)"),
    ((1.0,), "window must be a pair (t0, t1) of times in s, got (1.0,)"),
    ("ab", "window must be a pair (t0, t1) of times in s, got 'ab'"),
])
def test_bad_windows_raise_exact_messages(window, message):
    res = sine_result()
    with pytest.raises(ConfigError) as err:
        compute_metrics(res, window=window)
    assert str(err.value) == message
    if len(window) == 2 and not isinstance(window, str):
        with pytest.raises(ConfigError) as err:
            window_rms(res, *window)
        assert str(err.value) == message


def test_window_between_logged_rows_raises():
    res = make_result(np.arange(11) * 0.1, e=np.ones((11, 1)), dt_control=0.1)
    with pytest.raises(ConfigError) as err:
        compute_metrics(res, window=(0.31, 0.39))
    assert str(err.value) == "window (0.31, 0.39) s contains no logged row (rows every 0.1 s)"


def test_empty_and_malformed_results_raise():
    empty = make_result(np.zeros(0), e=np.zeros((0, 2)))
    for call in (lambda: compute_metrics(empty), lambda: window_rms(empty, 0.0, 1.0)):
        with pytest.raises(ConfigError) as err:
            call()
        assert str(err.value) == "the result is empty (no logged rows)"
    bad = make_result(np.arange(5) * H, e=np.zeros((5, 2)), diagnostics={"e": np.zeros((5, 3))})
    with pytest.raises(DimensionError) as err:
        compute_metrics(bad)
    assert str(err.value) == "result.diagnostics['e'] must have shape (5, 2), got (5, 3)"
    bad_tau = dataclasses.replace(make_result(np.arange(5) * H, e=np.zeros((5, 2))), tau=np.zeros((4, 2)))
    with pytest.raises(DimensionError) as err:
        compute_metrics(bad_tau)
    assert str(err.value) == "result.tau must have shape (5, 2), got (4, 2)"


# ---------------------------------------------------------------- a real run, and the import graph


@pytest.fixture(scope="module")
def adaptive_run():
    import afcontrol
    from afcontrol.controllers import make_controller
    from afcontrol.plant import PaperDisturbance, Plant, ScaleError
    from afcontrol.simulation import Timing, simulate
    from afcontrol.trajectories import PaperTrajectory

    robot = afcontrol.load_robot("urdf/two_link.urdf")
    plant = Plant(robot, error=ScaleError(0.2), disturbance=PaperDisturbance())
    return simulate(robot, plant, make_controller("adaptive_fuzzy", robot, 1e-3), PaperTrajectory(),
                    Timing(1.0, 1e-3, log_every=2), progress=False)


def test_metrics_of_a_simulated_adaptive_run(adaptive_run):
    res = adaptive_run
    m = compute_metrics(res)
    e = res.diagnostics["e"]
    assert m.controller == "adaptive_fuzzy" and m.success and m.joint_names == res.joint_names
    assert m.window == pytest.approx((res.t[-1] / 2, res.t[-1]))
    assert m.dt_log == pytest.approx(2e-3, rel=1e-15)
    np.testing.assert_allclose(m.iae, np.abs(e).sum(axis=0) * 2e-3, rtol=1e-12)
    np.testing.assert_allclose(m.rms_error_window, window_rms(res, *m.window), rtol=0, atol=0)
    mask = res.t >= res.t[-1] / 2 - 1e-12
    np.testing.assert_allclose(m.r2_window, r2_score(res.f[mask], res.diagnostics["fhat"][mask]), rtol=1e-12)
    np.testing.assert_allclose(m.chattering, np.abs(np.diff(res.tau, axis=0)).mean(axis=0) / 2, rtol=1e-12)
    assert m.wall_time == res.metadata["wall_time"] and m.real_time_factor == res.metadata["real_time_factor"]
    json.dumps(m.to_dict(), allow_nan=False)


def test_importing_metrics_does_not_import_matplotlib():
    code = ("import sys, afcontrol.metrics, afcontrol.plots; "
            "print(sorted(m for m in sys.modules if m.split('.')[0] == 'matplotlib'))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


def test_metrics_compile_no_numba_kernel_on_a_fresh_cache(tmp_path):
    # a fresh numba cache is a user's first run: every kernel compiled there costs seconds (the applied-torque
    # peak was a numba kernel); the saturated result checks that the torque limits path runs too
    code = ("import numpy as np; from numba.core import event; from afcontrol.metrics import compute_metrics; "
            "from afcontrol.simulation import Result; seen = []\n"
            "class L(event.Listener):\n"
            "    def on_start(self, ev): seen.append(ev.data['dispatcher'].py_func.__qualname__)\n"
            "    def on_end(self, ev): pass\n"
            "event.register('numba:compile', L())\n"
            "t = np.arange(100) * 1e-3; z = np.zeros((100, 2)); tau = np.column_stack([np.arange(100.0), -t])\n"
            "r = Result(t=t, q=z, v=z, a=z, q_d=z, v_d=z, a_d=z, tau=tau, tau_d=z, f=z, diagnostics={}, "
            "joint_names=('j1', 'j2'), metadata={'timing': {'dt_control': 1e-3, 'log_every': 1}, "
            "'plant': {'torque_limit': [50.0, 0.0]}})\n"
            "m = compute_metrics(r); print(m.peak_applied_torque.tolist(), m.flags, seen)")
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path)}
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, env=env,
                         timeout=margin(120))
    assert out.stdout.strip() == "[50.0, 0.099] ('saturated',) []"


def test_metrics_class_is_exported():
    assert isinstance(compute_metrics(sine_result()), Metrics)


# ---------------------------------------------------------------- status: diverged, saturated, not tracking


def test_saturated_fraction_and_applied_peak_are_exact_counts():
    # τ1 = k − 1000 on rows k = 0..1999 (−1000 .. 999 N·m), τ2 = 0; limits 250 and 1 N·m
    t = np.arange(K) * H
    tau = np.column_stack([np.arange(K) - 1000.0, np.zeros(K)])
    q_d = np.column_stack([np.sin(OMEGA * t), np.sin(OMEGA * t)])
    res = make_result(t, q=q_d, q_d=q_d, tau=tau, metadata={"plant": {"torque_limit": [250.0, 1.0]}})
    m = compute_metrics(res)
    # |τ1| > 250: −1000..−251 (750 rows) and 251..999 (749 rows)
    assert m.saturated_fraction.tolist() == [1499 / K, 0.0]
    assert m.peak_applied_torque.tolist() == [250.0, 0.0] and m.peak_torque.tolist() == [1000.0, 0.0]
    assert (m.status, m.flags, m.label) == ("completed", ("saturated",), "completed, SATURATED")
    assert m.summary_line() == ("completed; SATURATED: j1 75.0 % of steps (peak applied 250 N·m, commanded 1000 N·m)")
    d = m.to_dict()
    assert d["saturated_fraction"] == [1499 / K, 0.0] and d["flags"] == ["saturated"]
    assert d["summary"] == m.summary_line()
    # no limits in the metadata: nothing saturates, the applied torque is the command
    free = compute_metrics(make_result(t, q=q_d, q_d=q_d, tau=tau))
    assert free.flags == () and free.saturated_fraction.tolist() == [0.0, 0.0]
    assert free.peak_applied_torque.tolist() == [1000.0, 0.0] and free.label == "completed"


@pytest.mark.parametrize(("scale", "flagged"), [(0.4, False), (0.6, True)])
def test_not_tracking_when_the_window_error_exceeds_half_the_reference_amplitude(scale, flagged):
    # q_d = sin ωt (RMS amplitude 1/√2 over whole periods), e = scale · sin ωt: RMS e = scale/√2
    t = np.arange(K) * H
    q_d = np.column_stack([np.sin(OMEGA * t)])
    res = make_result(t, q=(1 + scale) * q_d, q_d=q_d)
    m = compute_metrics(res)
    np.testing.assert_allclose(m.reference_rms, [1 / math.sqrt(2)], rtol=1e-12)
    np.testing.assert_allclose(m.rms_error_window, [scale / math.sqrt(2)], rtol=1e-12)
    assert (m.flags, m.not_tracking) == ((("not tracking",), ("j1",)) if flagged else ((), ()))
    if flagged:
        assert m.summary_line() == "completed; NOT TRACKING: j1 window RMS e 0.424 rad > 0.5 × reference RMS 0.707 rad"
        assert m.label == "completed, NOT TRACKING"


def test_a_growing_error_is_not_tracking_even_below_half_the_amplitude():
    # e = 1e-3 · exp(t · ln(100) / 2 s): 100× larger at the end, RMS over the window far below 0.5 · 0.707
    t = np.arange(K) * H
    q_d = np.column_stack([np.sin(OMEGA * t)])
    e = 1e-3 * np.exp(t * math.log(100.0) / 2.0)[:, None]
    m = compute_metrics(make_result(t, q=q_d + e, q_d=q_d))
    assert m.rms_error_window[0] < 0.5 * m.reference_rms[0]
    assert m.rms_error_end[0] > 10 * m.rms_error_start[0] and m.rms_error_end[0] > 0.1 * m.reference_rms[0]
    assert m.flags == ("not tracking",)
    assert m.summary_line() == (f"completed; NOT TRACKING: j1 RMS e grew from {m.rms_error_start[0]:.3g} to "
                                f"{m.rms_error_end[0]:.3g} rad (first to last tenth of the run)")
    # the same growth ending below a tenth of the reference scale is no flag
    small = compute_metrics(make_result(t, q=q_d + 0.5 * e, q_d=q_d))
    assert small.rms_error_end[0] < 0.1 * small.reference_rms[0] and small.flags == ()


def test_a_diverged_run_has_no_window_metrics_and_is_marked_in_tables():
    t = np.arange(K) * H
    q_d = np.column_stack([np.sin(OMEGA * t), np.sin(OMEGA * t)])
    failed = dataclasses.replace(make_result(t, q=q_d, q_d=q_d), success=False,
                                 message="simulation diverged at t = 1.9990 s")
    m = compute_metrics(failed, window=(5.0, 10.0))  # beyond the rows: no error, the run was to cover it
    assert (m.status, m.flags, m.label, m.rows) == ("diverged", (), "FAILED (diverged)", K)
    assert m.rms_error_window is None and m.max_error_window is None and m.r2_window is None
    assert m.summary_line() == "FAILED: simulation diverged at t = 1.9990 s (kept 2000 rows)"
    d = m.to_dict()
    assert (d["rms_error_window"], d["max_error_window"], d["status"]) == (None, None, "diverged")
    ok = compute_metrics(make_result(t, q=q_d, q_d=q_d))
    lines = metrics_table({"bad": m, "good": ok}).splitlines()
    assert lines[2] == "| bad | j1 | – | – | – | – | – | FAILED (diverged) |"
    assert lines[4] == "| good | j1 | 0.000e+00 | 0.000e+00 | 0 | 0 | n/a | completed |"
    with pytest.raises(ConfigError):  # a malformed window is still an error
        compute_metrics(failed, window=(2.0, 1.0))


def test_events_of_the_plant_are_in_the_summary_line():
    t = np.arange(K) * H
    q_d = np.column_stack([np.sin(OMEGA * t)])
    m = compute_metrics(make_result(t, q=q_d, q_d=q_d, metadata={"events": ["payload of 1 kg attached to 'link2' "
                                                                            "at t = 1.000 s"]}))
    assert m.summary_line() == "completed; events: payload of 1 kg attached to 'link2' at t = 1.000 s"
    assert m.to_dict()["events"] == ["payload of 1 kg attached to 'link2' at t = 1.000 s"]


def test_the_paper_cases_complete_without_flags_and_keep_their_numbers():
    from afcontrol.reproduce.paper import WINDOW, run_cases

    results = run_cases(echo=None)
    metrics = {k: compute_metrics(r, window=WINDOW) for k, r in results.items()}
    assert {k: m.label for k, m in metrics.items()} == {k: "completed" for k in results}
    readme = {"paper_afc_20": [1.21e-03, 4.72e-03], "paper_afc_50": [1.39e-02, 3.81e-02],
              "paper_afc_50_a500": [3.01e-03, 7.73e-03], "paper_robust_20": [3.00e-03, 5.39e-03],
              "paper_robust_50": [1.13e-02, 1.95e-02], "paper_robust_50_a200": [9.97e-03, 1.74e-02],
              "paper_ct_20": [1.40e-02, 2.53e-02], "paper_ct_50": [3.53e-02, 6.23e-02]}  # the README's table
    assert {k: [float(f"{x:.3g}") for x in m.rms_error_window] for k, m in metrics.items()} == readme


def test_the_p4_tiny_gain_case_does_not_track():
    from conftest import REPO

    from afcontrol.scenario import build, load_scenario, run_setup

    sc = load_scenario(REPO / "scripts" / "scenarios" / "paper_afc_20.toml",
                       overrides={"plant.error.p": 4.0, "controller.params.alpha": 1.0, "controller.params.beta": 1.0})
    m = compute_metrics(run_setup(build(sc), progress=False))
    assert m.status == "completed" and m.flags == ("not tracking",) and m.not_tracking == ("joint1", "joint2")
    assert m.rms_error_window[0] > 1.0  # rad, about 2.6 × the reference's RMS amplitude


def test_rms_of_huge_finite_values_is_finite_and_exact_without_a_warning():
    # a measurement noise of 1e300 rad: the squares overflow, the RMS must not (no inf, no RuntimeWarning)
    t = np.arange(K) * H
    q = np.zeros((K, 2))
    res = make_result(t, q=q)
    res = dataclasses.replace(res, q_measured=np.column_stack([np.where(np.arange(K) % 2, 3e300, -3e300),
                                                               np.full(K, 2.0)]),
                              v_measured=np.zeros((K, 2)), tau_applied=np.zeros((K, 2)))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        m = compute_metrics(res)
    np.testing.assert_allclose(m.measurement_error_q, [3e300, 2.0], rtol=1e-12)


# ---------------------------------------------------------------- start-up: peak torques and ringing


def startup_result(tau_applied=None) -> Result:
    """Closed-form start-up on K rows spaced H (t = 0 .. 1.999 s; start-up [0, 1] s, default window [~1, 2] s).

    e1 = a_m sin(ωt) on half period m (M rows each): a = 0.1, 0.06, 0.004, 0.02 in the start-up, then 0.001,
    so its lobes after the first peak at 0.06, 0.004, 0.02 against the band max(0.05 · 0.1, 0.001) = 0.005.
    e2 = 0.2 exp(−5t): one lobe, no crossing. τ1 = 40 N·m with −500 at row 10; τ2 = 10 N·m with 30 at row 20.
    """
    t = np.arange(K) * H
    amp = np.array([0.1, 0.06, 0.004, 0.02] + [0.001] * 4)[np.arange(K) // M]
    e = np.column_stack([amp * np.sin(OMEGA * t), 0.2 * np.exp(-5.0 * t)])
    tau = np.column_stack([np.full(K, 40.0), np.full(K, 10.0)])
    tau[10, 0], tau[20, 1] = -500.0, 30.0
    res = make_result(t, e=e, tau=tau)
    return res if tau_applied is None else dataclasses.replace(res, tau_applied=tau_applied)


def test_startup_peaks_ratio_and_overshoots_match_the_closed_form():
    m = compute_metrics(startup_result())
    assert m.startup == (0.0, 1.0)
    assert m.startup_peak_torque.tolist() == [500.0, 30.0]
    assert m.steady_peak_torque.tolist() == [40.0, 10.0]
    assert m.startup_torque_ratio.tolist() == [12.5, 3.0]
    np.testing.assert_allclose(m.ringing_band, [0.005, 0.01], rtol=1e-12)  # 5 % of 0.1 and of 0.2
    assert m.startup_overshoots.tolist() == [2.0, 0.0]  # 0.06 and 0.02 beyond 0.005; 0.004 within it
    assert m.ringing_joints() == [0] and m.flags == () and m.label == "completed"  # a note, not a flag
    assert m.summary_line() == ("completed; RINGING at start-up ([0, 1] s): j1 2 overshoots beyond 0.005 rad "
                                "(peak τ 500 N·m, 12.5× the window's)")
    assert m.startup_line() == ("start-up [0, 1] s: peak τ 500, 30 N·m vs 40, 10 N·m in the window (12.5×, 3×); "
                                "overshoots beyond the band 2, 0")
    d = m.to_dict()
    assert d["startup"] == [0.0, 1.0] and d["startup_overshoots"] == [2.0, 0.0]
    assert d["startup_torque_ratio"] == [12.5, 3.0]
    # a shorter start-up window holds the first lobe and one overshoot: no ringing
    short = compute_metrics(startup_result(), startup=0.5)
    assert short.startup == (0.0, 0.5) and short.startup_overshoots.tolist() == [1.0, 0.0]
    assert short.ringing_joints() == [] and short.summary_line() == "completed"


def test_startup_torque_is_the_actuators_when_there_is_one():
    applied = np.full((K, 2), 5.0)
    applied[3] = [-70.0, 9.0]
    m = compute_metrics(startup_result(tau_applied=applied))
    assert m.startup_peak_torque.tolist() == [70.0, 9.0] and m.steady_peak_torque.tolist() == [5.0, 5.0]
    assert m.peak_torque.tolist() == [500.0, 30.0]  # the command, as before


def test_startup_overshoots_function_and_the_steady_error_floor():
    from afcontrol.metrics import startup_overshoots

    e = np.array([[0.0], [1.0], [2.0], [-0.5], [0.0], [-0.7], [0.3], [-0.05]])  # lobes 2, -0.7, 0.3, -0.05
    assert startup_overshoots(e, [0.1]).tolist() == [2.0]
    assert startup_overshoots(e, [0.6]).tolist() == [1.0]
    assert startup_overshoots(np.zeros((4, 1)), [0.0]).tolist() == [0.0]
    # a sine tracking error of constant amplitude crosses zero but never beyond its own window level: no ringing
    m = compute_metrics(sine_result())
    assert m.startup_overshoots.tolist() == [0.0, 0.0]
    np.testing.assert_allclose(m.ringing_band, m.max_error_window, rtol=1e-12)


def test_startup_of_a_diverged_run_has_peaks_only():
    failed = dataclasses.replace(startup_result(), success=False, message="simulation diverged at t = 1.9990 s")
    m = compute_metrics(failed)
    assert m.startup_peak_torque.tolist() == [500.0, 30.0]
    assert m.steady_peak_torque is None and m.startup_overshoots is None and m.startup_torque_ratio is None
    assert m.startup_line() == "start-up [0, 1] s: peak τ 500, 30 N·m"


@pytest.mark.parametrize(("startup", "message"), [
    (0.0, "startup must be a positive finite time in s, got 0.0"),
    (math.nan, "startup must be a positive finite time in s, got nan"),
    ("x", "startup must be a time in s, got 'x'"),
    (2.5, "startup window [0, 2.5] s is not within the run, which covers [0, 2] s"),
])
def test_bad_startup_windows_raise_exact_messages(startup, message):
    with pytest.raises(ConfigError) as err:
        compute_metrics(startup_result(), startup=startup)
    assert str(err.value) == message


def test_startup_fields_in_the_table():
    from afcontrol.metrics import STARTUP_FIELDS

    lines = metrics_table({"run, start-up": compute_metrics(startup_result())}, fields=STARTUP_FIELDS).splitlines()
    assert lines[0] == ("| run | joint | peak abs τ, start-up (N·m) | peak abs τ, window (N·m) "
                        "| start-up / window peak τ | start-up overshoots | status |")
    assert lines[2] == "| run, start-up | j1 | 500 | 40 | 12.5 | 2 | completed |"
    assert lines[3] == "| run, start-up | j2 | 30 | 10 | 3 | 0 | completed |"
