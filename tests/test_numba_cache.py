"""Tests of afcontrol.numba_cache: a kernel's disk cache is stale when any kernel file changes, and hit otherwise."""

from __future__ import annotations

import importlib
import os
import shutil
import subprocess
import sys

from conftest import margin
from numba.core.caching import NullCache
from numba.core.registry import CPUDispatcher as Dispatcher
from afcontrol import numba_cache
from afcontrol.controllers.adaptive_fuzzy import afc_step
from afcontrol.simulation.fused import advance

# begin_period (simulation/kernels.py) calls joint_torque (plant/plant.py): numba compiles the callee into it
RUN = ("import numpy as np; from numba.core import event; seen = []\n"
       "class L(event.Listener):\n"
       "    def on_start(self, ev): seen.append(ev.data['dispatcher'].py_func.__name__)\n"
       "    def on_end(self, ev): pass\n"
       "event.register('numba:compile', L())\n"
       "from afcontrol.simulation import kernels as sk\n"
       "S = np.zeros((sk.N_ROWS, 2)); sk.begin_period(np.zeros(2), S, np.zeros((1, 2)), 0)\n"
       "print(S[sk.TOT].tolist(), sorted(set(seen)))")


def test_the_locator_comes_first_and_serves_afcontrol_kernels():
    assert numba_cache.CACHE_IMPL._locator_classes[0] is numba_cache.KernelCacheLocator
    for kernel in (afc_step, advance):
        locator = kernel._cache._impl.locator
        assert isinstance(locator, numba_cache.KernelCacheLocator)
        assert locator.get_source_stamp()[1] == numba_cache.kernel_stamp()
    files = {p.relative_to(numba_cache.PACKAGE).as_posix() for p in numba_cache.kernel_files()}
    assert {"simulation/fused.py", "simulation/aba.py", "controllers/laws.py", "plant/plant.py",
            "fuzzy/kernels.py"} <= files and "metrics.py" not in files


def test_every_cached_kernel_of_every_kernel_file_uses_it():
    # a new package of kernels must import afcontrol.numba_cache first (as the five packages' __init__ do)
    seen = 0
    for path in numba_cache.kernel_files():
        rel = path.relative_to(numba_cache.PACKAGE.parent).with_suffix("")
        module = importlib.import_module(".".join(p for p in rel.parts if p != "__init__"))
        for obj in vars(module).values():
            if isinstance(obj, Dispatcher) and obj.py_func.__module__ == module.__name__ and \
                    not isinstance(obj._cache, NullCache):
                assert isinstance(obj._cache._impl.locator, numba_cache.KernelCacheLocator), obj
                seen += 1
    assert seen >= 60  # 65 when written


def test_a_function_outside_afcontrol_keeps_numbas_own_locator(tmp_path):
    src = tmp_path / "elsewhere.py"
    src.write_text("def f():\n    return 1\n")
    ns: dict = {}
    exec(compile(src.read_text(), str(src), "exec"), ns)
    assert numba_cache.KernelCacheLocator.from_function(ns["f"], str(src)) is None


def test_an_edit_in_a_callees_file_recompiles_its_callers_and_an_unchanged_tree_hits_the_cache(tmp_path):
    # a copy of the package, so that its plant.py can be edited; its own fresh numba cache
    pkg = tmp_path / "src" / "afcontrol"
    shutil.copytree(numba_cache.PACKAGE, pkg, ignore=shutil.ignore_patterns("__pycache__"))
    env = {**os.environ, "PYTHONPATH": str(pkg.parent), "NUMBA_CACHE_DIR": str(tmp_path / "cache")}

    def run():
        out = subprocess.run([sys.executable, "-c", RUN], capture_output=True, text=True, env=env, check=True,
                             cwd=tmp_path, timeout=margin(180))
        return out.stdout.strip()

    assert run() == "[0.0, 0.0] ['begin_period']"  # cold: compiled
    assert run() == "[0.0, 0.0] []"  # warm: from the cache
    plant = pkg / "plant" / "plant.py"
    text = plant.read_text(encoding="utf-8")
    assert text.count("return t + tau_d") == 1, "joint_torque's return line changed: update this test"
    plant.write_text(text.replace("return t + tau_d", "return 1.0 + t + tau_d"), encoding="utf-8")
    # numba alone keys begin_period on simulation/kernels.py only and would print the stale [0.0, 0.0]
    assert run() == "[1.0, 1.0] ['begin_period']"


def test_is_cached_says_whether_a_kernel_would_load_from_the_cache(tmp_path):
    code = ("import numpy as np\n"
            "from afcontrol.numba_cache import is_cached\n"
            "from afcontrol.simulation.kernels import state_bad, rk4_stage\n"
            "before = is_cached(state_bad)\n"
            "state_bad(np.zeros(2), np.zeros(2), 1.0, 1.0)\n"
            "print(before, is_cached(state_bad), is_cached(rk4_stage), is_cached(len))")
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "cache")}

    def run():
        return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, check=True,
                              timeout=margin(180)).stdout.split()

    assert run() == ["False", "True", "False", "True"]  # cold; compiled (and saved); never compiled; not a kernel
    assert run() == ["True", "True", "False", "True"]  # another process finds it
