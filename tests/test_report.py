"""report.html: one self-contained page per run, comparison, paper reproduction and sweep, checked in Chromium.

Browser checks load each page from disk with every request that is not the
page's own file blocked (and recorded), then drive the page's time cursor and
read the state back (``window.afReport``, the Meshcat scene's objects, the
uPlot instances). They need ``/usr/bin/chromium`` and Playwright for Python,
and fail without them. ``AFCONTROL_WRITE_SCREENSHOT=1`` writes ``docs/report.png``.
"""

from __future__ import annotations

import dataclasses
import io
import os
import subprocess
import sys
import time

try:
    import tomllib
except ModuleNotFoundError:  # Python 3.10
    import tomli as tomllib

import numpy as np
import pytest
from PIL import Image

from afcontrol.controllers import make_controller
from afcontrol.errors import ConfigError, VisualizationError
from afcontrol.metrics import compute_metrics
from afcontrol.plant import PaperDisturbance, Plant, ScaleError
from afcontrol.report import (check_report_available, write_compare_report, write_paper_report, write_run_report,
                              write_sweep_report)
from afcontrol.report.data import applied_torque, envelope_indices, run_status, toml_text
from afcontrol.report.page import split_commands
from afcontrol.simulation import Timing, simulate
from afcontrol.trajectories import PaperTrajectory, Sinusoid
from afcontrol.viz import frame_indices, scene_geometry
from afcontrol.viz.scene import geometry_placements
from conftest import REPO, raises_exactly
from test_viz import CHROMIUM, CHROMIUM_FLAGS, robot_pixels

PAGE_TIMEOUT_MS = 120_000
FPS = 25.0


# -- runs and pages ---------------------------------------------------------------------------
@pytest.fixture(scope="module")
def afc_run(two_link):
    """The paper's adaptive fuzzy case (20 % error, paper disturbance), 3 s."""
    plant = Plant(two_link, error=ScaleError(0.2), disturbance=PaperDisturbance())
    return simulate(two_link, plant, make_controller("adaptive_fuzzy", two_link, 1e-3), PaperTrajectory(),
                    Timing(3.0, 1e-3), progress=False)


@pytest.fixture(scope="module")
def failed_run(afc_run):
    """The same run cut at 1.2 s and marked as diverged."""
    k = int(np.searchsorted(afc_run.t, 1.2))
    cut = {f: getattr(afc_run, f)[:k] for f in ("t", "q", "v", "a", "q_d", "v_d", "a_d", "tau", "tau_d", "f")}
    diags = {name: d[:k] for name, d in afc_run.diagnostics.items()}
    return dataclasses.replace(afc_run, **cut, diagnostics=diags, success=False,
                               message="the state is not finite at t = 1.200 s")


@pytest.fixture(scope="module")
def pages(tmp_path_factory, two_link, afc_run, failed_run):
    out = tmp_path_factory.mktemp("report")
    run = write_run_report(afc_run, two_link, out / "run.html", compute_metrics(afc_run), fps=FPS)
    cmp = write_compare_report({"adaptive_fuzzy": afc_run, "diverged copy": failed_run}, two_link, out / "cmp.html",
                               {"adaptive_fuzzy": compute_metrics(afc_run)}, fps=FPS)
    return {"run": run, "compare": cmp}


@pytest.fixture(scope="module")
def panda_compare(tmp_path_factory, panda):
    """The Panda under 3 controllers, 2 s each, in one comparison page."""
    traj = Sinusoid(amplitude=[0.5, 0.4, 0.5, 0.4, 0.5, 0.5, 0.5], frequency=[0.4] * 7, offset=panda.q_ref)
    results = {name: simulate(panda, Plant(panda, error=ScaleError(0.2)), make_controller(name, panda, 1e-3), traj,
                              Timing(2.0, 1e-3), progress=False)
               for name in ("adaptive_fuzzy", "robust", "computed_torque")}
    path, size = write_compare_report(results, panda, tmp_path_factory.mktemp("panda") / "report.html",
                                      {k: compute_metrics(r) for k, r in results.items()})
    return path, size, results


@pytest.fixture(scope="module")
def browser():
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p:
        b = p.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_FLAGS[1:], timeout=60_000)
        yield b
        b.close()


def open_report(browser, path, viewport=(1200, 900)):
    """The page, loaded offline: every request but the file itself is aborted; returns (page, requests)."""
    page = browser.new_page(viewport={"width": viewport[0], "height": viewport[1]})
    requests = []
    page.on("request", lambda r: requests.append(r.url))
    uri = path.resolve().as_uri()
    page.route("**/*", lambda route: route.continue_() if route.request.url == uri else route.abort())
    start = time.monotonic()
    page.goto(uri, timeout=PAGE_TIMEOUT_MS)
    page.wait_for_function("() => window.afReport && (afReport.ready || afReport.errors.length > 0)",
                           timeout=PAGE_TIMEOUT_MS)
    page.load_seconds = time.monotonic() - start
    assert page.evaluate("() => afReport.errors") == []
    return page, requests


def scrub(page, t: float) -> None:
    page.evaluate("(t) => { const b = document.getElementById('af-scrub'); b.value = String(t); "
                  "b.dispatchEvent(new Event('input')); }", t)


ROBOT_MATRIX = """(name) => { const o = viewer.scene_tree.find(["afcontrol", "robot", name]).object;
                                o.updateMatrix(); return Array.from(o.matrix.elements); }"""


def expected_pose(robot, result, fps, frame, which="q"):
    """World poses (4×4) of the geometries at animation frame ``frame`` of ``result``."""
    k = frame_indices(result.t, fps)[frame]
    q = robot.configuration(getattr(result, which)[k])
    geometry = scene_geometry(robot)
    gm = geometry.geometry_model
    return geometry.names, geometry_placements(robot.model, robot.model.createData(), gm, gm.createData(), q)


def shown_pose(page, name) -> np.ndarray:
    return np.array(page.evaluate(ROBOT_MATRIX, name)).reshape(4, 4).T  # three.js is column-major


def cursor_times(page) -> list[float]:
    """The time under each plot's cursor line, read from its pixel position."""
    return page.evaluate("() => afReport.plots.map(u => u.posToVal(parseFloat(u.afCursor.style.left), 'x'))")


# -- pure functions ---------------------------------------------------------------------------
def test_envelope_keeps_every_extreme_and_exact_samples():
    K = 20_000
    rng = np.random.default_rng(3)
    y = np.column_stack([np.sin(np.arange(K) * 1e-3) + 0.01 * rng.standard_normal(K), np.zeros(K)])
    y[12_345, 1] = 7.0  # a single spike
    y[17_000, 0] = -5.0
    idx = envelope_indices(y, max_points=1000)
    assert idx[0] == 0 and idx[-1] == K - 1 and np.all(np.diff(idx) > 0)
    assert 12_345 in idx and 17_000 in idx
    assert len(idx) < 2200
    assert np.array_equal(envelope_indices(y[:900], max_points=1000), np.arange(900))  # short: every row


def test_applied_torque_and_status_marking(afc_run, failed_run):
    assert applied_torque(afc_run) is None  # no torque limit
    limited = dataclasses.replace(afc_run, metadata={**afc_run.metadata,
                                                     "plant": {**afc_run.metadata["plant"], "torque_limit": [50.0, 0]}})
    applied = applied_torque(limited)
    assert applied[:, 0].max() == 50.0 and afc_run.tau[:, 0].max() > 50.0
    np.testing.assert_array_equal(applied[:, 1], afc_run.tau[:, 1])  # 0: no limit on joint 2
    assert run_status(limited, None) == {"kind": "warn",
                                         "text": "completed, SATURATED: the torque limit cut the commanded torque"}
    assert run_status(failed_run, None) == {
        "kind": "failed", "text": f"FAILED: the state is not finite at t = 1.200 s (kept {failed_run.t.size} rows)"}
    assert run_status(afc_run, compute_metrics(afc_run).to_dict()) == {"kind": "ok", "text": "completed"}
    # a status from the metrics (when they carry one) wins
    assert run_status(afc_run, {"status": "completed", "flags": ["not_tracking"], "label": "completed, NOT TRACKING",
                                "summary": "completed, NOT TRACKING: RMS e 0.3 rad"}) == {
        "kind": "warn", "text": "completed, NOT TRACKING: RMS e 0.3 rad"}


def test_scenario_toml_reads_back():
    from afcontrol.reproduce.cases import paper_scenarios

    data = paper_scenarios()["paper_afc_50_a500"]
    assert tomllib.loads(toml_text(data)) == data


def test_unknown_page_layout_is_refused():
    with raises_exactly(VisualizationError, "unexpected Meshcat page layout (no drawing commands or no "
                                            "#meshcat-pane): cannot build the report's scene"):
        split_commands("<html><body><p>not a meshcat page</p></body></html>")


def test_report_check_imports_no_viewer():
    """The check before a run only looks meshcat up: importing it costs most of a second, the page does it."""
    code = "import sys; from afcontrol.report import check_report_available; check_report_available(); " \
           "print('meshcat' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


def test_missing_meshcat_is_one_line(monkeypatch):
    monkeypatch.setitem(sys.modules, "meshcat", None)
    with raises_exactly(ConfigError, "report.html needs meshcat: pip install 'afcontrol[viz]', or pass --no-report"):
        check_report_available()


def test_empty_result_is_refused(tmp_path, two_link, afc_run):
    empty = dataclasses.replace(afc_run, **{f: getattr(afc_run, f)[:0] for f in ("t", "q", "v", "a", "q_d", "v_d",
                                                                                 "a_d", "tau", "tau_d", "f")},
                                diagnostics={})
    with raises_exactly(VisualizationError, "no run logged a single row: there is nothing to show in a report"):
        write_run_report(empty, two_link, tmp_path / "r.html")
    assert list(tmp_path.iterdir()) == []


# -- the run page in Chromium -----------------------------------------------------------------
def test_run_page_is_small_and_offline(browser, pages):
    path, size = pages["run"]
    assert path.stat().st_size == size and size < 3_000_000
    page, requests = open_report(browser, path)
    try:
        assert requests == [path.resolve().as_uri()]  # nothing else was even asked for
        timings = page.evaluate("() => afReport.timings")
        load = os.getloadavg()[0] / (os.cpu_count() or 1)
        assert timings["interactive"] / 1000 < 5.0 * max(1.0, load), timings  # a loaded machine gets more time
    finally:
        page.close()


def test_scrubbing_moves_the_arm_and_every_cursor(browser, pages, two_link, afc_run):
    page, _ = open_report(browser, pages["run"][0])
    try:
        fps = page.evaluate("() => afReport.data.fps")
        assert fps == FPS
        for t in (0.6, 2.28):
            scrub(page, t)
            state = page.evaluate("() => ({time: afReport.time, frame: afReport.frame})")
            assert state["time"] == pytest.approx(t)
            assert state["frame"] == round(t * fps)
            names, expected = expected_pose(two_link, afc_run, fps, state["frame"])
            for name, T in zip(names, expected):
                np.testing.assert_allclose(shown_pose(page, name), T, atol=1e-5)
            px = page.evaluate("() => afReport.plots.map(u => (u.scales.x.max - u.scales.x.min) / u.over.clientWidth)")
            for tc, dt in zip(cursor_times(page), px):
                assert abs(tc - t) <= dt  # within one pixel
        assert len(cursor_times(page)) == 5  # q, e, tau, f-hat, theta
        # clicking a plot moves the arm to that instant
        box = page.evaluate("() => { afReport.plots[1].over.scrollIntoView({block: 'center'}); "
                            "const r = afReport.plots[1].over.getBoundingClientRect(); "
                            "return [r.left, r.top, r.width, r.height]; }")
        page.mouse.click(box[0] + 0.25 * box[2], box[1] + 0.5 * box[3])
        t_click = page.evaluate("() => afReport.plots[1].posToVal(afReport.plots[1].over.clientWidth * 0.25, 'x')")
        state = page.evaluate("() => ({time: afReport.time, frame: afReport.frame})")
        assert state["time"] == pytest.approx(t_click, abs=0.02)
        names, expected = expected_pose(two_link, afc_run, fps, state["frame"])
        np.testing.assert_allclose(shown_pose(page, names[-1]), expected[-1], atol=1e-5)
    finally:
        page.close()


def test_plots_hold_the_runs_numbers(browser, pages, afc_run):
    page, _ = open_report(browser, pages["run"][0])
    try:
        plots = page.evaluate("() => afReport.plots.map(u => ({id: u.afSpec.id, labels: u.series.map(s => s.label),"
                              " data: u.data}))")
    finally:
        page.close()
    by_id = {p["id"]: p for p in plots}
    assert set(by_id) == {"q", "e", "tau", "fhat", "theta"}
    assert by_id["q"]["labels"][1:] == ["joint1 q", "joint1 q_d", "joint2 q", "joint2 q_d"]
    truth = {("q", 1): afc_run.q[:, 0], ("q", 4): afc_run.q_d[:, 1], ("tau", 2): afc_run.tau[:, 1],
             ("fhat", 2): afc_run.diagnostics["fhat"][:, 0], ("e", 2): afc_run.diagnostics["e"][:, 1],
             ("theta", 1): afc_run.diagnostics["theta1_norm"]}
    for (pid, col), values in truth.items():
        x = np.array(by_id[pid]["data"][0])
        y = np.array(by_id[pid]["data"][col], dtype=float)
        for i in (0, len(x) // 3, len(x) // 2, len(x) - 1):
            k = int(np.argmin(np.abs(afc_run.t - x[i])))
            assert abs(afc_run.t[k] - x[i]) < 1e-9
            assert y[i] == pytest.approx(values[k], rel=1e-6, abs=1e-12), (pid, col, i)
    # the torque's largest value (the start-up peak) is in the plot: envelopes keep extremes
    assert np.nanmax(np.abs(by_id["tau"]["data"][1])) == pytest.approx(np.abs(afc_run.tau[:, 0]).max(), rel=1e-6)


def test_screenshot_shows_the_robot(browser, pages):
    page, _ = open_report(browser, pages["run"][0], viewport=(1100, 1000))
    try:
        scrub(page, 1.5)
        page.wait_for_timeout(300)
        pane = np.asarray(Image.open(io.BytesIO(page.locator("#meshcat-pane").screenshot())).convert("RGB"))
        assert robot_pixels(pane) > 1000
    finally:
        page.close()


# -- comparison pages -------------------------------------------------------------------------
def test_compare_page_switches_arms_and_marks_the_failed_run(browser, pages, two_link, afc_run, failed_run):
    page, _ = open_report(browser, pages["compare"][0])
    try:
        failed_rows = page.evaluate("() => Array.from(document.querySelectorAll('#af-metrics tr.af-failed'))"
                                    ".map(r => r.textContent)")
        assert failed_rows and "FAILED: the state is not finite at t = 1.200 s" in failed_rows[0]
        assert "diverged copy" in failed_rows[0]
        page.select_option("#af-run", "1")
        scrub(page, 2.5)  # past the failed run's end: its last frame stays, and the page says so
        state = page.evaluate("() => ({run: afReport.run, frame: afReport.frame, "
                              "note: document.getElementById('af-frame').textContent, "
                              "badge: document.getElementById('af-status').className})")
        n_frames = len(frame_indices(failed_run.t, FPS))
        assert state["run"] == 1 and state["frame"] == n_frames - 1
        assert state["note"].startswith("(the run stopped at ") and "af-failed" in state["badge"]
        names, expected = expected_pose(two_link, failed_run, FPS, n_frames - 1)
        np.testing.assert_allclose(shown_pose(page, names[-1]), expected[-1], atol=1e-5)
        page.select_option("#af-run", "0")
        assert page.evaluate("() => afReport.frame") == 63  # 2.5 s at 25 fps: JavaScript rounds 62.5 up
        names, expected = expected_pose(two_link, afc_run, FPS, 63)
        np.testing.assert_allclose(shown_pose(page, names[-1]), expected[-1], atol=1e-5)
        assert page.evaluate("() => afReport.plots[0].afSpec.id") == "overview"  # ‖e‖ of both runs
    finally:
        page.close()


SIDE_STATE = """() => afReport.side.arms.map((arm) => ({
    offset: arm.group.position.toArray(), label: arm.label.userData.text, visible: afReport.side.group.visible,
    robot: arm.robot.map((o) => { o.updateMatrix(); return Array.from(o.matrix.elements); }),
    ghost: arm.ghost.map((o) => { o.updateMatrix(); return Array.from(o.matrix.elements); })}))"""
SHARED_MESHES = """() => { const ids = (objects) => { const out = new Set();
    for (const o of objects) o.traverse((c) => { if (c.geometry) out.add(c.geometry.uuid); }); return out; };
    const mine = ids(afReport.robot.concat(afReport.ghost));
    return afReport.side.arms.map((a) => { const theirs = ids(a.robot.concat(a.ghost));
        return [theirs.size, [...theirs].every((id) => mine.has(id))]; }); }"""


def test_compare_page_puts_the_arms_side_by_side(browser, pages, two_link, afc_run, failed_run):
    page, _ = open_report(browser, pages["compare"][0])
    try:
        assert page.evaluate("() => [afReport.layout, afReport.side]") == ["one", None]  # built on first use
        camera = page.evaluate("() => viewer.camera.position.toArray()")
        page.select_option("#af-layout", "side")
        scrub(page, 2.5)  # past the failed run's end: its arm keeps its last pose
        arms = page.evaluate(SIDE_STATE)
        assert [a["label"] for a in arms] == ["adaptive_fuzzy", "diverged copy"] and arms[0]["visible"]
        assert page.evaluate("() => viewer.scene_tree.find(['afcontrol']).object.visible") is False
        frames = [63, len(frame_indices(failed_run.t, FPS)) - 1]  # 2.5 s at 25 fps: JavaScript rounds 62.5 up
        for arm, result, frame in zip(arms, (afc_run, failed_run), frames):
            for which, key in (("robot", "q"), ("ghost", "q_d")):
                names, expected = expected_pose(two_link, result, FPS, frame, which=key)
                for shown, T in zip(arm[which], expected):
                    np.testing.assert_allclose(np.array(shown).reshape(4, 4).T, T, atol=1e-5)
        offsets = np.array([a["offset"] for a in arms])
        spacing = np.linalg.norm(offsets[1] - offsets[0])
        reach = max(np.linalg.norm(T[:3, 3]) for r in (afc_run, failed_run)
                    for frame in range(0, len(frame_indices(r.t, FPS)), 5)
                    for T in expected_pose(two_link, r, FPS, frame)[1])
        assert offsets[:, 2].tolist() == [0, 0] and spacing > reach  # apart: two arms never overlap
        np.testing.assert_allclose(offsets.sum(axis=0), 0, atol=1e-12)  # centred on the scene's origin
        for count, shared in page.evaluate(SHARED_MESHES):
            assert count > 0 and shared  # the copies draw the scene's own meshes (nothing decoded twice)
        pane = np.asarray(Image.open(io.BytesIO(page.locator("#meshcat-pane").screenshot())).convert("RGB"))
        assert robot_pixels(pane) > 1000
        page.select_option("#af-layout", "one")
        assert page.evaluate("() => [afReport.side.group.visible, viewer.scene_tree.find(['afcontrol']).object.visible,"
                             " viewer.camera.position.toArray()]") == [False, True, camera]
    finally:
        page.close()


def test_panda_comparison_page_size_and_pose(browser, panda_compare, panda):
    """Also writes docs/report.png (the page at 1200 × 1000) and docs/report_side.png (the scene, side by side) when
    AFCONTROL_WRITE_SCREENSHOT=1."""
    path, size, results = panda_compare
    assert size < 15_000_000
    page, requests = open_report(browser, path, viewport=(1200, 1000))
    try:
        assert requests == [path.resolve().as_uri()]
        page.select_option("#af-run", "2")
        scrub(page, 1.0)
        frame = page.evaluate("() => afReport.frame")
        fps = page.evaluate("() => afReport.data.fps")
        names, expected = expected_pose(panda, results["computed_torque"], fps, frame)
        for name, T in zip(names, expected):
            np.testing.assert_allclose(shown_pose(page, name), T, atol=1e-5)
        names, ghost = expected_pose(panda, results["computed_torque"], fps, frame, which="q_d")
        shown = np.array(page.evaluate(ROBOT_MATRIX.replace('"robot"', '"ghost"'), names[3])).reshape(4, 4).T
        np.testing.assert_allclose(shown, ghost[3], atol=1e-5)
        pane = np.asarray(Image.open(io.BytesIO(page.locator("#meshcat-pane").screenshot())).convert("RGB"))
        assert robot_pixels(pane) > 1500
        if os.environ.get("AFCONTROL_WRITE_SCREENSHOT") == "1":
            out = REPO / "docs" / "report.png"
            tmp = out.with_name(".report.png.part")
            tmp.write_bytes(page.screenshot(timeout=30_000))
            os.replace(tmp, out)
        page.select_option("#af-layout", "side")  # the three controllers' arms side by side
        page.wait_for_timeout(300)
        side = page.locator("#meshcat-pane").screenshot(timeout=30_000)
        assert robot_pixels(np.asarray(Image.open(io.BytesIO(side)).convert("RGB"))) > 1500
        if os.environ.get("AFCONTROL_WRITE_SCREENSHOT") == "1":
            out = REPO / "docs" / "report_side.png"
            tmp = out.with_name(".report_side.png.part")
            tmp.write_bytes(side)
            os.replace(tmp, out)
    finally:
        page.close()


# -- paper and sweep pages --------------------------------------------------------------------
def test_paper_page_links_each_case_to_its_replay(browser, tmp_path, two_link, afc_run, failed_run):
    png = tmp_path / "figure4.png"
    Image.new("RGB", (40, 20), (200, 30, 30)).save(png)
    report = {"window": [1.0, 3.0], "cases": {"paper_afc_20": {"panel": "Fig. 4(a,b)", "description": "ok case"},
                                              "cut": {"panel": "Fig. 5(a,b)", "description": "cut case"}},
              "claims": [{"id": "a", "claim": "it tracks", "holds": True, "evidence": "RMS e small"},
                         {"id": "b", "claim": "it does not", "holds": False, "evidence": "RMS e large"}]}
    path, _ = write_paper_report({"paper_afc_20": afc_run, "cut": failed_run}, two_link, tmp_path / "report.html",
                                 report, [(png, "Figure 4")])
    page, _ = open_report(browser, path)
    try:
        verdicts = page.evaluate("() => Array.from(document.querySelectorAll('#af-claims tr')).slice(1)"
                                 ".map(r => [r.className, r.cells[1].textContent])")
        assert verdicts == [["af-ok", "holds"], ["af-failed", "DOES NOT HOLD"]]
        assert page.evaluate("() => document.querySelector('#af-figures img').naturalWidth") == 40
        page.click("#af-cases a[data-run='1']")
        assert page.evaluate("() => afReport.run") == 1
    finally:
        page.close()


def test_sweep_page_points_open_their_member(browser, tmp_path, two_link, afc_run):
    rows = [{"member": i, "run_id": f"r{i}", "plant.error.p": p, "controller": "adaptive_fuzzy", "status": "completed",
             "error": "", "rms_error_window": 1e-3 * (1 + 10 * p)} for i, p in enumerate((0.0, 0.25, 0.5))]
    rows.append({"member": 3, "run_id": "r3", "plant.error.p": 0.75, "controller": "adaptive_fuzzy",
                 "status": "diverged", "error": "the state is not finite", "rms_error_window": None})
    summary = {"adaptive_fuzzy": {"runs": 4, "ok": 3, "failed": 1, "diverged": 1, "errors": 0,
                                  **{m: {"median": 1e-3, "worst": 2e-3} for m in ("rms_error_window",
                                                                                  "max_error_window", "chattering")}}}
    path, _ = write_sweep_report(rows, ["plant.error.p"], tmp_path / "report.html", title="sweep test",
                                 summary=summary, replays={2: afc_run}, robot=two_link,
                                 commands={i: f"afcontrol run x.toml --set plant.error.p={i}" for i in range(4)})
    page, _ = open_report(browser, path)
    try:
        def click_point(member_pos, series):
            xy = page.evaluate("([k, s]) => { const u = afReport.extra[0]; u.over.scrollIntoView({block: 'center'}); "
                               "const r = u.over.getBoundingClientRect(); return [r.left + "
                               "u.valToPos(u.data[0][k], 'x'), r.top + u.valToPos(u.data[s][k], 'y')]; }",
                               [member_pos, series])
            page.mouse.click(*xy)
            return page.evaluate("() => document.getElementById('af-member').textContent")

        text = click_point(2, 1)
        assert text.startswith("member 2: adaptive_fuzzy; plant.error.p = 0.5; status completed") and "show its replay" in text
        page.click("#af-member a")
        assert page.evaluate("() => afReport.run") == 0
        text = click_point(3, 2)  # the failed member, drawn at the top
        assert "member 3" in text and "status diverged" in text and "--set plant.error.p=3" in text
    finally:
        page.close()


# -- the command line -------------------------------------------------------------------------
def test_cli_run_writes_the_report_unless_told_not_to(tmp_path):
    from afcontrol.cli.main import main

    scenario = REPO / "scripts" / "scenarios" / "paper_ct_20.toml"
    args = ["run", str(scenario), "--set", "timing.duration=0.3", "--no-plots"]
    assert main(args + ["--out", str(tmp_path / "a")]) == 0
    assert (tmp_path / "a" / "report.html").stat().st_size > 100_000
    assert main(args + ["--out", str(tmp_path / "a"), "--no-report"]) == 0
    assert not (tmp_path / "a" / "report.html").exists()  # a stale page of an earlier run is removed


def page_data(path) -> dict:
    """The JSON data block of a report page, decoded as the browser does."""
    import base64
    import gzip
    import json
    import re

    text = path.read_text(encoding="utf-8")
    blob = re.search(r'<script id="af-data" type="application/octet-stream">([^<]*)</script>', text).group(1)
    return json.loads(gzip.decompress(base64.b64decode(blob)))


def test_sweep_writes_a_page_with_its_diverged_member_marked(tmp_path):
    from afcontrol.sweep.runner import run_sweep
    from afcontrol.sweep.schema import load_sweep

    sweep_file = tmp_path / "fail.toml"
    sweep_file.write_text(f'scenario = "{(REPO / "scripts" / "scenarios" / "paper_ct_20.toml").as_posix()}"\n'
                          '[grid]\n"controller.params.alpha" = [100.0, 1.0e5]\n"plant.error.p" = [0.2, 0.3]\n'
                          '[overrides]\n"timing.duration" = 0.2\n', encoding="utf-8")
    report = run_sweep(load_sweep(sweep_file), tmp_path / "out", workers=1, progress=False, echo=lambda *a: None,
                       page=True)
    assert tmp_path / "out" / "report.html" in report.files
    data = page_data(tmp_path / "out" / "report.html")
    kinds = {run["label"]: run["status"]["kind"] for run in data["runs"]}
    diverged = [k for k, v in kinds.items() if v == "failed"]
    assert len(diverged) == 1 and sum(v == "ok" for v in kinds.values()) == 2  # best and worst + first diverged
    member = int(diverged[0].split()[1])
    assert data["sweep"]["members"][str(member)]["run"] == list(kinds).index(diverged[0])
    assert "status diverged" in data["sweep"]["members"][str(member)]["text"]
    assert data["sweep"]["members"]["0"]["command"].startswith("afcontrol run ")


def test_the_core_does_not_import_the_report():
    import subprocess

    code = ("import sys, afcontrol, afcontrol.simulation, afcontrol.metrics, afcontrol.scenario, afcontrol.sweep; "
            "assert 'afcontrol.report' not in sys.modules; import afcontrol.report; "
            "bad = [m for m in sys.modules if m.split('.')[0] in ('meshcat', 'playwright')]; assert not bad, bad")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr


def test_cli_compare_writes_one_page_with_every_controller(tmp_path):
    from afcontrol.cli.main import main

    scenario = REPO / "scripts" / "scenarios" / "paper_ct_20.toml"
    assert main(["compare", str(scenario), "--set", "timing.duration=0.3", "--no-plots", "--controllers",
                 "computed_torque", "robust", "--out", str(tmp_path / "c")]) == 0
    data = page_data(tmp_path / "c" / "report.html")
    assert [r["label"] for r in data["runs"]] == ["computed_torque", "robust"]
    assert data["overview"]["id"] == "overview" and data["kind"] == "compare"


def test_a_report_that_cannot_be_built_keeps_the_run(tmp_path, monkeypatch, capsys):
    from afcontrol.cli.main import main
    from afcontrol.report import page

    def broken(result, robot):
        raise VisualizationError("the Meshcat server at tcp://127.0.0.1:1 did not answer 'get_scene' within 5 s")

    monkeypatch.setattr(page, "scene_page", broken)
    monkeypatch.setattr("afcontrol.report.reports.scene_page", broken)
    scenario = REPO / "scripts" / "scenarios" / "paper_ct_20.toml"
    assert main(["run", str(scenario), "--set", "timing.duration=0.2", "--no-plots", "--out", str(tmp_path / "r")]) == 0
    assert "afcontrol: warning: report.html not written: the Meshcat server at tcp://127.0.0.1:1 did not answer " \
           "'get_scene' within 5 s\n" in capsys.readouterr().err
    assert sorted(p.name for p in (tmp_path / "r").iterdir()) == ["metrics.json", "result.npz"]


@pytest.fixture
def short_paper(monkeypatch):
    """``afcontrol paper`` on 0.4 s cases, claims over [0.2, 0.4] s (the page and its failure, not the paper)."""
    from afcontrol.reproduce import paper
    from afcontrol.reproduce.cases import paper_scenarios
    from afcontrol.scenario import run_scenario

    def run_cases(echo=print):
        return {name: run_scenario(paper._scenario({**data, "timing": {**data["timing"], "duration": 0.4}}),
                                   progress=False) for name, data in paper_scenarios().items()}

    monkeypatch.setattr(paper, "run_cases", run_cases)
    monkeypatch.setattr(paper, "WINDOW", (0.2, 0.4))


def test_paper_and_sweep_keep_their_outputs_when_the_page_fails(tmp_path, monkeypatch, capsys, short_paper):
    """One behaviour for every command (as test_a_report_that_cannot_be_built_keeps_the_run for run)."""
    from afcontrol.cli.main import main
    from afcontrol.report import page

    def broken(result, robot):
        raise VisualizationError("the scene could not be drawn")

    monkeypatch.setattr(page, "scene_page", broken)
    monkeypatch.setattr("afcontrol.report.reports.scene_page", broken)
    warning = "afcontrol: warning: report.html not written: the scene could not be drawn\n"
    assert main(["paper", "--no-beyond", "--out", str(tmp_path / "p")]) == 0
    out = capsys.readouterr()
    assert out.err == warning and "report.md) in " in out.out  # the page is not announced
    assert sorted(p.name for p in (tmp_path / "p").iterdir()) == [
        "figure4.png", "figure5.png", "metrics.json", "metrics.md", "report.json", "report.md", "results"]
    sweep_file = tmp_path / "s.toml"
    sweep_file.write_text(f'scenario = "{(REPO / "scripts" / "scenarios" / "paper_ct_20.toml").as_posix()}"\n'
                          '[grid]\n"plant.error.p" = [0.2, 0.3]\n[overrides]\n"timing.duration" = 0.2\n'
                          '[outputs]\nplots = false\n', encoding="utf-8")
    assert main(["sweep", str(sweep_file), "--workers", "1", "--out", str(tmp_path / "s")]) == 0
    assert capsys.readouterr().err.endswith(warning)  # after the progress bar
    assert sorted(p.name for p in (tmp_path / "s").iterdir()) == [
        "plan.json", "results.csv", "summary.json", "summary.md"]


def test_the_page_uses_the_projects_toml_writer_and_says_when_it_cannot():
    from afcontrol.reproduce.cases import paper_scenarios
    from afcontrol.scenario.toml_text import dumps

    data = paper_scenarios()["paper_afc_50_a500"]
    assert toml_text(data) == dumps(data)
    odd = {"name": "x", "plant": {"torque_limit": None}}  # a result's metadata is JSON: it can hold a null
    assert toml_text(odd) == ("# not writable as TOML (cannot write a NoneType to a TOML scenario); the scenario as "
                              'JSON:\n{\n  "name": "x",\n  "plant": {\n    "torque_limit": null\n  }\n}\n')


def test_the_pages_saturation_is_the_metrics_one(afc_run, monkeypatch):
    import afcontrol.metrics as metrics

    limited = dataclasses.replace(afc_run, metadata={**afc_run.metadata,
                                                     "plant": {**afc_run.metadata["plant"], "torque_limit": [50.0, 0]}})
    applied, cut = metrics.saturation(limited.tau, np.array([50.0, 0.0]))
    np.testing.assert_array_equal(applied_torque(limited), applied)
    assert compute_metrics(limited).saturated_fraction[0] == cut[:, 0].mean() > 0
    calls = []
    monkeypatch.setattr(metrics, "saturation", lambda tau, limit: calls.append(limit) or (tau, tau != tau))
    assert applied_torque(limited) is None and len(calls) == 1  # nothing cut, by the metrics' own function


@pytest.fixture
def own_registry():
    """The controller registry as it was before the test (the test loads a plugin in this process)."""
    from afcontrol.controllers import registry

    saved = [(live, dict(live)) for live in (registry.REGISTRY, registry.ORIGINS, registry._LOADED)]
    modules = set(sys.modules)
    yield
    for live, old in saved:
        live.clear()
        live.update(old)
    for name in set(sys.modules) - modules:
        if name.startswith("afcontrol_plugin_"):
            del sys.modules[name]


def test_a_sweep_members_rerun_command_is_that_member(tmp_path, capsys, own_registry):
    """Same overrides, drawn values, controller, its own parameters, --plugin and --package-dir/--missing-meshes:
    the command's scenario is the member's (same run_id), and running it gives the member's numbers."""
    import shlex

    from afcontrol.cli.commands import _scenario_of
    from afcontrol.cli.main import _parser, main
    from afcontrol.controllers import load_plugin
    from afcontrol.report.reports import rerun_command
    from afcontrol.sweep.runner import run_sweep
    from afcontrol.sweep.schema import _run_id, load_sweep
    from afcontrol.sweep.table import read_rows

    plugin = REPO / "examples" / "pid_gravity.py"
    load_plugin(str(plugin))
    (tmp_path / "pkg").mkdir()
    sweep_file = tmp_path / "members.toml"
    sweep_file.write_text(
        f'scenario = "{(REPO / "scripts" / "scenarios" / "paper_afc_20.toml").as_posix()}"\n'
        '[overrides]\n"timing.duration" = 0.3\n'
        '[grid]\n"controller.name" = ["adaptive_fuzzy", "robust", "pid_gravity"]\n'
        '[random]\ndraws = 2\n"plant.error" = { kind = "random", mass = 0.3, inertia = 0.3 }\n'
        '"initial.q" = { uniform = [[-0.1, -0.1], [0.1, 0.1]] }\n'
        '[outputs]\nwindow = [0.1, 0.3]\nplots = false\n', encoding="utf-8")
    options = {"package_dirs": [str(tmp_path / "pkg")], "missing_meshes": "skip"}
    sweep = load_sweep(sweep_file, robot_options=options)
    assert [m.scenario["controller"]["name"] for m in sweep.members] == \
        ["adaptive_fuzzy"] * 2 + ["robust"] * 2 + ["pid_gravity"] * 2
    commands = {m.index: rerun_command(sweep, m, [str(plugin)]) for m in sweep.members}
    for m in sweep.members:
        words = shlex.split(commands[m.index])
        assert words[:2] == ["afcontrol", "run"] and words[3:5] == ["--plugin", str(plugin)]
        sc, _ = _scenario_of(_parser().parse_args(words[1:]))
        assert tuple(sc.outputs.window) == sweep.window == (0.1, 0.3)  # the table's window
        scenario = {k: v for k, v in sc.raw.items() if k != "outputs"}
        assert scenario == m.scenario and _run_id(scenario, sweep.window) == m.run_id, m.index
    assert "--set 'controller.params={  }'" in commands[4]  # pid_gravity: none of the base's fuzzy parameters
    assert "--set 'robot.missing_meshes=\"skip\"'" in commands[0]
    report = run_sweep(sweep, tmp_path / "out", workers=1, progress=False, echo=lambda *a: None,
                       plugins=[str(plugin)])
    row = next(r for r in read_rows(report.table) if r["member"] == 3)  # robust, second draw
    words = shlex.split(commands[3])
    assert main(words[1:] + ["--out", str(tmp_path / "again"), "--no-plots", "--no-report"]) == 0
    import json

    rms = json.loads((tmp_path / "again" / "metrics.json").read_text())["rms_error_window"]
    assert rms == pytest.approx([row["rms_error_window_1"], row["rms_error_window_2"]], rel=1e-12)


def test_pose_blocks_store_a_shared_ghost_once(panda_compare):
    from afcontrol.report.data import pose_blocks

    a = {"frames": 2, "robot": np.arange(14, dtype="f4"), "ghost": np.ones(14, "f4")}
    b = {"frames": 2, "robot": np.arange(14, dtype="f4") + 1, "ghost": np.ones(14, "f4")}
    block, index = pose_blocks([a, b])
    assert index == [{"frames": 2, "robot": [0, 14], "ghost": [14, 14]},
                     {"frames": 2, "robot": [28, 14], "ghost": [14, 14]}]
    assert len(block) == 42 * 4
    np.testing.assert_array_equal(np.frombuffer(block, "<f4")[28:42], b["robot"])
    # the panda comparison's three runs follow one reference: one ghost in the file
    runs = page_data(panda_compare[0])["runs"]
    assert len(runs) == 3 and len({tuple(r["poses"]["ghost"]) for r in runs}) == 1
    assert len({tuple(r["poses"]["robot"]) for r in runs}) == 3


def test_the_page_plots_the_actuators_torque_of_a_run_with_an_actuation_model():
    """A run with [actuation] (result.tau_applied): the torque plot shows commanded and applied, the applied
    being the actuator's (lagged) torque, not sat(τ) of the command."""
    from afcontrol.report.data import applied_torque, run_plots
    from afcontrol.scenario import build, run_setup, scenario_from_dict

    data = {"robot": {"source": str(REPO / "urdf" / "two_link.urdf")}, "actuation": {"bandwidth": 20.0},
            "trajectory": {"kind": "sinusoid", "amplitude": 0.5, "frequency": 0.2}, "timing": {"duration": 0.5},
            "controller": {"name": "computed_torque"}}
    res = run_setup(build(scenario_from_dict(data)), progress=False)
    assert res.tau_applied is not None
    np.testing.assert_array_equal(applied_torque(res), res.tau_applied)
    tau = next(p for p in run_plots(res) if p["id"] == "tau")
    assert tau["title"] == "Torque: commanded τ (solid) and the actuator's applied torque (dashed)"
    assert [s["label"] for s in tau["series"]][:2] == ["joint1 τ commanded", "joint1 actuator applied"]


def test_page_blocks_are_gzip_level_6():
    """Level 9 took three times as long for 0.1 % fewer bytes: the blocks are gzip level 6 (header byte XFL = 0)."""
    import base64
    import gzip

    from afcontrol.report.page import GZIP_LEVEL, packed_bytes, packed_json

    assert GZIP_LEVEL == 6
    for blob in (packed_bytes(bytes(range(256)) * 64), packed_json({"a": list(range(1000))})):
        raw = base64.b64decode(blob)
        assert raw[8] == 0 and gzip.decompress(raw)  # XFL: 2 for level 9, 4 for level 1, 0 otherwise


def test_a_viewer_that_fails_to_import_costs_only_the_page(capsys):
    from afcontrol.report import write_or_warn

    def write(*args):
        raise ImportError("cannot import name 'Visualizer' from 'meshcat'")

    assert write_or_warn(write, 1) is None
    assert capsys.readouterr().err == ("afcontrol: warning: report.html not written: cannot import name "
                                       "'Visualizer' from 'meshcat'\n")
