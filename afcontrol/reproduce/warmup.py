"""Compile and run the paper's cases on two cores when numba's cache is cold.

From an empty cache, compiling the kernels of ``afcontrol paper`` takes longer
than running the cases. The adaptive fuzzy step is the largest of them;
the robust and computed-torque laws, the integrator and
the trajectory kernels together take about as long. So, cold,
:func:`compiling_alongside` starts a helper process (``python -m
afcontrol.reproduce.warmup CASE... [--run FOLDER CASE...]``) that runs each of
:data:`HELPER_CASES` for two control periods, which compiles their kernels into
numba's on-disk cache, and says so on its standard output (:data:`COMPILED`);
this process compiles the adaptive step meanwhile (:func:`compile_local`, from
its argument types). :func:`run_split` (what ``afcontrol paper`` uses) then
lets the helper also run :data:`HELPER_RUNS` in full, saving each result into
a folder (:meth:`~afcontrol.simulation.Result.save`), while this process runs
the other cases; their results are loaded from that folder. The arrays are the
same bytes either way (a saved result loads bit for bit); only the wall times
differ.

If the helper fails, this process compiles or runs whatever it left undone
itself, only slower. With a warm cache nothing is started: starting a process
would cost more than the runs it took over.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

#: Cases whose kernels the helper process compiles (their laws, the plant's integrator, the trajectory).
HELPER_CASES = ("paper_robust_20", "paper_ct_20")
#: Cases the helper then runs in full for :func:`run_split` (so that both processes finish about together).
HELPER_RUNS = ("paper_robust_20", "paper_robust_50", "paper_robust_50_a200")
#: Control periods each helper run takes (enough to call every kernel of the step once).
HELPER_STEPS = 2
#: The line the helper prints once its kernels are compiled.
COMPILED = "compiled"
#: Seconds to wait for the helper at most (then it is killed, and its work done here).
HELPER_TIMEOUT = 900.0


def compiling_alongside(cases=HELPER_CASES, run=(), folder=None):
    """While the body runs, a helper process runs each paper case of ``cases`` for :data:`HELPER_STEPS`
    control periods (compiling their kernels into numba's cache), prints :data:`COMPILED`, then runs each case
    of ``run`` in full and saves its result as ``folder/NAME.npz``; on exit, wait for it (kill it on an error,
    or after :data:`HELPER_TIMEOUT`). Yields the helper's ``Popen``, or None when it cannot be started (then the
    body's caller compiles and runs it all). A context manager
    (:func:`afcontrol.simulation.precompile.alongside`)."""
    from afcontrol.simulation.precompile import alongside, start_process

    args = [sys.executable, "-m", "afcontrol.reproduce.warmup", *cases]
    if run:
        args += ["--run", str(folder), *run]
    helper = start_process(args, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, text=True)
    return alongside(helper, timeout=HELPER_TIMEOUT)


def wait_compiled(helper) -> bool:
    """Block until the helper (None: none) has printed :data:`COMPILED` or ended; returns whether it printed it."""
    if helper is None:
        return False
    for line in helper.stdout:
        if line.strip() == COMPILED:
            return True
    return False


def compile_local() -> None:
    """Compile (or load) the law this process compiles while the helper compiles the others: the adaptive step
    (as long to compile as the rest together), for the argument types every run passes it (six contiguous float64 vectors; :class:`~afcontrol.controllers.adaptive_fuzzy.AdaptiveFuzzy`)."""
    from numba import types

    from afcontrol.controllers.adaptive_fuzzy import afc_step

    afc_step.compile((types.float64[::1],) * 6)


def cold_cache() -> bool:
    """Whether numba's cache lacks the paper's kernels (tested on the adaptive step, the largest): a run compiles."""
    from afcontrol.controllers.adaptive_fuzzy import afc_step
    from afcontrol.numba_cache import is_cached

    return not is_cached(afc_step)


def compile_kernels(cases: dict) -> bool:
    """With a cold numba cache, compile the paper's kernels on two cores (see the module); returns whether it did.

    Args:
        cases: The paper's cases as scenario data, {name: mapping} (:func:`~afcontrol.reproduce.cases.paper_scenarios`).
    """
    if not cold_cache():
        return False
    with compiling_alongside(HELPER_CASES):
        compile_local()
    return True


def run_split(cases: dict, run_one, echo=None, meanwhile=None) -> dict:
    """Run every case; cold, on two cores (see the module). Returns {name: Result} in the order of ``cases``.

    Args:
        cases: {name: scenario data} (:func:`~afcontrol.reproduce.cases.paper_scenarios`).
        run_one: ``run_one(name) -> Result``: runs one case in this process.
        echo: None, or ``echo(name, result)`` for each case, in the order of ``cases``, once its result and
            those of the cases before it are there.
        meanwhile: None, or a function called, cold, once this process has compiled its kernels and before it
            waits for the helper's (work that would otherwise come later: imports of the figures' modules).
    """
    import tempfile

    from afcontrol.simulation import Result

    results, order, told = {}, list(cases), [0]

    def done(name, r):
        results[name] = r
        while echo and told[0] < len(order) and order[told[0]] in results:
            echo(order[told[0]], results[order[told[0]]])
            told[0] += 1

    if not cold_cache():
        for name in cases:
            done(name, run_one(name))
        return results
    mine = [name for name in cases if name not in HELPER_RUNS]
    with tempfile.TemporaryDirectory(prefix="afcontrol-paper-") as tmp:
        with compiling_alongside(HELPER_CASES, HELPER_RUNS, tmp) as helper:
            compile_local()
            if meanwhile is not None:
                meanwhile()
            wait_compiled(helper)  # its kernels are in the cache: the cases load them
            for name in mine:
                done(name, run_one(name))
        for name in HELPER_RUNS:
            path = Path(tmp) / f"{name}.npz"
            done(name, Result.load(path) if path.is_file() else run_one(name))
    return {name: results[name] for name in order}


def main(argv=None) -> int:
    """The helper process: ``CASE... [--run FOLDER CASE...]`` (see :func:`compiling_alongside`)."""
    from afcontrol.reproduce.cases import PAPER_STEP, case_scenario, paper_scenarios
    from afcontrol.scenario import run_scenario

    args = list(sys.argv[1:] if argv is None else argv)
    run, folder = [], None
    if "--run" in args:
        i = args.index("--run")
        folder, run, args = Path(args[i + 1]), args[i + 2:], args[:i]
    cases = paper_scenarios()
    for name in args:
        data = cases[name]
        data["timing"]["duration"] = HELPER_STEPS * data["timing"]["dt_control"]
        run_scenario(case_scenario(data), progress=False, step=PAPER_STEP)
    print(COMPILED, flush=True)
    cases = paper_scenarios()
    for name in run:
        run_scenario(case_scenario(cases[name]), progress=False, step=PAPER_STEP).save(folder / f"{name}.npz")
    return 0


if __name__ == "__main__":
    sys.exit(main())
