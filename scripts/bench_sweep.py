"""Benchmark sweeps and batched simulation, in one run.

  * sweep throughput (simulated integration steps per second) of the same
    sweep (the 2-link adaptive fuzzy case over a grid of parameter errors p) on
    1 and on 2 local worker processes; target ratio >= 1.8;
  * batched simulation of 256 rollouts of the 2-link paper case (adaptive
    fuzzy, p = 0.2, paper disturbance, RK4 at 1 kHz, random initial states,
    2 s) against running them one at a time in this process, per rollout;
    target >= 5x. Also the variant with a different p per rollout (the
    "scaled" ABA route), and the largest difference between the two.

    python scripts/bench_sweep.py [--members 24] [--duration 6] [--rollouts 256] [--single 32]

Timings exclude worker start-up and model building (both done before the clock starts).
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np

from afcontrol.batch import run_setups_batched
from afcontrol.scenario import build, load_scenario, run_setup
from afcontrol.sweep import load_sweep, run_sweep

REPO = Path(__file__).resolve().parents[1]
PAPER = REPO / "scripts" / "scenarios" / "paper_afc_20.toml"


def sweep_rate(members: int, duration: float, workers: int, tmp: Path) -> float:
    ps = ", ".join(f"{p:.4f}" for p in np.linspace(0.0, 0.5, members))
    path = tmp / f"bench_{workers}.toml"
    path.write_text(f'name = "bench"\nscenario = "{PAPER.as_posix()}"\n[grid]\n"plant.error.p" = [{ps}]\n'
                    f'[overrides]\n"timing.duration" = {duration}\n[outputs]\nplots = false\n')
    report = run_sweep(load_sweep(path), tmp / f"out_{workers}", workers=workers, progress=False,
                       echo=lambda *a: None)
    assert report.ran == members and report.failed == 0
    return report.steps_per_second


def batched_vs_single(rollouts: int, single: int, duration: float, vary_p: bool):
    rng = np.random.default_rng(0)
    base = load_scenario(PAPER, overrides={"timing.duration": duration})
    ps = np.linspace(0.0, 0.5, rollouts) if vary_p else np.full(rollouts, 0.2)
    scenarios = [base.with_overrides({"plant.error.p": float(p), "initial.q": rng.uniform(-0.1, 0.1, 2).tolist()})
                 for p in ps]
    run_setups_batched([build(sc) for sc in scenarios[:8]], progress=False)  # warm-up (numba caches)
    run_setup(build(scenarios[0]), progress=False)
    setups = [build(sc) for sc in scenarios]
    t0 = time.perf_counter()
    batched = run_setups_batched(setups, progress=False)
    t_batch = time.perf_counter() - t0
    idx = np.linspace(0, rollouts - 1, single).round().astype(int)
    singles = [build(scenarios[i]) for i in idx]
    t0 = time.perf_counter()
    results = [run_setup(s, progress=False) for s in singles]
    t_single = (time.perf_counter() - t0) / single
    worst = 0.0
    for i, r in zip(idx, results):
        b = batched[i]
        for name in ("q", "v", "a", "tau", "f"):
            worst = max(worst, float(np.abs(getattr(b, name) - getattr(r, name)).max()))
    return t_batch, t_single, worst, batched[0].metadata["batch"]["dynamics"]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--members", type=int, default=24, help="sweep members (default 24)")
    ap.add_argument("--duration", type=float, default=6.0, help="simulated seconds per sweep member (default 6)")
    ap.add_argument("--rollouts", type=int, default=256, help="batch size (default 256)")
    ap.add_argument("--single", type=int, default=32, help="rollouts timed one at a time (default 32)")
    ap.add_argument("--batch-duration", type=float, default=2.0, help="simulated seconds per rollout (default 2)")
    args = ap.parse_args(argv)

    with tempfile.TemporaryDirectory() as tmp:
        r1 = sweep_rate(args.members, args.duration, 1, Path(tmp))
        r2 = sweep_rate(args.members, args.duration, 2, Path(tmp))
    print(f"sweep 1 worker: {r1:.4g} steps/s")
    print(f"sweep 2 workers: {r2:.4g} steps/s (ratio {r2 / r1:.2f}, target >= 1.8)")

    for vary_p, what in ((False, "p = 0.2, random initial states"), (True, "p in [0, 0.5], one per rollout")):
        tb, ts, worst, route = batched_vs_single(args.rollouts, args.single, args.batch_duration, vary_p)
        per = tb / args.rollouts
        print(f"batched ({args.rollouts} rollouts of the 2-link paper case, {what}, {args.batch_duration:g} s, "
              f"ABA route {route!r}): {tb:.3f} s, {per * 1e3:.2f} ms per rollout")
        print(f"one at a time: {ts * 1e3:.2f} ms per rollout (mean of {args.single}); "
              f"batched is {ts / per:.1f}x faster per rollout (target >= 5); max |batched - single| = {worst:.2e}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
