"""The four report pages: a run, a comparison, the paper's reproduction, a sweep."""

from __future__ import annotations

import math

import numpy as np

from afcontrol.errors import VisualizationError
from afcontrol.report import sections
from afcontrol.metrics import COMPLETED, DIVERGED
from afcontrol.report.data import frame_poses, numbers, pose_blocks, run_plots, run_status, toml_text
from afcontrol.report.page import assemble, scene_page, split_commands, write_atomic

#: Animation frames per second of the arm (the plots keep every extreme of the signals).
DEFAULT_FPS = 25.0
#: Most animation frames per run (longer runs get a lower frame rate).
MAX_FRAMES = 1500
#: Most sweep members whose replay a sweep page embeds.
SWEEP_REPLAYS = 6


def _entry(index: int, label: str, result, metrics) -> dict:
    md = metrics.to_dict() if hasattr(metrics, "to_dict") else (metrics or None)
    return {"index": index, "label": str(label), "result": result, "metrics": md, "status": run_status(result, md)}


def _overview(entries) -> dict | None:
    """‖e(t)‖ of every run on one plot, when the runs share their time grid (a prefix of the longest)."""
    from afcontrol.metrics import tracking_error

    if len(entries) < 2:
        return None
    longest = max(entries, key=lambda e: e["result"].t.size)["result"].t
    lines = []
    for e in entries:
        t = e["result"].t
        if not np.allclose(t, longest[: t.size], rtol=0, atol=1e-9):
            return None
        norm = np.full(longest.size, np.nan)
        with np.errstate(invalid="ignore", over="ignore"):
            norm[: t.size] = np.linalg.norm(tracking_error(e["result"]), axis=1)
        lines.append((f"{e['label']} ‖e‖", norm, "solid", e["index"]))
    from afcontrol.report.data import plot_spec

    return plot_spec("overview", "Tracking error norm ‖e(t)‖ of every run (the arm shows the selected run)", "rad",
                 longest, lines)


def _page(path, robot, entries, *, title: str, kind: str, body: str = "", fps: float = DEFAULT_FPS,
          sweep: dict | None = None, header: str = ""):
    """Build and write the page; returns ``(path, size in bytes)``."""
    if not (isinstance(fps, (int, float)) and math.isfinite(fps) and fps > 0):
        raise VisualizationError(f"fps must be a positive number of frames per second, got {fps!r}")
    shown = [e for e in entries if e["result"].t.size >= 1]
    if not shown:
        raise VisualizationError("no run logged a single row: there is nothing to show in a report")
    for i, e in enumerate(shown):
        e["run"] = i
    t0 = min(float(e["result"].t[0]) for e in shown)
    t1 = max(float(e["result"].t[-1]) for e in shown)
    fps = float(min(fps, MAX_FRAMES / (t1 - t0))) if t1 > t0 else float(fps)
    from afcontrol.viz import scene_geometry

    page, commands = split_commands(scene_page(shown[0]["result"], robot))
    poses, where = pose_blocks([frame_poses(e["result"], robot, fps) for e in shown])
    data = {"kind": kind, "fps": fps, "t0": t0, "t1": t1, "ghost": True,
            "nodes": list(scene_geometry(robot).names),
            "runs": [{"label": e["label"], "status": e["status"], "plots": run_plots(e["result"]), "poses": at}
                     for e, at in zip(shown, where)],
            "overview": _overview(shown), "sweep": sweep}
    scenarios, seen = [], set()
    for e in shown:  # each distinct scenario once (a comparison shares one; the paper's cases differ)
        sc = (e["result"].metadata or {}).get("scenario") or {}
        toml = toml_text(sc["data"]) if isinstance(sc.get("data"), dict) else None
        if toml not in seen:
            seen.add(toml)
            scenarios.append((e["label"], e["result"], toml))
    body = body + sections.metrics_html(entries) + sections.scenario_html(scenarios)
    text = assemble(page, commands, data, poses, title=title,
                    header=sections.header_html(entries, robot.name) + header, body=body,
                    runs=[e["label"] for e in shown])
    return write_atomic(path, text)


def write_run_report(result, robot, path, metrics=None, *, fps: float = DEFAULT_FPS):
    """``report.html`` of one run: the arm and its ghost, the plots under one time cursor, metrics, scenario.

    Args:
        result: A :class:`~afcontrol.simulation.Result` of ``robot``.
        robot: The nominal :class:`~afcontrol.model.RobotModel` of the run.
        path: The file to write (its folder must exist); written atomically.
        metrics: The run's metrics (a :class:`~afcontrol.metrics.Metrics` or its ``to_dict()``), or None.
        fps: Animation frames per second (at most :data:`MAX_FRAMES` per run).

    Returns:
        ``(path, size in bytes)``.

    Raises:
        VisualizationError: Empty result, result of another robot, bad fps, missing folder.
    """
    controller = ((result.metadata or {}).get("controller") or {}).get("name") or "run"
    return _page(path, robot, [_entry(0, controller, result, metrics)], kind="run", fps=fps,
                 title=f"afcontrol report: {robot.name}, {controller}")


def write_compare_report(results: dict, robot, path, metrics: dict | None = None, *, fps: float = DEFAULT_FPS):
    """``report.html`` of a comparison: one arm per controller (a selector switches), all runs' ‖e‖, metrics.

    Args:
        results: ``{controller name: Result}`` (same scenario, same robot).
        metrics: ``{controller name: Metrics or dict}`` (missing: none for that run).
        Others: As :func:`write_run_report`.
    """
    metrics = metrics or {}
    entries = [_entry(i, name, r, metrics.get(name)) for i, (name, r) in enumerate(results.items())]
    return _page(path, robot, entries, kind="compare", fps=fps,
                 title=f"afcontrol comparison: {robot.name}, {', '.join(results)}")


def write_paper_report(results: dict, robot, path, report: dict, figures=(), metrics: dict | None = None, *,
                       fps: float = DEFAULT_FPS):
    """``report.html`` of ``afcontrol paper``: claims and verdicts, figures, and every case's replay.

    Args:
        results: ``{case name: Result}``.
        report: The report dict of :func:`afcontrol.reproduce.paper.reproduce` (claims, cases, window).
        figures: (PNG path, caption) pairs embedded as they are.
        metrics: ``{case name: Metrics}``.
    """
    metrics = metrics or {}
    entries = [_entry(i, name, r, metrics.get(name)) for i, (name, r) in enumerate(results.items())]
    shown = {e["label"]: i for i, e in enumerate(e for e in entries if e["result"].t.size >= 1)}
    body = sections.paper_html(report, figures, shown)
    held = sum(bool(c["holds"]) for c in report["claims"])
    kind = "ok" if held == len(report["claims"]) else "failed"
    header = (f'<div><a href="#af-claims" class="af-badge af-{kind}">claims: {held} of {len(report["claims"])} '
              f'hold</a> · <a href="#af-figures">figures</a> · <a href="#af-cases">cases</a> · '
              f'<a href="#af-metrics">metrics</a></div>')
    return _page(path, robot, entries, kind="paper", fps=fps, body=body, header=header,
                 title="afcontrol: reproduction of the paper's section 4")


def sweep_data(rows, param_columns, replay_runs: dict, commands: dict, metric: str = "rms_error_window") -> dict:
    """The sweep part of the page's data: one scatter plot per varied parameter, member details.

    Args:
        rows: The results table's rows (dicts).
        param_columns: The sweep's parameter columns.
        replay_runs: member index -> index of its run on the page (members with a replay).
        commands: member index -> a command line that reruns it.
        metric: The plotted column.
    """
    from afcontrol.sweep.summary import plot_axes

    controllers = list(dict.fromkeys(str(r.get("controller")) for r in rows))
    plots = []
    finite = [float(r[metric]) for r in rows if r.get("status") == COMPLETED and isinstance(r.get(metric), (int, float))
              and math.isfinite(r[metric]) and r[metric] > 0]
    top = max(finite) * 3 if finite else 1.0
    for col in plot_axes(rows, param_columns):
        pts = sorted(rows, key=lambda r: float(r[col]))
        groups = controllers + ["failed"]
        series, members = [], []
        for gi, g in enumerate(groups):
            ys, ms = [], []
            for r in pts:
                ok = r.get("status") == COMPLETED and isinstance(r.get(metric), (int, float)) and math.isfinite(r[metric]) \
                    and r[metric] > 0
                mine = (g == "failed" and not ok) or (g != "failed" and ok and str(r.get("controller")) == g)
                ys.append((float(r[metric]) if ok else top) if mine else None)
                ms.append(int(r["member"]))
            if any(y is not None for y in ys):
                label = g if g != "failed" else "failed runs (drawn at the top)"
                series.append({"label": label, "style": "solid", "color": gi if g != "failed" else -1,
                               "values": numbers(ys)})
                members.append(ms)
        plots.append({"id": f"sweep-{col}", "title": f"{metric} against {col}", "unit": f"{metric} (rad)",
                      "xlabel": col, "x": numbers([float(r[col]) for r in pts]), "series": series,
                      "members": members})
    details = {}
    for r in rows:
        m = int(r["member"])
        params = ", ".join(f"{c} = {r.get(c)}" for c in param_columns if c in r)
        value = r.get(metric)
        status = r.get("status") or "?"
        text = f"{r.get('controller')}; {params}; status {status}" + (
            f"; {metric} = {value:.3e} rad" if isinstance(value, (int, float)) and math.isfinite(value) else "") + (
            f"; {r.get('error')}" if r.get("error") else "")
        details[str(m)] = {"text": text, "run": replay_runs.get(m), "command": commands.get(m, "")}
    return {"plots": plots, "members": details}


def write_sweep_report(rows, param_columns, path, *, title: str, summary: dict, replays: dict, robot, commands=None,
                       metrics: dict | None = None, fps: float = DEFAULT_FPS):
    """``report.html`` of a sweep: summary table, error-vs-parameter scatter plots, a few members' replays.

    Args:
        rows: The results table's rows.
        param_columns: The sweep's parameter columns.
        summary: :func:`afcontrol.sweep.summary.summarize` of ``rows``.
        replays: ``{member index: Result}`` of the members replayed on the page (same robot), at least one.
        robot: Their robot.
        commands: ``{member index: command line}`` that reruns each member.
        metrics: ``{member index: Metrics}`` of the replayed members.
    """
    from afcontrol.sweep.summary import SUMMARY_METRICS

    if not replays:
        raise VisualizationError("a sweep report needs at least one member's result to show")
    entries = []
    for i, (m, r) in enumerate(replays.items()):
        controller = ((r.metadata or {}).get("controller") or {}).get("name") or "?"
        entries.append(_entry(i, f"member {m} ({controller})", r, (metrics or {}).get(m)))
    replay_runs = {m: i for i, m in enumerate(replays) if replays[m].t.size >= 1}
    header = ["controller", "runs", "failed"] + [f"{w} {n} ({u})" for n, u in SUMMARY_METRICS
                                                 for w in ("median", "worst")]
    table = []
    for c, s in summary.items():
        cells = [c, str(s["runs"]), f"{s['failed']} ({s['diverged']} diverged, {s['errors']} errors)"]
        for n, _ in SUMMARY_METRICS:
            cells += ["n/a" if s[n][w] is None else f"{s[n][w]:.3e}" for w in ("median", "worst")]
        table.append(cells)
    body = sections.sweep_html(table, header)
    data = sweep_data(rows, param_columns, replay_runs, commands or {})
    return _page(path, robot, entries, kind="sweep", fps=fps, body=body, sweep=data, title=title)


def replay_members(rows, budget: int = SWEEP_REPLAYS) -> list[int]:
    """Members worth a replay on a sweep page: per controller the best and the worst successful run
    (``rms_error_window``), then the first failed run of each controller, at most ``budget``."""
    chosen: list[int] = []
    controllers = list(dict.fromkeys(str(r.get("controller")) for r in rows))
    for c in controllers:
        ok = [r for r in rows if str(r.get("controller")) == c and r.get("status") == COMPLETED
              and isinstance(r.get("rms_error_window"), (int, float)) and math.isfinite(r["rms_error_window"])]
        ok.sort(key=lambda r: r["rms_error_window"])
        for r in ok[:1] + ok[-1:]:
            if int(r["member"]) not in chosen:
                chosen.append(int(r["member"]))
    for c in controllers:
        bad = [r for r in rows if str(r.get("controller")) == c and r.get("status") == DIVERGED]
        if bad and int(bad[0]["member"]) not in chosen:
            chosen.append(int(bad[0]["member"]))
    return chosen[:budget]


def rerun_command(sweep, member, plugins=(), base: dict | None = None) -> str:
    """The ``afcontrol run`` command line that reruns one member exactly.

    ``afcontrol run <base scenario> [--plugin P ...] --set key=value ...`` (values as TOML): the ``--set``
    keys are :func:`overrides_between` the base scenario file and the member's checked scenario, so they hold
    everything the sweep changed: its overrides, grid and drawn values, the parameters a member running
    another controller gets (:func:`afcontrol.sweep.schema.own_controller_params`), and the sweep command's
    ``--package-dir`` / ``--missing-meshes`` (as ``robot.package_dirs`` / ``robot.missing_meshes``), and the
    sweep's metrics window (as ``outputs.window``: the run's metrics.json then holds the table's numbers).

    Args:
        sweep: The :class:`~afcontrol.sweep.schema.Sweep`.
        member: One of its members.
        plugins: The sweep command's ``--plugin`` specs (a member's controller may come from one).
        base: The base scenario file's mapping, as ``afcontrol run`` reads it (read here when not given).

    Raises:
        VisualizationError: The member's scenario cannot be written as ``--set`` values (never for a checked one).
    """
    import shlex

    from afcontrol.scenario import load_scenario
    from afcontrol.scenario.schema import apply_overrides
    from afcontrol.scenario.toml_text import toml_value

    if base is None:
        base = load_scenario(sweep.scenario_path).raw  # what `afcontrol run` reads before its --set
    target = member.scenario
    if sweep.window is not None:  # the table's windowed metrics: the run's metrics.json gets the same
        target = {**target, "outputs": {**(target.get("outputs") or {}), "window": list(sweep.window)}}
    sets = overrides_between(base, target)

    if _canonical(apply_overrides(base, sets, sweep.scenario_path)) != _canonical(target):
        raise VisualizationError(f"member {member.index}: its scenario cannot be written as --set values")
    words = ["afcontrol", "run", str(sweep.scenario_path)]
    for spec in plugins:
        words += ["--plugin", str(spec)]
    for key, value in sets.items():
        words += ["--set", f"{key}={toml_value(value)}"]
    return " ".join(shlex.quote(w) for w in words)


def overrides_between(data: dict, target: dict, prefix: str = "") -> dict:
    """Dotted-key overrides that turn the scenario mapping ``data`` into ``target`` (``apply_overrides`` of them).

    A value that differs (or is new) is set by its dotted key; a table that lost a key, or one with a key
    that holds a ``.``, is set whole, and so is every list (arrays of tables included).

    Raises:
        VisualizationError: A top-level key of ``data`` is not in ``target`` (an override cannot remove one).
    """
    out: dict = {}
    if not prefix:
        gone = [k for k in data if k not in target]
        if gone:
            raise VisualizationError(f"the scenario drops the key {gone[0]!r}: no --set can do that")
    for key, value in target.items():
        old = data.get(key)
        if key in data and _canonical(old) == _canonical(value):
            continue
        if isinstance(value, dict) and isinstance(old, dict) and set(old) <= set(value) \
                and all(k and "." not in k for k in value):
            out.update(overrides_between(old, value, f"{prefix}{key}."))
        else:
            out[f"{prefix}{key}"] = value
    return out


def _canonical(value) -> str:
    """JSON of ``value`` with sorted keys: equal exactly when the values are (1, 1.0 and true differ)."""
    import json

    return json.dumps(value, sort_keys=True, allow_nan=True)


def write_sweep_page(sweep, rows, path, *, budget: int = SWEEP_REPLAYS, fps: float = DEFAULT_FPS, plugins=()):
    """The sweep's ``report.html``: reruns up to ``budget`` members (:func:`replay_members`, the robot of the
    first one) to embed their replays, and writes :func:`write_sweep_report`; every member gets its
    :func:`rerun_command` (``plugins``: the sweep command's ``--plugin`` specs).

    Returns:
        ``(path, size in bytes)``, or None when no member could be replayed (every member failed to build).
    """
    from afcontrol.scenario import build, load_scenario, run_setup, scenario_from_dict
    from afcontrol.sweep.summary import summarize

    from afcontrol.errors import ConfigError
    from afcontrol.metrics import compute_metrics

    by_index = {m.index: m for m in sweep.members}
    replays, metrics, robot, robot_key = {}, {}, None, None
    for idx in replay_members(rows, budget):
        member = by_index.get(idx)
        if member is None:
            continue
        key = repr(member.scenario.get("robot"))
        if robot_key not in (None, key):
            continue  # one scene per page: the members on another robot keep their rerun command
        setup = build(scenario_from_dict(member.scenario, path=sweep.scenario_path))
        replays[idx] = run_setup(setup, progress=False)
        robot, robot_key = setup.robot, key
        if replays[idx].t.size:
            try:
                metrics[idx] = compute_metrics(replays[idx], window=sweep.window)
            except ConfigError:  # a run that stopped before the window: the metrics of what it computed
                metrics[idx] = compute_metrics(replays[idx])
    if not replays:
        return None
    base = load_scenario(sweep.scenario_path).raw
    commands = {}
    for m in sweep.members:
        try:
            commands[m.index] = rerun_command(sweep, m, plugins, base)
        except VisualizationError as exc:  # never for a checked member; the page says so rather than guess
            commands[m.index] = f"(no exact command: {exc})"
    return write_sweep_report(rows, sweep.param_columns, path, title=f"afcontrol sweep {sweep.name}",
                              summary=summarize(rows), replays=replays, robot=robot, commands=commands,
                              metrics=metrics, fps=fps)
