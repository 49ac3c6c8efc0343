"""Slotine–Li against the tuned adaptive fuzzy preset, robust and computed torque: one Markdown table.

Cases: the paper's 2-link arm at 20 % and 50 % error (30 s, paper disturbance), 50 % without the disturbance
(purely parametric), a 1 kg payload on the tool from t = 10 s, joint friction (viscous 0.5 N·m·s/rad, Coulomb
0.3 N·m) with Slotine–Li with and without its friction columns, and every shipped larger arm (10 s).
RMS e per joint over the last 5 s (2-link) or the second half (arms), and the chattering index.

    python scripts/bench_slotine_li.py
"""

from __future__ import annotations

import time

import numpy as np

from afcontrol.metrics import compute_metrics
from afcontrol.reproduce.beyond import arm_scenarios, two_link_scenario
from afcontrol.scenario import build, load_scenario, run_setup

RUNS = (("tuned AFC", "adaptive_fuzzy", {"preset": "tuned"}), ("Slotine-Li", "slotine_li", {}),
        ("Slotine-Li + friction columns", "slotine_li", {"viscous": True, "coulomb": True}),
        ("robust", "robust", {"preset": "paper"}), ("computed torque", "computed_torque", {"preset": "paper"}))
FRICTION = {"source": "params", "viscous": 0.5, "coulomb": 0.3}


def two_link_cases() -> dict:
    sc20, sc50 = two_link_scenario(0.2, 30.0), two_link_scenario(0.5, 30.0)
    return {"2-link 20 %": sc20, "2-link 50 %": sc50,
            "2-link 50 %, no disturbance": sc50.with_overrides({"plant.disturbance": []}),
            "2-link 20 %, 1 kg payload from 10 s": sc20.with_overrides(
                {"plant.payload": [{"link": "tool", "mass": 1.0, "t_on": 10.0}]}),
            "2-link 20 %, friction": sc20.with_overrides({"plant.friction": FRICTION})}


def row(case: str, label: str, sc, name: str, params: dict, window) -> str:
    cp = sc.controller.params  # slotine_li reads alpha, beta from the scenario itself
    shared = {} if name == "slotine_li" else {k: cp[k] for k in ("alpha", "beta") if k in cp}
    p = {**shared, **params}
    setup = build(sc, controller=name, params=p)
    t0 = time.perf_counter()
    res = run_setup(setup, progress=False)
    wall = time.perf_counter() - t0
    if not res.success:
        return f"| {case} | {label} | FAILED: {res.message} | | |"
    m = compute_metrics(res, window=window)
    rms = ", ".join(f"{x:.2e}" for x in m.rms_error_window)
    return f"| {case} | {label} | {max(m.rms_error_window):.2e} | {rms} | {np.mean(m.chattering):.3g} | {wall:.1f} |"


def main() -> None:
    print("| case | controller | max RMS e (rad) | RMS e per joint (rad) | chattering (N·m/step) | wall (s) |")
    print("|---|---|---:|---|---:|---:|")
    for case, sc in two_link_cases().items():
        for label, name, params in RUNS:
            if "friction columns" in label and "friction" not in case:
                continue
            print(row(case, label, sc, name, params, (25.0, 30.0)), flush=True)
    for path in arm_scenarios():
        sc = load_scenario(path)
        T = float(sc.timing.duration)
        for label, name, params in RUNS:
            print(row(sc.name, label, sc, name, params, (T / 2, T)), flush=True)


if __name__ == "__main__":
    main()
