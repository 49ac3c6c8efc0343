"""Tests of afcontrol.function_value: a compiled kernel passed to another as a value, compiled and cached apart."""

from __future__ import annotations

import os
import subprocess
import sys

import numba
import numpy as np
import pytest

from conftest import margin
from afcontrol.function_value import FunctionValue

KERNELS = '''
import numba

@numba.njit(cache=True)
def axpy(x, y, a):
    for i in range(x.shape[0]):
        y[i] += a * x[i]

@numba.njit(cache=True)
def twice(f, x, y):
    f(x, y, 2.0)
    f(x, y, 0.5)
'''

RUN = '''
import numpy as np
from numba.core import event
seen = []
class L(event.Listener):
    def on_start(self, ev): seen.append(ev.data["dispatcher"].py_func.__name__)
    def on_end(self, ev): pass
event.register("numba:compile", L())
from afcontrol.function_value import FunctionValue
import kernels
x, y = np.arange(3.0), np.ones(3)
kernels.twice(FunctionValue(kernels.axpy, x, y, 1.0), x, y)
print(y.tolist(), sorted(set(seen)))
'''


@numba.njit
def _scale(x, out, a):
    for i in range(x.shape[0]):
        out[i] = a * x[i]


@numba.njit
def _apply(f, x, out):
    f(x, out, 3.0)


@numba.njit
def _apply_direct(x, out):
    _scale(x, out, 3.0)


def _multiplies(kernel) -> bool:
    """Whether the compiled code of ``kernel`` holds a floating-point multiplication (_scale's arithmetic)."""
    return " fmul " in "".join(kernel.inspect_llvm().values())


def test_a_function_value_is_called_by_the_kernel_it_is_passed_to():
    x, out = np.arange(4.0), np.zeros(4)
    f = FunctionValue(_scale, x, out, 1.0)
    _apply(f, x, out)
    assert out.tolist() == [0.0, 3.0, 6.0, 9.0]
    assert str(f.signature()) == "(Array(float64, 1, 'C', False, aligned=True), Array(float64, 1, 'C', False, " \
                                 "aligned=True), float64) -> none"
    # the caller holds an indirect call: it does not compile the callee into itself, as a direct call does
    _apply_direct(x, out)
    assert _multiplies(_apply_direct) and not _multiplies(_apply)


def test_caller_and_callee_are_cached_apart_across_processes(tmp_path):
    # two fresh processes on one cache: the first compiles both kernels, the second neither
    (tmp_path / "kernels.py").write_text(KERNELS)
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path / "cache"),
               PYTHONPATH=os.pathsep.join([str(tmp_path), os.environ.get("PYTHONPATH", "")]))
    outs = [subprocess.run([sys.executable, "-c", RUN], env=env, capture_output=True, text=True, check=True,
                           timeout=margin(120)).stdout.strip() for _ in range(2)]
    assert outs[0] == "[1.0, 3.5, 6.0] ['axpy', 'twice']"
    assert outs[1] == "[1.0, 3.5, 6.0] []"


def test_only_a_numba_function_makes_a_value():
    with pytest.raises(TypeError, match=r"^a function value needs a numba-compiled function, got function$"):
        FunctionValue(lambda x: x, 1.0)
