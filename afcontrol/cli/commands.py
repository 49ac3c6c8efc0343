"""Subcommands of the CLI. Each returns an exit code; errors are AfcontrolError."""

from __future__ import annotations

import json
from pathlib import Path

from afcontrol.errors import ConfigError
from afcontrol.output import OutputDir, check_file_target, check_out_dir, default_out


def parse_sets(items) -> dict:
    """``["a.b=1", "c='x'"]`` → ``{"a.b": 1, "c": "x"}``; values are TOML (bare words are strings)."""
    try:
        import tomllib
    except ModuleNotFoundError:  # Python 3.10
        import tomli as tomllib

    out = {}
    for item in items:
        key, sep, raw = item.partition("=")
        if not sep or not key.strip():
            raise ConfigError(f"--set expects KEY=VALUE, got {item!r}")
        try:
            value = tomllib.loads(f"v = {raw}")["v"]
        except tomllib.TOMLDecodeError:
            value = raw
        except RecursionError:
            raise ConfigError(f"--set {key.strip()}: the value nests lists or tables too deeply") from None
        out[key.strip()] = value
    return out


def cmd_robots(args) -> int:
    from afcontrol.model.robots import ARMS

    print("example-robot-data arms (use the name as [robot] source or with `afcontrol inspect`):")
    for a in ARMS.values():
        print(f"  {a.name:28s} {a.description}")
    return 0


def cmd_inspect(args) -> int:
    from afcontrol.model import load_robot

    robot = load_robot(args.source, joints=args.joints, locked=args.locked, package_dirs=args.package_dir,
                       missing_meshes=args.missing_meshes)
    print(robot.summary())
    return 0


def run_metrics(result, window=None, startup=None):
    """Metrics of a run as a dict (:meth:`afcontrol.metrics.Metrics.to_dict`; its ``summary`` is the status line).

    A diverged run has no window metrics (None). Returns ``(metrics dict, note)``; ``note`` is "" or says
    why there are no metrics at all.
    """
    from afcontrol.metrics import compute_metrics

    if result.t.size == 0:
        return {"success": result.success, "message": result.message, "rows": 0}, "no row was logged"
    return compute_metrics(result, window=window, startup=startup).to_dict(), ""


def write_run(result, out: OutputDir, *, plots=True, csv=False, window=None, startup=None) -> dict:
    """result.npz, metrics.json, optional CSV and plots; returns the metrics dict."""
    result.save(out.path("result.npz"))
    metrics, note = run_metrics(result, window, startup)
    if note:
        metrics["note"] = note
        print(f"note: {note}")
    out.path("metrics.json").write_text(json.dumps(metrics, indent=2))
    if csv:
        result.to_csv(out.path("result.csv"))
    if plots and result.t.size >= 2:
        from afcontrol.plots import save_run_plots

        save_run_plots(result, out.path("plots/x").parent)
    return metrics


def _print_metrics(md: dict, result) -> None:
    if md.get("rms_error_window") is None:  # no rows, or a diverged run
        return
    names = result.joint_names
    t0, t1 = md["startup"]
    print(f"{'joint':24s} {'RMS e (window)':>17s} {'max |e|':>10s} {'RMS tau':>10s} {'peak tau start-up':>18s} "
          f"{'peak tau window':>16s} {'overshoots':>10s}")
    for i, j in enumerate(names):
        print(f"{j:24s} {md['rms_error_window'][i]:17.3e} {md['max_error'][i]:10.3e} {md['rms_torque'][i]:10.3f} "
              f"{md['startup_peak_torque'][i]:18.4g} {md['steady_peak_torque'][i]:16.4g} "
              f"{md['startup_overshoots'][i]:10.0f}")
    print(f"(start-up: [{t0:g}, {t1:g}] s; peak tau: of the torque reaching the plant, before its limit, N·m; "
          f"overshoots: start-up lobes of e beyond the ringing band)")


def _scenario_of(args):
    """The scenario of ``run``/``compare`` and, for a robot (URDF path or name), the scenario.toml text to write.

    A robot gets :func:`afcontrol.scenario.default.default_scenario` (with the
    ``--set`` overrides in it), read back from the text it is written as.
    """
    from afcontrol.scenario import load_scenario
    from afcontrol.scenario.build import with_robot_options
    from afcontrol.scenario.default import default_scenario, names_a_robot

    if not names_a_robot(args.scenario):
        sc, text = load_scenario(args.scenario, overrides=parse_sets(args.set)), None
    else:
        generated = default_scenario(args.scenario, overrides=parse_sets(args.set), package_dirs=args.package_dir,
                                     missing_meshes=args.missing_meshes)
        return generated.scenario(default_out(generated.name, args.out) / "scenario.toml"), generated.text
    return with_robot_options(sc, args.package_dir, args.missing_meshes), text


def _wrote_scenario(out_dir) -> None:
    print(f"wrote the scenario used to {out_dir / 'scenario.toml'} (rerun or edit it: "
          f"afcontrol run {out_dir / 'scenario.toml'})")


def cmd_run(args) -> int:
    from afcontrol.metrics import failure_line
    from afcontrol.scenario import build, run_setup
    from afcontrol.scenario.build import check_startup, check_window

    sc, text = _scenario_of(args)
    check_window(sc.outputs.window, sc.timing.duration, sc.origin)
    check_startup(sc.outputs.startup_window, sc.timing.duration, sc.origin)
    setup = build(sc, controller=args.controller)
    if not (args.fps > 0):
        raise ConfigError(f"--fps must be positive, got {args.fps:g}")
    if args.controller and args.controller != sc.controller.name:
        given = sorted(k for k in parse_sets(args.set) if k.startswith("controller.params."))
        if given:
            raise ConfigError(f"--set {given[0]} applies to the scenario's controller {sc.controller.name!r}, not to "
                              f"--controller {args.controller}; use --set controller.baselines.{args.controller}."
                              f"{given[0].split('.', 2)[2]}=...")
    out_dir = default_out(sc.name, args.out)
    check_out_dir(out_dir)
    _check_report(args)
    html = check_file_target(args.html, "--html") if args.html else None
    if args.export_plant:
        check_file_target(args.export_plant, "--export-plant")
    _check_step(args, setup, viewing=args.view)
    callback, every, server, viewer = None, 0, None, None
    if args.view:
        from afcontrol.viz import LiveViewer, LoopbackServer

        server = LoopbackServer().start()
        port = server.web_url.rsplit(":", 1)[1].split("/")[0]
        print(f"Meshcat viewer: {server.web_url}  (listening on 127.0.0.1 only; on a remote machine run "
              f"`ssh -L {port}:127.0.0.1:{port} <host>` locally)")
        viewer = LiveViewer(setup.robot, server.visualizer(), rate=args.fps)
        callback, every = viewer, max(1, int(round(1.0 / (args.fps * setup.timing.dt_control))))
    try:
        print(f"running {sc.name}: {setup.robot.name} ({setup.robot.nv} joints), {setup.controller!r}")
        if setup.tuning is not None:  # the settings the controller was made from, as they run
            print(setup.tuning.explain())
        result = run_setup(setup, callback=callback, callback_every=every, step=args.step)
        with OutputDir(out_dir) as out:
            md = write_run(result, out, plots=not args.no_plots and sc.outputs.plots, csv=args.csv or sc.outputs.csv,
                           window=sc.outputs.window, startup=sc.outputs.startup_window)
            if text is not None:
                out.path("scenario.toml").write_text(text, encoding="utf-8")
            page = None
            if not args.no_report and result.t.size:
                from afcontrol.report import write_run_report

                page = _report(write_run_report, result, setup.robot, out.path("report.html"), md)
        _print_metrics(md, result)
        status = md.get("summary") or failure_line(result.message, 0)
        print(f"{status}; wall time {result.metadata['wall_time']:.2f} s "
              f"(real-time factor {result.metadata['real_time_factor']:.1f}); wrote {out_dir}/")
        if text is not None:
            _wrote_scenario(out_dir)
        if page is not None:
            print(f"report: {out_dir / 'report.html'} ({page[1] / 1e6:.2f} MB), open it in a browser")
        if html is not None:
            from afcontrol.viz import export_html

            path, size = export_html(result, setup.robot, html, fps=args.fps)
            print(f"wrote {path} ({size / 1e6:.2f} MB)")
        if args.export_plant:
            from afcontrol.plant import export_plant_urdf

            print(f"wrote the true plant to {export_plant_urdf(setup.plant, setup.robot, args.export_plant)}")
        if server is not None:
            from afcontrol.viz import show_result

            show_result(result, setup.robot, server.visualizer(), fps=args.fps, scene=viewer.scene)
            print(f"replay loaded at {server.web_url}; press Ctrl-C to stop the server")
            _wait_for_ctrl_c(server)
    finally:
        if server is not None:
            server.stop()
    return 0 if result.success else 1


def _check_report(args) -> None:
    """Unless --no-report: fail now, before any run, when report.html cannot be written."""
    if not getattr(args, "no_report", True):
        from afcontrol.report import check_report_available

        check_report_available()


def _report(write, *args):
    """Write report.html; when the page cannot be built, say why and keep the run's other outputs."""
    from afcontrol.report import write_or_warn

    return write_or_warn(write, *args)


def _wait_for_ctrl_c(server) -> None:
    import time

    try:
        while server.running:
            time.sleep(0.25)
    except KeyboardInterrupt:
        print("stopping the Meshcat server")


def _check_step(args, setup, viewing: bool = False) -> None:
    """``--step compiled``: refuse now, before any output or viewer, a run the compiled loop cannot take."""
    if args.step != "compiled":
        return
    from afcontrol.simulation.simulator import compiled_refusal

    why = compiled_refusal(setup.robot, setup.plant, setup.controller, callback=True if viewing else None)
    if why is not None:
        raise ConfigError(f"--step compiled cannot run this scenario: {why}; use --step auto or python")


def cmd_compare(args) -> int:
    from afcontrol.controllers import controller_class
    from afcontrol.metrics import STARTUP_FIELDS, compute_metrics, failure_line, metrics_table
    from afcontrol.scenario import build, run_setup
    from afcontrol.scenario.build import check_startup, check_window
    from afcontrol.scenario.default import COMPARE_CONTROLLERS

    sc, text = _scenario_of(args)
    check_out_dir(default_out(sc.name, args.out))
    _check_report(args)
    args.controllers = args.controllers or list(COMPARE_CONTROLLERS)
    for name in args.controllers:
        controller_class(name)
    check_window(sc.outputs.window, sc.timing.duration, sc.origin)
    check_startup(sc.outputs.startup_window, sc.timing.duration, sc.origin)
    setups = {name: build(sc, controller=name) for name in args.controllers}
    for setup in setups.values():
        _check_step(args, setup)
    results, metrics = {}, {}
    for name, setup in setups.items():
        print(f"running {sc.name} with {name} ...")
        results[name] = run_setup(setup, step=args.step)
        res = results[name]
        if res.t.size:
            metrics[name] = compute_metrics(res, window=sc.outputs.window, startup=sc.outputs.startup_window)
            print(f"  {name}: {metrics[name].summary_line()}")
            print(f"  {name}: {metrics[name].startup_line()}")
        else:
            print(f"  {name}: {failure_line(res.message, 0)}")
    out_dir = default_out(sc.name, args.out)
    with OutputDir(out_dir) as out:
        table = metrics_table(metrics) if metrics else "no run logged a row\n"
        if metrics:  # the start-up, one table below (rows "<run>, start-up")
            table += "\n" + metrics_table({f"{k}, start-up": m for k, m in metrics.items()}, fields=STARTUP_FIELDS)
        out.path("metrics.md").write_text(table + "\n")
        js = {k: m.to_dict() for k, m in metrics.items()}
        js.update({k: {"success": False, "message": r.message, "rows": 0} for k, r in results.items() if k not in js})
        out.path("metrics.json").write_text(json.dumps(js, indent=2))
        for name, res in results.items():
            res.save(out.path(f"{name}.npz"))
        if text is not None:
            out.path("scenario.toml").write_text(text, encoding="utf-8")
        plottable = {k: r for k, r in results.items() if r.t.size >= 2}
        if not args.no_plots and plottable:
            from afcontrol.plots import plot_compare

            plot_compare(plottable, out.path("compare_error.png"), quantity="error")
            plot_compare(plottable, out.path("compare_tracking.png"), quantity="tracking")
            plot_compare(plottable, out.path("compare_torque.png"), quantity="torque")
        if not args.no_report and any(r.t.size for r in results.values()):
            from afcontrol.report import write_compare_report

            _report(write_compare_report, results, next(iter(setups.values())).robot, out.path("report.html"), metrics)
    print(table)
    print(f"wrote {out_dir}/")
    if text is not None:
        _wrote_scenario(out_dir)
    return 0 if all(r.success for r in results.values()) else 1


def cmd_paper(args) -> int:
    from afcontrol.reproduce.paper import reproduce

    check_out_dir(Path(args.out))  # every target checked before the cases run
    if args.html:
        check_file_target(args.html, "--html")
    _check_report(args)
    report = reproduce(Path(args.out), beyond=not args.no_beyond, arms=args.arms, html=args.html, echo=print,
                       page=not args.no_report)
    return 0 if report["all_ran"] else 1


def cmd_view(args) -> int:
    from afcontrol.simulation import Result

    result = Result.load(args.result)
    robot = _robot_of(result, args.package_dir, args.missing_meshes)
    from afcontrol.viz import view_result

    if not (args.fps > 0):
        raise ConfigError(f"--fps must be positive, got {args.fps:g}")
    view_result(result, robot, html=args.html, open_server=args.html is None, fps=args.fps, port=args.port, out=print)
    return 0


def _robot_of(result, package_dirs=(), missing_meshes=None):
    """Rebuild the nominal model a result was computed with (from its scenario data).

    The metadata is untrusted input: the URDF it names goes through the same
    checks as any other (a mesh path to a file that is not a mesh is refused;
    with ``missing_meshes`` "warn" or "skip", the viewer draws simple geometry).
    """
    from afcontrol.scenario import scenario_from_dict
    from afcontrol.scenario.build import build_robot, with_robot_options

    sc_meta = result.metadata.get("scenario")
    if sc_meta is not None and not isinstance(sc_meta, dict):
        raise ConfigError(f"the result's metadata 'scenario' must be a JSON object, got {type(sc_meta).__name__}")
    if sc_meta and sc_meta.get("data"):
        data, path = sc_meta["data"], sc_meta.get("path")
        if not isinstance(path, (str, type(None))):
            raise ConfigError(f"the result's metadata 'scenario.path' must be a string, got {type(path).__name__}")
        sc = scenario_from_dict(data, path=path)
        return build_robot(with_robot_options(sc, package_dirs, missing_meshes))
    from afcontrol.model import load_robot

    info = result.metadata.get("robot", {})
    if not isinstance(info, dict):
        raise ConfigError(f"the result's metadata 'robot' must be a JSON object, got {type(info).__name__}")
    origin = info.get("origin", "")
    src = origin.split(" (")[0].removeprefix("example-robot-data:") if isinstance(origin, str) and origin \
        else info.get("name")
    if not src or not isinstance(src, str):
        raise ConfigError("the result does not say which robot it was computed with")
    return load_robot(src, joints=list(result.joint_names), package_dirs=package_dirs,
                      missing_meshes=missing_meshes or "warn")


def cmd_sweep(args) -> int:
    from afcontrol.sweep.cli import run_sweep_command

    return run_sweep_command(args)
