"""Monte Carlo of random per-link errors on the panda scenario: the tuned fuzzy preset against the better baseline.

Each draw d replaces the scenario's [plant.error] by ``kind = "random"`` (mass, COM and
inertia bounds below) with ``seed = d``: the same plant for every controller. Each
adaptive fuzzy configuration is the tuned preset derived for its layout (and options
of the derivation, e.g. ``adapt_ratio``); the baselines are the robust controller and
computed torque with the scenario's parameters. For every joint the ratio is
min(robust, computed torque) / fuzzy of the RMS error over the second half; the
target is a ratio >= 100 on every joint of every draw.

    python scripts/coupling_mc.py [--draws 6] [--configs per_joint coupled coupled:adapt_ratio=0.7] [--slotine-li]

A configuration is ``layout[:option=value,...]`` with options of
:func:`afcontrol.controllers.tuning.tuned_params` (e.g. ``adapt_ratio``).
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from afcontrol.metrics import compute_metrics
from afcontrol.scenario import build, load_scenario, run_setup
from afcontrol.scenario.design import scenario_tuning

TARGET = 100.0


def run(setup) -> tuple[np.ndarray, float]:
    """RMS error over the second half per joint (rad; inf when the run did not complete) and the mean
    chattering index (N·m/step)."""
    m = compute_metrics(run_setup(setup, progress=False))
    if m.rms_error_window is None:
        return np.full(setup.robot.nv, np.inf), float("nan")
    return np.asarray(m.rms_error_window), float(np.mean(m.chattering))


def fuzzy_setup(sc, config: str):
    """The tuned preset derived for ``config`` = "layout[:option=value,...]" (options of tuned_params)."""
    layout, _, rest = config.partition(":")
    options = {k: float(v) for k, v in (kv.split("=") for kv in rest.split(",") if kv)}
    s0 = build(sc, controller="robust")  # robot, reference and timing only
    tuning = scenario_tuning(sc, s0.robot, s0.trajectory, s0.timing, params={"layout": layout}, **options)
    return build(sc, controller="adaptive_fuzzy", params=dict(tuning.params))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default=str(Path(__file__).resolve().parent / "scenarios" / "panda.toml"))
    ap.add_argument("--draws", type=int, default=6)
    ap.add_argument("--first", type=int, default=1, help="seed of the first draw")
    ap.add_argument("--mass", type=float, default=0.3)
    ap.add_argument("--com", type=float, default=0.02)
    ap.add_argument("--inertia", type=float, default=0.3)
    ap.add_argument("--configs", nargs="+", default=["per_joint", "per_joint:adapt_ratio=0.7", "coupled",
                                                      "coupled:adapt_ratio=0.7"])
    ap.add_argument("--slotine-li", action="store_true", help="also run slotine_li (its derived gains)")
    args = ap.parse_args(argv)
    base = load_scenario(args.scenario)
    error = {"kind": "random", "mass": args.mass, "com": args.com, "inertia": args.inertia}
    print(f"{base.name}: random per-link errors mass {args.mass:g}, com {args.com:g} m, inertia {args.inertia:g}; "
          f"draws {args.first}..{args.first + args.draws - 1}; ratio = min(robust, computed torque) / fuzzy, RMS e over the second half")
    print("| draw | controller | max RMS e (rad) | worst joint | worst ratio | ratio per joint | "
          "chattering × computed torque | better baseline max RMS e (rad) | s |")
    print("|---:|---|---:|---:|---:|---|---:|---:|---:|")
    configs = args.configs + (["slotine_li"] if args.slotine_li else [])
    worst = {c: np.inf for c in configs}
    for d in range(args.first, args.first + args.draws):
        sc = base.with_overrides({"plant.error": error, "seed": d})
        e_rb, _ = run(build(sc, controller="robust"))
        e_ct, chat_ct = run(build(sc, controller="computed_torque"))
        best = np.minimum(e_rb, e_ct)
        for config in configs:
            t0 = time.perf_counter()
            e, chat = run(build(sc, controller="slotine_li") if config == "slotine_li" else fuzzy_setup(sc, config))
            ratio = best / e
            j = int(np.argmin(ratio))
            worst[config] = min(worst[config], float(ratio[j]))
            print(f"| {d} | {config} | {e.max():.2e} | {j + 1} | {ratio[j]:.3g} | "
                  f"{', '.join(f'{r:.0f}' for r in ratio)} | {chat / chat_ct:.2f} | {best.max():.2e} | "
                  f"{time.perf_counter() - t0:.0f} |", flush=True)
    print()
    for config, w in worst.items():
        verdict = "PASS" if w >= TARGET else "FAIL"
        print(f"{verdict}: {config}: worst ratio over every joint and draw {w:.3g} (target >= {TARGET:.0f})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
