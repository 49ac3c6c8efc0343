"""docs/adaptive_mc.png and a Markdown table from the adaptive_mc_* sweeps (tuned AFC vs Slotine-Li).

    for a in two_link panda ur5; do afcontrol sweep scripts/sweeps/adaptive_mc_$a.toml --out results/adaptive_mc_$a; done
    python scripts/plot_adaptive_mc.py [results] [docs/adaptive_mc.png]
"""

import sys
from pathlib import Path

import numpy as np

from afcontrol.sweep import read_rows
from afcontrol.sweep.summary import plot_joint_metric

ARMS = ("two_link", "panda", "ur5")


def main(results="results", png="docs/adaptive_mc.png"):
    tables = {a: read_rows(Path(results) / f"adaptive_mc_{a}" / "results.csv") for a in ARMS}
    plot_joint_metric({f"{a} ({len(rows) // 2} draws)": rows for a, rows in tables.items()}, png)
    print("| arm | controller | completed | worst joint's RMS e (rad), median [max] over draws | "
          "best joint's | chattering (N·m/step), median |")
    print("|---|---|---|---|---|---|")
    for arm, rows in tables.items():
        for c in dict.fromkeys(r["controller"] for r in rows):
            sel = [r for r in rows if r["controller"] == c]
            ok = [r for r in sel if r["status"] == "completed"]
            per = np.array([[r[f"rms_error_window_{j + 1}"] for j in range(r["n_joints"])] for r in ok])
            worst, best = per.max(axis=1), per.min(axis=1)
            chat = np.median([r["chattering"] for r in ok])
            print(f"| {arm} | {c} | {len(ok)}/{len(sel)} | {np.median(worst):.2e} [{worst.max():.2e}] | "
                  f"{np.median(best):.2e} [{best.max():.2e}] | {chat:.3g} |")
    print(f"wrote {png}")


if __name__ == "__main__":
    main(*sys.argv[1:])
