"""Performance metrics of a run: tracking error, torque effort, chattering, estimate quality.

Metrics consume a :class:`~afcontrol.simulation.Result`; they never drive a
simulation. This module needs numpy (and the plant's sat(τ) kernel); never matplotlib.

Notation: the result logs K rows at times t_k (s) with the spacing
dt_log = dt_control · log_every (``metadata['timing']``); e_k ∈ Rⁿ is the
tracking error of the TRUE state (``diagnostics['e']`` when the controller
logged it, which is wrapped to (−π, π] on continuous joints, else q − q_d; with
a measurement model, whose controller saw the measured state, always q − q_d),
τ_k ∈ Rⁿ the commanded torque. Every metric is per joint, an array (n,):

    RMS(e)      = sqrt( (1/K) Σ_k e_k² )                     rad
    max |e|     = max_k |e_k|                                rad
    IAE         = Σ_k |e_k| dt_log   (rectangle rule)        rad·s
    RMS(τ)      = sqrt( (1/K) Σ_k τ_k² ),  peak = max_k |τ_k| N·m
    TV(τ)       = Σ_k |τ_{k+1} − τ_k|                        N·m
    chattering  = TV(τ) / ((K − 1) · log_every)              N·m per control step
    R²          = 1 − Σ(f − f̂)² / Σ(f − mean f)²             (window rows only)
    measurement = RMS_window(q_measured − q), RMS_window(v_measured − v)   rad, rad/s
                  (runs with a measurement model only; else None)

Start-up. The start-up window is the rows with t_k ≤ t_0 + S, S = ``startup``
(s; scenario key ``outputs.startup_window``, default :data:`STARTUP_WINDOW` =
1 s, or the whole run when it is shorter). With τ_a the torque reaching the
plant before its limit (``tau_applied`` with an actuation model, else the
command τ):

    startup_peak_torque  = max_{start-up} |τ_a|                  N·m
    steady_peak_torque   = max_{window} |τ_a|                    N·m
    startup_torque_ratio = startup_peak_torque / steady_peak_torque
    startup_overshoots   = #{lobes of e after the first whose peak |e| > b}

A lobe is a maximal run of start-up rows where e_i keeps one sign (rows with
e_i = 0 exactly are skipped); the first lobe is the initial error itself, every
later one is the error crossing zero and swinging back beyond the band
b_i = max(RINGING_BAND · max_{start-up} |e_i|, max_{window} |e_i|): 5 % of the
start-up's peak error (the classical settling band), and never below the
run's own steady-state error (the tracking error of the window, which crosses
zero with the reference, is not ringing). 0: the error returns without
crossing beyond the band; 1: one overshoot, then it settles; RINGING_OVERSHOOTS
(2) or more on a joint: it rings, and :meth:`Metrics.summary_line` says so.
The steady-state fields, the ratio and the count need the window (None for a
diverged run); the start-up peak is computed for every run.

Units are those of revolute joints; prismatic joints use m and N instead of
rad and N·m.

The window metrics use the rows with t0 ≤ t_k ≤ t1; the default window is the
second half of the run, [T/2, T], T the last logged time (precisely the upper
half of [t_0, T], the same when the run starts at t = 0).

Status. Every run gets one status, computed here and only here
(:attr:`Metrics.status`, :attr:`Metrics.flags`, :attr:`Metrics.label`); every
table and summary line shows it:

* ``"diverged"``: the run stopped early (``result.success`` is False: a state
  or torque that is not finite, or a runaway velocity). Its window metrics
  are not computed (None): the rows it kept say nothing about tracking.
* ``"completed"``: the run reached its end, possibly with flags:

  - ``"saturated"``: on some joint the commanded torque exceeded the plant's
    torque limit L (``metadata['plant']['torque_limit']``) on at least one
    logged row. Per joint: ``saturated_fraction`` = #{k : |τ_k| > L} / K and
    ``peak_applied_torque`` = max_k |sat(τ_k)| next to ``peak_torque`` =
    max_k |τ_k| (the command). Also computed for a diverged run.
  - ``"not tracking"``: on some joint j, with the reference's own RMS
    amplitude r_j = sqrt(mean_k (q_d,kj − mean_k q_d,kj)²) over the run and
    the scale s_j = max(r_j, TRACKING_FLOOR),

        RMS_window(e_j) > TRACKING_RATIO · s_j                (far from the reference), or
        RMS_end(e_j) > GROWTH_RATIO · RMS_start(e_j)  and
        RMS_end(e_j) > GROWTH_FLOOR · s_j                     (the error keeps growing),

    RMS_start / RMS_end over the first / last tenth of the logged rows
    (``rms_error_start``, ``rms_error_end``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from afcontrol.errors import ConfigError, DimensionError

#: Per-joint array fields of :class:`Metrics`, in display order.
ARRAY_FIELDS = ("rms_error", "max_error", "rms_error_window", "max_error_window", "iae", "rms_torque",
                "peak_torque", "chattering", "total_variation", "r2_window", "saturated_fraction",
                "peak_applied_torque", "reference_rms", "rms_error_start", "rms_error_end",
                "measurement_error_q", "measurement_error_v", "startup_peak_torque", "steady_peak_torque",
                "startup_torque_ratio", "startup_overshoots", "ringing_band")
#: Fields that describe the window; None for a diverged run.
WINDOW_FIELDS = ("rms_error_window", "max_error_window", "r2_window", "measurement_error_q", "measurement_error_v",
                 "steady_peak_torque", "startup_torque_ratio", "startup_overshoots", "ringing_band")
#: The start-up fields, in display order (``afcontrol compare``'s start-up table).
STARTUP_FIELDS = ("startup_peak_torque", "steady_peak_torque", "startup_torque_ratio", "startup_overshoots")

#: Run outcomes (:attr:`Metrics.status`).
COMPLETED, DIVERGED = "completed", "diverged"
#: Flags of a run (:attr:`Metrics.flags`), in this order.
SATURATED, NOT_TRACKING = "saturated", "not tracking"
#: Not tracking: window RMS error above this fraction of the reference's RMS amplitude.
TRACKING_RATIO = 0.5
#: Smallest reference scale s_j (rad, or m on prismatic joints): a joint held still is judged against it.
TRACKING_FLOOR = 0.01
#: Not tracking: RMS error over the last tenth above this multiple of that over the first tenth ...
GROWTH_RATIO = 10.0
#: ... and above this fraction of the reference scale.
GROWTH_FLOOR = 0.1
#: Share of the logged rows in RMS_start and RMS_end.
EDGE_SHARE = 0.1
#: Default start-up window S, s: the rows with t <= t_0 + S (the whole run when it is shorter).
STARTUP_WINDOW = 1.0
#: Ringing band: an overshoot counts beyond this fraction of the start-up's peak |e| (and the window's max |e|).
RINGING_BAND = 0.05
#: A joint with at least this many start-up overshoots rings (named in the summary line).
RINGING_OVERSHOOTS = 2

#: Column header and number format of each field in :func:`metrics_table`.
TABLE_COLUMNS = {
    "rms_error": ("RMS e (rad)", ".3e"),
    "max_error": ("max abs e (rad)", ".3e"),
    "rms_error_window": ("RMS e, window (rad)", ".3e"),
    "max_error_window": ("max abs e, window (rad)", ".3e"),
    "iae": ("IAE (rad·s)", ".3e"),
    "rms_torque": ("RMS τ (N·m)", ".4g"),
    "peak_torque": ("peak abs τ (N·m)", ".4g"),
    "chattering": ("chattering (N·m/step)", ".3g"),
    "total_variation": ("TV τ (N·m)", ".4g"),
    "r2_window": ("R² of f̂, window", ".4f"),
    "saturated_fraction": ("saturated steps", ".1%"),
    "peak_applied_torque": ("peak abs sat(τ) (N·m)", ".4g"),
    "reference_rms": ("reference RMS (rad)", ".3e"),
    "rms_error_start": ("RMS e, first tenth (rad)", ".3e"),
    "rms_error_end": ("RMS e, last tenth (rad)", ".3e"),
    "measurement_error_q": ("RMS q meas − q, window (rad)", ".3e"),
    "measurement_error_v": ("RMS v meas − v, window (rad/s)", ".3e"),
    "startup_peak_torque": ("peak abs τ, start-up (N·m)", ".4g"),
    "steady_peak_torque": ("peak abs τ, window (N·m)", ".4g"),
    "startup_torque_ratio": ("start-up / window peak τ", ".3g"),
    "startup_overshoots": ("start-up overshoots", ".0f"),
    "ringing_band": ("ringing band (rad)", ".3g"),
}

#: Fields shown by default in :func:`metrics_table`.
DEFAULT_TABLE_FIELDS = ("rms_error_window", "max_error_window", "rms_torque", "chattering", "r2_window")

_TIME_TOL = 1e-12  # s, same tolerance as Result.window


@dataclass(frozen=True, eq=False)
class Metrics:
    """Metrics of one run. Every array is (n,), one value per joint, read-only.

    Attributes:
        joint_names: n joint names.
        controller: Controller name (``metadata['controller']['name']``), or "unknown".
        window: (t0, t1) in s, the window actually used.
        dt_log: Logged row spacing dt_control · log_every, s (NaN if unknown).
        rms_error: RMS tracking error over the whole run, rad.
        max_error: max |e| over the whole run, rad.
        rms_error_window: RMS tracking error over the window, rad.
        max_error_window: max |e| over the window, rad.
        iae: ∫|e| dt over the whole run by the rectangle rule, rad·s.
        rms_torque: RMS of the commanded torque τ, N·m.
        peak_torque: max |τ|, N·m.
        chattering: Mean |Δτ| per control step, N·m. Computed from
            consecutive logged rows divided by log_every, so with log
            decimation (log_every > 1) it is approximate: switching faster
            than the logging is under-counted. NaN for a single-row run.
        total_variation: Σ|Δτ| over consecutive logged rows, N·m (a lower
            bound of the true total variation when log_every > 1).
        r2_window: R² of f̂ against the true f over the window (see
            :func:`r2_score`), or None when the run has no ``diagnostics['fhat']``
            (non-adaptive controllers).
        saturated_fraction: Share of the logged rows whose |τ| reaching the
            plant (the command, or with a measurement model the actuator's
            torque ``tau_applied``) exceeds its torque limit (0 where there is no limit).
        peak_applied_torque: max |sat(τ)| of that torque, N·m.
        reference_rms: The reference's RMS amplitude about its mean, rad.
        rms_error_start: RMS error over the first tenth of the rows, rad.
        rms_error_end: RMS error over the last tenth of the rows, rad.
        measurement_error_q: RMS of (measured − true) position over the
            window, rad; None without a measurement model (or diverged).
        measurement_error_v: RMS of (velocity estimate − true velocity) over the window, rad/s; None likewise.
        startup_peak_torque: max |τ_a| over the start-up window (τ_a: ``tau_applied``, else τ; before
            the plant's limit), N·m.
        steady_peak_torque: max |τ_a| over the window, N·m.
        startup_torque_ratio: startup_peak_torque / steady_peak_torque (NaN if both are 0, inf if only the window's).
        startup_overshoots: Overshoots of e beyond the ringing band in the start-up window (a count,
            as floats; see the module docstring).
        ringing_band: The band b of that count, rad.
        startup: (t0, t1) in s, the start-up window actually used.
        wall_time: Wall-clock time of the run, s (NaN if not recorded).
        real_time_factor: Simulated time / wall time (NaN if not recorded).
        success: False if the run diverged.
        message: The run's final message.
        status: :data:`COMPLETED` or :data:`DIVERGED` (see the module docstring).
        flags: Subset of (:data:`SATURATED`, :data:`NOT_TRACKING`), in that order.
        not_tracking: Names of the joints that do not track (empty unless flagged).
        rows: Number of logged rows K.
        events: What happened to the plant during the run (payloads attached), one line each.

    The window fields (:data:`WINDOW_FIELDS`) are None for a diverged run.
    """

    joint_names: tuple
    controller: str
    window: tuple
    dt_log: float
    rms_error: np.ndarray
    max_error: np.ndarray
    rms_error_window: np.ndarray
    max_error_window: np.ndarray
    iae: np.ndarray
    rms_torque: np.ndarray
    peak_torque: np.ndarray
    chattering: np.ndarray
    total_variation: np.ndarray
    r2_window: np.ndarray | None
    saturated_fraction: np.ndarray
    peak_applied_torque: np.ndarray
    reference_rms: np.ndarray
    rms_error_start: np.ndarray
    rms_error_end: np.ndarray
    measurement_error_q: np.ndarray | None
    measurement_error_v: np.ndarray | None
    startup_peak_torque: np.ndarray
    steady_peak_torque: np.ndarray | None
    startup_torque_ratio: np.ndarray | None
    startup_overshoots: np.ndarray | None
    ringing_band: np.ndarray | None
    startup: tuple
    wall_time: float
    real_time_factor: float
    success: bool
    message: str
    status: str
    flags: tuple
    not_tracking: tuple
    rows: int
    events: tuple

    def __post_init__(self):
        for name in ARRAY_FIELDS:
            value = getattr(self, name)
            if value is not None:
                arr = np.array(value, dtype=float)
                arr.setflags(write=False)
                object.__setattr__(self, name, arr)

    @property
    def n(self) -> int:
        """Number of joints."""
        return len(self.joint_names)

    @property
    def label(self) -> str:
        """The status in one cell: "completed", "completed, SATURATED, NOT TRACKING", "FAILED (diverged)"."""
        if self.status != COMPLETED:
            return f"FAILED ({self.status})"
        return ", ".join([COMPLETED] + [f.upper() for f in self.flags])

    def to_dict(self) -> dict:
        """Plain JSON-able data: lists and floats, NaN and ±inf replaced by None.

        Returns:
            ``{"status", "flags", "label", "summary", "not_tracking", "controller",
            "joint_names", "window", "dt_log", "rows", <array fields as lists
            of n floats or None>, "wall_time", "real_time_factor", "success",
            "message", "events"}``; ``r2_window`` is None for non-adaptive runs,
            every window field is None for a diverged run.
        """
        out = {"status": self.status, "flags": list(self.flags), "label": self.label,
               "summary": self.summary_line(), "not_tracking": list(self.not_tracking), "controller": self.controller,
               "joint_names": list(self.joint_names), "window": [_clean(x) for x in self.window],
               "dt_log": _clean(self.dt_log), "rows": int(self.rows), "startup": [_clean(x) for x in self.startup]}
        for name in ARRAY_FIELDS:
            value = getattr(self, name)
            out[name] = None if value is None else [_clean(x) for x in value]
        out.update(wall_time=_clean(self.wall_time), real_time_factor=_clean(self.real_time_factor),
                   success=bool(self.success), message=str(self.message), events=list(self.events))
        return out

    def summary_line(self) -> str:
        """The run's status in one line, with the evidence for each flag and the plant's events.

        E.g. ``completed``, ``FAILED: <message> (kept 2 rows)``, or
        ``completed; SATURATED: joint1 62.1 % of steps (peak applied 5 N·m,
        commanded 3208 N·m); NOT TRACKING: joint1 window RMS e 1.74 rad >
        0.5 × reference RMS 0.666 rad; RINGING at start-up ([0, 1] s): joint1
        2 overshoots beyond 0.000435 rad (peak τ 642.4 N·m, 13.7× the
        window's); events: payload of ...``.
        """
        parts = [COMPLETED if self.status == COMPLETED else failure_line(self.message, self.rows)]
        if SATURATED in self.flags:
            sat = [f"{name} {100 * x:.1f} % of steps (peak applied {a:.4g} N·m, commanded {c:.4g} N·m)"
                   for name, x, a, c in zip(self.joint_names, self.saturated_fraction, self.peak_applied_torque,
                                            self.peak_torque) if x > 0]
            parts.append("SATURATED: " + ", ".join(sat))
        if NOT_TRACKING in self.flags:
            why = []
            for j, name in enumerate(self.joint_names):
                if name not in self.not_tracking:
                    continue
                s = tracking_scale(self.reference_rms)[j]
                if self.rms_error_window[j] > TRACKING_RATIO * s:
                    why.append(f"{name} window RMS e {self.rms_error_window[j]:.3g} rad > {TRACKING_RATIO:g} × "
                               f"reference RMS {s:.3g} rad")
                else:
                    why.append(f"{name} RMS e grew from {self.rms_error_start[j]:.3g} to {self.rms_error_end[j]:.3g} "
                               f"rad (first to last tenth of the run)")
            parts.append("NOT TRACKING: " + ", ".join(why))
        rings = self.ringing_joints()
        if rings:
            t0, t1 = self.startup
            parts.append(f"RINGING at start-up ([{t0:g}, {t1:g}] s): " + ", ".join(
                f"{self.joint_names[j]} {self.startup_overshoots[j]:.0f} overshoots beyond {self.ringing_band[j]:.3g} "
                f"rad (peak τ {self.startup_peak_torque[j]:.4g} N·m, {self.startup_torque_ratio[j]:.3g}× the "
                f"window's)" for j in rings))
        if self.events:
            parts.append("events: " + ", ".join(self.events))
        return "; ".join(parts)

    def ringing_joints(self) -> list[int]:
        """Indices of the joints with at least :data:`RINGING_OVERSHOOTS` start-up overshoots (none if diverged)."""
        if self.startup_overshoots is None:
            return []
        return [j for j, k in enumerate(self.startup_overshoots) if k >= RINGING_OVERSHOOTS]

    def startup_line(self) -> str:
        """The start-up in one line: per joint peak |τ| start-up vs window, their ratio and the overshoots.

        E.g. ``start-up [0, 1] s: peak τ 593.7, 252.3 N·m vs 48.57, 18.94 N·m in the window (12.2×, 13.3×);
        overshoots beyond the band 0, 0``; a diverged run gives the start-up peaks only.
        """
        t0, t1 = self.startup
        peaks = ", ".join(f"{x:.4g}" for x in self.startup_peak_torque)
        if self.steady_peak_torque is None:
            return f"start-up [{t0:g}, {t1:g}] s: peak τ {peaks} N·m"
        steady = ", ".join(f"{x:.4g}" for x in self.steady_peak_torque)
        ratio = ", ".join(_fmt(x, ".3g") + "×" for x in self.startup_torque_ratio)
        count = ", ".join(f"{x:.0f}" for x in self.startup_overshoots)
        return (f"start-up [{t0:g}, {t1:g}] s: peak τ {peaks} N·m vs {steady} N·m in the window ({ratio}); "
                f"overshoots beyond the band {count}")

    def __repr__(self) -> str:
        rms = "None" if self.rms_error_window is None else \
            "[" + ", ".join(f"{x:.3g}" for x in self.rms_error_window) + "]"
        return (f"Metrics({self.controller}, n={self.n}, window=({self.window[0]:g}, {self.window[1]:g}) s, "
                f"rms_error_window={rms} rad, status={self.label!r})")


# ------------------------------------------------------------------------------------ public API


def tracking_error(result) -> np.ndarray:
    """The tracking error of a run.

    Args:
        result: A :class:`~afcontrol.simulation.Result` with K >= 1 rows.

    Returns:
        e (K, n), rad, of the true state: ``diagnostics['e']`` when the controller
        logged it (wrapped to (−π, π] on continuous joints) and saw the true
        state, else q − q_d (a run with a measurement model: its controller's e
        is the measured one).

    Raises:
        ConfigError: Empty result.
        DimensionError: Arrays whose shapes do not match (K, n).
    """
    if "e" in result.diagnostics and getattr(result, "q_measured", None) is None:
        return _joint_array(result, "diagnostics['e']", result.diagnostics["e"])
    q = _joint_array(result, "q", result.q)
    return q - _joint_array(result, "q_d", result.q_d)


def compute_metrics(result, window: tuple[float, float] | None = None, startup: float | None = None) -> Metrics:
    """Compute the metrics of a run.

    Args:
        result: A :class:`~afcontrol.simulation.Result` with K >= 1 rows.
        window: (t0, t1) in s for the window metrics; default the second half
            of the run, [T/2, T] with T the last logged time.
        startup: Length S of the start-up window [t_0, t_0 + S], s; default
            :data:`STARTUP_WINDOW` (or the whole run when it is shorter).

    Returns:
        A :class:`Metrics`.

    Raises:
        ConfigError: Empty result, or a window that is not a pair of finite
            times, has t0 >= t1, lies outside the run or holds no logged row;
            a start-up length that is not a positive time or exceeds the run.
        DimensionError: Arrays of the result with inconsistent shapes.
    """
    e = tracking_error(result)
    completed = bool(result.success)
    mask, win = _window_mask(result, window, within=completed)
    tau = _joint_array(result, "tau", result.tau)
    q_d = _joint_array(result, "q_d", result.q_d)
    dt_log = _dt_log(result)
    log_every = _log_every(result)
    K, n = e.shape

    abs_e = np.abs(e)
    dtau = np.abs(np.diff(tau, axis=0))
    tv = dtau.sum(axis=0)
    if tau.shape[0] >= 2:
        chattering = tv / ((tau.shape[0] - 1) * log_every)
    else:
        chattering = np.full(tau.shape[1], np.nan)

    rms_window = max_window = r2 = meas_q = meas_v = None
    if completed:
        if getattr(result, "q_measured", None) is not None:
            meas_q = _rms((_joint_array(result, "q_measured", result.q_measured) - result.q)[mask])
            meas_v = _rms((_joint_array(result, "v_measured", result.v_measured) - result.v)[mask])
        ew = e[mask]
        rms_window, max_window = _rms(ew), np.abs(ew).max(axis=0)
        fhat = result.diagnostics.get("fhat")
        if fhat is not None:
            fhat = _joint_array(result, "diagnostics['fhat']", fhat)
            f = _joint_array(result, "f", result.f)
            r2 = r2_score(f[mask], fhat[mask])

    actuator = tau if getattr(result, "tau_applied", None) is None else _joint_array(result, "tau_applied",
                                                                                     result.tau_applied)
    early, startup_span = _startup_mask(result, startup, within=completed)
    startup_peak = np.abs(actuator[early]).max(axis=0)
    steady_peak = ratio = overshoots = band = None
    if completed:
        steady_peak = np.abs(actuator[mask]).max(axis=0)
        with np.errstate(divide="ignore", invalid="ignore"):
            ratio = startup_peak / steady_peak
        band = np.maximum(RINGING_BAND * np.abs(e[early]).max(axis=0), max_window)
        overshoots = startup_overshoots(e[early], band)
    applied, saturated = saturation(actuator, torque_limits(result, n))
    saturated_fraction = saturated.sum(axis=0) / K
    peak_applied = np.abs(applied).max(axis=0)
    reference_rms = _rms(q_d - q_d.mean(axis=0))
    edge = max(1, math.ceil(EDGE_SHARE * K))
    rms_start, rms_end = _rms(e[:edge]), _rms(e[K - edge:])

    flags, lost = [], ()
    if saturated_fraction.max() > 0:
        flags.append(SATURATED)
    if completed:
        lost = not_tracking_joints(rms_window, rms_start, rms_end, reference_rms)
        if lost.any():
            flags.append(NOT_TRACKING)
    names = tuple(result.joint_names) or tuple(f"joint{j + 1}" for j in range(n))

    meta = result.metadata or {}
    controller = (meta.get("controller") or {}).get("name") or "unknown"
    return Metrics(
        joint_names=names,
        controller=str(controller),
        window=win,
        dt_log=dt_log,
        rms_error=_rms(e),
        max_error=abs_e.max(axis=0),
        rms_error_window=rms_window,
        max_error_window=max_window,
        iae=abs_e.sum(axis=0) * dt_log,
        rms_torque=_rms(tau),
        peak_torque=np.abs(tau).max(axis=0),
        chattering=chattering,
        total_variation=tv,
        r2_window=r2,
        saturated_fraction=saturated_fraction,
        peak_applied_torque=peak_applied,
        reference_rms=reference_rms,
        rms_error_start=rms_start,
        rms_error_end=rms_end,
        measurement_error_q=meas_q,
        measurement_error_v=meas_v,
        startup_peak_torque=startup_peak,
        steady_peak_torque=steady_peak,
        startup_torque_ratio=ratio,
        startup_overshoots=overshoots,
        ringing_band=band,
        startup=startup_span,
        wall_time=_float(meta.get("wall_time")),
        real_time_factor=_float(meta.get("real_time_factor")),
        success=completed,
        message=str(result.message),
        status=COMPLETED if completed else DIVERGED,
        flags=tuple(flags),
        not_tracking=tuple(name for name, bad in zip(names, lost) if bad),
        rows=int(K),
        events=tuple(str(x) for x in meta.get("events") or ()),
    )


def startup_overshoots(e, band) -> np.ndarray:
    """Overshoots of the error beyond a band: per joint, the lobes after the first whose peak |e| exceeds it.

    Args:
        e: Tracking error over the start-up window (K, n), rad.
        band: b (n,), rad.

    Returns:
        (n,) counts (floats). A lobe is a maximal run of rows where e_j keeps one
        sign; rows with e_j = 0 exactly belong to no lobe.
    """
    e = np.asarray(e, dtype=float)
    out = np.zeros(e.shape[1])
    for j in range(e.shape[1]):
        x = e[:, j][e[:, j] != 0.0]
        if x.size == 0:
            continue
        starts = np.flatnonzero(np.diff(np.signbit(x))) + 1  # first row of each lobe after the first
        peaks = np.maximum.reduceat(np.abs(x), np.concatenate([[0], starts]))
        out[j] = np.count_nonzero(peaks[1:] > band[j])
    return out


def failure_line(message: str, rows: int) -> str:
    """The status line of a run that stopped early: ``FAILED: <message> (kept <rows> rows)``."""
    return f"FAILED: {message} (kept {rows} rows)"


def torque_limits(result, n: int) -> np.ndarray:
    """The plant's torque limits of a run (n,), N·m, from ``metadata['plant']['torque_limit']``; 0 = no limit.

    Raises:
        DimensionError: The metadata holds limits of another length.
    """
    raw = ((result.metadata or {}).get("plant") or {}).get("torque_limit")
    if raw is None:
        return np.zeros(n)
    limit = np.asarray(raw, dtype=float).reshape(-1)
    if limit.shape != (n,):
        raise DimensionError(f"metadata['plant']['torque_limit'] has {limit.size} entries, the result has {n} joints")
    return np.where(np.isfinite(limit) & (limit > 0), limit, 0.0)


def saturation(tau, limit) -> tuple[np.ndarray, np.ndarray]:
    """What the plant applied of the commanded torque, and where its limit cut it.

    Args:
        tau: Commanded torques τ (K, n), N·m (or the actuator's torque, with an actuation model).
        limit: Torque limits L (n,), N·m (:func:`torque_limits`; 0 = no limit).

    Returns:
        ``(applied, cut)``: sat(τ) (K, n), N·m (the plant's own saturation), and
        |τ| > L (K, n) bool.
    """
    tau = np.asarray(tau, dtype=float)
    bound = np.where(np.asarray(limit, dtype=float) > 0, limit, np.inf)
    # in numpy: a numba kernel here cost every fresh numba cache about a second of compiling
    return np.clip(tau, -bound, bound), np.abs(tau) > bound


def tracking_scale(reference_rms) -> np.ndarray:
    """s_j = max(r_j, TRACKING_FLOOR): the scale a joint's error is judged against (n,), rad."""
    return np.maximum(np.asarray(reference_rms, dtype=float), TRACKING_FLOOR)


def not_tracking_joints(rms_window, rms_start, rms_end, reference_rms) -> np.ndarray:
    """Which joints do not track (n,) bool: the criterion of the module docstring.

    Args:
        rms_window: RMS error over the window (n,), rad.
        rms_start: RMS error over the first tenth of the rows (n,), rad.
        rms_end: RMS error over the last tenth (n,), rad.
        reference_rms: The reference's RMS amplitude about its mean (n,), rad.
    """
    s = tracking_scale(reference_rms)
    far = np.asarray(rms_window) > TRACKING_RATIO * s
    end = np.asarray(rms_end)
    growing = (end > GROWTH_RATIO * np.asarray(rms_start)) & (end > GROWTH_FLOOR * s)
    return far | growing | ~np.isfinite(end)


def window_rms(result, t0: float, t1: float) -> np.ndarray:
    """RMS tracking error over [t0, t1].

    Args:
        result: A :class:`~afcontrol.simulation.Result`.
        t0: Window start, s.
        t1: Window end, s (> t0).

    Returns:
        sqrt(mean of e² over the rows with t0 <= t <= t1), (n,), rad.

    Raises:
        ConfigError: As :func:`compute_metrics` for a bad window.
    """
    e = tracking_error(result)
    mask, _ = _window_mask(result, (t0, t1))
    return _rms(e[mask])


def r2_score(y_true, y_pred):
    """Coefficient of determination R² = 1 − Σ(y − ŷ)² / Σ(y − ȳ)², per column.

    Constant truth: when Σ(y − ȳ)² is zero (up to rounding: at most
    m·(16 ε max|y|)²), R² is 1.0 if the prediction is exact and NaN otherwise
    (serialized as None). Non-finite values anywhere in a column give NaN.

    Args:
        y_true: True values, (m,) or (m, n).
        y_pred: Predictions, same shape.

    Returns:
        A float for (m,) inputs, an array (n,) for (m, n) inputs.

    Raises:
        DimensionError: Shapes differ, are not 1-D or 2-D, or m == 0.
    """
    y = np.asarray(y_true, dtype=float)
    p = np.asarray(y_pred, dtype=float)
    if y.shape != p.shape:
        raise DimensionError(f"r2_score expects y_true and y_pred of the same shape, got {y.shape} and {p.shape}")
    if y.ndim not in (1, 2):
        raise DimensionError(f"r2_score expects arrays of shape (m,) or (m, n), got {y.shape}")
    if y.shape[0] == 0:
        raise DimensionError(f"r2_score needs at least one sample, got shape {y.shape}")
    vector = y.ndim == 1
    y2, p2 = (y[:, None], p[:, None]) if vector else (y, p)
    m = y2.shape[0]
    with np.errstate(invalid="ignore", over="ignore"):
        ss_res = ((y2 - p2) ** 2).sum(axis=0)
        ss_tot = ((y2 - y2.mean(axis=0)) ** 2).sum(axis=0)
        scale = np.abs(y2).max(axis=0)
        constant = ss_tot <= m * (16.0 * np.finfo(float).eps * scale) ** 2
        r2 = np.where(constant, np.where(ss_res == 0.0, 1.0, np.nan), 1.0 - ss_res / np.where(constant, 1.0, ss_tot))
    finite = np.isfinite(y2).all(axis=0) & np.isfinite(p2).all(axis=0)
    r2 = np.where(finite, r2, np.nan)
    return float(r2[0]) if vector else r2


def metrics_table(rows: dict, fields=DEFAULT_TABLE_FIELDS) -> str:
    """A Markdown table of several runs: one line per (run label, joint).

    Args:
        rows: ``{label: Metrics}``, in display order.
        fields: Names from :data:`TABLE_COLUMNS` (per-joint array fields).

    Returns:
        The table, lines joined by "\\n", ending with a newline; the last
        column is the run's status (:attr:`Metrics.label`). Undefined values
        (NaN, or R² of a non-adaptive run) show as "n/a"; a diverged run shows
        "–" in every metric column (what it logged before stopping is no
        measure of tracking).

    Raises:
        ConfigError: No rows, a value that is not a :class:`Metrics`, or an unknown field.
    """
    rows = _check_rows(rows)
    fields = tuple(fields)
    unknown = [f for f in fields if f not in TABLE_COLUMNS]
    if unknown:
        raise ConfigError(f"unknown metrics field(s) {', '.join(map(repr, unknown))}; "
                          f"choose from {', '.join(TABLE_COLUMNS)}")
    header = ["run", "joint"] + [TABLE_COLUMNS[f][0] for f in fields] + ["status"]
    lines = ["| " + " | ".join(header) + " |",
             "|" + "|".join([":---", ":---"] + ["---:"] * len(fields) + [":---"]) + "|"]
    for label, m in rows.items():
        for j, joint in enumerate(m.joint_names):
            cells = [_md(str(label)), _md(str(joint))]
            for f in fields:
                arr = getattr(m, f)
                if m.status != COMPLETED:
                    cells.append("–")
                else:
                    cells.append(_fmt(None if arr is None else arr[j], TABLE_COLUMNS[f][1]))
            lines.append("| " + " | ".join(cells + [m.label]) + " |")
    return "\n".join(lines) + "\n"


def metrics_json(rows: dict) -> dict:
    """JSON-able ``{label: Metrics.to_dict()}`` (no NaN: undefined values are None).

    Raises:
        ConfigError: No rows, or a value that is not a :class:`Metrics`.
    """
    return {str(label): m.to_dict() for label, m in _check_rows(rows).items()}


# ------------------------------------------------------------------------------------ helpers


def _check_rows(rows) -> dict:
    if not isinstance(rows, dict) or not rows:
        raise ConfigError("expected a non-empty dict {label: Metrics}")
    for label, m in rows.items():
        if not isinstance(m, Metrics):
            raise ConfigError(f"row {label!r} is a {type(m).__name__}, expected Metrics")
    return rows


def _rms(x: np.ndarray) -> np.ndarray:
    """RMS over the rows, column by column. A finite column whose squares overflow (a measurement noise of
    1e300 rad, say) is scaled by its largest |x| first, so that it gets its finite RMS, not inf."""
    x = np.asarray(x, dtype=float)
    with np.errstate(over="ignore"):
        r = np.sqrt(np.mean(x * x, axis=0))
    big = np.isinf(r) & np.isfinite(x).all(axis=0)
    if big.any():
        scale = np.abs(x[:, big]).max(axis=0)
        r[big] = scale * np.sqrt(np.mean((x[:, big] / scale) ** 2, axis=0))
    return r


def _n_rows(result) -> tuple[int, int]:
    t = np.asarray(result.t)
    q = np.asarray(result.q)
    if t.ndim != 1 or t.size == 0:
        raise ConfigError("the result is empty (no logged rows)")
    if q.ndim != 2 or q.shape[0] != t.size:
        raise DimensionError(f"result.q must have shape ({t.size}, n) to match t, got {q.shape}")
    return t.size, q.shape[1]


def _joint_array(result, name: str, value) -> np.ndarray:
    K, n = _n_rows(result)
    arr = np.asarray(value, dtype=float)
    if arr.shape != (K, n):
        raise DimensionError(f"result.{name} must have shape ({K}, {n}), got {arr.shape}")
    return arr


def _timing(result) -> dict:
    return (result.metadata or {}).get("timing") or {}


def _log_every(result) -> int:
    k = _timing(result).get("log_every", 1)
    return int(k) if k else 1


def _dt_log(result) -> float:
    """dt_control · log_every from the metadata, else the median row spacing, else NaN."""
    timing = _timing(result)
    if timing.get("dt_control"):
        return float(timing["dt_control"]) * _log_every(result)
    t = np.asarray(result.t, dtype=float)
    return float(np.median(np.diff(t))) if t.size >= 2 else math.nan


def _window_mask(result, window, within: bool = True) -> tuple[np.ndarray, tuple[float, float]]:
    """Rows in the window and the window; ``within=False`` (a diverged run) skips the checks against the rows."""
    K, _ = _n_rows(result)
    t = np.asarray(result.t, dtype=float)
    start, end = float(t[0]), float(t[-1])
    if window is None:
        mid = 0.5 * (start + end)
        return t >= mid - _TIME_TOL, (mid, end)
    try:
        t0, t1 = (float(x) for x in window)
    except (TypeError, ValueError):
        raise ConfigError(f"window must be a pair (t0, t1) of times in s, got {window!r}") from None
    if not (math.isfinite(t0) and math.isfinite(t1)):
        raise ConfigError(f"window must be a pair (t0, t1) of finite times in s, got ({t0:g}, {t1:g})")
    if t0 >= t1:
        raise ConfigError(f"window must have t0 < t1, got ({t0:g}, {t1:g}) s")
    if not within:
        return (t >= t0 - _TIME_TOL) & (t <= t1 + _TIME_TOL), (t0, t1)
    dt = _dt_log(result)
    stop = end + (dt if math.isfinite(dt) else 0.0)  # the last row holds until t_K−1 + dt_log
    if t0 < start - _TIME_TOL or t1 > stop + 1e-9 * max(1.0, abs(stop)):
        raise ConfigError(f"window ({t0:g}, {t1:g}) s is not within the run, which covers [{start:g}, {stop:g}] s")
    mask = (t >= t0 - _TIME_TOL) & (t <= t1 + _TIME_TOL)
    if not mask.any():
        raise ConfigError(f"window ({t0:g}, {t1:g}) s contains no logged row (rows every {dt:g} s)")
    return mask, (t0, t1)


def _startup_mask(result, startup, within: bool = True) -> tuple[np.ndarray, tuple[float, float]]:
    """Rows of the start-up window [t_0, t_0 + S] and that window (S = ``startup`` or :data:`STARTUP_WINDOW`)."""
    t = np.asarray(result.t, dtype=float)
    start, end = float(t[0]), float(t[-1])
    if startup is None:
        span = min(STARTUP_WINDOW, end - start) if end > start else STARTUP_WINDOW
    else:
        try:
            span = float(startup)
        except (TypeError, ValueError):
            raise ConfigError(f"startup must be a time in s, got {startup!r}") from None
        if not (math.isfinite(span) and span > 0):
            raise ConfigError(f"startup must be a positive finite time in s, got {startup!r}")
        dt = _dt_log(result)
        stop = end + (dt if math.isfinite(dt) else 0.0)  # the last row holds until t_K−1 + dt_log, as for the window
        if within and start + span > stop + 1e-9 * max(1.0, abs(stop)):
            raise ConfigError(f"startup window [{start:g}, {start + span:g}] s is not within the run, which covers "
                              f"[{start:g}, {stop:g}] s")
    return t <= start + span + _TIME_TOL, (start, start + span)


def _float(x) -> float:
    try:
        return float(x)
    except (TypeError, ValueError):
        return math.nan


def _clean(x):
    x = float(x)
    return x if math.isfinite(x) else None


def _fmt(x, spec: str) -> str:
    if x is None or not math.isfinite(float(x)):
        return "n/a"
    return format(float(x), spec)


def _md(text: str) -> str:
    return text.replace("|", "\\|").replace("\n", " ")


__all__ = ["ARRAY_FIELDS", "COMPLETED", "DEFAULT_TABLE_FIELDS", "DIVERGED", "GROWTH_FLOOR", "GROWTH_RATIO",
           "NOT_TRACKING", "RINGING_BAND", "RINGING_OVERSHOOTS", "SATURATED", "STARTUP_FIELDS", "STARTUP_WINDOW",
           "TABLE_COLUMNS", "TRACKING_FLOOR", "TRACKING_RATIO", "WINDOW_FIELDS", "Metrics",
           "compute_metrics", "failure_line", "metrics_json", "metrics_table", "not_tracking_joints", "r2_score",
           "startup_overshoots", "torque_limits", "tracking_error", "tracking_scale", "window_rms"]
