"""Subcommands of the CLI. Each returns an exit code; errors are AfcontrolError."""

from __future__ import annotations

import json
import os
import shutil
import tempfile
from pathlib import Path

from afcontrol.errors import ConfigError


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

    #: Files a run may write; a stale one from an earlier run into the same folder is removed on commit.
    ARTIFACTS = ("result.npz", "result.csv", "metrics.json", "metrics.md", "plots/tracking.png", "plots/error.png",
                 "plots/torques.png", "plots/estimate.png", "compare_error.png", "compare_tracking.png",
                 "compare_torque.png")

    def __init__(self, final: Path):
        self.final = Path(final)
        check_out_dir(self.final)
        self.final.parent.mkdir(parents=True, exist_ok=True)
        self.tmp = Path(tempfile.mkdtemp(prefix=f".{self.final.name}.", dir=self.final.parent))

    def path(self, name: str) -> Path:
        p = self.tmp / name
        p.parent.mkdir(parents=True, exist_ok=True)
        return p

    def commit(self) -> list[Path]:
        self.final.mkdir(parents=True, exist_ok=True)
        for name in self.ARTIFACTS:
            old = self.final / name
            if old.is_file() and not (self.tmp / name).exists():
                old.unlink()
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


def check_out_dir(path: Path) -> None:
    """An output folder must be a folder (or not exist yet)."""
    if path.exists() and not path.is_dir():
        raise ConfigError(f"output folder {str(path)!r} exists and is not a folder")


def check_file_target(path, option: str) -> Path:
    """A file to write: its folder must exist and it must not be a folder itself."""
    p = Path(path)
    if p.is_dir():
        raise ConfigError(f"{option}: {str(p)!r} is a folder, expected a file name")
    if not p.parent.is_dir():
        raise ConfigError(f"{option}: folder {str(p.parent)!r} does not exist")
    return p


def run_metrics(result, window=None):
    """Metrics of a run; a failed run that ended before the window gets the metrics of what it computed.

    Returns ``(metrics dict, note)``; ``note`` says what was done instead, or is ``""``.
    """
    from afcontrol.metrics import compute_metrics

    if result.t.size == 0:
        return {"success": result.success, "message": result.message, "rows": 0}, "no row was logged"
    try:
        return compute_metrics(result, window=window).to_dict(), ""
    except ConfigError:
        if result.success:
            raise
    return compute_metrics(result).to_dict(), "the run stopped before the metrics window: metrics of its second half"


def write_run(result, out: OutputDir, *, plots=True, csv=False, window=None) -> dict:
    """result.npz, metrics.json, optional CSV and plots; returns the metrics dict."""
    result.save(out.path("result.npz"))
    metrics, note = run_metrics(result, window)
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
    if "rms_error_window" not in md:
        return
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
    if args.controller and args.controller != sc.controller.name:
        given = sorted(k for k in parse_sets(args.set) if k.startswith("controller.params."))
        if given:
            raise ConfigError(f"--set {given[0]} applies to the scenario's controller {sc.controller.name!r}, not to "
                              f"--controller {args.controller}; use --set controller.baselines.{args.controller}."
                              f"{given[0].split('.', 2)[2]}=...")
    out_dir = _default_out(sc, args.out)
    check_out_dir(out_dir)
    html = check_file_target(args.html, "--html") if args.html else None
    if args.export_plant:
        check_file_target(args.export_plant, "--export-plant")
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
        elif _is_tuned(sc, setup, "slotine_li"):
            from afcontrol.scenario.slotine_li import slotine_li_tuning

            params = dict(_params_of(sc, setup.controller.name))
            print(slotine_li_tuning(sc, setup.robot, setup.trajectory, setup.timing, params).explain())
        result = run_setup(setup, callback=callback, callback_every=every)
        with OutputDir(out_dir) as out:
            md = write_run(result, out, plots=not args.no_plots and sc.outputs.plots, csv=args.csv or sc.outputs.csv,
                           window=sc.outputs.window)
        _print_metrics(md, result)
        status = "completed" if result.success else f"FAILED: {result.message} (kept {result.t.size} rows)"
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


def _params_of(sc, name: str) -> dict:
    from afcontrol.scenario.build import controller_params

    return controller_params(sc, name)


def _is_tuned(sc, setup, name: str = "adaptive_fuzzy") -> bool:
    default = getattr(type(setup.controller), "default_preset", None)
    return setup.controller.name == name and _params_of(sc, name).get("preset", default) == "tuned"


def _wait_for_ctrl_c(server) -> None:
    import time

    try:
        while server.running:
            time.sleep(0.25)
    except KeyboardInterrupt:
        print("stopping the Meshcat server")


def cmd_compare(args) -> int:
    from afcontrol.controllers import controller_class
    from afcontrol.metrics import compute_metrics, metrics_table
    from afcontrol.scenario import build, load_scenario, run_setup

    sc = load_scenario(args.scenario, overrides=parse_sets(args.set))
    check_out_dir(_default_out(sc, args.out))
    for name in args.controllers:
        controller_class(name)
    setups = {name: build(sc, controller=name) for name in args.controllers}
    results, metrics = {}, {}
    for name, setup in setups.items():
        print(f"running {sc.name} with {name} ...")
        results[name] = run_setup(setup)
        res = results[name]
        if not res.success:
            print(f"  {name} FAILED: {res.message} (kept {res.t.size} rows)")
        if res.t.size:
            try:
                metrics[name] = compute_metrics(res, window=sc.outputs.window)
            except ConfigError:
                if res.success:
                    raise
                metrics[name] = compute_metrics(res)
    out_dir = _default_out(sc, args.out)
    with OutputDir(out_dir) as out:
        table = metrics_table(metrics)
        out.path("metrics.md").write_text(table + "\n")
        js = {k: m.to_dict() for k, m in metrics.items()}
        js.update({k: {"success": False, "message": r.message, "rows": 0} for k, r in results.items() if k not in js})
        out.path("metrics.json").write_text(json.dumps(js, indent=2))
        for name, res in results.items():
            res.save(out.path(f"{name}.npz"))
        plottable = {k: r for k, r in results.items() if r.t.size >= 2}
        if not args.no_plots and plottable:
            from afcontrol.plots import plot_compare

            plot_compare(plottable, out.path("compare_error.png"), quantity="error")
            plot_compare(plottable, out.path("compare_tracking.png"), quantity="tracking")
            plot_compare(plottable, out.path("compare_torque.png"), quantity="torque")
    print(table)
    print(f"wrote {out_dir}/")
    return 0 if all(r.success for r in results.values()) else 1


def cmd_paper(args) -> int:
    from afcontrol.reproduce.paper import reproduce

    report = reproduce(Path(args.out), beyond=not args.no_beyond, arms=args.arms, html=args.html, echo=print)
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
