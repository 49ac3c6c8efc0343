"""Cold start of the first batched sweep: 64 members of the 2-link adaptive fuzzy case from an empty numba cache.

Runs ``afcontrol sweep --no-report`` (the report's replays are single runs) on a sweep file of ``--members`` members (p varied, ``batch = --members``, one
local worker, ``--duration`` simulated seconds each) in a fresh process with ``NUMBA_CACHE_DIR`` set to
an empty folder (cold), then again in another fresh process on the cache the first filled (warm).
Prints each run's wall time and PASS/FAIL of the cold wall time against the target (20 s, issue 11).
Then the same batch in one fresh process on another empty cache, its wall and CPU time (the process's
own, and its leaves' helper process's: the sweep's worker is a process of its own, whose CPU the parent
cannot count) and numba's compile CPU time per dispatcher of the process (inclusive: a callee compiled from
inside its caller is counted in both).

    python scripts/bench_cold_sweep.py [--members 64] [--duration 2] [--target 20]

The machine may be shared: CPU seconds do not count the time other processes took the cores; wall
seconds do.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
PAPER = REPO / "scripts" / "scenarios" / "paper_afc_20.toml"


def sweep_file(folder: Path, members: int, duration: float) -> Path:
    """A sweep of ``members`` runs of the 2-link adaptive case (p in [0, 0.5]), all in one batch."""
    ps = ", ".join(f"{p:.4f}" for p in np.linspace(0.0, 0.5, members))
    path = folder / "cold_sweep.toml"
    path.write_text(f'name = "cold_sweep"\nscenario = "{PAPER.as_posix()}"\n[grid]\n"plant.error.p" = [{ps}]\n'
                    f'[overrides]\n"timing.duration" = {duration}\n[execution]\nbatch = {members}\n'
                    f'[outputs]\nplots = false\n')
    return path


def timed_sweep(path: Path, out: Path, cache: Path) -> float:
    """Wall seconds of ``afcontrol sweep path`` in a fresh process."""
    env = dict(os.environ, NUMBA_CACHE_DIR=str(cache))
    cmd = [sys.executable, "-m", "afcontrol", "sweep", str(path), "--out", str(out), "--workers", "1", "--no-report"]
    t0 = time.perf_counter()
    done = subprocess.run(cmd, env=env, cwd=REPO, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    if done.returncode != 0:
        raise SystemExit(f"afcontrol sweep failed ({done.returncode}): {done.stderr.strip()[-2000:]}")
    return wall


def compile_times(members: int, duration: float) -> None:
    """Print numba's compile time per dispatcher of one batch (run in a process with an empty cache)."""
    from numba.core import event

    starts, totals = {}, {}

    class Listener(event.Listener):
        def on_start(self, ev):
            starts[id(ev.data["dispatcher"]), str(ev.data["args"])] = time.process_time()

        def on_end(self, ev):
            d = ev.data["dispatcher"]
            key = id(d), str(ev.data["args"])
            name = f"{d.py_func.__module__}.{d.py_func.__qualname__}"
            totals[name] = totals.get(name, 0.0) + time.process_time() - starts.pop(key)

    event.register("numba:compile", Listener())
    from afcontrol.batch import run_setups_batched
    from afcontrol.scenario import build, load_scenario

    base = load_scenario(PAPER, overrides={"timing.duration": duration})
    setups = [build(base.with_overrides({"plant.error.p": float(p)})) for p in np.linspace(0.0, 0.5, members)]
    import resource

    t0, c0 = time.perf_counter(), time.process_time()
    k0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    run_setups_batched(setups, progress=False)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    k1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    child = (k1.ru_utime + k1.ru_stime) - (k0.ru_utime + k0.ru_stime)
    print(f"the same batch in one process, cold: {wall:.1f} s wall, {cpu:.1f} s CPU in the process and {child:.1f} s "
          f"in its helper (the step's leaves, afcontrol/simulation/precompile.py); compile CPU time per dispatcher "
          f"of the process (inclusive, s):")
    for name, t in sorted(totals.items(), key=lambda kv: -kv[1]):
        if t >= 0.05:
            print(f"  {t:7.2f}  {name}")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--members", type=int, default=64, help="sweep members, all in one batch (default 64)")
    ap.add_argument("--duration", type=float, default=2.0, help="simulated seconds per member (default 2)")
    ap.add_argument("--target", type=float, default=20.0, help="cold wall-time target, s (default 20)")
    ap.add_argument("--child-compile", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.child_compile:
        compile_times(args.members, args.duration)
        return 0
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        path = sweep_file(tmp, args.members, args.duration)
        cache = tmp / "numba_cache"
        cache.mkdir()
        cold = timed_sweep(path, tmp / "out_cold", cache)
        warm = timed_sweep(path, tmp / "out_warm", cache)
        verdict = "PASS" if cold <= args.target else "FAIL"
        print(f"first batched sweep, {args.members} members x {args.duration:g} s of the 2-link adaptive fuzzy case "
              f"(afcontrol sweep --no-report, 1 worker):")
        print(f"  cold (empty numba cache): {cold:.1f} s wall; target <= {args.target:g} s wall: {verdict}")
        print(f"  warm (the same cache, a new process): {warm:.1f} s wall")
        env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp / "numba_cache_2"))
        subprocess.run([sys.executable, __file__, "--child-compile", "--members", str(args.members),
                        "--duration", str(args.duration)], env=env, cwd=REPO, check=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
