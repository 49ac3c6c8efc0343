"""Compile the paper's kernels on two cores when numba's cache is cold.

From an empty cache, compiling the kernels of ``afcontrol paper`` takes longer
than running the cases. The adaptive fuzzy step is the largest of them
(:data:`LOCAL_CASES`); the robust and computed-torque laws, the integrator and
the trajectory kernels together take about as long. So, cold,
:func:`compile_kernels` starts a helper process (``python -m
afcontrol.reproduce.warmup CASE...``) that runs each of :data:`HELPER_CASES`
for two control periods, which compiles their kernels into numba's on-disk
cache, while this process compiles the laws of :data:`LOCAL_CASES` with one
control step of a throwaway controller each; then it waits for the helper.
The cases then load every kernel from the cache.

The helper only fills numba's cache (its runs are thrown away, its output
discarded): if it fails, the cases compile what is missing themselves,
only slower. With a warm cache nothing is started.
"""

from __future__ import annotations

import subprocess
import sys
from contextlib import contextmanager

#: Cases whose kernels the helper process compiles (their laws, the plant's integrator, the trajectory).
HELPER_CASES = ("paper_robust_20", "paper_ct_20")
#: Cases whose control law this process compiles meanwhile (the adaptive step: as long as the rest together).
LOCAL_CASES = ("paper_afc_20",)
#: Control periods each helper run takes (enough to call every kernel of the step once).
HELPER_STEPS = 2


@contextmanager
def compiling_alongside(cases=HELPER_CASES):
    """While the body runs, a helper process runs each paper case of ``cases`` for :data:`HELPER_STEPS`
    control periods (compiling their kernels into numba's cache); on exit, wait for it (kill it on an error).
    Yields the helper's ``Popen``, or None when it cannot be started (then the body's caller compiles it all)."""
    try:
        helper = subprocess.Popen([sys.executable, "-m", "afcontrol.reproduce.warmup", *cases],
                                  stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                                  close_fds=True)
    except OSError:
        yield None
        return
    done = False
    try:
        yield helper
        done = True
    finally:
        if not done:
            helper.kill()
        helper.wait()


def compile_kernels(cases: dict) -> bool:
    """With a cold numba cache, compile the paper's kernels on two cores (see the module); returns whether it did.

    Args:
        cases: The paper's cases as scenario data, {name: mapping} (:func:`~afcontrol.reproduce.cases.paper_scenarios`).
    """
    from afcontrol.controllers.adaptive_fuzzy import afc_step
    from afcontrol.numba_cache import is_cached

    if is_cached(afc_step):
        return False
    with compiling_alongside(HELPER_CASES):
        import numpy as np

        from afcontrol.reproduce.cases import case_scenario
        from afcontrol.scenario import build

        for name in LOCAL_CASES:  # a throwaway controller: one step compiles its law
            setup = build(case_scenario(cases[name]))
            zero = np.zeros(setup.robot.nv)
            setup.controller.compute(0.0, setup.q0.copy(), zero.copy(), setup.q0.copy(), zero.copy(), zero.copy())
    return True


def main(argv=None) -> int:
    """Run each named paper case for :data:`HELPER_STEPS` control periods (the helper process)."""
    from afcontrol.reproduce.cases import case_scenario, paper_scenarios
    from afcontrol.scenario import run_scenario

    cases = paper_scenarios()
    for name in sys.argv[1:] if argv is None else argv:
        data = cases[name]
        data["timing"]["duration"] = HELPER_STEPS * data["timing"]["dt_control"]
        run_scenario(case_scenario(data), progress=False)
    return 0


if __name__ == "__main__":
    sys.exit(main())
