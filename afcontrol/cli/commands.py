"""Subcommands of the CLI. Each returns an exit code; errors are AfcontrolError."""

from __future__ import annotations

import json
import os
import shutil
import sys
import tempfile
from pathlib import Path

from afcontrol.errors import ConfigError


def parse_sets(items) -> dict:
    """``["a.b=1", "c='x'"]`` → ``{"a.b": 1, "c": "x"}``; values are TOML (bare words are strings)."""
    import tomllib

    out = {}
    for item in items:
        key, sep, raw = item.partition("=")
        if not sep or not key.strip():
            raise ConfigError(f"--set expects KEY=VALUE, got {item!r}")
        try:
            value = tomllib.loads(f"v = {raw}")["v"]
        except tomllib.TOMLDecodeError:
            value = raw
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

    robot = load_robot(args.source, joints=args.joints, locked=args.locked, package_dirs=args.package_dir)
    print(robot.summary())
    return 0


class OutputDir:
    """Write files into a temporary folder, then move them into ``final`` together (nothing half-written)."""

    def __init__(self, final: Path):
        self.final = Path(final)
        self.final.parent.mkdir(parents=True, exist_ok=True)
        self.tmp = Path(tempfile.mkdtemp(prefix=f".{self.final.name}.", dir=self.final.parent))

    def path(self, name: str) -> Path:
        p = self.tmp / name
        p.parent.mkdir(parents=True, exist_ok=True)
        return p

    def commit(self) -> list[Path]:
        self.final.mkdir(parents=True, exist_ok=True)
        moved = []
        for src in sorted(self.tmp.rglob("*")):
            if src.is_file():
                dst = self.final / src.relative_to(self.tmp)
                dst.parent.mkdir(parents=True, exist_ok=True)
                os.replace(src, dst)
                moved.append(dst)
        shutil.rmtree(self.tmp, ignore_errors=True)
        return moved

    def abort(self) -> None:
        shutil.rmtree(self.tmp, ignore_errors=True)

    def __enter__(self):
        return self

    def __exit__(self, exc_type, exc, tb):
        if exc_type is None:
            self.commit()
        else:
            self.abort()
        return False


def write_run(result, out: OutputDir, *, plots=True, csv=False, window=None) -> dict:
    """result.npz, metrics.json, optional CSV and plots; returns the metrics dict."""
    from afcontrol.metrics import compute_metrics

    result.save(out.path("result.npz"))
    metrics = compute_metrics(result, window=window)
    out.path("metrics.json").write_text(json.dumps(metrics.to_dict(), indent=2))
    if csv:
        result.to_csv(out.path("result.csv"))
    if plots:
        from afcontrol.plots import save_run_plots

        save_run_plots(result, out.path("plots/x").parent)
    return metrics.to_dict()


def _print_metrics(md: dict, result) -> None:
    names = result.joint_names
    print(f"{'joint':24s} {'RMS e (window)':>17s} {'max |e|':>10s} {'RMS tau':>10s}")
    for i, j in enumerate(names):
        print(f"{j:24s} {md['rms_error_window'][i]:17.3e} {md['max_error'][i]:10.3e} {md['rms_torque'][i]:10.3f}")


def _default_out(sc, given) -> Path:
    return Path(given) if given else Path("results") / sc.name


def cmd_run(args) -> int:
    from afcontrol.scenario import build, load_scenario, run_setup

    sc = load_scenario(args.scenario, overrides=parse_sets(args.set))
    setup = build(sc, controller=args.controller)
    if not (args.fps > 0):
        raise ConfigError(f"--fps must be positive, got {args.fps:g}")
    out_dir = _default_out(sc, args.out)
    html = Path(args.html) if args.html else None
    if html is not None and not html.parent.is_dir():
        raise ConfigError(f"--html: folder {str(html.parent)!r} does not exist")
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
        if _is_tuned(sc, setup):
            from afcontrol.controllers.tuning import tuned_params

            print(tuned_params(sc, setup.robot, setup.trajectory, setup.timing).explain())
        result = run_setup(setup, callback=callback, callback_every=every)
        with OutputDir(out_dir) as out:
            md = write_run(result, out, plots=not args.no_plots and sc.outputs.plots, csv=args.csv or sc.outputs.csv,
                           window=sc.outputs.window)
        _print_metrics(md, result)
        status = "completed" if result.success else f"FAILED: {result.message}"
        print(f"{status}; wall time {result.metadata['wall_time']:.2f} s "
              f"(real-time factor {result.metadata['real_time_factor']:.1f}); wrote {out_dir}/")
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


def _is_tuned(sc, setup) -> bool:
    from afcontrol.scenario.build import controller_params

    return setup.controller.name == "adaptive_fuzzy" and \
        controller_params(sc, setup.controller.name).get("preset") == "tuned"


def _wait_for_ctrl_c(server) -> None:
    import time

    try:
        while server.running:
            time.sleep(0.25)
    except KeyboardInterrupt:
        print("stopping the Meshcat server")


def cmd_compare(args) -> int:
    from afcontrol.controllers import REGISTRY
    from afcontrol.metrics import compute_metrics, metrics_json, metrics_table
    from afcontrol.scenario import build, load_scenario, run_setup

    sc = load_scenario(args.scenario, overrides=parse_sets(args.set))
    for name in args.controllers:
        if name not in REGISTRY:
            raise ConfigError(f"unknown controller {name!r}; choose from {', '.join(sorted(REGISTRY))}")
    setups = {name: build(sc, controller=name) for name in args.controllers}
    results, metrics = {}, {}
    for name, setup in setups.items():
        print(f"running {sc.name} with {name} ...")
        results[name] = run_setup(setup)
        metrics[name] = compute_metrics(results[name], window=sc.outputs.window)
    out_dir = _default_out(sc, args.out)
    with OutputDir(out_dir) as out:
        table = metrics_table(metrics)
        out.path("metrics.md").write_text(table + "\n")
        out.path("metrics.json").write_text(json.dumps(metrics_json(metrics), indent=2))
        for name, res in results.items():
            res.save(out.path(f"{name}.npz"))
        if not args.no_plots:
            from afcontrol.plots import plot_compare

            plot_compare(results, out.path("compare_error.png"), quantity="error")
            plot_compare(results, out.path("compare_tracking.png"), quantity="tracking")
            plot_compare(results, out.path("compare_torque.png"), quantity="torque")
    print(table)
    print(f"wrote {out_dir}/")
    return 0 if all(r.success for r in results.values()) else 1


def cmd_paper(args) -> int:
    from afcontrol.reproduce.paper import reproduce

    report = reproduce(Path(args.out), beyond=not args.no_beyond, html=args.html, echo=print)
    return 0 if report["all_ran"] else 1


def cmd_view(args) -> int:
    from afcontrol.simulation import Result

    result = Result.load(args.result)
    robot = _robot_of(result)
    from afcontrol.viz import view_result

    if not (args.fps > 0):
        raise ConfigError(f"--fps must be positive, got {args.fps:g}")
    view_result(result, robot, html=args.html, open_server=args.html is None, fps=args.fps, port=args.port, out=print)
    return 0


def _robot_of(result):
    """Rebuild the nominal model a result was computed with (from its scenario data)."""
    from afcontrol.scenario import scenario_from_dict
    from afcontrol.scenario.build import build_robot

    sc_meta = result.metadata.get("scenario")
    if sc_meta and sc_meta.get("data"):
        sc = scenario_from_dict(sc_meta["data"], path=sc_meta.get("path"))
        return build_robot(sc)
    from afcontrol.model import load_robot

    info = result.metadata.get("robot", {})
    origin = info.get("origin", "")
    src = origin.split(" (")[0].removeprefix("example-robot-data:") if origin else info.get("name")
    if not src:
        raise ConfigError("the result does not say which robot it was computed with")
    return load_robot(src, joints=list(result.joint_names), missing_meshes="skip")


def cmd_sweep(args) -> int:
    from afcontrol.sweep.cli import run_sweep_command

    return run_sweep_command(args)
