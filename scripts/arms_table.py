"""Run every shipped larger-arm scenario under every controller and print one Markdown table.

For each arm (scripts/scenarios/{panda,ur5,kinova,z1,talos_arm}.toml) and each controller (the
paper-preset adaptive fuzzy controller with universes spread over the reference, the tuned preset,
the robust controller, computed torque, PD + gravity): the largest and the mean over joints of the RMS
tracking error over the second half, and the mean chattering index; then the same run with sensors
(:data:`~afcontrol.reproduce.beyond.WITH_SENSORS`: 18-bit encoders, velocity by difference filtered at
200 Hz, one control period of delay): its largest RMS error (of the true state) and mean chattering.
The status is the ideal run's, followed by the run with sensors' when it differs.

    python scripts/arms_table.py
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from afcontrol.metrics import compute_metrics
from afcontrol.reproduce.beyond import WITH_SENSORS
from afcontrol.scenario import build, load_scenario, run_setup

ARMS = ("panda", "ur5", "kinova", "z1", "talos_arm")
RUNS = (("adaptive fuzzy (paper preset)", "adaptive_fuzzy", None), ("adaptive fuzzy (tuned preset)", "adaptive_fuzzy",
        {"preset": "tuned"}), ("robust", "robust", None), ("computed torque", "computed_torque", None),
        ("PD + gravity", "pd_gravity", None))
HEADER = ("| arm | n | controller | max RMS e (rad) | mean RMS e (rad) | chattering (N·m/step) | "
          "max RMS e with sensors (rad) | chattering with sensors (N·m/step) | status |\n"
          "|---|---:|---|---:|---:|---:|---:|---:|---|")


def row(arm: str, n: int, label: str, ideal, sensed) -> str:
    """One table row from the ideal run's and the run with sensors' metrics (``rms_error_window`` None: diverged).

    A diverged run's numbers are "–"; the status is the ideal run's label, then ``; with sensors: <label>``
    when the run with sensors' label differs.
    """
    def cells(m, mean: bool) -> list[str]:
        if m.rms_error_window is None:
            return ["–"] * (3 if mean else 2)
        rms = np.asarray(m.rms_error_window)
        out = [f"{rms.max():.2e}"] + ([f"{rms.mean():.2e}"] if mean else [])
        return out + [f"{np.mean(m.chattering):.3g}"]

    status = ideal.label if sensed.label == ideal.label else f"{ideal.label}; with sensors: {sensed.label}"
    return "| " + " | ".join([arm, str(n), label, *cells(ideal, True), *cells(sensed, False), status]) + " |"


def main() -> None:
    folder = Path(__file__).resolve().parent / "scenarios"
    print(HEADER)
    for arm in ARMS:
        scenarios = [load_scenario(folder / f"{arm}.toml", overrides=o) for o in (None, WITH_SENSORS)]
        for label, name, params in RUNS:
            setups = [build(sc, controller=name, params=params) for sc in scenarios]
            ideal, sensed = (compute_metrics(run_setup(s, progress=False)) for s in setups)
            print(row(arm, setups[0].robot.nv, label, ideal, sensed), flush=True)


if __name__ == "__main__":
    main()
