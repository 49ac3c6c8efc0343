"""afcontrol.reproduce (beyond.py, paper.py): a diverged run is marked in the tables and fails its targets and
claims instead of crashing them."""

from __future__ import annotations

from types import SimpleNamespace

from afcontrol.reproduce.beyond import ARM_RUNS, TWO_LINK_RUNS, markdown, targets


def _numbers(rms, status="completed", adaptive=False):
    nb = {"rms_late": rms, "rms_early": rms, "chattering": [0.1, 0.1] if rms[0] is not None else [None, None],
          "chattering_vs_ct": [1.0, 1.0] if rms[0] is not None else [None, None], "success": status == "completed",
          "status": status, "wall_time": 1.0}
    if adaptive:
        nb.update({k: ([0.9, 0.9] if rms[0] is not None else [None, None])
                   for k in ("r2", "frozen_r2", "r2_f_plus_d", "frozen_r2_f_plus_d", "theta_norm_end",
                             "max_abs_fhat_late", "max_abs_f_late")})
    return nb


def _arm(rms, status="completed"):
    nb = {"rms_second_half": rms, "chattering": rms, "steady_tv": rms, "chattering_vs_ct": [1.0, 1.0],
          "steady_tv_vs_ct": [1.0, 1.0], "success": status == "completed", "status": status, "message": status}
    if rms[0] is None:
        nb.update(chattering_vs_ct=[None, None], steady_tv_vs_ct=[None, None])
    return SimpleNamespace(numbers=nb, result=SimpleNamespace(joint_names=("j1", "j2")))


def test_a_diverged_run_is_marked_and_fails_its_targets():
    runs = {label: SimpleNamespace(numbers=_numbers([1e-3, 2e-3], adaptive="AFC" in label)) for label in TWO_LINK_RUNS}
    runs["tuned AFC"] = SimpleNamespace(numbers=_numbers([None, None], "FAILED (diverged)", adaptive=True))
    arms = {"arm": {k: _arm([1e-3, 2e-3]) for k in ARM_RUNS}}
    arms["arm"]["tuned AFC"] = _arm([None, None], "FAILED (diverged)")
    arms["arm"]["robust"] = _arm([1e-3, 2e-3], "completed, NOT TRACKING")
    m = {"two_link": {0.5: runs}, "arms": arms}
    tg = targets(m["two_link"], m["arms"])
    failed = {t["id"] for t in tg if not t["passed"]}
    assert {"rms_50", "chattering_50", "frozen_r2_50", "decreasing_50", "adaptation_works_50", "arm_arm_better",
            "arm_arm_calm"} <= failed
    text = markdown({**m, "targets": tg}, "explain", 1.0)
    assert "| tuned AFC | " + " | ".join(["–, –"] * 8) + " | FAILED (diverged) |" in text
    assert "| paper AFC | 1.00e-03, 2.00e-03 |" in text and text.count("| completed |") >= 3
    assert ("| arm | j1 | – | 1.00e-03 | 1.00e-03 | 1.00e-03 | – | – | 1.00 | tuned: FAILED (diverged); CT: completed; "
            "robust: completed, NOT TRACKING; Slotine-Li: completed |") in text


def test_a_diverged_paper_case_makes_its_claims_fail_not_crash():
    import dataclasses

    from afcontrol.reproduce.paper import claims, run_cases

    results = run_cases(echo=None)
    base = {c["id"]: c["holds"] for c in claims(results)}
    assert base["afc_20_tracks"] and base["afc_500_inputs_worse"]
    bad = dict(results)
    bad["paper_afc_50_a500"] = dataclasses.replace(results["paper_afc_50_a500"], success=False,
                                                   message="simulation diverged at t = 9.0000 s")
    after = {c["id"]: c["holds"] for c in claims(bad)}
    assert after["afc_500_removes"] is False and after["afc_500_inputs_worse"] is False
    assert {k: v for k, v in after.items() if k not in ("afc_500_removes", "afc_500_inputs_worse")} == \
        {k: v for k, v in base.items() if k not in ("afc_500_removes", "afc_500_inputs_worse")}


def test_the_startup_table_of_beyond_md_and_a_diverged_run_in_it():
    def run(status="completed"):
        nb = _numbers([1e-3, 2e-3] if status == "completed" else [None, None], status, adaptive=True)
        done = status == "completed"
        nb.update(startup_peak_torque=[900.0, 400.0], steady_peak_torque=[48.0, 19.5] if done else [None, None],
                  startup_overshoots=[2.0, 0.0] if done else [None, None])
        return SimpleNamespace(numbers=nb)

    runs = {label: run() for label in TWO_LINK_RUNS}
    runs["tuned AFC"] = run("FAILED (diverged)")
    m = {"two_link": {0.5: runs}, "arms": {}}
    text = markdown({**m, "targets": targets(m["two_link"], {})}, "explain", 1.0)
    assert "| controller | peak τ start-up / window (N·m) | start-up overshoots | status |" in text
    assert "| paper AFC | 900 / 48, 400 / 19.5 | 2, 0 | completed |" in text
    assert "| tuned AFC | 900 / –, 400 / – | –, – | FAILED (diverged) |" in text


def test_paper_figure_draws_once_without_pyplot(tmp_path):
    """plot_paper_figure draws on an Agg canvas (pyplot never imported) and savefig draws the figure once."""
    import subprocess
    import sys
    from pathlib import Path

    code = ("import sys, tempfile, pathlib; sys.path.insert(0, 'tests'); "
            "from test_plots import synthetic; from matplotlib.figure import Figure; "
            "from afcontrol.reproduce.figures import plot_paper_figure; "
            "draws = []; plain = Figure.draw; Figure.draw = lambda self, r: (draws.append(1), plain(self, r))[1]; "
            "d = pathlib.Path(tempfile.mkdtemp()); "
            "plot_paper_figure([('a', synthetic()), ('b', synthetic())], d / 'f.png', 'Figure 4'); "
            "print('matplotlib.pyplot' in sys.modules, len(draws), (d / 'f.png').stat().st_size > 10000)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True,
                         cwd=Path(__file__).resolve().parents[1])
    assert out.stdout.split() == ["False", "1", "True"]


def test_a_cold_cache_compiles_the_paper_on_two_cores(tmp_path):
    """From an empty numba cache, compile_kernels fills it (a helper process compiles part of it) so that every
    paper case then runs without compiling anything; with the cache warm it starts nothing."""
    import os
    import subprocess
    import sys

    from conftest import margin

    code = ("import numpy as np\n"
            "from numba.core import event\n"
            "from afcontrol.reproduce import warmup\n"
            "from afcontrol.reproduce.cases import PAPER_STEP, case_scenario as _scenario, paper_scenarios\n"
            "from afcontrol.scenario import run_scenario\n"
            "cases = paper_scenarios()\n"
            "first = warmup.compile_kernels(paper_scenarios())\n"
            "seen = []\n"
            "class L(event.Listener):\n"
            "    def on_start(self, ev): seen.append(ev.data['dispatcher'].py_func.__name__)\n"
            "    def on_end(self, ev): pass\n"
            "event.register('numba:compile', L())\n"
            "for name, data in cases.items():\n"
            "    data['timing']['duration'] = 0.003\n"
            "    assert run_scenario(_scenario(data), progress=False, step=PAPER_STEP).success\n"
            "again = warmup.compile_kernels(paper_scenarios())\n"
            "print(first, again, sorted(set(seen)))")
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "cache")}
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, check=True,
                         timeout=margin(600))
    assert out.stdout.split() == ["True", "False", "[]"], out.stderr[-2000:]


def test_a_helper_that_cannot_start_costs_only_time(monkeypatch):
    import subprocess

    from afcontrol.reproduce import warmup

    def cannot(*args, **kwargs):
        raise OSError("no such interpreter")

    monkeypatch.setattr(subprocess, "Popen", cannot)
    ran = []
    with warmup.compiling_alongside(("paper_robust_20",)) as helper:
        ran.append(helper)
    assert ran == [None]


def _fake_cases():
    from afcontrol.reproduce import warmup

    return {name: {} for name in ("paper_afc_20", *warmup.HELPER_RUNS, "paper_ct_20")}


def test_run_split_with_a_helper_that_cannot_start_runs_every_case_here_in_order(monkeypatch):
    import subprocess

    from afcontrol.reproduce import warmup

    def cannot(*args, **kwargs):
        raise OSError("no such interpreter")

    monkeypatch.setattr(subprocess, "Popen", cannot)
    monkeypatch.setattr(warmup, "cold_cache", lambda: True)
    monkeypatch.setattr(warmup, "compile_local", lambda: None)
    cases, ran, told = _fake_cases(), [], []
    out = warmup.run_split(cases, lambda name: ran.append(name) or name.upper(),
                           lambda name, r: told.append((name, r)), meanwhile=lambda: ran.append("meanwhile"))
    helper_runs = list(warmup.HELPER_RUNS)
    assert ran == ["meanwhile", "paper_afc_20", "paper_ct_20", *helper_runs]  # the helper's cases last, here
    assert list(out) == list(cases) and [n for n, _ in told] == list(cases)  # told in the cases' order
    assert all(r == n.upper() for n, r in told)


def test_run_split_runs_here_what_a_helper_left_undone(monkeypatch):
    """A helper that says it compiled and then ends without saving a result: those cases run here."""
    import subprocess
    import sys

    from afcontrol.reproduce import warmup

    real = subprocess.Popen
    monkeypatch.setattr(subprocess, "Popen",
                        lambda args, **kw: real([sys.executable, "-c", f"print({warmup.COMPILED!r})"], **kw))
    monkeypatch.setattr(warmup, "cold_cache", lambda: True)
    monkeypatch.setattr(warmup, "compile_local", lambda: None)
    ran = []
    out = warmup.run_split(_fake_cases(), lambda name: ran.append(name) or name)
    assert ran == ["paper_afc_20", "paper_ct_20", *warmup.HELPER_RUNS]
    assert list(out.values()) == list(_fake_cases())


def test_a_cold_paper_run_split_over_two_processes_gives_the_same_results_bit_for_bit(tmp_path):
    """From an empty numba cache the helper process runs HELPER_RUNS and this one the rest; every array of every
    case equals a run of it in one process, and the cases are told in their order."""
    import os
    import subprocess
    import sys

    from conftest import margin

    code = ("import numpy as np\n"
            "from afcontrol.reproduce import warmup\n"
            "from afcontrol.reproduce.cases import PAPER_STEP, case_scenario, paper_scenarios\n"
            "from afcontrol.scenario import run_scenario\n"
            "cases = paper_scenarios()\n"
            "one = lambda name: run_scenario(case_scenario(cases[name]), progress=False, step=PAPER_STEP)\n"
            "told, here = [], []\n"
            "split = warmup.run_split(cases, lambda n: here.append(n) or one(n), lambda name, r: told.append(name))\n"
            "assert told == list(cases), told\n"
            "assert sorted(here) == sorted(set(cases) - set(warmup.HELPER_RUNS)), here  # the helper ran the rest\n"
            "keys = ('t', 'q', 'v', 'a', 'q_d', 'v_d', 'a_d', 'tau', 'tau_d', 'f')\n"
            "same = [all(np.array_equal(getattr(split[n], k), getattr(one(n), k)) for k in keys) and\n"
            "        all(np.array_equal(split[n].diagnostics[k], v) for k, v in one(n).diagnostics.items())\n"
            "        for n in cases]\n"
            "print(warmup.cold_cache(), same.count(True), len(same))")
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "cache")}
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=margin(600))
    assert out.returncode == 0, out.stderr[-3000:]
    assert out.stdout.split() == ["False", "8", "8"], out.stderr[-2000:]
