"""``afcontrol paper``, part 2: beyond the paper.

The paper's own parameters leave its estimator idle (‖θ‖ ≈ 1e-5 while the
lumped uncertainty f of eq. (6) is 3–10 rad/s²). This part runs the tuned
preset (:mod:`afcontrol.controllers.tuning`) beside it:

* the 2-link cases at 20 % and 50 % error, the paper's trajectory and
  disturbance, 30 s at dt = 1 ms, under the paper AFC, the tuned AFC, the
  tuned AFC with adaptation off (θ ≡ 0), the robust controller and computed
  torque: RMS error over [25, 30] s and [5, 10] s, chattering, R² of f̂
  against f over [25, 30] s while adapting and with θ frozen at 25 s
  (:func:`~afcontrol.controllers.tuning.frozen_theta_r2`), and the same two
  R² against f + d, which is what the loop can learn (f̂ compensates f and
  d = M0⁻¹ τ_d alike);
* every shipped larger-arm scenario (``scripts/scenarios/*.toml`` other
  than ``paper_*`` and ``tuned_*``, robots with more than 2 joints): the
  tuned AFC against computed torque and the robust controller;
* "with sensors": the 2-link cases again (tuned, tuned without adaptation,
  robust, computed torque) and, with the arms, the larger arms (tuned,
  computed torque, robust), all seeing 18-bit encoders, velocity by
  difference filtered at 200 Hz and one control period of delay
  (:data:`WITH_SENSORS`, :mod:`afcontrol.simulation.sensing`);
* the targets of the issue, each with its measured numbers and a verdict.

Files written by :func:`beyond_the_paper`: ``beyond.md``,
``beyond_estimate.png`` (f̂ against f), ``beyond_error.png`` (|e| of the
four controllers at 50 %).
"""

from __future__ import annotations

import dataclasses
import json
import math
import time
from pathlib import Path

import numpy as np

from afcontrol.reproduce.cases import REPO_URDF, paper_scenario

#: Duration of the 2-link runs, s.
TWO_LINK_DURATION = 30.0
#: The late and early windows, s.
LATE = (25.0, 30.0)
EARLY = (5.0, 10.0)
#: The 2-link error levels.
ERRORS = (0.2, 0.5)
#: Where the shipped scenario files are.
SCENARIO_DIR = Path(__file__).resolve().parents[2] / "scripts" / "scenarios"
#: Labels of the 2-link runs, in table order.
TWO_LINK_RUNS = ("paper AFC", "tuned AFC", "tuned AFC, no adaptation", "Slotine-Li", "robust", "computed torque")
#: Labels of the larger-arm runs.
ARM_RUNS = ("tuned AFC", "computed torque", "robust", "Slotine-Li")
#: Targets of the issue.
RMS_TARGET = {0.5: 3e-5, 0.2: 2e-5}
CHATTER_FACTOR = 1.5
FROZEN_R2_TARGET = 0.8
#: An arm run "oscillates" if its torque's mean |Δτ| per step over the second half exceeds this × computed torque's.
OSCILLATION_FACTOR = 2.0
#: "With sensors": 18-bit encoders, velocity by difference filtered at 200 Hz, one control period of delay.
WITH_SENSORS = {"sensing.encoder_bits": 18, "sensing.velocity": "difference", "sensing.velocity_cutoff": 200.0,
                "sensing.delay": 1}
#: The 2-link runs repeated with sensors, and the larger-arm ones.
SENSOR_RUNS = ("tuned AFC", "tuned AFC, no adaptation", "robust", "computed torque")
ARM_SENSOR_RUNS = ("tuned AFC", "computed torque", "robust")


@dataclasses.dataclass(frozen=True)
class Run:
    """One simulated run and its numbers (per-joint values are lists).

    Attributes:
        label: Row label.
        result: The :class:`~afcontrol.simulation.Result`.
        controller: The controller that ran it.
        numbers: JSON-able measured numbers.
        frozen: f̂ with θ frozen at the late window's start, over that window (K', n), or None.
        tuning: The :class:`~afcontrol.controllers.tuning.Tuning` of a tuned run, or None.
        f_plus_d: f + d = f + M0⁻¹ τ_d over the late window (K', n), rad/s², or None.
    """

    label: str
    result: object
    controller: object
    numbers: dict
    frozen: np.ndarray | None = None
    tuning: object = None
    f_plus_d: np.ndarray | None = None


# ------------------------------------------------------------------------------------ building runs


def two_link_scenario(p: float, duration: float = TWO_LINK_DURATION, controller: str = "adaptive_fuzzy"):
    """The paper's 2-link case with error p (paper trajectory and disturbance), ``duration`` s, as a Scenario."""
    from afcontrol.scenario import scenario_from_dict

    data = paper_scenario(f"beyond_{controller}_{round(100 * p)}", controller, p, 100.0,
                          f"{controller}, {100 * p:g} % error, {duration:g} s")
    data = json.loads(json.dumps(data))
    data["robot"]["source"] = str(REPO_URDF)
    data["timing"]["duration"] = float(duration)
    return scenario_from_dict(data, path=None)


def tuned_setup(scenario, base=None, **overrides):
    """A runnable setup of ``scenario`` with the tuned adaptive fuzzy controller, and its :class:`Tuning`.

    The robot, plant, reference, timing and initial state come from the
    scenario (or from ``base``, a :class:`~afcontrol.scenario.build.Setup` of
    it, whose robot is reused and whose plant is rebuilt); the controller is
    built from :func:`~afcontrol.scenario.design.scenario_tuning` (α, β from
    the scenario's ``controller.params``), with ``overrides`` (constructor
    keywords, e.g. ``adapt=False``) on top.

    Returns:
        (:class:`~afcontrol.scenario.build.Setup`, :class:`~afcontrol.controllers.tuning.Tuning`).
    """
    from afcontrol.controllers import AdaptiveFuzzyController
    from afcontrol.scenario.design import scenario_tuning

    base = _base_setup(scenario) if base is None else base
    tuning = scenario_tuning(scenario, base.robot, base.trajectory, base.timing)
    ctrl = AdaptiveFuzzyController(base.robot, base.timing.dt_control, **{**tuning.params, **overrides})
    return _with_controller(scenario, base, ctrl, tuning), tuning


def preset_setup(scenario, controller: str, base=None):
    """The scenario under a registry controller with the paper preset (α, β from the scenario if it sets them)."""
    from afcontrol.scenario.build import build_controller

    base = _base_setup(scenario) if base is None else base
    params = {"preset": "paper"}
    for key in ("alpha", "beta"):
        if key in scenario.controller.params:
            params[key] = scenario.controller.params[key]
    ctrl = build_controller(scenario, base.robot, base.trajectory, base.timing, controller, params)
    return _with_controller(scenario, base, ctrl)


def slotine_li_setup(scenario, base=None):
    """The scenario under ``slotine_li`` with its gains derived from the scenario (its default preset)."""
    from afcontrol.scenario.build import build_controller

    base = _base_setup(scenario) if base is None else base
    ctrl = build_controller(scenario, base.robot, base.trajectory, base.timing, "slotine_li", {})
    return _with_controller(scenario, base, ctrl)


def _base_setup(scenario):
    """The scenario built once (robot loaded once) under computed torque."""
    from afcontrol.scenario.build import build

    return build(scenario, controller="computed_torque", params={})


def _with_controller(scenario, base, controller, tuning=None):
    """``base`` with another controller (and the tuning it was made from) and a freshly built plant (same draws)."""
    from afcontrol.scenario.build import build_plant

    return dataclasses.replace(base, controller=controller, plant=build_plant(scenario, base.robot), tuning=tuning)


def _disturbance_acceleration(result, robot, rows) -> np.ndarray:
    """d = M0(q)⁻¹ τ_d (eq. 7) along the logged rows, (K', n)."""
    q = np.asarray(result.q)[rows]
    taud = np.asarray(result.tau_d)[rows]
    return np.array([np.linalg.solve(robot.mass_matrix(robot.configuration(qk)), tk) for qk, tk in zip(q, taud)])


def _steady_tv(result) -> np.ndarray:
    """Mean |Δτ| per control step over the second half of a run, (n,), N·m."""
    t = np.asarray(result.t)
    half = t >= 0.5 * (t[0] + t[-1])
    log_every = int(((result.metadata or {}).get("timing") or {}).get("log_every", 1))
    return np.abs(np.diff(np.asarray(result.tau)[half], axis=0)).mean(axis=0) / log_every


def _simulate(setup, snapshot_at: float | None):
    from afcontrol.controllers.tuning import ThetaSnapshot
    from afcontrol.reproduce.cases import PAPER_STEP
    from afcontrol.scenario.build import run_setup

    snap = None
    if snapshot_at is not None and hasattr(setup.controller, "theta1"):
        snap = ThetaSnapshot(setup.controller, snapshot_at)
        return run_setup(setup, progress=False, callback=snap, callback_every=1, step=PAPER_STEP), snap
    return run_setup(setup, progress=False, step=PAPER_STEP), snap


def _lst(a) -> list:
    return [None if not math.isfinite(float(x)) else float(x) for x in np.atleast_1d(a)]


def run_two_link(p: float, echo=print, duration: float = TWO_LINK_DURATION, labels=TWO_LINK_RUNS,
                 overrides: dict | None = None) -> dict:
    """The 2-link runs at error p (``labels``, default all six); ``{label: Run}`` in :data:`TWO_LINK_RUNS` order.

    Windows: :data:`LATE` = [T − 5, T] and :data:`EARLY`. ``overrides``: dotted scenario keys set on the
    scenario (e.g. ``[sensing]``'s, :data:`WITH_SENSORS`).
    """
    from afcontrol.controllers.tuning import frozen_estimate
    from afcontrol.metrics import COMPLETED, compute_metrics, r2_score, window_rms

    late = (duration - 5.0, duration)
    sc = two_link_scenario(p, duration)
    if overrides:
        sc = sc.with_overrides(overrides)
    base = _base_setup(sc)
    builders = {
        "paper AFC": lambda: (preset_setup(sc, "adaptive_fuzzy", base), None),
        "tuned AFC": lambda: tuned_setup(sc, base),
        "tuned AFC, no adaptation": lambda: tuned_setup(sc, base, adapt=False),
        "Slotine-Li": lambda: (slotine_li_setup(sc, base), None),
        "robust": lambda: (preset_setup(sc, "robust", base), None),
        "computed torque": lambda: (preset_setup(sc, "computed_torque", base), None),
    }
    runs = {}
    for label in [x for x in TWO_LINK_RUNS if x in labels]:
        setup, tuning = builders[label]()
        result, snap = _simulate(setup, late[0])
        m = compute_metrics(result, window=late)
        frozen = fd = None
        done = m.status == COMPLETED  # a diverged run gets no window numbers (None)
        none = [None] * m.n
        nb = {"rms_late": _lst(m.rms_error_window) if done else none,
              "rms_early": _lst(window_rms(result, *EARLY)) if done else none,
              "chattering": _lst(m.chattering) if done else none, "success": bool(result.success),
              "status": m.label, "wall_time": float(result.metadata.get("wall_time", float("nan"))),
              "startup_peak_torque": _lst(m.startup_peak_torque),
              "steady_peak_torque": _lst(m.steady_peak_torque) if done else none,
              "startup_overshoots": _lst(m.startup_overshoots) if done else none}
        if not done and "fhat" in result.diagnostics:
            nb.update({k: none for k in ("r2", "frozen_r2", "r2_f_plus_d", "frozen_r2_f_plus_d", "theta_norm_end",
                                         "max_abs_fhat_late", "max_abs_f_late")})
        if done and "fhat" in result.diagnostics:
            mask = (result.t >= late[0] - 1e-9) & (result.t <= late[1] + 1e-9)
            f = np.asarray(result.f)[mask]
            fd = f + _disturbance_acceleration(result, setup.robot, mask)
            fhat = np.asarray(result.diagnostics["fhat"])[mask]
            frozen = frozen_estimate(result, setup.controller, snap.theta1, snap.theta2, rows=mask)
            nb.update(r2=_lst(r2_score(f, fhat)), frozen_r2=_lst(r2_score(f, frozen)),
                      r2_f_plus_d=_lst(r2_score(fd, fhat)), frozen_r2_f_plus_d=_lst(r2_score(fd, frozen)),
                      theta_norm_end=[float(result.diagnostics["theta1_norm"][-1]),
                                      float(result.diagnostics["theta2_norm"][-1])],
                      max_abs_fhat_late=_lst(np.abs(fhat).max(axis=0)), max_abs_f_late=_lst(np.abs(f).max(axis=0)))
        if tuning is not None:
            nb["tuning"] = tuning.to_dict()["numbers"]
        runs[label] = Run(label, result, setup.controller, nb, frozen, tuning, fd)
        if result.q_measured is not None:
            nb["measurement_error_q"] = _lst(m.measurement_error_q) if done else none
        if echo:
            echo(f"  2-link {100 * p:g} % {label:26s} RMS e [{late[0]:g}, {late[1]:g}] s = "
                 + ", ".join("–" if x is None else f"{x:.2e}" for x in nb["rms_late"])
                 + f" rad, {nb['status']}  ({nb['wall_time']:.1f} s)")
    if "computed torque" in runs:
        ct = runs["computed torque"].numbers["chattering"]
        for r in runs.values():
            r.numbers["chattering_vs_ct"] = _lst(_ratio(r.numbers["chattering"], ct))
    return runs


def _peaks(nb: dict) -> str:
    """"start-up / window" peak |τ| per joint (N·m), "–" where a number is missing (a diverged run's window)."""
    start, steady = nb.get("startup_peak_torque"), nb.get("steady_peak_torque")
    if start is None or steady is None:
        return "–"
    return ", ".join(f"{'–' if a is None else format(a, '.4g')} / {'–' if b is None else format(b, '.4g')}"
                     for a, b in zip(start, steady))


def _ratio(a, b) -> np.ndarray:
    """a / b elementwise, None entries (a diverged run) as NaN."""
    def arr(x):
        return np.array([np.nan if v is None else v for v in np.atleast_1d(x)], dtype=float)

    with np.errstate(invalid="ignore", divide="ignore"):
        return arr(a) / arr(b)


def arm_scenarios(folder: Path = SCENARIO_DIR) -> list[Path]:
    """The shipped larger-arm scenario files: ``*.toml`` other than ``paper_*`` and ``tuned_*``, sorted."""
    return sorted(p for p in Path(folder).glob("*.toml") if not p.name.startswith(("paper_", "tuned_")))


def run_arm(path, echo=print, labels=ARM_RUNS, overrides: dict | None = None) -> dict | None:
    """Tuned AFC, computed torque, robust and Slotine-Li (``labels``) on one scenario file; ``{label: Run}``, None
    if n <= 2.

    Numbers: RMS error over the second half [T/2, T], chattering (whole
    run), mean |Δτ| per step over the second half, success. ``overrides``: as :func:`run_two_link`.
    """
    from afcontrol.metrics import COMPLETED, compute_metrics
    from afcontrol.scenario import load_scenario

    sc = load_scenario(path, overrides=overrides)
    base = _base_setup(sc)
    if base.robot.nv <= 2:
        return None
    T = float(sc.timing.duration)
    runs = {}
    for label in [x for x in ARM_RUNS if x in labels]:
        if label == "tuned AFC":
            setup, tuning = tuned_setup(sc, base)
        elif label == "Slotine-Li":
            setup, tuning = slotine_li_setup(sc, base), None
        else:
            setup, tuning = preset_setup(sc, "computed_torque" if label == "computed torque" else "robust", base), None
        result, _ = _simulate(setup, None)
        m = compute_metrics(result, window=(T / 2, T))
        done = m.status == COMPLETED  # a diverged run gets no window numbers (None)
        none = [None] * m.n
        nb = {"rms_second_half": _lst(m.rms_error_window) if done else none,
              "chattering": _lst(m.chattering) if done else none,
              "steady_tv": _lst(_steady_tv(result)) if done else none, "success": bool(result.success),
              "status": m.label, "message": result.message,
              "wall_time": float(result.metadata.get("wall_time", float("nan")))}
        if tuning is not None:
            t = tuning.numbers
            nb["tuning"] = {k: t[k] for k in ("lambda", "omega", "eta", "k_sl", "mu", "layout", "rules",
                                              "discrete_spectral_radius")}
        runs[label] = Run(label, result, setup.controller, nb, None, tuning)
    ct = runs["computed torque"].numbers
    for r in runs.values():
        r.numbers["chattering_vs_ct"] = _lst(_ratio(r.numbers["chattering"], ct["chattering"]))
        r.numbers["steady_tv_vs_ct"] = _lst(_ratio(r.numbers["steady_tv"], ct["steady_tv"]))
    if echo and all(k in runs for k in ("tuned AFC", "computed torque", "robust")):
        tu, ct, rb = (_Nan(runs[k]).numbers for k in ("tuned AFC", "computed torque", "robust"))
        echo(f"  {sc.name:12s} tuned RMS e max {_max(tu['rms_second_half']):.2e} rad, computed torque "
             f"{_max(ct['rms_second_half']):.2e}, robust {_max(rb['rms_second_half']):.2e} "
             f"({sum(r.numbers['wall_time'] for r in runs.values()):.1f} s)")
    return runs


# ------------------------------------------------------------------------------------ targets


def targets(two_link: dict, arms: dict) -> list[dict]:
    """The issue's targets with measured numbers: ``[{id, target, measured, passed}]``.

    Args:
        two_link: ``{p: {label: Run}}`` from :func:`run_two_link`.
        arms: ``{name: {label: Run}}`` from :func:`run_arm`.
    """
    out = []
    two_link = {p: {k: _Nan(r) for k, r in runs.items()} for p, runs in two_link.items()}
    arms = {name: {k: _Nan(r) for k, r in runs.items()} for name, runs in arms.items()}

    def add(tid, text, passed, measured):
        out.append({"id": tid, "target": text, "measured": measured, "passed": bool(passed)})

    def fmt(a, spec=".2e"):
        return "[" + ", ".join(format(x, spec) for x in a) + "]"

    for p in sorted(two_link, reverse=True):
        runs = two_link[p]
        tu = runs["tuned AFC"].numbers
        pc = f"{100 * p:g} %"
        if p in RMS_TARGET:
            lim = RMS_TARGET[p]
            add(f"rms_{round(100 * p)}", f"2-link {pc}: tuned RMS e over {list(LATE)} s <= {lim:g} rad on both joints",
                all(x <= lim for x in tu["rms_late"]),
                f"{fmt(tu['rms_late'])} rad (computed torque {fmt(runs['computed torque'].numbers['rms_late'])}, "
                f"robust {fmt(runs['robust'].numbers['rms_late'])})")
        add(f"chattering_{round(100 * p)}", f"2-link {pc}: chattering <= {CHATTER_FACTOR:g} x computed torque's",
            all(x <= CHATTER_FACTOR for x in tu["chattering_vs_ct"]),
            f"{fmt(tu['chattering'], '.4g')} N·m/step = {fmt(tu['chattering_vs_ct'], '.2f')} x computed torque's")
        if p == 0.5:
            add("frozen_r2_50", f"2-link {pc}: frozen-theta R² >= {FROZEN_R2_TARGET:g} on joint 1",
                tu["frozen_r2"][0] >= FROZEN_R2_TARGET,
                f"frozen R² vs f {fmt(tu['frozen_r2'], '.3f')}, adapting {fmt(tu['r2'], '.3f')}; "
                f"vs f + d: frozen {fmt(tu['frozen_r2_f_plus_d'], '.3f')}")
        add(f"decreasing_{round(100 * p)}", f"2-link {pc}: RMS e over {list(LATE)} s below RMS e over {list(EARLY)} s",
            all(a < b for a, b in zip(tu["rms_late"], tu["rms_early"])),
            f"{fmt(tu['rms_late'])} vs {fmt(tu['rms_early'])} rad")
        off = runs["tuned AFC, no adaptation"].numbers
        add(f"adaptation_works_{round(100 * p)}", f"2-link {pc}: adaptation off is worse (RMS e, both joints)",
            all(a < b for a, b in zip(tu["rms_late"], off["rms_late"])),
            f"{fmt(tu['rms_late'])} with vs {fmt(off['rms_late'])} rad without")
    for name, runs in arms.items():
        tu, ct, rb = (runs[k].numbers for k in ("tuned AFC", "computed torque", "robust"))
        better = all(a < min(b, c) for a, b, c in zip(tu["rms_second_half"], ct["rms_second_half"],
                                                       rb["rms_second_half"]))
        ratio = _max(a / min(b, c) for a, b, c in zip(tu["rms_second_half"], ct["rms_second_half"],
                                                     rb["rms_second_half"]))
        add(f"arm_{name}_better", f"{name}: tuned RMS e below computed torque's and robust's on every joint",
            better, f"largest tuned / best-other ratio {ratio:.3g}; tuned max {_max(tu['rms_second_half']):.2e} rad")
        calm = tu["success"] and _max(tu["steady_tv_vs_ct"]) <= OSCILLATION_FACTOR
        add(f"arm_{name}_calm", f"{name}: no divergence, no oscillation (second-half mean |dtau| per step <= "
                                f"{OSCILLATION_FACTOR:g} x computed torque's)",
            calm, f"{tu['message']}; ratio max {_max(tu['steady_tv_vs_ct']):.2f} "
                  f"(whole-run chattering ratio max {_max(tu['chattering_vs_ct']):.2f})")
    return out


class _Nan:
    """A Run whose ``numbers`` show None (no value: a diverged run) as NaN, so a target on it fails instead of
    raising."""

    def __init__(self, run):
        self.numbers = {k: [math.nan if x is None else x for x in v] if isinstance(v, list) else v
                        for k, v in run.numbers.items()}


def _max(xs) -> float:
    """The largest value, NaN if any is NaN."""
    xs = list(xs)
    return math.nan if any(math.isnan(x) for x in xs) else max(xs)


# ------------------------------------------------------------------------------------ the whole part


def measure(echo=print, arms: bool = True) -> dict:
    """Run the 2-link cases and (if ``arms``) the larger arms; returns the runs and the targets.

    Returns:
        ``{"two_link": {p: {label: Run}}, "arms": {name: {label: Run}}, "targets": [...], "wall_time": s}``.
    """
    t0 = time.perf_counter()
    two = {p: run_two_link(p, echo) for p in ERRORS}
    said = (lambda text: echo("  with sensors:" + text[1:])) if echo else None
    sensors = {p: run_two_link(p, said, labels=SENSOR_RUNS, overrides=WITH_SENSORS) for p in ERRORS}
    arm_runs, arm_sensors = {}, {}
    if arms:
        for path in arm_scenarios():
            runs = run_arm(path, echo)
            if runs is not None:
                arm_runs[path.stem] = runs
                arm_sensors[path.stem] = run_arm(path, said, labels=ARM_SENSOR_RUNS, overrides=WITH_SENSORS)
    return {"two_link": two, "arms": arm_runs, "targets": targets(two, arm_runs),
            "with_sensors": {"two_link": sensors, "arms": arm_sensors}, "wall_time": time.perf_counter() - t0}


def beyond_the_paper(od, echo=print, arms: bool = False) -> dict:
    """Run :func:`measure`, write ``beyond.md``, ``beyond_estimate.png``, ``beyond_error.png`` into ``od``.

    Args:
        od: An output folder with ``path(name)`` (:class:`afcontrol.output.OutputDir`).
        echo: Progress printer (None for silence).
        arms: Also run the tuned preset on every shipped larger arm (about 5 s more).

    Returns:
        JSON-able ``{"markdown", "two_link", "arms", "targets", "tuning_2link_50", "wall_time"}``.
    """
    from afcontrol.plots import plot_compare

    if echo:
        echo("beyond the paper: tuned adaptive fuzzy preset ...")
    t0 = time.perf_counter()
    m = measure(echo, arms=arms)
    r50 = m["two_link"][0.5]
    plot_estimate_comparison(r50, od.path("beyond_estimate.png"), "2-link arm, 50 % error")
    plot_compare({k: r50[k].result for k in ("paper AFC", "tuned AFC", "robust", "computed torque")},
                 od.path("beyond_error.png"), "error")
    wall = time.perf_counter() - t0
    report = {
        "two_link": {f"{round(100 * p)}": {k: r.numbers for k, r in runs.items()} for p, runs in m["two_link"].items()},
        "arms": {name: {k: r.numbers for k, r in runs.items()} for name, runs in m["arms"].items()},
        "with_sensors": {"settings": dict(WITH_SENSORS),
                         "two_link": {f"{round(100 * p)}": {k: r.numbers for k, r in runs.items()}
                                      for p, runs in m["with_sensors"]["two_link"].items()},
                         "arms": {name: {k: r.numbers for k, r in runs.items()}
                                  for name, runs in m["with_sensors"]["arms"].items()}},
        "targets": m["targets"],
        "tuning_2link_50": r50["tuned AFC"].numbers["tuning"],
        "wall_time": wall,
    }
    explain = r50["tuned AFC"].tuning.explain()
    report["markdown"] = markdown(m, explain, wall)
    od.path("beyond.md").write_text("# Beyond the paper\n\n" + report["markdown"] + "\n")
    if echo:
        for tg in m["targets"]:
            echo(f"  [{'pass' if tg['passed'] else 'FAIL'}] {tg['target']}: {tg['measured']}")
        echo(f"  beyond the paper: {wall:.1f} s")
    return report


def markdown(m: dict, explain: str, wall: float) -> str:
    """The Markdown section: tables, targets, derived numbers."""

    def f(a, spec=".2e"):
        return ", ".join("–" if x is None else format(x, spec) for x in a)

    def g(x, spec):
        return "–" if x is None else format(x, spec)

    lines = ["Same 2-link cases as the paper (trajectory, disturbance, q(0) = q̇(0) = 0, θ(0) = 0), "
             f"{TWO_LINK_DURATION:g} s at dt = 1 ms. *Tuned AFC*: the preset derived from the scenario "
             "(`afcontrol.controllers.tuning`, settings below); *no adaptation*: the same with θ ≡ 0. "
             f"R² over {list(LATE)} s; *frozen*: θ frozen at {LATE[0]:g} s and evaluated along the same trajectory. "
             "f̂ compensates f and d = M0⁻¹τ_d alike, so R² against f + d is what the loop can learn; against f "
             "alone it is capped by d's share (joint 2 most).", ""]
    for p, runs in m["two_link"].items():
        lines += [f"#### 2-link, {100 * p:g} % error", "",
                  f"| controller | RMS e {list(LATE)} s (rad) | RMS e {list(EARLY)} s (rad) | chattering "
                  "(N·m/step) | × computed torque | R² of f̂ vs f | frozen-θ R² vs f | R² vs f + d | "
                  "frozen-θ R² vs f + d | status |",
                  "|:---|---:|---:|---:|---:|---:|---:|---:|---:|:---|"]
        for label, r in runs.items():
            nb = r.numbers
            lines.append(f"| {label} | {f(nb['rms_late'])} | {f(nb['rms_early'])} | {f(nb['chattering'], '.4g')} | "
                         f"{f(nb['chattering_vs_ct'], '.2f')} | "
                         + " | ".join(f(nb[k], ".3f") if k in nb else "–"
                                      for k in ("r2", "frozen_r2", "r2_f_plus_d", "frozen_r2_f_plus_d"))
                         + f" | {nb['status']} |")
        lines += ["", f"Start-up [0, 1] s against the window {list(LATE)} s (peak |τ| per joint; overshoots of e beyond the "
                      "ringing band, `afcontrol.metrics`):", "",
                  "| controller | peak τ start-up / window (N·m) | start-up overshoots | status |",
                  "|:---|---:|---:|:---|"]
        for label, r in runs.items():
            nb = r.numbers
            lines.append(f"| {label} | {_peaks(nb)} | {f(nb.get('startup_overshoots', [None]), '.0f')} | "
                         f"{nb['status']} |")
        tu, pa = runs["tuned AFC"].numbers, runs["paper AFC"].numbers
        lines += ["", f"‖θ1‖, ‖θ2‖ at {TWO_LINK_DURATION:g} s: paper {f(pa['theta_norm_end'], '.3g')}, tuned "
                      f"{f(tu['theta_norm_end'], '.3g')}; max |f̂| over {list(LATE)} s: paper "
                      f"{f(pa['max_abs_fhat_late'], '.3g')}, tuned {f(tu['max_abs_fhat_late'], '.3g')} rad/s² "
                      f"(max |f| {f(tu['max_abs_f_late'], '.3g')}).", ""]
    if m["arms"]:
        lines += ["#### Larger arms (shipped scenarios, 10 s; RMS e over the second half)", "",
                  "| scenario | joint | tuned AFC (rad) | computed torque (rad) | robust (rad) | Slotine-Li (rad) | "
                  "tuned chattering × CT (whole run) | tuned mean abs Δτ × CT (second half) | Slotine-Li chattering "
                  "× CT | status (tuned, CT, robust, Slotine-Li) |",
                  "|:---|:---|---:|---:|---:|---:|---:|---:|---:|:---|"]
        for name, runs in m["arms"].items():
            tu, ct, rb, sl = (runs[k].numbers for k in ARM_RUNS)
            joints = runs["tuned AFC"].result.joint_names
            for j, jn in enumerate(joints):
                labels = [x["status"] for x in (tu, ct, rb, sl)]
                status = "completed" if set(labels) == {"completed"} else \
                    "; ".join(f"{k}: {v}" for k, v in zip(("tuned", "CT", "robust", "Slotine-Li"), labels))
                lines.append(f"| {name} | {jn} | {g(tu['rms_second_half'][j], '.2e')} | "
                             f"{g(ct['rms_second_half'][j], '.2e')} | {g(rb['rms_second_half'][j], '.2e')} | "
                             f"{g(sl['rms_second_half'][j], '.2e')} | "
                             f"{g(tu['chattering_vs_ct'][j], '.2f')} | {g(tu['steady_tv_vs_ct'][j], '.2f')} | "
                             f"{g(sl['chattering_vs_ct'][j], '.2f')} | {status} |")
        lines.append("")
    lines += sensors_markdown(m.get("with_sensors"))
    lines += ["#### Targets", "", "| target | measured | verdict |", "|:---|:---|:---|"]
    for tg in m["targets"]:
        lines.append(f"| {tg['target']} | {tg['measured']} | {'pass' if tg['passed'] else '**FAIL**'} |")
    lines += ["", "#### Derived settings, 2-link 50 %", "", "```", explain, "```", "",
              f"Figures: `beyond_estimate.png` (f̂ against f), `beyond_error.png` (|e| at 50 %). "
              f"Wall time of this part: {wall:.1f} s."]
    return "\n".join(lines)


def sensors_markdown(sensors: dict | None) -> list[str]:
    """The "with sensors" row group: the 2-link tables and the larger arms' (lines; none without runs)."""
    if not sensors or not sensors.get("two_link"):
        return []
    bits = WITH_SENSORS["sensing.encoder_bits"]
    step = 2 * math.pi / 2 ** bits

    def f(a, spec=".2e"):
        return ", ".join("–" if x is None else format(x, spec) for x in a)

    lines = [f"#### With sensors: {bits}-bit encoders, velocity by difference filtered at "
             f"{WITH_SENSORS['sensing.velocity_cutoff']:g} Hz, {WITH_SENSORS['sensing.delay']} period of delay", "",
             f"The same cases, the controller seeing only the encoder reading (step 2π/2^{bits} = {step:.2e} rad), "
             "the filtered difference velocity and measurements one control period old "
             "(`afcontrol.simulation.sensing`); errors of the TRUE state.", ""]
    for p, runs in sensors["two_link"].items():
        lines += [f"| 2-link {100 * p:g} % | RMS e {list(LATE)} s (rad) | chattering (N·m/step) | × computed torque | "
                  "RMS measured − true q (rad) | status |", "|:---|---:|---:|---:|---:|:---|"]
        for label, r in runs.items():
            nb = r.numbers
            lines.append(f"| {label} | {f(nb['rms_late'])} | {f(nb['chattering'], '.4g')} | "
                         f"{f(nb.get('chattering_vs_ct', [None] * len(nb['rms_late'])), '.2f')} | "
                         f"{f(nb.get('measurement_error_q', [None] * len(nb['rms_late'])))} | {nb['status']} |")
        tu = runs["tuned AFC"].numbers["rms_late"]
        if None not in tu:
            words = ", ".join(f"joint {j + 1} {x / step:.2g}×" for j, x in enumerate(tu))
            lines += ["", f"At {100 * p:g} % the tuned RMS error is {words} the encoder step {step:.2e} rad "
                          f"(a ratio below 1: finer than one encoder step)."]
        lines.append("")
    if sensors.get("arms"):
        lines += ["| scenario, with sensors | joint | tuned AFC (rad) | computed torque (rad) | robust (rad) | status "
                  "(tuned, CT, robust) |", "|:---|:---|---:|---:|---:|:---|"]
        for name, runs in sensors["arms"].items():
            tu, ct, rb = (runs[k].numbers for k in ARM_SENSOR_RUNS)
            for j, jn in enumerate(runs["tuned AFC"].result.joint_names):
                cells = ["–" if x["rms_second_half"][j] is None else f"{x['rms_second_half'][j]:.2e}"
                         for x in (tu, ct, rb)]
                lines.append(f"| {name} | {jn} | {' | '.join(cells)} | {tu['status']}; {ct['status']}; "
                             f"{rb['status']} |")
        lines.append("")
    return lines


def plot_estimate_comparison(runs: dict, path, title: str = "") -> Path:
    """f̂ against f at one error level: per joint, the whole run (paper and tuned AFC) and the last 5 s zoomed
    with the frozen-θ estimate. Writes a PNG (matplotlib on an Agg canvas, no pyplot)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    tuned, paper = runs["tuned AFC"], runs["paper AFC"]
    r = tuned.result
    n = r.f.shape[1]
    t_end = float(r.t[-1]) + float(r.metadata["timing"]["dt_control"])
    late = (r.t >= t_end - 5.0 - 1e-9)
    t0 = float(r.t[late][0])
    fig = Figure(figsize=(11.0, 2.6 * n), dpi=100, layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(n, 2, squeeze=False)
    step = max(1, r.t.size // 3000)
    for j in range(n):
        ax = axes[j, 0]
        ax.plot(r.t[::step], r.f[::step, j], color="k", lw=0.8, label="true $f$")
        ax.plot(paper.result.t[::step], paper.result.diagnostics["fhat"][::step, j], color="C3", lw=1.0,
                label=r"$\hat f$, paper AFC")
        ax.plot(r.t[::step], r.diagnostics["fhat"][::step, j], color="C0", lw=0.8, ls="--",
                label=r"$\hat f$, tuned AFC")
        ax.set_ylim(*_limits(np.append(r.f[r.t >= 1.0, j], 0.0)))
        ax.set_ylabel(f"joint {j + 1}: rad/s²")
        ax.set_title(f"joint {j + 1}, whole run", fontsize=9, loc="left")
        ax.legend(fontsize=7, loc="upper right")
        ax.grid(True, alpha=0.3)
        ax = axes[j, 1]
        ax.plot(r.t[late], r.f[late, j], color="k", lw=1.0, label="true $f$")
        if tuned.f_plus_d is not None and tuned.f_plus_d.shape[0] == int(late.sum()):
            ax.plot(r.t[late], tuned.f_plus_d[:, j], color="0.6", lw=1.0, label="$f + d$")
        ax.plot(r.t[late], r.diagnostics["fhat"][late, j], color="C0", lw=1.0, ls="--", label=r"$\hat f$ adapting")
        if tuned.frozen is not None and tuned.frozen.shape[0] == int(late.sum()):
            ax.plot(r.t[late], tuned.frozen[:, j], color="C2", lw=1.2, ls=":",
                    label=rf"$\hat f$, $\theta$ frozen at {t0:g} s")
        ax.set_title(f"joint {j + 1}, last 5 s (tuned AFC)", fontsize=9, loc="left")
        ax.legend(fontsize=7, loc="upper right")
        ax.grid(True, alpha=0.3)
    for ax in axes[-1]:
        ax.set_xlabel("t (s)")
    fig.suptitle(r"Fuzzy estimate $\hat f$ against the true lumped uncertainty $f$ (eq. 6), " + title, fontsize=10)
    path = Path(path)
    fig.savefig(path, format="png")
    return path


def _limits(y: np.ndarray) -> tuple[float, float]:
    lo, hi = float(np.min(y)), float(np.max(y))
    pad = 0.15 * max(hi - lo, 1e-9)
    return lo - pad, hi + pad
