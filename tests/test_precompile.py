"""Tests of the batch step's cold compile on two cores: declared function values, the leaves' helper process."""

from __future__ import annotations

import fcntl
import os
import subprocess
import sys
import time

import numba
import numpy as np
import pytest

from conftest import TWO_LINK_URDF, margin
from afcontrol.controllers import make_controller
from afcontrol.function_value import FunctionValue
from afcontrol.plant import Plant
from afcontrol.simulation import Timing, fused, leaves, precompile, simulate
from afcontrol.simulation.aba_one import aba_one, aba_rows, rnea_one
from afcontrol.trajectories import Sinusoid


@numba.njit
def _count_positive(x):
    c = 0
    for i in range(x.shape[0]):
        c += x[i] > 0.0
    return c


@numba.njit
def _call(f, x):
    return f(x)


def test_a_declared_function_value_compiles_at_its_first_use_and_checks_its_signature():
    x = np.array([1.0, -2.0, 3.0])
    declared = FunctionValue(_count_positive, x, restype=numba.int64)
    assert not _count_positive.signatures  # not compiled: only declared
    assert str(declared.signature()) == "(Array(float64, 1, 'C', False, aligned=True),) -> int64"
    assert _call(declared, x) == 2  # the caller is compiled from the type; the callee at the call
    assert len(_count_positive.signatures) == 1
    wrong = FunctionValue(_count_positive, np.zeros(2), restype=numba.float64)
    with pytest.raises(TypeError, match=r"_count_positive was declared \(Array\(float64, 1, 'C', False, "
                                        r"aligned=True\),\) -> float64 but compiles to .* -> int64"):
        wrong.__wrapper_address__()


def _a_tile(two_link, monkeypatch, single=False):
    """The first tile of a real two-member batch (``single``: of a single run on the compiled step), and a
    disturbance table of its run."""
    from afcontrol.batch import simulate_batch
    from afcontrol.plant import ScaleError

    seen = []
    prepare = fused.Tile.prepare

    def spy(self, REF, table, cfg):
        seen.append((self, table))
        return prepare(self, REF, table, cfg)

    monkeypatch.setattr(fused.Tile, "prepare", spy)
    traj = Sinusoid(np.array([0.5, 0.3]), np.array([0.2, 0.3]))
    plants = [Plant(two_link, error=ScaleError(p)) for p in (0.0, 0.2)]
    ctrls = [make_controller("robust", two_link, 1e-3) for _ in plants]
    if single:
        simulate(two_link, plants[0], ctrls[0], traj, Timing(0.002, 1e-3), progress=False, step="compiled")
    else:
        simulate_batch(two_link, plants, ctrls, traj, Timing(0.002, 1e-3), progress=False)
    return seen[0]


def test_the_helper_compiles_the_leaves_a_real_batch_declares(two_link, monkeypatch):
    """The helper's example tile has every leaf's types: its cache entries are the ones a batch loads."""
    tile, table = _a_tile(two_link, monkeypatch)
    aba, rnea, K = fused.leaf_functions(tile, table)
    real = [aba, rnea, *(f for name, f in zip(K._fields, K) if name not in fused.LOCAL_KERNELS)]
    helper = leaves.compile_leaves()
    assert [str(f.signature()) for f in helper] == [str(f.signature()) for f in real]
    assert [f.dispatcher for f in helper] == [f.dispatcher for f in real]
    assert len(real) == 2 + len(fused.Kernels._fields) - len(fused.LOCAL_KERNELS) == 11


def test_the_helper_compiles_the_leaves_a_single_run_declares(two_link, monkeypatch):
    """``--one``: the one-member ABA and RNEA of a single run on the compiled step, and the same kernels."""
    tile, table = _a_tile(two_link, monkeypatch, single=True)
    assert tile.single and tile.b1 - tile.b0 == 1
    aba, rnea, K = fused.leaf_functions(tile, table)
    real = [aba, rnea, *(f for name, f in zip(K._fields, K) if name not in fused.local_kernels(True))]
    assert len(real) == 2 + len(fused.Kernels._fields) == 13  # a single run's helper compiles every leaf
    helper = leaves.compile_leaves(one=True)
    assert [f.dispatcher for f in helper[:2]] == [aba_one, rnea_one]
    assert [str(f.signature()) for f in helper] == [str(f.signature()) for f in real]
    assert [f.dispatcher for f in helper] == [f.dispatcher for f in real]
    assert len(aba_rows.signatures) == 1  # f after the run: the helper compiled the run's own signature


def test_no_helper_is_started_once_this_process_has_the_leaves(two_link, monkeypatch):
    """After a run on the compiled step this process holds its leaves: the next run starts no helper, even
    where numba's cache cannot give them (a folder it cannot write), and a batch's leaves are another matter."""
    import afcontrol.numba_cache as numba_cache

    started = []
    monkeypatch.setattr(numba_cache, "is_cached", lambda f: False)
    monkeypatch.setattr(precompile, "start_process", lambda *a, **k: started.append(a[0]) or None)
    simulate(two_link, Plant(two_link), make_controller("robust", two_link, 1e-3), Sinusoid(np.array([0.5, 0.3]),
             np.array([0.2, 0.3])), Timing(0.002, 1e-3), progress=False, step="compiled")
    assert aba_one.overloads
    first = list(started)  # the run started one unless an earlier test's run had loaded the leaves
    assert first in ([], [[sys.executable, "-m", "afcontrol.simulation.leaves", "--one"]])
    started.clear()
    assert precompile.start_helper(single=True) is None and started == []
    from afcontrol.simulation.aba import aba_lanes

    if not aba_lanes.overloads:  # no batch ran in this process yet: its helper would start
        precompile.start_helper(single=False)
        assert started and started[0][-1] == "afcontrol.simulation.leaves"


def test_a_second_helper_waits_for_the_lock_of_the_first(tmp_path):
    """While another helper holds the lock, a helper does not compile; it finishes once the lock is free."""
    env = dict(os.environ)
    path = precompile.lock_path()
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "a") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        helper = subprocess.Popen([sys.executable, "-m", "afcontrol.simulation.leaves"], stdin=subprocess.PIPE,
                                  stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, env=env)
        time.sleep(1.0)
        assert helper.poll() is None  # waiting for the lock (or still importing): not done
    try:  # its stdin stays open (its parent is alive): it ends because it is done, and cleanly (exit code 0)
        helper.wait(timeout=margin(300))
        err = helper.stderr.read()
    finally:
        helper.kill()
        helper.stdin.close()
    assert helper.returncode == 0, err.decode()
    assert err == b""


def test_a_helper_ends_with_the_process_that_started_it(tmp_path):
    """The helper reads EOF on its stdin when its parent is gone (even by SIGKILL) and ends."""
    path = precompile.lock_path()
    path.parent.mkdir(parents=True, exist_ok=True)
    parent = ("import subprocess, sys, os\n"
              "h = subprocess.Popen([sys.executable, '-m', 'afcontrol.simulation.leaves'], stdin=subprocess.PIPE,\n"
              "                     stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)\n"
              "print(h.pid, flush=True)\n"
              "os.kill(os.getpid(), 9)\n")
    with open(path, "a") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)  # the helper blocks on it: only its parent's death can end it
        proc = subprocess.run([sys.executable, "-c", parent], capture_output=True, text=True, timeout=margin(60))
        pid = int(proc.stdout.split()[0])
        deadline = time.monotonic() + margin(60)
        while time.monotonic() < deadline and _alive(pid):
            time.sleep(0.05)
        assert not _alive(pid), "the helper outlived its parent"


def _alive(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(")", 1)[1].split()[0] != "Z"
    except FileNotFoundError:
        return False


def test_a_batched_sweep_warms_its_workers_up_on_the_batch(monkeypatch):
    """warm_up with ``"batch": true`` runs two members together (compiling the batch's step), not one alone."""
    import afcontrol.batch as batch
    import afcontrol.scenario as scenario
    from afcontrol.sweep.worker import warm_up

    calls = []
    monkeypatch.setattr(batch, "run_setups_batched", lambda setups, progress: calls.append(("batch", len(setups))))
    monkeypatch.setattr(scenario, "run_setup", lambda setup, progress: calls.append(("single", 1)))
    data = {"robot": {"source": str(TWO_LINK_URDF)}, "controller": {"name": "robust"},
            "timing": {"duration": 1.0, "dt_control": 0.001}}
    warm_up({"scenario": data, "path": None, "batch": True})
    assert calls == [("batch", 2)]
    calls.clear()
    warm_up({"scenario": data, "path": None})
    assert calls == [("single", 1)]


def test_a_batched_sweep_starts_the_helper_only_for_controllers_with_a_compiled_law():
    from types import SimpleNamespace

    from afcontrol.sweep.runner import _any_compiled_law

    def members(*names):
        return [SimpleNamespace(scenario={"controller": {"name": n}} if n else {}) for n in names]

    assert _any_compiled_law(members("robust", "no_such_controller"))
    assert _any_compiled_law(members(None))  # the default, adaptive_fuzzy
    assert not _any_compiled_law(members("no_such_controller"))
