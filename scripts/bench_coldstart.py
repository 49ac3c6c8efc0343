"""Cold and warm start of `afcontrol paper --no-beyond` (issue 11's target: <= 10 s wall from an empty numba cache).

    python scripts/bench_coldstart.py [--repeat 3]

Each repeat runs the command twice in a fresh process: *cold* with NUMBA_CACHE_DIR set to a new empty folder
(every kernel compiled), then *warm* with the same folder (every kernel loaded). Printed per run: wall seconds and
CPU seconds of the process and its children (the compile helper included); then the medians, PASS/FAIL of the
cold median against 10 s; then one cold and one warm `afcontrol run` of the 2-link adaptive scenario (a single
run on the compiled loop); and the load average per core at the start and the end (the machine is shared: a busy
machine makes the wall times longer, the CPU times much less so).
"""

from __future__ import annotations

import argparse
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

TARGET = 10.0


#: The single run also timed cold and warm: a scenario run on the compiled loop (the default since issue 11).
RUN = ["run", str(Path(__file__).resolve().parent / "scenarios" / "paper_afc_20.toml"), "--no-plots", "--no-report"]


def paper_once(cache: str, out: str, command=("paper", "--no-beyond")) -> tuple[float, float]:
    """(wall s, CPU s of the command and its children) of one `afcontrol paper --no-beyond` (or ``command``)
    with this cache."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-m", "afcontrol.cli.main", *command, "--out", out],
                   env={**os.environ, "NUMBA_CACHE_DIR": cache}, check=True, stdout=subprocess.DEVNULL)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    return wall, (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3, help="cold/warm pairs (default 3)")
    args = ap.parse_args()
    load0 = os.getloadavg()[0] / os.cpu_count()
    runs = {"cold": [], "warm": []}
    with tempfile.TemporaryDirectory(prefix="afcontrol-coldstart-") as tmp:
        for k in range(args.repeat):
            cache = os.path.join(tmp, f"cache{k}")
            os.mkdir(cache)
            for kind in ("cold", "warm"):
                wall, cpu = paper_once(cache, os.path.join(tmp, f"out{k}_{kind}"))
                runs[kind].append((wall, cpu))
                print(f"  {kind} {k + 1}: {wall:6.2f} s wall, {cpu:6.2f} s CPU")
    for kind, rs in runs.items():
        wall, cpu = statistics.median(r[0] for r in rs), statistics.median(r[1] for r in rs)
        verdict = (" PASS" if wall <= TARGET else " FAIL") + f" (target <= {TARGET:g} s)" if kind == "cold" else ""
        print(f"afcontrol paper --no-beyond, {kind} numba cache: {wall:.2f} s wall (median of {len(rs)}), "
              f"{cpu:.2f} s CPU{verdict}")
    with tempfile.TemporaryDirectory(prefix="afcontrol-coldstart-") as tmp:
        cache = os.path.join(tmp, "cache")
        os.mkdir(cache)
        for kind in ("cold", "warm"):
            wall, cpu = paper_once(cache, os.path.join(tmp, f"run_{kind}"), RUN)
            print(f"afcontrol run scripts/scenarios/paper_afc_20.toml --no-plots --no-report (10 s, compiled loop), "
                  f"{kind} numba cache: {wall:.2f} s wall, {cpu:.2f} s CPU (one run)")
    print(f"load average per core: {load0:.2f} at the start, {os.getloadavg()[0] / os.cpu_count():.2f} at the end")
    return 0


if __name__ == "__main__":
    sys.exit(main())
