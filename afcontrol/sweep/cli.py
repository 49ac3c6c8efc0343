"""``afcontrol sweep SWEEP [--out DIR] [--workers N] [--scheduler ADDRESS] [--resume]``."""

from __future__ import annotations


def run_sweep_command(args) -> int:
    """Run the sweep named by ``args.sweep``; returns the exit code (0: every planned run is in the table).

    Failed runs (diverged, bad parameters) are rows of the table, not errors of
    the command. Input errors raise :class:`~afcontrol.errors.ConfigError`.
    """
    from afcontrol.sweep.runner import run_sweep
    from afcontrol.sweep.schema import load_sweep

    sweep = load_sweep(args.sweep, robot_options={"package_dirs": getattr(args, "package_dir", None) or (),
                                                  "missing_meshes": getattr(args, "missing_meshes", None)})
    if not getattr(args, "no_report", True):
        from afcontrol.report import check_report_available

        check_report_available()
    report = run_sweep(sweep, args.out, workers=args.workers, scheduler=args.scheduler, resume=args.resume,
                       page=not getattr(args, "no_report", True), plugins=getattr(args, "plugin", ()))
    print(f"wrote {report.out}/ ({', '.join(p.name for p in report.files)})")
    return 0
