"""What a report page shows, as plain JSON-able data (no meshcat, no browser).

A page holds one or more *runs* (a run, the controllers of a comparison, the
cases of the paper, some members of a sweep). For each run:

* ``plots``: the time series of the page's plots, each a list of exact
  samples of the result (the min/max envelope of every line when the run is
  longer than :data:`MAX_POINTS` rows, as :mod:`afcontrol.plots` draws them):
  q vs q_d, e, τ (commanded, and applied sat(τ) when the plant's torque limit
  cut it), and for the adaptive controllers f̂ vs f and ‖θ‖;
* ``poses``: for every animation frame (t0 + j / fps), the world pose of each
  geometry of the arm (from q) and of its ghost (from q_d), 7 numbers each:
  position (m) and quaternion (x, y, z, w), as float32 in one binary block
  beside the JSON (:func:`pose_blocks`; the JSON says where each run's are);
* ``status``: how the run ended, marked on the page when it failed, saturated
  or did not track.

Non-finite values (a diverged run) become ``None`` (a gap in the plot).
"""

from __future__ import annotations

import math

import numpy as np

#: Largest number of samples per plot line (beyond that: each bucket's min and max).
MAX_POINTS = 1500
#: Significant digits of the plotted values (the page holds the result's numbers to this precision).
DIGITS = 7


def numbers(values, digits: int = DIGITS) -> list:
    """Floats rounded to ``digits`` significant digits, non-finite as ``None`` (JSON has no NaN)."""
    fmt = f"%.{digits}g"
    return [float(fmt % v) if math.isfinite(v) else None for v in np.asarray(values, dtype=float).ravel().tolist()]


def envelope_indices(columns, max_points: int = MAX_POINTS) -> np.ndarray:
    """Row indices that keep every line's extremes: all rows, or each bucket's argmin and argmax.

    Args:
        columns: Lines of one plot, (K, S) (S lines of K samples).
        max_points: Target number of indices (about; first and last rows are always in).

    Returns:
        Increasing indices into the K rows.
    """
    y = np.asarray(columns, dtype=float)
    K = y.shape[0]
    if K <= max_points:
        return np.arange(K)
    S = max(1, y.shape[1])
    nb = max(50, max_points // (2 * S))
    b = math.ceil(K / nb)
    nb = K // b
    blocks = np.where(np.isfinite(y[: nb * b]), y[: nb * b], np.nan).reshape(nb, b, S)
    base = (np.arange(nb) * b)[:, None]
    with np.errstate(invalid="ignore"):
        filled_lo = np.where(np.isnan(blocks), np.inf, blocks)
        filled_hi = np.where(np.isnan(blocks), -np.inf, blocks)
    lo = (base + np.argmin(filled_lo, axis=1)).ravel()
    hi = (base + np.argmax(filled_hi, axis=1)).ravel()
    bad = np.flatnonzero(~np.isfinite(y).all(axis=1))[:1]  # the first non-finite row: where the gap starts
    return np.unique(np.concatenate([lo, hi, np.arange(nb * b, K), [0, K - 1], bad]))


def applied_torque(result) -> np.ndarray | None:
    """The torque the plant got (K, n), N·m, or None where it is the commanded τ.

    With an actuation model (``result.tau_applied``: lag, quantization) that torque, limited; otherwise sat(τ)
    with the plant's torque limit, None when the limit never cut τ (or the run has none). The saturation is
    :func:`afcontrol.metrics.saturation`, the one behind the metrics' "saturated" flag.
    """
    from afcontrol.errors import DimensionError
    from afcontrol.metrics import saturation, torque_limits

    tau = np.asarray(result.tau, dtype=float)
    actuator = getattr(result, "tau_applied", None)
    source = tau if actuator is None else np.asarray(actuator, dtype=float)
    try:
        limit = torque_limits(result, tau.shape[1])
    except (DimensionError, ValueError, TypeError):  # limits that do not fit: the metrics say so, not the plot
        return None
    applied, cut = saturation(source, limit)
    if actuator is not None:
        return None if np.array_equal(applied, tau) else applied
    return applied if cut.any() else None


def plot_spec(pid: str, title: str, unit: str, t, lines) -> dict:
    """One plot: ``lines`` is a list of (label, values (K,), style, colour index), style "solid" or "dash"."""
    cols = np.column_stack([np.asarray(v, dtype=float) for _, v, _, _ in lines])
    idx = envelope_indices(cols)
    return {"id": pid, "title": title, "unit": unit, "x": numbers(np.asarray(t, dtype=float)[idx]),
            "series": [{"label": label, "style": style, "color": int(c),
                        "values": numbers(np.asarray(v, dtype=float)[idx])} for label, v, style, c in lines]}


def run_plots(result) -> list[dict]:
    """The plots of one run (see the module docstring); a line per joint, legend labels name the joint."""
    from afcontrol.metrics import tracking_error

    t = result.t
    names = list(result.joint_names) or [f"joint{j + 1}" for j in range(result.n)]
    plots = [
        plot_spec("q", "Joint positions: q (solid) vs reference q_d (dashed)", "rad", t,
              [line for j, name in enumerate(names)
               for line in ((f"{name} q", result.q[:, j], "solid", j), (f"{name} q_d", result.q_d[:, j], "dash", j))]),
        plot_spec("e", "Tracking error e = q − q_d", "rad", t,
              [(f"{name} e", col, "solid", j) for j, (name, col) in enumerate(zip(names, tracking_error(result).T))]),
    ]
    applied = applied_torque(result)
    tau_lines = [(f"{name} τ", result.tau[:, j], "solid", j) for j, name in enumerate(names)]
    title = "Commanded torque τ"
    if applied is not None:
        actuator = getattr(result, "tau_applied", None) is not None
        what = "actuator" if actuator else "sat(τ)"
        tau_lines = [line for j, name in enumerate(names)
                     for line in ((f"{name} τ commanded", result.tau[:, j], "solid", j),
                                  (f"{name} {what} applied", applied[:, j], "dash", j))]
        title = ("Torque: commanded τ (solid) and the actuator's applied torque (dashed)" if actuator else
                 "Torque: commanded τ (solid) and applied sat(τ) (dashed): the torque limit cut it")
    plots.append(plot_spec("tau", title, "N·m", t, tau_lines))
    diag = result.diagnostics
    if "fhat" in diag:
        fhat = np.asarray(diag["fhat"], dtype=float)
        title = "Fuzzy estimate f̂ (dashed) vs true uncertainty f (solid), eq. (6)"
        plots.append(plot_spec("fhat", title, "rad/s²", t,
                           [line for j, name in enumerate(names)
                            for line in ((f"{name} f", result.f[:, j], "solid", j),
                                         (f"{name} f̂", fhat[:, j], "dash", j))]))
    norms = [k for k in sorted(diag) if k.startswith("theta") and k.endswith("_norm") and np.ndim(diag[k]) == 1]
    if norms:
        plots.append(plot_spec("theta", "Norm of the fuzzy weights ‖θ‖", "", t,
                           [(f"‖θ{k[5:-5]}‖", diag[k], "solid", i) for i, k in enumerate(norms)]))
    return plots


def run_status(result, metrics: dict | None) -> dict:
    """How the run ended: ``{"kind": "ok" | "warn" | "failed", "text": one line}``.

    Uses the metrics' own status (``label``/``status``/``flags``) when they
    carry one; otherwise: a run with ``success`` False failed (its message
    says why), a run whose torque the limit cut is marked "saturated".
    """
    metrics = metrics or {}
    if not result.success:
        label = metrics.get("label") or "FAILED"
        return {"kind": "failed", "text": f"{label}: {result.message} (kept {result.t.size} rows)"}
    if metrics.get("label") is not None:
        flags = metrics.get("flags") or []
        label = str(metrics["label"])
        failed = metrics.get("status") not in (None, "completed")
        kind = "failed" if failed else ("warn" if flags else "ok")
        return {"kind": kind, "text": str(metrics.get("summary") or label)}
    if applied_torque(result) is not None:
        return {"kind": "warn", "text": "completed, SATURATED: the torque limit cut the commanded torque"}
    return {"kind": "ok", "text": "completed"}


def frame_poses(result, robot, fps: float) -> dict:
    """Poses of the arm and the ghost at each animation frame.

    Returns:
        ``{"frames": F, "robot": array, "ghost": array}``: float32 arrays of
        F × G × 7 numbers (G geometries; position m, quaternion x, y, z, w).
    """
    import pinocchio as pin

    from afcontrol.viz import scene_geometry
    from afcontrol.viz.replay import result_configurations
    from afcontrol.viz.scene import geometry_placements

    _, qs, qds = result_configurations(result, robot, fps)
    geometry = scene_geometry(robot)
    model, gm = robot.model, geometry.geometry_model
    data, gd = model.createData(), gm.createData()
    out = {}
    for which, configs in (("robot", qs), ("ghost", qds)):
        rows = []
        for q in configs:
            for T in geometry_placements(model, data, gm, gd, q):
                x, y, z, w = pin.Quaternion(T[:3, :3]).coeffs()  # pinocchio's coeffs are (x, y, z, w)
                rows.append([T[0, 3], T[1, 3], T[2, 3], x, y, z, w])
        out[which] = np.asarray(rows, dtype="<f4").reshape(-1)
    out["frames"] = len(qs)
    return out


def pose_blocks(poses: list[dict]) -> tuple[bytes, list[dict]]:
    """The runs' poses as one binary block, each distinct array once, and where each run's arrays are.

    A comparison's runs follow one reference: their ghosts are the same array, stored once.

    Args:
        poses: :func:`frame_poses` of each run.

    Returns:
        ``(block, index)``: little-endian float32 numbers, and per run ``{"frames": F,
        "robot": [start, count], "ghost": [start, count]}`` (in numbers, not bytes).
    """
    chunks, where, index, size = [], {}, [], 0
    for p in poses:
        entry = {"frames": int(p["frames"])}
        for which in ("robot", "ghost"):
            raw = np.ascontiguousarray(p[which], dtype="<f4").tobytes()
            if raw not in where:
                where[raw] = size
                chunks.append(raw)
                size += len(raw) // 4
            entry[which] = [where[raw], len(raw) // 4]
        index.append(entry)
    return b"".join(chunks), index


def toml_text(data: dict) -> str:
    """A scenario mapping as TOML (:func:`afcontrol.scenario.toml_text.dumps`, the project's one TOML writer).

    A mapping TOML cannot hold (a result's metadata is only JSON: a null, a NaN) is shown as JSON instead,
    under a comment that says so.
    """
    import json

    from afcontrol.scenario.toml_text import dumps

    try:
        return dumps(data)
    except ValueError as exc:
        return f"# not writable as TOML ({exc}); the scenario as JSON:\n" + json.dumps(data, indent=2) + "\n"
