"""The helper process of :mod:`afcontrol.simulation.precompile`: compile the batch step's leaves into numba's cache.

``python -m afcontrol.simulation.leaves [--one]`` compiles (or loads) the lanes ABA and
RNEA (with ``--one``: the one-member ABA and RNEA of a single run, :mod:`~afcontrol.simulation.aba_one`)
and the :class:`~afcontrol.simulation.fused.Kernels` but the
:func:`~afcontrol.simulation.fused.local_kernels` (with ``--one`` also the ABA at rows that computes f after a single
run), for a tile of a
one-joint arm (the leaves' types do not depend on the robot, the batch size or
the controller), under :func:`~afcontrol.simulation.precompile.lock_path`'s
lock, and ends early when the process that started it does (EOF on stdin).
"""

from __future__ import annotations

import os
import sys


def compile_leaves(one: bool = False) -> list:
    """Compile (or load) the leaves of a one-member tile of a one-joint arm (a single run's if ``one``, else a
    batch's), but the :func:`~afcontrol.simulation.fused.local_kernels`; with ``one`` also
    :func:`~afcontrol.simulation.aba_one.aba_rows` (f after a single run). Returns the leaves' function values."""
    import numpy as np
    import pinocchio as pin

    from afcontrol.simulation.aba import TreeModel
    from afcontrol.simulation.fused import Tile, leaf_functions, local_kernels

    model = pin.Model()
    joint = model.addJoint(0, pin.JointModelRY(), pin.SE3.Identity(), "joint1")
    model.appendBodyToJoint(joint, pin.Inertia.FromSphere(1.0, 0.1), pin.SE3.Identity())
    n, B = 1, 1
    tree = TreeModel(model, [model])
    tile = object.__new__(Tile)  # only its arrays: the types of every tile's
    tile.single = one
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
    out = [aba, rnea, *(f for name, f in zip(K._fields, K) if name not in local_kernels(one))]
    for f in out:
        f.__wrapper_address__()
    if one:  # f after the run (simulator.lumped_uncertainty) on the nominal model's one-member tree
        from afcontrol.simulation.aba_one import aba_rows

        aba_rows(Q, V, Q.copy(), np.zeros((B, n)), *tree.arrays)
    return out


def _exit_at_eof() -> None:
    """End this process when its stdin reaches EOF: the process that started it (and holds the pipe) is gone."""
    sys.stdin.buffer.read()
    os._exit(0)


def _done() -> None:
    """End this process now, with exit code 0. A normal interpreter shutdown would abort (SIGABRT, Python's fatal
    error "_enter_buffered_busy") while the thread of :func:`_exit_at_eof` is blocked reading stdin, which it is
    whenever the parent outlives the compile; numba's cache files are written and closed by then."""
    sys.stdout.flush()
    os._exit(0)


def main() -> int:
    """The helper process: compile the leaves (see the module), under :func:`lock_path`'s lock; ends early when
    its parent does (EOF on stdin)."""
    import threading

    threading.Thread(target=_exit_at_eof, name="afcontrol-exit-with-parent", daemon=True).start()
    try:
        import fcntl
    except ImportError:  # not POSIX: no lock (two helpers may then compile the same leaves)
        compile_leaves("--one" in sys.argv[1:])
        _done()
    from afcontrol.simulation.precompile import lock_path

    path = lock_path()
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "a") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)  # released when the file closes, or the process ends
        compile_leaves("--one" in sys.argv[1:])
    _done()


if __name__ == "__main__":
    sys.exit(main())
