"""Sweeps: grid and random members, local processes and Dask, append-as-you-go table, resume, failures.

Checked: a 2 x 3 grid gives 6 rows carrying exactly the grid's parameter
pairs (CSV and Parquet), and the same table when its members are simulated
in batches; a random sweep is a function of its seed (members and table);
a Dask LocalCluster gives the same table as local processes; a sweep killed
part-way and resumed ends with every row once, the finished rows untouched
and not re-run; a diverging member and a bad-parameter member are failed
rows; bad sweep files are refused with exact messages and nothing written.
"""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from afcontrol.cli.main import main
from afcontrol.errors import ConfigError
from afcontrol.sweep import load_sweep, read_rows, run_sweep
from conftest import margin, raises_exactly

REPO = Path(__file__).resolve().parents[1]
SCENARIOS = REPO / "scripts" / "scenarios"
#: Columns that depend on the machine and the moment, not on the run.
VOLATILE = ("wall_time", "worker")


def _write(tmp_path: Path, name: str, body: str, scenario: str = "paper_afc_20") -> Path:
    path = tmp_path / f"{name}.toml"
    path.write_text(f'scenario = "{(SCENARIOS / f"{scenario}.toml").as_posix()}"\n{body}', encoding="utf-8")
    return path


def _stable(rows) -> list[dict]:
    return sorted(({k: v for k, v in r.items() if k not in VOLATILE} for r in rows), key=lambda r: r["run_id"])


GRID = """
name = "grid"
[grid]
"plant.error.p" = [0.2, 0.5]
"controller.name" = ["adaptive_fuzzy", "robust", "computed_torque"]
[overrides]
"timing.duration" = 0.2
[outputs]
window = [0.1, 0.2]
"""

RANDOM = """
name = "mc"
seed = 11
[random]
draws = 3
"plant.error" = { kind = "random", mass = 0.3, com = 0.0, inertia = 0.3 }
"initial.q" = { uniform = [[-0.1, -0.1], [0.1, 0.1]] }
"controller.params.alpha" = { uniform = [60.0, 140.0] }
[overrides]
"timing.duration" = 0.2
"""


def test_grid_2x3_gives_6_rows_with_the_right_parameters(tmp_path):
    path = _write(tmp_path, "grid", GRID + '\ntable = "parquet"\n')
    sweep = load_sweep(path)
    report = run_sweep(sweep, tmp_path / "out", workers=2, progress=False, echo=lambda *a: None)
    assert (report.total, report.ran, report.failed, report.done_before) == (6, 6, 0, 0)
    assert report.sim_steps == 6 * 200
    rows = read_rows(tmp_path / "out" / "results.csv")
    assert len(rows) == 6
    pairs = sorted((r["plant.error.p"], r["controller.name"]) for r in rows)
    assert pairs == sorted((p, c) for p in (0.2, 0.5) for c in ("adaptive_fuzzy", "robust", "computed_torque"))
    for r in rows:
        m = sweep.members[r["member"]]
        assert (r["run_id"], r["plant.error.p"], r["controller.name"]) == (m.run_id, *m.params.values())
        assert r["status"] == "completed" and r["error"] == "" and r["controller"] == r["controller.name"]
        assert (r["robot"], r["n_joints"], r["control_steps"]) == ("two_link", 2, 200)
        assert 0 < r["rms_error_window"] < 0.1
        assert r["rms_error_window"] == pytest.approx(np.sqrt((r["rms_error_window_1"] ** 2
                                                               + r["rms_error_window_2"] ** 2) / 2), rel=1e-12)
        assert r["max_error"] == max(r["max_error_1"], r["max_error_2"])
        assert (r["r2_window"] is None) == (r["controller"] != "adaptive_fuzzy")
    import pandas as pd

    df = pd.read_parquet(tmp_path / "out" / "results.parquet")
    assert len(df) == 6 and sorted(df["run_id"]) == sorted(r["run_id"] for r in rows)
    summary = report.summary
    assert list(summary) == ["adaptive_fuzzy", "robust", "computed_torque"]
    for c, s in summary.items():
        ours = [r["rms_error_window"] for r in rows if r["controller"] == c]
        assert (s["runs"], s["ok"], s["failed"]) == (2, 2, 0)
        assert s["rms_error_window"]["worst"] == max(ours)
        assert s["rms_error_window"]["median"] == pytest.approx(np.median(ours), rel=1e-15)
    for name in ("summary.md", "summary.json", "error_vs_p.png", "plan.json"):
        assert (tmp_path / "out" / name).stat().st_size > 0

    # the same members simulated in batches (afcontrol.batch): the same table to 1e-9
    batched = _write(tmp_path, "grid_batched", GRID + "[execution]\nbatch = 8\n")
    run_sweep(load_sweep(batched), tmp_path / "outb", workers=2, progress=False, echo=lambda *a: None)
    rb = _stable(read_rows(tmp_path / "outb" / "results.csv"))
    for a, b in zip(rb, _stable(rows)):
        assert a.keys() == b.keys() and a["run_id"] == b["run_id"]
        for k, v in b.items():
            if isinstance(v, float):
                assert abs(a[k] - v) <= 1e-9 * max(1.0, abs(v)), k
            else:
                assert a[k] == v, k


def test_random_sweep_is_reproducible_from_its_seed(tmp_path):
    path = _write(tmp_path, "mc", RANDOM)
    a, b = load_sweep(path), load_sweep(path)
    assert [m.params for m in a.members] == [m.params for m in b.members]
    assert [m.run_id for m in a.members] == [m.run_id for m in b.members]
    assert [m.params["draw"] for m in a.members] == [0, 1, 2]
    assert len({m.params["seed"] for m in a.members}) == 3
    for m in a.members:
        assert all(-0.1 <= x <= 0.1 for x in m.params["initial.q"])
        assert 60.0 <= m.params["controller.params.alpha"] <= 140.0
        assert m.scenario["plant"]["error"]["kind"] == "random"
    other = load_sweep(_write(tmp_path, "mc2", RANDOM.replace("seed = 11", "seed = 12")))
    assert [m.params for m in other.members] != [m.params for m in a.members]
    # the keys' order does not change the draws
    swapped = RANDOM.replace('"initial.q" = { uniform = [[-0.1, -0.1], [0.1, 0.1]] }\n', "")
    swapped = swapped.replace("draws = 3\n", 'draws = 3\n"initial.q" = { uniform = [[-0.1, -0.1], [0.1, 0.1]] }\n')
    assert [m.run_id for m in load_sweep(_write(tmp_path, "mc3", swapped)).members] == [m.run_id for m in a.members]

    run_sweep(a, tmp_path / "one", workers=2, progress=False, echo=lambda *a: None)
    run_sweep(b, tmp_path / "two", workers=1, progress=False, echo=lambda *a: None)
    one, two = (_stable(read_rows(tmp_path / d / "results.csv")) for d in ("one", "two"))
    assert one == two and len(one) == 3
    assert [r["initial.q"] for r in sorted(one, key=lambda r: r["member"])] == [m.params["initial.q"] for m in a.members]
    assert len({r["rms_error_window"] for r in one}) == 3  # three different random plants


def test_dask_local_cluster_gives_the_local_table(tmp_path):
    distributed = pytest.importorskip("distributed")
    sweep = load_sweep(_write(tmp_path, "mc", RANDOM))
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None,
                                  host="127.0.0.1") as cluster:
        report = run_sweep(sweep, tmp_path / "dask", scheduler=cluster.scheduler_address, progress=False,
                           echo=lambda *a: None)
    assert report.ran == 3 and report.engine.startswith("the Dask cluster at tcp://127.0.0.1:")
    run_sweep(sweep, tmp_path / "local", workers=2, progress=False, echo=lambda *a: None)
    dask_rows = read_rows(tmp_path / "dask" / "results.csv")
    assert _stable(dask_rows) == _stable(read_rows(tmp_path / "local" / "results.csv"))
    assert all(r["status"] == "completed" for r in dask_rows)


def test_killed_sweep_resumes_without_rerunning_finished_rows(tmp_path, capsys):
    body = """
name = "long"
[grid]
"plant.error.p" = [0.0, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7]
[overrides]
"timing.duration" = 15.0
"""
    path = _write(tmp_path, "long", body, scenario="paper_ct_20")
    out = tmp_path / "out"
    table = out / "results.csv"
    log = open(tmp_path / "first.log", "w")
    proc = subprocess.Popen([sys.executable, "-m", "afcontrol.cli.main", "sweep", str(path), "--out", str(out),
                             "--workers", "1"], stdout=log, stderr=subprocess.STDOUT, start_new_session=True)
    try:
        deadline = time.monotonic() + margin(90)
        while time.monotonic() < deadline:
            if table.is_file() and table.read_text().count("\n") >= 2:  # header + one row
                break
            if proc.poll() is not None:
                pytest.fail(f"the sweep ended before it could be killed: {(tmp_path / 'first.log').read_text()}")
            time.sleep(0.02)
        else:
            pytest.fail(f"no row within {margin(90):.0f} s")
    finally:
        os.killpg(proc.pid, signal.SIGKILL)  # the sweep and its worker processes
        proc.wait()
        log.close()
    before = table.read_bytes()
    done = before.count(b"\n") - 1
    assert 1 <= done < 8

    assert main(["sweep", str(path), "--out", str(out), "--workers", "2", "--resume"]) == 0
    printed = capsys.readouterr().out
    assert f"8 runs (grid 8); {done} already done, running {8 - done} on 2 local worker processes" in printed
    assert re.search(rf"^ran {8 - done} runs \(0 failed\)", printed, re.M)
    after = table.read_bytes()
    assert after.startswith(before[:before.rfind(b"\n") + 1])  # finished rows untouched
    rows = read_rows(table)
    sweep = load_sweep(path)
    assert sorted(r["run_id"] for r in rows) == sorted(m.run_id for m in sweep.members)  # each run once
    assert all(r["status"] == "completed" and r["control_steps"] == 15000 for r in rows)

    # resuming a complete table runs nothing
    assert main(["sweep", str(path), "--out", str(out), "--resume"]) == 0
    assert "8 runs (grid 8); all 8 already done" in capsys.readouterr().out
    assert table.read_bytes() == after


def test_a_torn_last_line_is_dropped_and_its_run_redone(tmp_path, capsys):
    path = _write(tmp_path, "grid", GRID)
    out = tmp_path / "out"
    assert main(["sweep", str(path), "--out", str(out), "--workers", "2"]) == 0
    table = out / "results.csv"
    full = table.read_bytes()
    lines = full.splitlines(keepends=True)
    table.write_bytes(b"".join(lines[:-1]) + lines[-1][:20])  # killed while writing the last row
    capsys.readouterr()
    assert main(["sweep", str(path), "--out", str(out), "--workers", "1", "--resume"]) == 0
    assert "5 already done, running 1 on 1 local worker process" in capsys.readouterr().out
    rows = read_rows(table)
    assert len(rows) == 6 and len({r["run_id"] for r in rows}) == 6
    assert table.read_bytes().startswith(b"".join(lines[:-1]))


def test_diverging_and_bad_members_are_failed_rows(tmp_path):
    body = """
[grid]
"controller.params.alpha" = [100.0, 1.0e5]
"plant.error.p" = [0.2, -1.5]
[overrides]
"timing.duration" = 0.2
"""
    sweep = load_sweep(_write(tmp_path, "fail", body, scenario="paper_ct_20"))
    report = run_sweep(sweep, tmp_path / "out", workers=2, progress=False, echo=lambda *a: None)
    assert (report.ran, report.failed) == (4, 3)
    rows = {(r["controller.params.alpha"], r["plant.error.p"]): r for r in read_rows(tmp_path / "out" / "results.csv")}
    ok, diverged = rows[(100.0, 0.2)], rows[(1e5, 0.2)]
    assert ok["status"] == "completed" and ok["rms_error_window"] > 0
    assert diverged["status"] == "diverged" and diverged["rms_error_window"] is None
    assert re.fullmatch(r"simulation diverged at t = 0\.0020 s: joint 'joint1' velocity reached \S+ rad/s "
                        r"\(runaway limit 10000 rad/s\)", diverged["error"])
    assert diverged["control_steps"] == 2
    for alpha in (100.0, 1e5):
        bad = rows[(alpha, -1.5)]
        assert bad["status"] == "error"
        assert bad["error"] == "parameter error p = -1.5 would make every mass non-positive (1 + p = -0.5); p must be > -1"
    s = report.summary["computed_torque"]
    assert (s["runs"], s["ok"], s["failed"], s["diverged"], s["errors"]) == (4, 1, 3, 1, 2)


@pytest.mark.parametrize("body, message", [
    ('[grid]\n"plant.error.p" = [0.1]\ngird = 1\n', None),
    ("gird = 1\n", "{f}: unknown key 'gird'; allowed keys: name, description, scenario, seed, overrides, grid, "
                   "random, execution, outputs"),
    ('[grid]\n"plant.eror.p" = [0.1, 0.2]\n', "{f}: [grid] 'plant.eror.p' is not a scenario key; allowed in [plant]: "
                                             "error, friction, disturbance, disturbance_scale, torque_limit, payload, source"),
    ('[grid]\nspeed = [1, 2]\n', "{f}: [grid] 'speed' is not a scenario key; allowed at the top level: robot, name, "
                                 "description, seed, plant, controller, trajectory, initial, timing, outputs, sensing, "
                                 "actuation"),
    ("[random]\ndraws = 0\n", "{f}: random.draws must be an integer >= 1, got 0 (a number)"),
    ("[random]\ndraws = 2.5\n", "{f}: random.draws must be an integer >= 1, got 2.5 (a number)"),
    ('[random]\n"initial.q" = { uniform = [-0.1, 0.1] }\n', "{f}: [random] needs draws (the number of random "
                                                           "draws, an integer >= 1)"),
    ('[grid]\n"plant.error.p" = 0.2\n', "{f}: [grid] 'plant.error.p' must be a non-empty list of values, got 0.2 "
                                        "(a number)"),
    ('[grid]\n"plant.error.p" = [0.2, 0.2]\n', "{f}: members 0 and 1 are the same run (plant.error.p=0.2); "
                                               "remove the repeated value"),
    ('[grid]\n"controller.params.alfa" = [1.0]\n', "{f}: member 0 (controller.params.alfa=1): controller.params: "
     "unknown parameter 'alfa' for adaptive_fuzzy; allowed: preset, alpha, beta, Q, sigma1, sigma2, d0, k_sl, eta1, "
     "eta2, layout, q_sets, qd_sets, qdd_sets, switching, mu, qdd_source, adapt, max_rules, qd_source, "
     "adapt_zone"),
    ("[overrides]\n\"timing.duration\" = 1.0\n", "{f}: nothing to sweep: add a [grid] table and/or [random] with "
                                                "draws"),
])
def test_bad_sweep_files_are_refused_and_nothing_is_written(tmp_path, capsys, body, message):
    path = _write(tmp_path, "bad", body)
    if message is None:  # a top-level key after a table is inside the table: TOML, not us
        message = "{f}: [grid] 'gird' must be a non-empty list of values, got 1 (a number)"
    message = message.format(f=path)
    with raises_exactly(ConfigError, message):
        load_sweep(path)
    out = tmp_path / "out"
    assert main(["sweep", str(path), "--out", str(out)]) == 2
    assert capsys.readouterr().err == f"afcontrol: error: {message}\n"
    assert not out.exists()


def test_an_existing_table_needs_resume(tmp_path, capsys):
    path = _write(tmp_path, "grid", GRID)
    out = tmp_path / "out"
    out.mkdir()
    (out / "results.csv").write_text("run_id,member\n")
    assert main(["sweep", str(path), "--out", str(out)]) == 2
    assert capsys.readouterr().err == (f"afcontrol: error: {out / 'results.csv'} already exists: pass --resume to "
                                       f"continue that sweep, or choose another --out\n")
    assert main(["sweep", str(path), "--out", str(out), "--resume"]) == 2
    assert capsys.readouterr().err == (f"afcontrol: error: {out / 'results.csv'}: its columns differ from this "
                                       f"sweep's (it was written by another sweep or version); use another --out\n")
    assert sorted(p.name for p in out.iterdir()) == ["results.csv"]


def test_importing_the_sweep_package_stays_light():
    code = ("import sys, afcontrol.sweep, afcontrol.batch; "
            "print(sorted(m for m in ('matplotlib', 'distributed', 'dask', 'pandas', 'pyarrow') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"


_NOT_UTF8 = ("{f}: a sweep file must be UTF-8 text; byte 0x{b:02x} at offset {o} is not UTF-8 (binary, UTF-16 or "
             "Latin-1?): save it as UTF-8")


@pytest.mark.parametrize("encoding, byte, offset", [("utf-16", 0xff, 0), ("latin-1", 0xe9, 18)])
def test_a_sweep_file_that_is_not_utf8_is_refused_like_a_scenario(tmp_path, capsys, monkeypatch, encoding, byte,
                                                                   offset):
    monkeypatch.chdir(tmp_path)
    text = 'description = "caf\xe9"\n' + f'scenario = "{(SCENARIOS / "paper_afc_20.toml").as_posix()}"\n' + GRID
    (tmp_path / "s.toml").write_bytes(text.encode(encoding))
    message = _NOT_UTF8.format(f="s.toml", b=byte, o=offset)
    with raises_exactly(ConfigError, message):
        load_sweep("s.toml")
    assert main(["sweep", "s.toml"]) == 2
    assert capsys.readouterr().err == f"afcontrol: error: {message}\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["s.toml"]


def test_a_deeply_nested_sweep_file_is_refused(tmp_path, capsys):
    path = _write(tmp_path, "deep", "x = " + "[" * 50_000 + "]" * 50_000 + "\n" + GRID)
    message = (f"{path}: invalid TOML: tables or lists nested deeper than Python can parse (at most 32 levels are "
               f"allowed)")
    with raises_exactly(ConfigError, message):
        load_sweep(path)
    assert main(["sweep", str(path)]) == 2
    assert capsys.readouterr().err == f"afcontrol: error: {message}\n"


@pytest.mark.parametrize("line, shown, key", [
    ('name = "../../../x"', "'../../../x'", "name"),
    ('name = "/an/absolute/path"', "'/an/absolute/path'", "name"),
    ('name = ""', "''", "name"),
    ('name = "a\\u0000b"', "'a\\x00b'", "name"),
])
def test_a_sweep_name_must_be_one_folder_name(tmp_path, capsys, monkeypatch, line, shown, key):
    from afcontrol.output import NAME_RULE

    monkeypatch.chdir(tmp_path)
    path = _write(tmp_path, "s", line + "\n" + GRID.replace('name = "grid"\n', ""))
    message = f"{path}: {key} must be {NAME_RULE}, got {shown} (it names the output folder results/<name>)"
    with raises_exactly(ConfigError, message):
        load_sweep(path)
    assert main(["sweep", str(path)]) == 2
    assert capsys.readouterr().err == f"afcontrol: error: {message}\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["s.toml"]
    assert not Path("/an/absolute/path").exists()


def test_the_default_name_is_the_file_stem_and_is_checked_too(tmp_path):
    from afcontrol.output import NAME_RULE

    path = _write(tmp_path, ".hidden", GRID.replace('name = "grid"\n', ""))
    with raises_exactly(ConfigError, f"{path}: name (by default the file's stem) must be {NAME_RULE}, got '.hidden' "
                                     f"(it names the output folder results/<name>)"):
        load_sweep(path)


def _children() -> dict[int, list[int]]:
    """{ppid: [pid, ...]} of every process now (Linux /proc)."""
    out: dict[int, list[int]] = {}
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            try:
                stat = Path(f"/proc/{entry}/stat").read_text()
            except OSError:
                continue
            ppid = int(stat.rsplit(")", 1)[1].split()[1])
            out.setdefault(ppid, []).append(int(entry))
    return out


def _descendants(pid: int) -> set[int]:
    tree, found, todo = _children(), set(), [pid]
    while todo:
        for child in tree.get(todo.pop(), []):
            if child not in found:
                found.add(child)
                todo.append(child)
    return found


def _alive(pid: int, start: str) -> bool:
    """The process pid is still the one that had this start time (pids may be reused), and not a zombie."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except OSError:
        return False
    return fields[19] == start and fields[0] != "Z"


def _start_time(pid: int) -> str:
    return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[19]


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
def test_killing_a_sweep_leaves_no_worker_forkserver_or_tracker_behind(tmp_path):
    body = """
name = "orphans"
[grid]
"plant.error.p" = [0.0, 0.1, 0.2, 0.3, 0.4, 0.5]
[overrides]
"timing.duration" = 30.0
"""
    path = _write(tmp_path, "orphans", body, scenario="paper_ct_20")
    out = tmp_path / "out"
    log = open(tmp_path / "sweep.log", "w")
    proc = subprocess.Popen([sys.executable, "-m", "afcontrol.cli.main", "sweep", str(path), "--out", str(out),
                             "--workers", "2"], stdout=log, stderr=subprocess.STDOUT, start_new_session=True)
    load = max(1.0, os.getloadavg()[0] / (os.cpu_count() or 1))
    try:
        deadline = time.monotonic() + 120 * load
        while time.monotonic() < deadline:  # the workers are simulating once the plan is written
            if (out / "plan.json").is_file() and len(_descendants(proc.pid)) >= 3:
                break
            if proc.poll() is not None:
                pytest.fail(f"the sweep ended before it could be killed: {(tmp_path / 'sweep.log').read_text()}")
            time.sleep(0.05)
        else:
            pytest.fail(f"the sweep did not start its workers within {120 * load:.0f} s")
        time.sleep(0.5)
        family = {pid: _start_time(pid) for pid in _descendants(proc.pid)}
        assert len(family) >= 3  # forkserver, two workers (and the resource tracker)
        proc.send_signal(signal.SIGKILL)  # the main process only
        proc.wait()
        margin = 10.0 * max(1.0, os.getloadavg()[0] / (os.cpu_count() or 1))
        deadline = time.monotonic() + margin
        while time.monotonic() < deadline and any(_alive(p, s) for p, s in family.items()):
            time.sleep(0.05)
        left = [p for p, s in family.items() if _alive(p, s)]
        assert left == [], f"still alive {margin:.0f} s after the sweep was killed: " + ", ".join(
            Path(f"/proc/{p}/cmdline").read_text().replace("\0", " ")[:80] for p in left if _alive(p, family[p]))
    finally:
        try:
            os.killpg(proc.pid, signal.SIGKILL)  # whatever is left of the sweep we started
        except ProcessLookupError:
            pass
        proc.wait()
        log.close()


def test_saturated_and_not_tracking_runs_are_flagged_rows_and_counted(tmp_path):
    body = """
[grid]
"plant.torque_limit" = [[1000.0, 1000.0], [5.0, 5.0]]
[overrides]
"timing.duration" = 2.0
"""
    sweep = load_sweep(_write(tmp_path, "flags", body, scenario="paper_ct_20"))
    report = run_sweep(sweep, tmp_path / "out", workers=1, progress=False, echo=lambda *a: None)
    assert (report.ran, report.failed) == (2, 0)
    rows = {r["plant.torque_limit"][0]: r for r in read_rows(tmp_path / "out" / "results.csv")}
    assert (rows[1000.0]["status"], rows[1000.0]["flags"]) == ("completed", "")
    assert (rows[5.0]["status"], rows[5.0]["flags"]) == ("completed", "saturated, not tracking")
    assert rows[5.0]["peak_applied_torque"] == 5.0 and rows[5.0]["peak_torque"] > 5.0
    assert 0 < rows[5.0]["saturated_fraction_1"] <= 1 and rows[1000.0]["saturated_fraction"] == 0.0
    s = report.summary["computed_torque"]
    assert (s["runs"], s["ok"], s["flagged"], s["saturated"], s["not_tracking"], s["failed"]) == (2, 1, 1, 1, 1, 0)
    md = (tmp_path / "out" / "summary.md").read_text()
    assert "| computed_torque | 2 | 0 (0 diverged, 0 errors) | 1 (1 saturated, 1 not tracking) | " in md


def test_a_sweep_over_a_tuned_scenario_accepts_the_design_bounds_run_accepts(tmp_path):
    # one controller-parameter check (afcontrol.controllers.unknown_parameters) for run, scenarios and sweeps
    path = _write(tmp_path, "design", '[grid]\n"controller.params.error_bound" = [0.3, 0.5]\n',
                  scenario="tuned_two_link_50")
    sweep = load_sweep(path)
    assert [m.params["controller.params.error_bound"] for m in sweep.members] == [0.3, 0.5]
    bad = _write(tmp_path, "bad", '[grid]\n"controller.params.error_bund" = [0.3]\n', scenario="tuned_two_link_50")
    with pytest.raises(ConfigError, match=re.escape("unknown parameter 'error_bund' for adaptive_fuzzy")):
        load_sweep(bad)


def _listening(pids) -> list[str]:
    """Local addresses ("ip:port") of the TCP sockets in LISTEN state held by these processes."""
    import ipaddress

    inodes = set()
    for pid in pids:
        try:
            for fd in os.listdir(f"/proc/{pid}/fd"):
                try:
                    link = os.readlink(f"/proc/{pid}/fd/{fd}")
                except OSError:
                    continue
                if link.startswith("socket:["):
                    inodes.add(link[8:-1])
        except OSError:
            continue
    found = []
    for table, v6 in (("/proc/net/tcp", False), ("/proc/net/tcp6", True)):
        try:
            lines = Path(table).read_text().splitlines()[1:]
        except OSError:
            continue
        for line in lines:
            cols = line.split()
            if cols[3] != "0A" or cols[9] not in inodes:  # 0A: LISTEN
                continue
            hexip, hexport = cols[1].split(":")
            raw = bytes.fromhex(hexip)
            ip = ipaddress.IPv6Address(b"".join(raw[i:i + 4][::-1] for i in range(0, 16, 4))) if v6 else \
                ipaddress.IPv4Address(raw[::-1])
            found.append(f"{ip}:{int(hexport, 16)}")
    return found


def _free_ports(n: int) -> list[int]:
    import socket

    socks = [socket.socket() for _ in range(n)]
    for s in socks:
        s.bind(("127.0.0.1", 0))
    ports = [s.getsockname()[1] for s in socks]
    for s in socks:
        s.close()
    return ports


def _readme_dask_commands(port: int, dashboard: int) -> list[list[str]]:
    import shlex

    readme = (REPO / "README.md").read_text()
    block = readme[readme.index("**On a Dask cluster, bound to loopback.**"):]
    block = block[block.index("```bash\n") + 8:]
    block = block[:block.index("\n```")]
    cmds = [line for line in block.splitlines() if line.startswith("dask ")]
    assert [c.split()[1] for c in cmds] == ["scheduler", "worker"]
    return [shlex.split(c.replace("8786", str(port)).replace("8787", str(dashboard)).replace("--nworkers 2",
                                                                                              "--nworkers 1"))
            for c in cmds]


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
def test_readme_dask_recipe_listens_on_loopback_only_and_losing_the_scheduler_prints_no_traceback(tmp_path):
    pytest.importorskip("distributed")
    import shutil

    if shutil.which("dask") is None:
        pytest.skip("no `dask` command")
    port, dashboard = _free_ports(2)
    sched_cmd, worker_cmd = _readme_dask_commands(port, dashboard)
    load = max(1.0, os.getloadavg()[0] / (os.cpu_count() or 1))
    procs = []
    logs = [open(tmp_path / f"{name}.log", "w") for name in ("scheduler", "worker", "sweep")]
    try:
        procs.append(subprocess.Popen(sched_cmd, stdout=logs[0], stderr=subprocess.STDOUT, start_new_session=True))
        procs.append(subprocess.Popen(worker_cmd, stdout=logs[1], stderr=subprocess.STDOUT, start_new_session=True))
        deadline = time.monotonic() + 120 * load
        while time.monotonic() < deadline:
            sched = _listening({procs[0].pid} | _descendants(procs[0].pid))
            worker = _listening({procs[1].pid} | _descendants(procs[1].pid))
            # scheduler: its port and the dashboard; worker: nanny, worker and its dashboard
            if f"127.0.0.1:{port}" in sched and len(sched) >= 2 and len(worker) >= 3:
                break
            time.sleep(0.2)
        else:
            pytest.fail(f"the Dask cluster did not start within {120 * load:.0f} s: "
                        f"{(tmp_path / 'scheduler.log').read_text()[-500:]} "
                        f"{(tmp_path / 'worker.log').read_text()[-500:]}")
        time.sleep(1.0)
        every = _listening({procs[0].pid, procs[1].pid} | _descendants(procs[0].pid) | _descendants(procs[1].pid))
        assert f"127.0.0.1:{dashboard}" in every
        assert [a for a in every if not a.startswith("127.0.0.1:")] == []

        os.killpg(procs[1].pid, signal.SIGKILL)  # no worker: the sweep waits until the scheduler is lost
        procs[1].wait()
        body = '[grid]\n"plant.error.p" = [0.0, 0.1]\n[overrides]\n"timing.duration" = 5.0\n'
        path = _write(tmp_path, "dk", body, scenario="paper_ct_20")
        sweep = subprocess.Popen([sys.executable, "-m", "afcontrol.cli.main", "sweep", str(path), "--out",
                                  str(tmp_path / "out"), "--scheduler", f"tcp://127.0.0.1:{port}"],
                                 stdout=logs[2], stderr=subprocess.PIPE, text=True, start_new_session=True)
        procs.append(sweep)
        deadline = time.monotonic() + 120 * load
        while time.monotonic() < deadline and "running 2 on" not in (tmp_path / "sweep.log").read_text():
            if sweep.poll() is not None:
                pytest.fail(f"the sweep ended early: {sweep.stderr.read()}")
            time.sleep(0.2)
        time.sleep(1.0)
        procs[0].send_signal(signal.SIGKILL)  # lose the scheduler
        procs[0].wait()
        err = sweep.communicate(timeout=120 * load)[1]
        assert sweep.returncode == 2
        assert "Traceback" not in err, err
        last = err.strip().splitlines()[-1]
        assert last.startswith(f"afcontrol: error: the sweep's engine (the Dask cluster at tcp://127.0.0.1:{port} ")
        assert last.endswith("the 0 finished runs are in " + str(tmp_path / "out" / "results.csv")
                             + ": run again with --resume to continue")
    finally:
        for proc in procs:
            try:
                os.killpg(proc.pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
            proc.wait()
        for log in logs:
            log.close()


def test_sweep_robot_options_reach_every_member(tmp_path):
    """``afcontrol sweep --package-dir D --missing-meshes skip``: the base scenario's [robot] gets them."""
    from afcontrol.sweep.schema import load_sweep

    path = _write(tmp_path, "grid", GRID)
    plain = load_sweep(path)
    sweep = load_sweep(path, robot_options={"package_dirs": [str(tmp_path / "meshes")], "missing_meshes": "skip"})
    assert plain.base.robot.missing_meshes == "warn" and plain.base.robot.package_dirs == []
    assert sweep.base.robot.package_dirs == [str((tmp_path / "meshes").resolve())]
    for member in sweep.members:
        assert member.scenario["robot"]["missing_meshes"] == "skip"
        assert member.scenario["robot"]["package_dirs"] == [str((tmp_path / "meshes").resolve())]


@pytest.mark.parametrize("arm, joints", [("two_link", 2), ("panda", 7), ("ur5", 6)])
def test_adaptive_monte_carlo_sweeps_pair_each_random_plant_with_both_adaptive_controllers(arm, joints):
    sweep = load_sweep(REPO / "scripts" / "sweeps" / f"adaptive_mc_{arm}.toml")
    members = [m.scenario for m in sweep.members]
    assert len(members) == 12 and {m["robot"]["source"] for m in members} == {members[0]["robot"]["source"]}
    by = {}
    for m in members:
        by.setdefault(m["controller"]["name"], []).append((m["seed"], m["plant"]["error"]))
    assert sorted(by) == ["adaptive_fuzzy", "slotine_li"] and by["adaptive_fuzzy"] == by["slotine_li"]
    assert len({seed for seed, _ in by["slotine_li"]}) == 6  # 6 different plants, the same 6 for both
    assert by["slotine_li"][0][1] == {"kind": "random", "mass": 0.3, "com": 0.02, "inertia": 0.3}
    assert len(members[0]["trajectory"].get("amplitude", [0.0] * joints)) == joints


def test_a_batched_sweep_runs_slotine_li_members_together(tmp_path):
    from afcontrol.sweep.worker import payload, run_members

    path = _write(tmp_path, "sl", '[grid]\n"controller.name" = ["slotine_li"]\n"plant.error.p" = [0.2, 0.5]\n'
                                  '[overrides]\n"timing.duration" = 0.2\n[outputs]\nwindow = [0.1, 0.2]\n')
    sweep = load_sweep(path)
    batched = run_members([payload(sweep, m) for m in sweep.members], batch=True)
    alone = run_members([payload(sweep, m) for m in sweep.members], batch=False)
    assert [r["status"] for r in batched] == ["completed", "completed"]
    assert batched[0]["wall_time"] == batched[1]["wall_time"]  # one batch, its time shared
    for b, a in zip(batched, alone):
        assert abs(b["rms_error_window"] - a["rms_error_window"]) <= 1e-9 * a["rms_error_window"]


def test_joint_metric_plot_draws_every_table(tmp_path):
    from afcontrol.sweep.summary import plot_joint_metric

    rows = [{"controller": c, "status": s, "n_joints": 2, "rms_error_window_1": 1e-5 * (d + 1),
             "rms_error_window_2": 2e-4} for c in ("a", "b") for d, s in enumerate(["completed", "diverged"])]
    path = plot_joint_metric({"arm one": rows, "arm two": rows[:2]}, tmp_path / "j.png")
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and not list(tmp_path.glob("*.part*"))
