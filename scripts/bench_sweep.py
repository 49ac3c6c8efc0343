"""Benchmark sweeps and batched simulation, in one run.

  * sweep throughput (simulated integration steps per second) of the same
    sweep (24 runs of 40 s of the 2-link adaptive fuzzy case, p varied) on 1 and
    on 2 local worker processes; target ratio >= 1.8;
  * batched simulation of 256 rollouts of the 2-link paper case (adaptive
    fuzzy, p = 0.2, paper disturbance, RK4 at 1 kHz, random initial states,
    2 s) against running them one at a time in this process, per rollout, on
    each single-run loop; target >= 5x against the Python loop. Also with a different p per rollout, and the paper's robust
    and computed-torque cases; with the largest difference between the two.

    python scripts/bench_sweep.py [--members 24] [--duration 40] [--rollouts 256] [--single 32] [--threads 1 2]

Timings exclude worker start-up and model building (both done before the clock starts); every
figure is the best of --repeat runs (the machine may be shared: other processes take cores).
"threads" is the batch's thread count: on the default "lanes" route, the threads that advance the
tiles of members (afcontrol.simulation.fused); the one-at-a-time runs use one core (only their lumped
uncertainty f is computed after the run on 2 threads), each timed on both single-run loops: the Python
loop (``step="python"``, the loop the >= 5x target was set against) and the compiled one (the default).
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
SCENARIOS = REPO / "scripts" / "scenarios"
PAPER = SCENARIOS / "paper_afc_20.toml"
#: Batched variants: (label, scenario, a different p per rollout?).
VARIANTS = (("adaptive fuzzy, p = 0.2, random initial states", "paper_afc_20", False),
            ("adaptive fuzzy, p in [0, 0.5] (one per rollout)", "paper_afc_20", True),
            ("robust, p = 0.2, random initial states", "paper_robust_20", False),
            ("computed torque, p = 0.2, random initial states", "paper_ct_20", False))


def sweep_rate(members: int, duration: float, workers: int, tmp: Path, tag: str) -> float:
    """Simulated steps per second of a sweep of ``members`` runs of the 2-link adaptive case (p varied)."""
    ps = ", ".join(f"{p:.4f}" for p in np.linspace(0.0, 0.5, members))
    path = tmp / f"bench_{tag}.toml"
    path.write_text(f'name = "bench"\nscenario = "{PAPER.as_posix()}"\n[grid]\n"plant.error.p" = [{ps}]\n'
                    f'[overrides]\n"timing.duration" = {duration}\n[outputs]\nplots = false\n')
    report = run_sweep(load_sweep(path), tmp / f"out_{tag}", workers=workers, progress=False,
                       echo=lambda *a: None)
    assert report.ran == members and report.failed == 0
    return report.steps_per_second


def best_of(fn, repeat: int):
    """(smallest wall time, last value) of ``repeat`` calls of fn()."""
    best, value = float("inf"), None
    for _ in range(repeat):
        t0 = time.perf_counter()
        value = fn()
        best = min(best, time.perf_counter() - t0)
    return best, value


def batched_vs_single(scenario: str, rollouts: int, single: int, duration: float, vary_p: bool, threads: int,
                      repeat: int):
    rng = np.random.default_rng(0)
    base = load_scenario(SCENARIOS / f"{scenario}.toml", overrides={"timing.duration": duration})
    ps = np.linspace(0.0, 0.5, rollouts) if vary_p else np.full(rollouts, 0.2)
    scenarios = [base.with_overrides({"plant.error.p": float(p), "initial.q": rng.uniform(-0.1, 0.1, 2).tolist()})
                 for p in ps]
    run_setups_batched([build(sc) for sc in scenarios[:8]], progress=False)  # warm-up (numba caches)
    run_setup(build(scenarios[0]), progress=False)
    setups = [build(sc) for sc in scenarios]
    t_batch, batched = best_of(lambda: run_setups_batched(setups, threads=threads, progress=False), repeat)
    idx = np.linspace(0, rollouts - 1, single).round().astype(int)
    t_single, worst = {}, 0.0
    for step in ("python", "compiled"):  # the single runs on each loop (compiled: the default now)
        singles = [build(scenarios[i]) for i in idx]
        run_setup(singles[0], progress=False, step=step)
        singles = [build(scenarios[i]) for i in idx]
        t, results = best_of(lambda: [run_setup(s, progress=False, step=step) for s in singles], repeat)
        t_single[step] = t / single
        for i, r in zip(idx, results):
            b = batched[i]
            for name in ("q", "v", "a", "tau", "f"):
                worst = max(worst, float(np.abs(getattr(b, name) - getattr(r, name)).max()))
    return t_batch, t_single, worst, batched[0].metadata["batch"]["dynamics"]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--members", type=int, default=24, help="sweep members (default 24)")
    ap.add_argument("--duration", type=float, default=40.0, help="simulated seconds per sweep member (default 40)")
    ap.add_argument("--rollouts", type=int, default=256, help="batch size (default 256)")
    ap.add_argument("--single", type=int, default=32, help="rollouts timed one at a time (default 32)")
    ap.add_argument("--batch-duration", type=float, default=2.0, help="simulated seconds per rollout (default 2)")
    ap.add_argument("--threads", type=int, nargs="+", default=[1, 2],
                    help="batch thread counts to try (default 1 2)")
    ap.add_argument("--repeat", type=int, default=3, help="timings are the best of this many (default 3)")
    args = ap.parse_args(argv)

    r1 = r2 = 0.0
    with tempfile.TemporaryDirectory() as tmp:
        for k in range(args.repeat):  # alternate, keep the best of each (the machine may be shared)
            r1 = max(r1, sweep_rate(args.members, args.duration, 1, Path(tmp), f"1_{k}"))
            r2 = max(r2, sweep_rate(args.members, args.duration, 2, Path(tmp), f"2_{k}"))
    print(f"sweep 1 worker: {r1:.4g} steps/s")
    print(f"sweep 2 workers: {r2:.4g} steps/s (ratio {r2 / r1:.2f}, target >= 1.8)")

    steps = int(round(args.batch_duration / 0.001))
    for what, scenario, vary_p in VARIANTS:
        for threads in args.threads:
            tb, ts, worst, route = batched_vs_single(scenario, args.rollouts, args.single, args.batch_duration, vary_p,
                                                     threads, args.repeat)
            per = tb / args.rollouts
            print(f"batched: {args.rollouts} rollouts of the 2-link paper case ({what}, {args.batch_duration:g} s, "
                  f"ABA route {route!r}, {threads} thread{'s' if threads > 1 else ''}): {tb:.3f} s, "
                  f"{per * 1e3:.2f} ms per rollout ({per / steps * 1e6:.2f} us per rollout-step)")
            for step, t in ts.items():
                target = " (target >= 5, set against this loop)" if step == "python" else ""
                print(f"  one at a time on the {step} loop: {t * 1e3:.2f} ms per rollout ({t / steps * 1e6:.2f} us "
                      f"per step, mean of {args.single}); batched is {t / per:.1f}x faster per rollout{target}")
            print(f"  max |batched - single| = {worst:.2e}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
