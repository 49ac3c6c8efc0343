"""``afcontrol paper``: reproduce the paper's section 4 and check its claims with numbers.

Runs the Figure 4 cases (adaptive fuzzy at 20 % and 50 % with α = β = 100, 50 %
with α = β = 500), the Figure 5 cases (robust controller at 20 %, 50 %, and 50 %
with α = β = 200) and computed torque for reference, with the paper's
parameters. Writes figure4.png, figure5.png, metrics.md/json, report.md/json and
each result. The paper preset is never tuned to make a claim hold.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np

from afcontrol.reproduce.cases import PAPER_CASES, PAPER_STEP, case_scenario, paper_scenarios

#: Tracking counts as "complete" (claim 1) when the RMS error over [5, 10] s is below this on every joint (rad).
TRACKS_TOL = 1e-2
WINDOW = (5.0, 10.0)
#: A case's Scenario from its data (built in :mod:`afcontrol.reproduce.cases`, which the warm-up shares).
_scenario = case_scenario


#: Modules the figures import (about 0.5 s): cold, imported while the helper process still compiles its kernels.
LATER_MODULES = ("matplotlib.figure", "matplotlib.backends.backend_agg")


def _import_later() -> None:
    import importlib

    for name in LATER_MODULES:
        try:
            importlib.import_module(name)
        except ImportError:  # raised again where it is needed
            pass


def run_cases(echo=print) -> dict:
    """Run every case; returns {name: Result}. From a cold numba cache, on two cores: the kernels compile in two
    processes, and a helper process runs some of the cases (:func:`afcontrol.reproduce.warmup.run_split`); this
    process imports :data:`LATER_MODULES` while it waits for the helper's kernels."""
    from afcontrol.reproduce.warmup import run_split
    from afcontrol.scenario import run_scenario

    cases = paper_scenarios()

    def tell(name, r):
        echo(f"  {name:22s} {'ok' if r.success else 'FAILED'}  {r.metadata['wall_time']:.2f} s")

    return run_split(cases, lambda name: run_scenario(case_scenario(cases[name]), progress=False, step=PAPER_STEP),
                     tell if echo else None, meanwhile=_import_later)


def claims(results: dict) -> list[dict]:
    """The paper's claims, each with the measured numbers and a verdict (a diverged case makes its claims fail)."""
    from afcontrol.metrics import COMPLETED, compute_metrics

    m = {k: compute_metrics(r, window=WINDOW) for k, r in results.items()}
    # a diverged case has no window metrics: NaN, so every claim on it reads "does not hold"
    rms = {k: np.asarray(v.rms_error_window if v.rms_error_window is not None else [np.nan] * v.n, dtype=float)
           for k, v in m.items()}
    chat = {k: np.asarray(v.chattering, dtype=float) if v.status == COMPLETED else np.full(v.n, np.nan)
            for k, v in m.items()}

    def fmt(a):
        return "[" + ", ".join(f"{x:.2e}" for x in a) + "]"

    out = []

    def claim(cid, text, holds, evidence):
        out.append({"id": cid, "claim": text, "holds": bool(holds), "evidence": evidence})

    a20, a50, a500 = rms["paper_afc_20"], rms["paper_afc_50"], rms["paper_afc_50_a500"]
    r20, r50, r200 = rms["paper_robust_20"], rms["paper_robust_50"], rms["paper_robust_50_a200"]
    claim("afc_20_tracks", "Fig. 4(a): with 20 % uncertainty the adaptive controller tracks the reference completely",
          np.all(a20 < TRACKS_TOL), f"RMS e over [5, 10] s = {fmt(a20)} rad (threshold {TRACKS_TOL:g} rad)")
    claim("afc_50_errors", "Fig. 4(c): with 50 % uncertainty and alpha = beta = 100 there are tracking errors",
          np.all(a50 > 2 * a20), f"RMS e = {fmt(a50)} rad vs {fmt(a20)} at 20 % (claim: clearly larger, > 2x)")
    claim("afc_500_removes", "Fig. 4(e): alpha = beta = 500 removes the tracking errors at 50 %",
          np.all(a500 < TRACKS_TOL) and np.all(a500 < a50 / 2),
          f"RMS e = {fmt(a500)} rad vs {fmt(a50)} with alpha = beta = 100")
    claim("afc_500_inputs_worse", "Fig. 4(f): with larger alpha, beta the control inputs get worse",
          np.all(chat["paper_afc_50_a500"] > chat["paper_afc_50"]),
          f"chattering (mean |dtau| per step) = {fmt(chat['paper_afc_50_a500'])} vs {fmt(chat['paper_afc_50'])} N·m")
    claim("robust_less_precise_20", "Sec. 4: the robust controller is less precise than the adaptive one (20 %)",
          np.all(r20 > a20), f"robust RMS e = {fmt(r20)} vs adaptive {fmt(a20)} rad")
    claim("robust_less_precise_50", "Sec. 4: the robust controller is less precise than the adaptive one (50 %)",
          np.all(r50 > a50), f"robust RMS e = {fmt(r50)} vs adaptive {fmt(a50)} rad")
    claim("robust_200_better", "Fig. 5(e): alpha = beta = 200 improves the robust controller at 50 %",
          np.all(r200 < r50), f"RMS e = {fmt(r200)} vs {fmt(r50)} rad")
    return out


def reproduce(out: Path, *, beyond: bool = True, arms: bool = False, html: str | None = None, echo=print,
              page: bool = False) -> dict:
    """Run everything, write the figures, tables and report into ``out``; returns the report dict.

    ``page``: also write ``report.html`` (claims, figures, each case's replay: :mod:`afcontrol.report`).
    """
    from afcontrol.output import OutputDir
    from afcontrol.metrics import compute_metrics, metrics_json, metrics_table
    from afcontrol.reproduce.figures import plot_paper_figure

    t0 = time.perf_counter()
    echo("paper section 4: running the cases ...")
    results = run_cases(echo)
    verdicts = claims(results)
    metrics = {k: compute_metrics(r, window=WINDOW) for k, r in results.items()}
    beyond_report = None
    with OutputDir(Path(out)) as od:
        for name, r in results.items():
            r.save(od.path(f"results/{name}.npz"))
        lab = {k: f"{v[4]}" for k, v in PAPER_CASES.items()}
        plot_paper_figure([(lab[k], results[k]) for k in ("paper_afc_20", "paper_afc_50", "paper_afc_50_a500")],
                          od.path("figure4.png"), "Figure 4: adaptive fuzzy controller")
        plot_paper_figure([(lab[k], results[k]) for k in ("paper_robust_20", "paper_robust_50", "paper_robust_50_a200")],
                          od.path("figure5.png"), "Figure 5: robust controller")
        table = metrics_table(metrics)
        od.path("metrics.md").write_text(table + "\n")
        od.path("metrics.json").write_text(json.dumps(metrics_json(metrics), indent=2))
        if beyond:
            from afcontrol.reproduce.beyond import beyond_the_paper

            beyond_report = beyond_the_paper(od, echo=echo, arms=arms)
        wall = time.perf_counter() - t0
        report = {"window": list(WINDOW), "claims": verdicts, "wall_time": wall,
                  "all_ran": all(r.success for r in results.values()),
                  "cases": {k: {"panel": v[3], "description": v[4]} for k, v in PAPER_CASES.items()},
                  "beyond": beyond_report}
        od.path("report.json").write_text(json.dumps(report, indent=2))
        od.path("report.md").write_text(report_markdown(report, table))
        wrote_page = False
        if page:  # a page that cannot be built costs only itself (a one-line warning)
            from afcontrol.report import write_or_warn, write_paper_report
            from afcontrol.scenario.build import build_robot

            robot = build_robot(case_scenario(paper_scenarios()["paper_afc_20"]))
            figures = [(od.path("figure4.png"), "Figure 4: adaptive fuzzy controller"),
                       (od.path("figure5.png"), "Figure 5: robust controller")]
            wrote_page = write_or_warn(write_paper_report, results, robot, od.path("report.html"), report,
                                       figures, metrics) is not None
    if html:
        from afcontrol.scenario.build import build_robot
        from afcontrol.viz import export_html

        sc = case_scenario(paper_scenarios()["paper_afc_20"])
        path, size = export_html(results["paper_afc_20"], build_robot(sc), html)
        echo(f"wrote {path} ({size / 1e6:.2f} MB)")
    echo("")
    for c in verdicts:
        echo(f"  [{'holds' if c['holds'] else 'DOES NOT HOLD'}] {c['claim']}: {c['evidence']}")
    echo(f"\nwrote {out}/ (figure4.png, figure5.png, metrics.md, report.md{', report.html' if wrote_page else ''}) "
         f"in {wall:.1f} s")
    return report


def report_markdown(report: dict, table: str) -> str:
    """The report as Markdown."""
    lines = ["# Reproduction of the paper's section 4", "",
             "Two-link point-mass arm (urdf/two_link.urdf), plant with every mass and inertia scaled by (1 + p), "
             "disturbance [0.5 cos t, 0.5 sin t], q(0) = q̇(0) = 0, θ(0) = 0, 10 s, RK4 at 1 kHz, controller at 1 kHz; "
             "paper parameters σ1 = σ2 = 1, η = 0.1, d0 = 0.5, Q = I4, five Gaussian sets per input (eq. 47), "
             f"625 rules per estimator. Errors are measured over t in [{report['window'][0]:g}, {report['window'][1]:g}] s.",
             "", "## Claims", "", "| claim | verdict | measured |", "|---|---|---|"]
    for c in report["claims"]:
        lines.append(f"| {c['claim']} | {'holds' if c['holds'] else '**does not hold**'} | {c['evidence']} |")
    lines += ["", "## Metrics", "", table, ""]
    if report.get("beyond"):
        lines += ["## Beyond the paper", "", report["beyond"]["markdown"], ""]
    lines.append(f"Wall time: {report['wall_time']:.1f} s.")
    return "\n".join(lines) + "\n"
