"""Run every shipped larger-arm scenario under every controller and print one Markdown table.

For each arm (scripts/scenarios/{panda,ur5,kinova,z1,talos_arm}.toml) and each controller (the
paper-preset adaptive fuzzy controller with universes spread over the reference, the tuned preset,
the robust controller, computed torque, PD + gravity): the largest and the mean over joints of the RMS
tracking error over the second half, and the mean chattering index.

    python scripts/arms_table.py
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from afcontrol.metrics import compute_metrics
from afcontrol.scenario import build, load_scenario, run_setup

ARMS = ("panda", "ur5", "kinova", "z1", "talos_arm")
RUNS = (("adaptive fuzzy (paper preset)", "adaptive_fuzzy", None), ("adaptive fuzzy (tuned preset)", "adaptive_fuzzy",
        {"preset": "tuned"}), ("robust", "robust", None), ("computed torque", "computed_torque", None),
        ("PD + gravity", "pd_gravity", None))


def main() -> None:
    folder = Path(__file__).resolve().parent / "scenarios"
    print("| arm | n | controller | max RMS e (rad) | mean RMS e (rad) | chattering (N·m/step) | status |")
    print("|---|---:|---|---:|---:|---:|---|")
    for arm in ARMS:
        sc = load_scenario(folder / f"{arm}.toml")
        for label, name, params in RUNS:
            setup = build(sc, controller=name, params=params)
            res = run_setup(setup, progress=False)
            m = compute_metrics(res)
            if m.rms_error_window is None:  # diverged: no window numbers
                print(f"| {arm} | {setup.robot.nv} | {label} | – | – | – | {m.label} |")
                continue
            rms = np.asarray(m.rms_error_window)
            print(f"| {arm} | {setup.robot.nv} | {label} | {rms.max():.2e} | {rms.mean():.2e} | "
                  f"{np.mean(m.chattering):.3g} | {m.label} |")


if __name__ == "__main__":
    main()
