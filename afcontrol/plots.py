"""PNG figures of runs: tracking, error, torques, fuzzy estimate, comparisons, the paper's Figures 4/5.

Every function takes :class:`~afcontrol.simulation.Result` objects, writes one
PNG (100 dpi, a few hundred pixels a side) and returns its :class:`~pathlib.Path`.
matplotlib is imported inside the functions, and figures are drawn on
matplotlib's Agg canvas directly (``matplotlib.figure.Figure`` +
``FigureCanvasAgg``), so importing this module loads no matplotlib and
plotting neither touches pyplot's global state nor switches the backend of
an interactive session.

Long runs are drawn through a min/max envelope of at most
:data:`MAX_POINTS` points per line: every extreme of the signal (chattering
included) stays visible, and the files stay small.

Axis units are those of revolute joints (rad, N·m, rad/s²); prismatic joints
use m, N and m/s².
"""

from __future__ import annotations

import io
import math
from pathlib import Path

import numpy as np

from afcontrol.errors import ConfigError, DimensionError
from afcontrol.metrics import tracking_error
from afcontrol.output import write_bytes_atomic

#: Resolution of every figure, dots per inch.
DPI = 100
#: Largest number of points drawn per line (min/max envelope beyond that).
MAX_POINTS = 2000
#: |e| below this (rad) is drawn at this value on log axes.
ERROR_FLOOR = 1e-12
#: Joint panels per column.
MAX_ROWS = 7
#: Quantities of :func:`plot_compare`.
COMPARE_QUANTITIES = ("error", "tracking", "torque")


# ------------------------------------------------------------------------------------ public API


def plot_tracking(result, path) -> Path:
    """Joint positions q against the reference q_d, one panel per joint.

    Args:
        result: A :class:`~afcontrol.simulation.Result`.
        path: Output file, ``.png``.

    Returns:
        The written path.

    Raises:
        ConfigError: Empty result, or a path that does not end in .png.
    """
    path = _png_path(path)
    K, n = _rows(result)
    fig, axes = _joint_figure(n)
    for j, ax in enumerate(axes[:n]):
        name = _names(result)[j]
        _line(ax, result.t, result.q_d[:, j], color="k", ls="--", lw=1.0, label=f"{name}: $q_d$")
        _line(ax, result.t, result.q[:, j], color=f"C{j % 10}", lw=1.2, label=f"{name}: $q$")
        ax.set_ylabel("position (rad)")
        ax.legend(loc="best", fontsize=7)
    fig.suptitle(f"Position tracking, {_describe(result)}", fontsize=10)
    return _save(fig, path)


def plot_error(result, path) -> Path:
    """Tracking error |e| per joint on a log scale (zeros clipped to :data:`ERROR_FLOOR`).

    Args:
        result: A :class:`~afcontrol.simulation.Result`; e is
            ``diagnostics['e']`` when logged, else q − q_d.
        path: Output file, ``.png``.

    Returns:
        The written path.

    Raises:
        ConfigError: Empty result, or a path that does not end in .png.
    """
    path = _png_path(path)
    e = np.abs(tracking_error(result))
    n = e.shape[1]
    fig, axes = _joint_figure(n)
    for j, ax in enumerate(axes[:n]):
        _line(ax, result.t, _floor(e[:, j]), color=f"C{j % 10}", lw=1.0, label=_names(result)[j])
        ax.set_yscale("log")
        _log_bottom(ax, e[:, j])
        ax.set_ylabel("|e| (rad)")
        ax.legend(loc="best", fontsize=7)
    fig.suptitle(f"Tracking error, {_describe(result)}", fontsize=10)
    return _save(fig, path)


def plot_torques(result, path) -> Path:
    """Commanded joint torques τ, one panel per joint.

    Args:
        result: A :class:`~afcontrol.simulation.Result`.
        path: Output file, ``.png``.

    Returns:
        The written path.

    Raises:
        ConfigError: Empty result, or a path that does not end in .png.
    """
    path = _png_path(path)
    K, n = _rows(result)
    fig, axes = _joint_figure(n)
    for j, ax in enumerate(axes[:n]):
        _line(ax, result.t, result.tau[:, j], color=f"C{j % 10}", lw=1.0, label=f"{_names(result)[j]}: $\\tau$")
        ax.set_ylabel("τ (N·m)")
        ax.legend(loc="best", fontsize=7)
    fig.suptitle(f"Control torque, {_describe(result)}", fontsize=10)
    return _save(fig, path)


def plot_estimate(result, path) -> Path:
    """Fuzzy estimate f̂ against the true lumped uncertainty f (eq. 6), plus ‖θ1‖, ‖θ2‖.

    One panel per joint with f and f̂ (rad/s²), and a last panel with the
    weight norms ``diagnostics['theta1_norm']``, ``['theta2_norm']`` when logged.

    Args:
        result: A result of the adaptive fuzzy controller (with ``diagnostics['fhat']``).
        path: Output file, ``.png``.

    Returns:
        The written path.

    Raises:
        ConfigError: The result has no ``diagnostics['fhat']``, is empty, or
            the path does not end in .png.
    """
    path = _png_path(path)
    if "fhat" not in result.diagnostics:
        have = ", ".join(sorted(result.diagnostics)) or "none"
        raise ConfigError(f"plot_estimate needs diagnostics['fhat'] (adaptive_fuzzy controller); "
                          f"the {_controller(result)} result has diagnostics: {have}")
    K, n = _rows(result)
    f = _checked(result, "f", result.f, (K, n))
    fhat = _checked(result, "diagnostics['fhat']", result.diagnostics["fhat"], (K, n))
    norms = [k for k in ("theta1_norm", "theta2_norm") if k in result.diagnostics]
    fig, axes = _joint_figure(n, extra=1 if norms else 0)
    for j, ax in enumerate(axes[:n]):
        name = _names(result)[j]
        _line(ax, result.t, f[:, j], color="k", lw=1.0, label=f"{name}: true $f$")
        _line(ax, result.t, fhat[:, j], color=f"C{j % 10}", lw=1.0, ls="--", label=f"{name}: $\\hat{{f}}$")
        ax.set_ylabel("f (rad/s²)")
        ax.legend(loc="best", fontsize=7)
    if norms:
        ax = axes[n]
        for i, key in enumerate(norms):
            values = _checked(result, f"diagnostics[{key!r}]", result.diagnostics[key], (K,))
            _line(ax, result.t, values, color=f"C{i + 2}", lw=1.2, label=f"$\\|\\theta_{key[5]}\\|$")
        ax.set_ylabel(r"$\|\theta\|$ (rad/s²)")
        ax.legend(loc="upper left", fontsize=7)
    fig.suptitle(f"Uncertainty estimate $\\hat{{f}}$ vs true $f$, {_describe(result)}", fontsize=10)
    return _save(fig, path)


def plot_compare(results: dict, path, quantity: str = "error") -> Path:
    """Several runs overlaid, one panel per joint.

    Args:
        results: ``{label: Result}`` with the same joint count; labels go in the legend.
        path: Output file, ``.png``.
        quantity: "error" (|e| on a log scale, rad), "tracking" (q, rad, with
            the first run's reference q_d dashed) or "torque" (τ, N·m).

    Returns:
        The written path.

    Raises:
        ConfigError: No results, an unknown quantity, an empty result, or a
            path that does not end in .png.
        DimensionError: Runs with different joint counts.
    """
    path = _png_path(path)
    if quantity not in COMPARE_QUANTITIES:
        raise ConfigError(f"quantity must be one of {', '.join(COMPARE_QUANTITIES)}, got {quantity!r}")
    if not isinstance(results, dict) or not results:
        raise ConfigError("plot_compare expects a non-empty dict {label: Result}")
    items = list(results.items())
    n = _rows(items[0][1])[1]
    for label, res in items:
        if _rows(res)[1] != n:
            raise DimensionError(f"plot_compare: run {label!r} has {_rows(res)[1]} joints, "
                                 f"run {items[0][0]!r} has {n}")
    fig, axes = _joint_figure(n)
    first = items[0][1]
    for j, ax in enumerate(axes[:n]):
        if quantity == "tracking":
            _line(ax, first.t, first.q_d[:, j], color="k", ls="--", lw=1.0, label="reference $q_d$")
        for i, (label, res) in enumerate(items):
            if quantity == "error":
                y = _floor(np.abs(tracking_error(res)[:, j]))
            elif quantity == "tracking":
                y = res.q[:, j]
            else:
                y = res.tau[:, j]
            _line(ax, res.t, y, color=f"C{i % 10}", lw=1.0, label=str(label))
        ax.set_title(_names(first)[j], fontsize=8, loc="left")
        ax.set_ylabel({"error": "|e| (rad)", "tracking": "q (rad)", "torque": "τ (N·m)"}[quantity])
        if quantity == "error":
            ax.set_yscale("log")
            _log_bottom(ax, *(np.abs(tracking_error(res)[:, j]) for _, res in items))
        ax.legend(loc="best", fontsize=7)
    what = {"error": "Tracking error", "tracking": "Position tracking", "torque": "Control torque"}[quantity]
    fig.suptitle(f"{what}: {', '.join(str(k) for k, _ in items)}", fontsize=10)
    return _save(fig, path)


def plot_paper_case(result, path, title: str) -> Path:
    """One case of the paper's Figures 4/5: (a) position tracking, (b) control input.

    Left panel: q_j (solid) and q_d,j (dashed) of every joint (both joints
    on the paper's two-link arm), rad. Right panel: the control input τ_j of
    every joint, N·m.

    Args:
        result: A :class:`~afcontrol.simulation.Result`.
        path: Output file, ``.png``.
        title: Figure title, e.g. "Adaptive fuzzy, 20 % uncertainty".

    Returns:
        The written path.

    Raises:
        ConfigError: Empty result, or a path that does not end in .png.
    """
    path = _png_path(path)
    K, n = _rows(result)
    names = _names(result)
    fig = _figure((10.0, 4.0))
    left, right = fig.subplots(1, 2)
    for j in range(n):
        c = f"C{j % 10}"
        _line(left, result.t, result.q[:, j], color=c, lw=1.3, label=f"{names[j]}: $q$")
        _line(left, result.t, result.q_d[:, j], color=c, lw=1.0, ls="--", alpha=0.8, label=f"{names[j]}: $q_d$")
        _line(right, result.t, result.tau[:, j], color=c, lw=1.0, label=f"{names[j]}: $\\tau$")
    left.set_title("(a) position tracking", fontsize=9)
    left.set_ylabel("position (rad)")
    right.set_title("(b) control input", fontsize=9)
    right.set_ylabel("τ (N·m)")
    for ax in (left, right):
        ax.set_xlabel("t (s)")
        ax.grid(True, alpha=0.3)
        ax.legend(loc="best", fontsize=7)
    fig.suptitle(str(title), fontsize=11)
    return _save(fig, path)


def save_run_plots(result, out_dir) -> list[Path]:
    """The standard figures of one run.

    Args:
        result: A :class:`~afcontrol.simulation.Result`.
        out_dir: Directory (created if missing).

    Returns:
        Paths of tracking.png, error.png, torques.png and, for a result with
        ``diagnostics['fhat']`` (adaptive controller), estimate.png.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = [plot_tracking(result, out / "tracking.png"), plot_error(result, out / "error.png"),
             plot_torques(result, out / "torques.png")]
    if "fhat" in result.diagnostics:
        paths.append(plot_estimate(result, out / "estimate.png"))
    return paths


# ------------------------------------------------------------------------------------ helpers


def _figure(figsize):
    """A Figure on an Agg canvas (no pyplot, no global backend change)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=figsize, dpi=DPI, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def _joint_figure(n: int, extra: int = 0):
    """Panels for n joints (+ extra), at most :data:`MAX_ROWS` per column; returns (fig, axes in order)."""
    total = n + extra
    ncols = math.ceil(total / MAX_ROWS)
    nrows = math.ceil(total / ncols)
    fig = _figure((min(6.4 * ncols, 13.0), 1.0 + 1.45 * nrows))
    grid = fig.subplots(nrows, ncols, sharex=True, squeeze=False)
    axes = [grid[r, c] for c in range(ncols) for r in range(nrows)]  # down each column first
    for ax in axes[total:]:
        ax.set_visible(False)
    for k, ax in enumerate(axes[:total]):
        ax.grid(True, alpha=0.3)
        last_in_column = k % nrows == nrows - 1 or k == total - 1
        if last_in_column:
            ax.set_xlabel("t (s)")
            ax.xaxis.set_tick_params(labelbottom=True)
    return fig, axes


def _envelope(t: np.ndarray, y: np.ndarray, max_points: int = MAX_POINTS):
    """(t, y) reduced to the min and max of each bucket, in time order, when longer than max_points."""
    K = y.shape[0]
    if K <= max_points:
        return t, y
    b = math.ceil(K / (max_points // 2))
    nb = K // b
    blocks = y[: nb * b].reshape(nb, b)
    base = np.arange(nb) * b
    lo = base + np.argmin(blocks, axis=1)
    hi = base + np.argmax(blocks, axis=1)
    idx = np.unique(np.concatenate([lo, hi, np.arange(nb * b, K), [0, K - 1]]))
    return t[idx], y[idx]


def _line(ax, t, y, **kwargs):
    tt, yy = _envelope(np.asarray(t, dtype=float), np.asarray(y, dtype=float))
    return ax.plot(tt, yy, **kwargs)


def _log_bottom(ax, *series):
    """Lower y limit of a log axis: half the smallest non-zero value (zeros lie below), at least the floor."""
    positive = [x[x > 0] for x in series]
    smallest = min((x.min() for x in positive if x.size), default=None)
    if smallest is not None and np.isfinite(smallest):
        ax.set_ylim(bottom=max(ERROR_FLOOR, 0.5 * smallest))


def _floor(x: np.ndarray) -> np.ndarray:
    return np.maximum(x, ERROR_FLOOR)


def _png_path(path) -> Path:
    path = Path(path)
    if path.suffix.lower() != ".png":
        raise ConfigError(f"plot files end in .png, got {str(path)!r}")
    return path


def _save(fig, path: Path) -> Path:
    """Write atomically (:func:`afcontrol.output.write_bytes_atomic`)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=DPI)
    return write_bytes_atomic(path, buf.getvalue())[0]


def _rows(result) -> tuple[int, int]:
    """(K, n) of a result, checking that q, q_d, tau have that shape."""
    e = tracking_error(result)  # raises on an empty or malformed result
    K, n = e.shape
    for name in ("q", "q_d", "tau"):
        _checked(result, name, getattr(result, name), (K, n))
    return K, n


def _checked(result, name, value, shape) -> np.ndarray:
    arr = np.asarray(value, dtype=float)
    if arr.shape != tuple(shape):
        raise DimensionError(f"result.{name} must have shape {tuple(shape)}, got {arr.shape}")
    return arr


def _names(result) -> tuple:
    n = np.asarray(result.q).shape[1]
    names = tuple(result.joint_names)
    return names if len(names) == n else tuple(f"joint{j + 1}" for j in range(n))


def _controller(result) -> str:
    return str(((result.metadata or {}).get("controller") or {}).get("name") or "unknown")


def _describe(result) -> str:
    text = _controller(result)
    if not result.success:
        message = str(result.message)
        text += f" (FAILED: {message if len(message) <= 60 else message[:57] + '...'})"
    return text


__all__ = ["COMPARE_QUANTITIES", "DPI", "ERROR_FLOOR", "MAX_POINTS", "plot_compare", "plot_error",
           "plot_estimate", "plot_paper_case", "plot_torques", "plot_tracking", "save_run_plots"]
