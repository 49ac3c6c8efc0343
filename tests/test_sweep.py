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
        assert r["status"] == "ok" and r["error"] == "" and r["controller"] == r["controller.name"]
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
    assert all(r["status"] == "ok" for r in dask_rows)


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
    assert all(r["status"] == "ok" and r["control_steps"] == 15000 for r in rows)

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
    assert ok["status"] == "ok" and ok["rms_error_window"] > 0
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
                                             "error, friction, disturbance, disturbance_scale, torque_limit, payload"),
    ('[grid]\nspeed = [1, 2]\n', "{f}: [grid] 'speed' is not a scenario key; allowed at the top level: robot, name, "
                                 "description, seed, plant, controller, trajectory, initial, timing, outputs"),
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
     "eta2, layout, q_sets, qd_sets, qdd_sets, switching, mu, qdd_source, adapt, max_rules, qd_source"),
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
