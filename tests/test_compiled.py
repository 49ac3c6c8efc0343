"""afcontrol.compiled: numba's disk cache keyed to the sources the compiled code is built from."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numba
import pytest

from afcontrol import compiled

CALLER = """
import numba
from callee import value
from afcontrol.compiled import key_cache, source_digest

def plain_f():
    return value()

def keyed_f():
    return value()

plain = numba.njit(cache=True)(plain_f)
keyed = key_cache(numba.njit(cache=True)(keyed_f), source_digest(["callee.py"]))
print(plain(), keyed())
"""


def _run(folder: Path) -> str:
    env = {**os.environ, "NUMBA_CACHE_DIR": str(folder / "cache"),
           "PYTHONPATH": os.pathsep.join([str(folder), str(Path(compiled.__file__).parents[1])])}
    out = subprocess.run([sys.executable, "caller.py"], cwd=folder, env=env, capture_output=True, text=True,
                         check=True)
    return out.stdout.strip()


def test_an_edited_callee_recompiles_a_keyed_caller_but_not_a_plain_one(tmp_path):
    (tmp_path / "callee.py").write_text("import numba\n@numba.njit(cache=True)\ndef value():\n    return 1\n")
    (tmp_path / "caller.py").write_text(CALLER)
    assert _run(tmp_path) == "1 1"
    (tmp_path / "callee.py").write_text("import numba\n@numba.njit(cache=True)\ndef value():\n    return 2\n")
    # numba's own cache checks only the caller's file: the plain caller runs the old callee; the keyed one not
    assert _run(tmp_path) == "1 2"


def test_compiled_sources_are_the_files_that_use_numba():
    names = {p.relative_to(compiled.PACKAGE).as_posix() for p in compiled.compiled_sources()}
    assert {"controllers/laws.py", "simulation/fused.py", "fuzzy/kernels.py", "plant/plant.py"} <= names
    assert "cli/main.py" not in names and "report/page.py" not in names


def test_source_digest_changes_with_any_byte(tmp_path):
    a, b = tmp_path / "a.py", tmp_path / "b.py"
    a.write_text("x = 1\n")
    b.write_text("y = 2\n")
    d0 = compiled.source_digest([a, b])
    assert d0 == compiled.source_digest([a, b])
    b.write_text("y = 3\n")
    assert compiled.source_digest([a, b]) != d0


def test_njit_keys_its_cache_and_keeps_numbas_options():
    @compiled.njit(inline="always")
    def one():
        return 1

    @compiled.njit
    def two():
        return one() + 1

    assert two() == 2
    assert isinstance(two, numba.core.registry.CPUDispatcher)
    stamp = two._cache._cache_file._source_stamp
    assert stamp[1] == compiled.source_digest(compiled.compiled_sources())
    assert one.targetoptions["inline"] == "always"
    with pytest.raises(TypeError, match="njit takes the function, or keyword options only"):
        compiled.njit(1, 2)
