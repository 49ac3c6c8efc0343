"""Output folders: safe names, atomic writes, leftovers of killed writers removed; no floor imports cli/."""

from __future__ import annotations

import ast
import os
import signal
import subprocess
import sys

import pytest

from afcontrol.errors import ConfigError
from afcontrol.output import NAME_RULE, OutputDir, check_name, remove_leftovers

from conftest import REPO, raises_exactly


@pytest.mark.parametrize("name", ["paper_afc_20", "p_sweep", "run-2.b+c", "_x", "my run 3", "a" * 100, "a..b"])
def test_plain_folder_names_are_accepted(name):
    assert check_name(name, "s.toml") == name


@pytest.mark.parametrize("name, shown", [
    ("/an/absolute/path", "'/an/absolute/path'"),
    ("../../../x", "'../../../x'"),
    ("..", "'..'"),
    (".", "'.'"),
    ("", "''"),
    ("a/b", "'a/b'"),
    ("a\\b", "'a\\\\b'"),
    ("a\0b", "'a\\x00b'"),
    ("a\nb", "'a\\nb'"),
    (".hidden", "'.hidden'"),
    ("-rf", "'-rf'"),
    (" lead", "' lead'"),
    ("trail ", "'trail '"),
    ("a" * 101, "'" + "a" * 60 + "'... (101 characters)"),
])
def test_unsafe_names_are_refused_with_the_rule(name, shown):
    with raises_exactly(ConfigError, f"s.toml: name must be {NAME_RULE}, got {shown} (it names the output folder "
                                     f"results/<name>)"):
        check_name(name, "s.toml")


def test_a_name_that_is_not_a_string():
    with raises_exactly(ConfigError, "s.toml: name must be a string, got int"):
        check_name(3, "s.toml")


def test_output_dir_writes_everything_or_nothing(tmp_path):
    final = tmp_path / "out"
    with OutputDir(final) as od:
        od.path("a.txt").write_text("a")
        od.path("sub/b.txt").write_text("b")
        assert not final.exists()
    assert sorted(p.relative_to(final).as_posix() for p in final.rglob("*") if p.is_file()) == ["a.txt", "sub/b.txt"]
    with pytest.raises(RuntimeError):
        with OutputDir(tmp_path / "other") as od:
            od.path("a.txt").write_text("a")
            raise RuntimeError("boom")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]


def _dead_pid() -> int:
    proc = subprocess.Popen([sys.executable, "-c", "pass"])
    proc.wait()
    return proc.pid


def test_leftovers_of_dead_writers_are_removed_and_live_ones_kept(tmp_path):
    final = tmp_path / "out"
    dead = tmp_path / f".out.{_dead_pid()}.abc_123"
    live = tmp_path / f".out.{os.getppid()}.xyz"
    other = tmp_path / ".outer.1.abc"  # another folder's temporary folder
    legacy = tmp_path / ".out.k2j3h4"  # no pid in the name: not ours to judge
    for d in (dead, live, other, legacy):
        d.mkdir()
        (d / "result.npz").write_text("x")
    assert remove_leftovers(final) == [dead]
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(p.name for p in (live, other, legacy))


def test_kill_9_during_the_write_leaves_a_folder_that_the_next_run_removes(tmp_path):
    code = ("import sys, time\n"
            "from afcontrol.output import OutputDir\n"
            "od = OutputDir(sys.argv[1])\n"
            "od.path('result.npz').write_text('half')\n"
            "print(od.tmp, flush=True)\n"
            "time.sleep(600)\n")
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    proc = subprocess.Popen([sys.executable, "-c", code, str(tmp_path / "out")], stdout=subprocess.PIPE, text=True,
                            env=env)
    try:
        tmp = proc.stdout.readline().strip()
        assert tmp and os.path.isdir(tmp)
    finally:
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=60)
        proc.stdout.close()
    assert [p.name for p in tmp_path.iterdir()] == [os.path.basename(tmp)]
    with OutputDir(tmp_path / "out") as od:
        assert [str(p) for p in od.removed] == [tmp]
        od.path("result.npz").write_text("whole")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]
    assert (tmp_path / "out" / "result.npz").read_text() == "whole"


def _imports(path):
    tree = ast.parse(path.read_text(encoding="utf-8"))
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.module:
            yield node.module
        elif isinstance(node, ast.Import):
            yield from (a.name for a in node.names)


def test_nothing_outside_cli_imports_cli():
    offenders = []
    for path in sorted((REPO / "afcontrol").rglob("*.py")):
        rel = path.relative_to(REPO / "afcontrol").as_posix()
        if rel.startswith("cli/") or rel == "__main__.py":  # python -m afcontrol: the command itself
            continue
        offenders += [f"{rel}: {m}" for m in _imports(path) if m == "afcontrol.cli" or m.startswith("afcontrol.cli.")]
    assert offenders == []


def test_output_module_imports_only_errors_from_afcontrol():
    mods = [m for m in _imports(REPO / "afcontrol" / "output.py") if m.startswith("afcontrol")]
    assert mods == ["afcontrol.errors"]
