"""Summary of a sweep's results table: per-controller statistics and error-vs-parameter plots.

Per controller: runs, failures (diverged or error), flagged runs (completed
but saturated or not tracking: the ``flags`` column, decided by
:func:`afcontrol.metrics.compute_metrics`), and over the completed runs
(flagged ones included, their count beside) the median and worst (largest) of the windowed RMS tracking error
(``rms_error_window``: RMS over the window's samples and the joints, rad), of
the windowed max |e| and of the chattering (mean |Δτ| per control step and
joint, N·m). Plots: for each numeric parameter varied over two values or more
(``plant.error.p`` → ``error_vs_p.png``), the median windowed RMS error
against it per controller, with 25–75 % and 10–90 % quantile bands over the
other parameters and draws. matplotlib is imported only to draw (Agg canvas,
no pyplot).
"""

from __future__ import annotations

import io
import json
import math
from pathlib import Path

import numpy as np

from afcontrol.metrics import COMPLETED, DIVERGED, NOT_TRACKING, SATURATED
from afcontrol.output import write_bytes_atomic

#: Metrics summarized per controller: (column, unit).
SUMMARY_METRICS = (("rms_error_window", "rad"), ("max_error_window", "rad"), ("chattering", "N·m/step"))
#: Parameter columns never plotted on an axis.
NOT_AXES = ("draw", "seed", "member")


def summarize(rows) -> dict:
    """Per controller: ``{"runs", "ok", "flagged", "saturated", "not_tracking", "failed", "diverged", "errors",
    <metric>: {"median", "worst"}}``; ``ok`` counts the completed runs without flags, the metrics are over
    every completed run."""
    out: dict = {}
    for r in rows:
        c = str(r.get("controller") or "unknown")
        s = out.setdefault(c, {"runs": 0, "ok": 0, "flagged": 0, "saturated": 0, "not_tracking": 0, "failed": 0,
                               "diverged": 0, "errors": 0, "_v": {}})
        s["runs"] += 1
        status = r.get("status")
        if status == COMPLETED:
            flags = [f.strip() for f in str(r.get("flags") or "").split(",") if f.strip()]
            s["flagged" if flags else "ok"] += 1
            s["saturated"] += SATURATED in flags
            s["not_tracking"] += NOT_TRACKING in flags
            for name, _ in SUMMARY_METRICS:
                x = r.get(name)
                if isinstance(x, (int, float)) and math.isfinite(x):
                    s["_v"].setdefault(name, []).append(float(x))
        else:
            s["failed"] += 1
            s["diverged" if status == DIVERGED else "errors"] += 1
    for s in out.values():
        values = s.pop("_v")
        for name, _ in SUMMARY_METRICS:
            xs = values.get(name, [])
            s[name] = {"median": float(np.median(xs)) if xs else None, "worst": max(xs) if xs else None}
    return out


def summary_markdown(summary: dict, title: str = "") -> str:
    """A Markdown table, one line per controller; the metric columns are over the completed runs only."""
    head = ["controller", "runs", "failed", "flagged"]
    for name, unit in SUMMARY_METRICS:
        head += [f"median {name} ({unit})", f"worst {name} ({unit})"]
    lines = ([f"# {title}", ""] if title else []) + ["| " + " | ".join(head) + " |",
                                                     "|" + "|".join([":---"] + ["---:"] * (len(head) - 1)) + "|"]
    for c, s in summary.items():
        cells = [c, str(s["runs"]), f"{s['failed']} ({s['diverged']} diverged, {s['errors']} errors)",
                 f"{s['flagged']} ({s['saturated']} saturated, {s['not_tracking']} not tracking)"]
        for name, _ in SUMMARY_METRICS:
            cells += [_fmt(s[name]["median"]), _fmt(s[name]["worst"])]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def plot_axes(rows, param_columns) -> list[str]:
    """Parameter columns worth an error-vs-parameter plot: numeric scalars with >= 2 distinct values."""
    axes = []
    for col in param_columns:
        if col in NOT_AXES:
            continue
        vals = [r.get(col) for r in rows]
        if all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in vals) and len(set(vals)) >= 2:
            axes.append(col)
    return axes


def plot_error_vs(rows, column: str, path, metric: str = "rms_error_window") -> Path:
    """Median ``metric`` against ``column`` per controller, with 25–75 % and 10–90 % bands; writes a PNG."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(6.4, 4.2), dpi=100)
    FigureCanvasAgg(fig)
    ax = fig.add_subplot(1, 1, 1)
    controllers = list(dict.fromkeys(str(r.get("controller")) for r in rows))
    for c in controllers:
        sel = [r for r in rows if str(r.get("controller")) == c]
        xs = sorted({r[column] for r in sel})
        med, q25, q75, q10, q90, fails = [], [], [], [], [], 0
        for x in xs:
            ys = [r[metric] for r in sel if r[column] == x and r.get("status") == COMPLETED
                  and isinstance(r.get(metric), (int, float))]
            fails += sum(1 for r in sel if r[column] == x and r.get("status") != COMPLETED)
            if ys:
                qs = np.quantile(ys, [0.5, 0.25, 0.75, 0.1, 0.9])
            else:
                qs = [np.nan] * 5
            for lst, q in zip((med, q25, q75, q10, q90), qs):
                lst.append(max(float(q), 1e-12) if np.isfinite(q) else np.nan)
        label = c + (f" ({fails} failed)" if fails else "")
        line, = ax.plot(xs, med, marker="o", label=label)
        ax.fill_between(xs, q10, q90, color=line.get_color(), alpha=0.12, linewidth=0)
        ax.fill_between(xs, q25, q75, color=line.get_color(), alpha=0.25, linewidth=0)
    ax.set_yscale("log")
    ax.set_xlabel(column)
    ax.set_ylabel(f"{metric} (rad)")
    ax.set_title(f"{metric} vs {column}\nmedian over the other parameters, 25–75 % and 10–90 % bands", fontsize=10)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    return _save_png(fig, path)


def plot_joint_metric(tables: dict, path, metric: str = "rms_error_window") -> Path:
    """Per joint, ``metric`` of every completed run (dots) and the median per controller (bars), one panel per table.

    Args:
        tables: ``{title: rows}`` (e.g. one sweep's :func:`~afcontrol.sweep.read_rows` per arm); a row's
            per-joint values are the columns ``<metric>_1 .. <metric>_n``.
        path: Output ``.png``.
        metric: A per-joint metric column prefix (rad for the error metrics; log scale).

    Returns:
        The written path. Failed runs are counted in the legend, not drawn.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(4.0 * len(tables) + 1.0, 4.0), dpi=100)
    FigureCanvasAgg(fig)
    axes = fig.subplots(1, len(tables), squeeze=False)[0]
    for ax, (title, rows) in zip(axes, tables.items()):
        controllers = list(dict.fromkeys(str(r.get("controller")) for r in rows))
        width = 0.8 / max(len(controllers), 1)
        for i, c in enumerate(controllers):
            sel = [r for r in rows if str(r.get("controller")) == c]
            ok = [r for r in sel if r.get("status") == COMPLETED]
            n = int(max((r.get("n_joints") or 0) for r in sel))
            ys = np.array([[r.get(f"{metric}_{j + 1}", np.nan) for j in range(n)] for r in ok], float).reshape(-1, n)
            x = np.arange(1, n + 1) + (i - (len(controllers) - 1) / 2) * width
            color = f"C{i % 10}"
            failed = len(sel) - len(ok)
            label = c + (f" ({failed} failed)" if failed else "")
            if ys.size:
                ax.bar(x, np.nanmedian(ys, axis=0), width=width, color=color, alpha=0.35, label=label)
                ax.plot(np.repeat(x[None, :], ys.shape[0], 0).ravel(), np.maximum(ys, 1e-12).ravel(), ".",
                        color=color, ms=4)
            else:
                ax.plot([], [], color=color, label=label)
        ax.set_yscale("log")
        ax.set_xticks(range(1, max(int(max((r.get("n_joints") or 0) for r in rows)), 1) + 1))
        ax.set_xlabel("joint")
        ax.set_title(title, fontsize=10)
        ax.grid(True, which="both", axis="y", alpha=0.3)
        ax.legend(fontsize=7)
    axes[0].set_ylabel(f"{metric} (rad)")
    fig.tight_layout()
    return _save_png(fig, path)


def write_summary(rows, param_columns, out_dir, title: str = "", plots: bool = True) -> list[Path]:
    """summary.md, summary.json and the error-vs-parameter plots into ``out_dir``; returns the paths."""
    out_dir = Path(out_dir)
    summary = summarize(rows)
    written = []
    for name, text in (("summary.md", summary_markdown(summary, title)),
                       ("summary.json", json.dumps(summary, indent=2) + "\n")):
        written.append(write_bytes_atomic(out_dir / name, text.encode("utf-8"))[0])
    if plots and rows:
        try:
            import matplotlib  # noqa: F401
        except ImportError:
            return written
        used = set()
        for col in plot_axes(rows, param_columns):
            short = col.rsplit(".", 1)[-1]
            name = short if short not in used else col.replace(".", "_")
            used.add(name)
            written.append(plot_error_vs(rows, col, out_dir / f"error_vs_{name}.png"))
    return written


def _fmt(x) -> str:
    return "n/a" if x is None else f"{x:.3e}"


def _save_png(fig, path) -> Path:
    """The figure as PNG at ``path``, written atomically (:func:`afcontrol.output.write_bytes_atomic`)."""
    buf = io.BytesIO()
    fig.savefig(buf, format="png")
    return write_bytes_atomic(Path(path), buf.getvalue())[0]
