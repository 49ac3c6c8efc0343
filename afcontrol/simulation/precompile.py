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
inside the helper itself, nothing is started. A helper compiles under an
exclusive lock (:func:`lock_path`, one per numba cache folder and kernel
stamp): a second helper started meanwhile (a sweep starts one before its
workers do, and each worker its own) waits for the first and then finds the
leaves cached, so they are compiled once.
"""

from __future__ import annotations

import os
import subprocess
import sys
from contextlib import contextmanager

#: Set in the helper's environment (so that it starts no helper of its own).
HELPER_ENV = "AFCONTROL_PRECOMPILE_HELPER"


def start_helper():
    """Start the helper process if the leaves are not cached (and this is not a helper); returns its ``Popen``
    or None."""
    from afcontrol.numba_cache import is_cached
    from afcontrol.simulation.aba import aba_lanes

    if os.environ.get(HELPER_ENV) or is_cached(aba_lanes):
        return None
    try:
        # its stdin is a pipe this process holds open: the helper ends when it reads EOF (this process is gone)
        return subprocess.Popen([sys.executable, "-m", "afcontrol.simulation.precompile"], stdin=subprocess.PIPE,
                                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, close_fds=True,
                                env=dict(os.environ, **{HELPER_ENV: "1"}))
    except OSError:
        return None


def stop_helper(helper, kill: bool = False) -> None:
    """Wait for a helper of :func:`start_helper` (None: nothing), or kill it first."""
    if helper is None:
        return
    if kill:
        helper.kill()
    helper.wait()
    helper.stdin.close()


@contextmanager
def leaves_alongside():
    """While the body runs, a helper process compiles the step's leaves into numba's cache, if they are not
    cached; on exit, wait for it (kill it on an error). Yields the helper's ``Popen``, or None."""
    helper = start_helper()
    done = False
    try:
        yield helper
        done = True
    finally:
        stop_helper(helper, kill=not done)


def compile_leaves() -> list:
    """Compile (or load) the leaves of a one-member tile of a one-joint arm, but the
    :data:`~afcontrol.simulation.fused.LOCAL_KERNELS`; returns their function values."""
    import numpy as np
    import pinocchio as pin

    from afcontrol.simulation.aba import TreeModel
    from afcontrol.simulation.fused import LOCAL_KERNELS, Tile, leaf_functions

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
    out = [aba, rnea, *(f for name, f in zip(K._fields, K) if name not in LOCAL_KERNELS)]
    for f in out:
        f.__wrapper_address__()
    return out


def lock_path():
    """The lock file the helpers of this numba cache folder and these kernels compile under."""
    import tempfile
    from pathlib import Path

    from numba.core import config

    from afcontrol.numba_cache import kernel_stamp

    folder = Path(config.CACHE_DIR) if config.CACHE_DIR else Path(tempfile.gettempdir())
    return folder / f"afcontrol-leaves-{kernel_stamp()[:16]}.lock"


def _exit_at_eof() -> None:
    """End this process when its stdin reaches EOF: the process that started it (and holds the pipe) is gone."""
    sys.stdin.buffer.read()
    os._exit(0)


def main() -> int:
    """The helper process: compile the leaves (see the module), under :func:`lock_path`'s lock; ends early when
    its parent does (EOF on stdin)."""
    import threading

    threading.Thread(target=_exit_at_eof, name="afcontrol-exit-with-parent", daemon=True).start()
    try:
        import fcntl
    except ImportError:  # not POSIX: no lock (two helpers may then compile the same leaves)
        compile_leaves()
        return 0
    path = lock_path()
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "a") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)  # released when the file closes, or the process ends
        compile_leaves()
    return 0


if __name__ == "__main__":
    sys.exit(main())
