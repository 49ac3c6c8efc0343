"""Figures laid out like the paper's Figures 4 and 5 (matplotlib, drawn on an Agg canvas without pyplot)."""

from __future__ import annotations

from pathlib import Path


def plot_paper_figure(cases, path, title: str) -> Path:
    """One row per case: left, q vs q_d of both joints; right, the control input τ.

    Args:
        cases: Sequence of (panel label, Result).
        path: PNG file to write.
        title: Figure title.
    """
    import numpy as np
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    rows = len(cases)
    fig = Figure(figsize=(10, 2.6 * rows))  # no pyplot: no global state, no backend switch, no pyplot import
    FigureCanvasAgg(fig)
    axes = fig.subplots(rows, 2, squeeze=False)
    letters = "abcdefghijkl"
    for r, (label, res) in enumerate(cases):
        ax_q, ax_u = axes[r]
        for j, name in enumerate(res.joint_names):
            c = f"C{j}"
            ax_q.plot(res.t, res.q_d[:, j], color=c, lw=1.0, ls="--", label=f"q_d{j + 1}")
            ax_q.plot(res.t, res.q[:, j], color=c, lw=1.6, alpha=0.8, label=f"q{j + 1}")
            ax_u.plot(res.t, res.tau[:, j], color=c, lw=0.8, label=f"tau{j + 1}")
        late = res.t >= 0.2
        peak = float(np.abs(res.tau).max()) if res.tau.size else 0.0
        extra = ""
        if late.any():
            lo, hi = float(res.tau[late].min()), float(res.tau[late].max())
            pad = 0.1 * max(hi - lo, 1e-9)
            if peak > max(abs(lo), abs(hi)) + 2 * pad:
                ax_u.set_ylim(lo - pad, hi + pad)
                extra = f" (initial peak {peak:.0f} N·m off scale)"
        ax_q.set_title(f"({letters[2 * r]}) position tracking: {label}", fontsize=9)
        ax_u.set_title(f"({letters[2 * r + 1]}) control input{extra}", fontsize=9)
        ax_q.set_ylabel("rad")
        ax_u.set_ylabel("N·m")
        for ax in (ax_q, ax_u):
            ax.grid(alpha=0.3)
            ax.legend(fontsize=7, loc="upper right", ncol=2)
        if r == rows - 1:
            ax_q.set_xlabel("t (s)")
            ax_u.set_xlabel("t (s)")
    fig.suptitle(title, fontsize=11)
    # fixed margins (inches, for these font sizes) instead of tight_layout, which measured every text of the figure
    # by drawing it (0.3 s a figure, a third of its cost)
    height = 2.6 * rows
    fig.subplots_adjust(left=0.07, right=0.985, bottom=0.5 / height, top=1.0 - 0.55 / height, wspace=0.2,
                        hspace=0.66 / (2.6 - 1.05 / rows))
    path = Path(path)
    fig.savefig(path, dpi=90)
    return path
