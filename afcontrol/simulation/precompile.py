"""Compile the batch step's leaves on a second core while this process compiles the rest.

From an empty numba cache the compiled step (:mod:`afcontrol.simulation.fused`)
compiles in pieces that do not wait for each other: the leaves (the lanes ABA
and RNEA, and the plant, integrator, log and sensing :class:`~afcontrol.simulation.fused.Kernels`),
about half the compile time, and the rest (the controllers' law, the plant step
and the step itself), which need only the leaves' *types* (declared
:class:`~afcontrol.function_value.FunctionValue`). So, cold,
:func:`leaves_alongside` starts a helper process (``python -m
afcontrol.simulation.precompile``) that compiles the leaves into numba's
on-disk cache for a one-member tile of a one-joint arm (the leaves' types do
not depend on the robot, the batch size or the controller), while this process
compiles the rest; then it waits for the helper, and the step's first call
loads the leaves from the cache.

The helper only fills numba's cache (its output is discarded): if it fails,
the step compiles what is missing itself, only slower. With a warm cache, or
inside the helper itself, nothing is started.
"""

from __future__ import annotations

import os
import subprocess
import sys
from contextlib import contextmanager

#: Set in the helper's environment (so that it starts no helper of its own).
HELPER_ENV = "AFCONTROL_PRECOMPILE_HELPER"


@contextmanager
def leaves_alongside():
    """While the body runs, a helper process compiles the step's leaves into numba's cache, if they are not
    cached; on exit, wait for it (kill it on an error). Yields the helper's ``Popen``, or None."""
    from afcontrol.numba_cache import is_cached
    from afcontrol.simulation.aba import aba_lanes

    if os.environ.get(HELPER_ENV) or is_cached(aba_lanes):
        yield None
        return
    try:
        helper = subprocess.Popen([sys.executable, "-m", "afcontrol.simulation.precompile"],
                                  stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                                  close_fds=True, env=dict(os.environ, **{HELPER_ENV: "1"}))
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


def compile_leaves() -> list:
    """Compile (or load) the leaves of a one-member tile of a one-joint arm; returns their function values."""
    import numpy as np
    import pinocchio as pin

    from afcontrol.simulation.aba import TreeModel
    from afcontrol.simulation.fused import Tile, leaf_functions

    model = pin.Model()
    joint = model.addJoint(0, pin.JointModelRY(), pin.SE3.Identity(), "joint1")
    model.appendBodyToJoint(joint, pin.Inertia.FromSphere(1.0, 0.1), pin.SE3.Identity())
    n, B = 1, 1
    tree = TreeModel(model, [model])
    tile = object.__new__(Tile)  # only its arrays: the types of every tile's
    Q, V = np.zeros((B, n)), np.zeros((B, n))
    scratch = tuple(np.zeros((B, n)) for _ in range(12))
    tile.S = (Q, V, np.zeros((B, 1)), np.zeros((B, n)), np.zeros((B, n)), *scratch, np.ones(B, dtype=np.bool_),
              np.zeros(B, dtype=np.int64), np.zeros((B, n)), np.zeros((B, n)), np.zeros((B, n)))
    tile.P = (np.zeros((3, B, n)), np.zeros(B), np.zeros(B, dtype=np.int64))
    tile.L = (*(np.zeros((B, 1, n)) for _ in range(5)), np.zeros((B, 1, 1)), np.zeros((B, 1, n)))
    tile.SE = (np.zeros((B, 4, n)), np.zeros((B, 1, 2, n)), *(np.zeros((B, n)) for _ in range(4)),
               *(np.zeros((B, 1, n)) for _ in range(3)))
    tile.tree = tree
    aba, rnea, K = leaf_functions(tile, np.zeros((1, 1, 3, 1, n)))
    out = [aba, rnea, *K]
    for f in out:
        f.__wrapper_address__()
    return out


def main() -> int:
    """The helper process: compile the leaves (see the module)."""
    compile_leaves()
    return 0


if __name__ == "__main__":
    sys.exit(main())
