"""Compile the batch step's leaves on a second core while this process compiles the rest.

From an empty numba cache the compiled step (:mod:`afcontrol.simulation.fused`)
compiles in pieces that do not wait for each other: the leaves (the lanes ABA
and RNEA, and the plant, integrator, log and sensing :class:`~afcontrol.simulation.fused.Kernels`),
about half the compile time, and the rest (the controllers' law, the plant step
and the step itself), which need only the leaves' *types* (declared
:class:`~afcontrol.function_value.FunctionValue`). So, cold,
:func:`leaves_alongside` starts a helper process (``python -m
afcontrol.simulation.leaves``, :mod:`afcontrol.simulation.leaves`) that compiles the leaves into numba's
on-disk cache for a one-member tile of a one-joint arm (the leaves' types do
not depend on the robot, the batch size or the controller), while this process
compiles the rest; then it waits for the helper, and the step's first call
loads the leaves from the cache.

The helper only fills numba's cache (its output is discarded) and ends when
the process that started it does: if it fails, the step compiles what is
missing itself, only slower. With a warm cache, or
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


def start_process(args, **popen):
    """``subprocess.Popen(args, close_fds=True, stderr=DEVNULL, **popen)``, or None when it cannot be started."""
    try:
        return subprocess.Popen(args, close_fds=True, stderr=subprocess.DEVNULL, **popen)
    except OSError:
        return None


def stop_process(process, kill: bool = False, timeout: float | None = None) -> None:
    """Wait for a process of :func:`start_process` (None: nothing), or kill it first; kill it after ``timeout``
    seconds of waiting; close its pipes."""
    if process is None:
        return
    if kill:
        process.kill()
    try:
        process.wait(timeout=timeout)
    except subprocess.TimeoutExpired:
        process.kill()
        process.wait()
    for pipe in (process.stdin, process.stdout):
        if pipe is not None:
            pipe.close()


@contextmanager
def alongside(process, timeout: float | None = None):
    """While the body runs, ``process`` (a ``Popen`` of :func:`start_process`, or None) runs too; on exit, wait
    for it (kill it on an error, or after ``timeout`` s). Yields ``process``."""
    done = False
    try:
        yield process
        done = True
    finally:
        stop_process(process, kill=not done, timeout=timeout)


def start_helper(single: bool = False):
    """Start the helper process if the leaves of a batch's step (``single``: of a single run's,
    :func:`~afcontrol.simulation.aba_one.dynamics_functions`) are neither in this process (an earlier run's) nor
    cached, and this is not a helper; returns its ``Popen`` or None."""
    from afcontrol.numba_cache import is_cached
    from afcontrol.simulation.aba_one import dynamics_functions

    aba = dynamics_functions(single)[0]  # compiled or loaded together with the other leaves
    if os.environ.get(HELPER_ENV) or aba.overloads or is_cached(aba):
        return None
    # its stdin is a pipe this process holds open: the helper ends when it reads EOF (this process is gone)
    args = [sys.executable, "-m", "afcontrol.simulation.leaves"] + (["--one"] if single else [])
    return start_process(args, stdin=subprocess.PIPE, stdout=subprocess.DEVNULL,
                         env=dict(os.environ, **{HELPER_ENV: "1"}))


def leaves_alongside(single: bool = False):
    """While the body runs, a helper process compiles the step's leaves (a single run's if ``single``) into
    numba's cache, if they are not cached; on exit, wait for it (kill it on an error). A context manager; yields the
    helper's ``Popen``, or None."""
    return alongside(start_helper(single))


def lock_path():
    """The lock file the helpers of this numba cache folder and these kernels compile under."""
    import tempfile
    from pathlib import Path

    from numba.core import config

    from afcontrol.numba_cache import kernel_stamp

    folder = Path(config.CACHE_DIR) if config.CACHE_DIR else Path(tempfile.gettempdir())
    return folder / f"afcontrol-leaves-{kernel_stamp()[:16]}.lock"  # one lock for both kinds of leaves
