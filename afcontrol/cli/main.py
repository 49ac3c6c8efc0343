"""The ``afcontrol`` command: a thin dispatcher over the library.

Every input error becomes one line ``afcontrol: error: ...`` on stderr and exit
code 2; heavy imports happen inside each subcommand.
"""

from __future__ import annotations

import argparse
import sys

from afcontrol.errors import AfcontrolError

#: ``--step`` of run and compare: :data:`afcontrol.simulation.simulator.STEPS` (not imported here: the parser stays
#: light; a test checks that the two are the same).
STEPS = ("auto", "compiled", "python")


def _parser() -> argparse.ArgumentParser:
    from afcontrol import __version__

    p = argparse.ArgumentParser(prog="afcontrol", description="Adaptive fuzzy sliding-mode control of robot arms.")
    p.add_argument("--version", action="version", version=f"afcontrol {__version__}")
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")

    sub.add_parser("robots", help="list the example-robot-data arms")

    s = sub.add_parser("inspect", help="describe a robot model (URDF file or example-robot-data name)")
    s.add_argument("source")
    s.add_argument("--joints", nargs="+", help="joints to control (the others are locked)")
    s.add_argument("--locked", nargs="+", help="joints to lock")
    def robot_flags(sp, default=None):
        sp.add_argument("--package-dir", action="append", default=[], metavar="DIR",
                        help="extra folder for package:// meshes (searched before the URDF's ancestors, "
                             "ROS_PACKAGE_PATH and AMENT_PREFIX_PATH); repeatable")
        sp.add_argument("--missing-meshes", choices=("error", "warn", "skip"), default=default,
                        help="a mesh that is missing or not a mesh file: stop, warn once and go on, or go on "
                             f"silently (default: {default or 'the scenario key robot.missing_meshes, warn'})")

    robot_flags(s, default="error")

    def plugin_flag(sp):
        sp.add_argument("--plugin", action="append", default=[], metavar="PATH.py|MODULE",
                        help="load your own controller classes from a .py file or an importable module (repeatable)")

    def run_like(sp):
        plugin_flag(sp)
        sp.add_argument("scenario", metavar="SCENARIO|ROBOT",
                        help="scenario TOML file, or a robot (URDF path or example-robot-data name) to run its "
                             "default scenario, written to the output folder as scenario.toml")
        sp.add_argument("--out", help="output folder (default: results/<scenario name>)")
        sp.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                        help="override a scenario key, e.g. --set plant.error.p=0.5 (VALUE is TOML)")
        sp.add_argument("--no-plots", action="store_true", help="skip the PNG plots")
        robot_flags(sp)
        sp.add_argument("--no-report", action="store_true", help="skip report.html (the run in one browser page)")
        sp.add_argument("--step", choices=STEPS, default="auto",
                        help="the step loop: auto (default: the compiled one wherever it can run), compiled, python")

    s = sub.add_parser("run", help="run a scenario: result, metrics and plots")
    run_like(s)
    s.add_argument("--controller", help="replace the scenario's controller (registry name)")
    s.add_argument("--csv", action="store_true", help="also write result.csv")
    s.add_argument("--view", action="store_true", help="stream the run live to a Meshcat page on 127.0.0.1")
    s.add_argument("--html", metavar="FILE", help="export the animated run as one self-contained HTML file")
    s.add_argument("--fps", type=float, default=30.0, help="frames per second of the viewer/HTML (default 30)")
    s.add_argument("--export-plant", metavar="FILE", help="also write the true plant as a URDF (for other simulators)")

    s = sub.add_parser("compare", help="run one scenario under several controllers")
    run_like(s)
    s.add_argument("--controllers", nargs="+", help="registry names (default: adaptive_fuzzy robust computed_torque)")

    s = sub.add_parser("paper", help="reproduce the paper's section 4 (Figures 4 and 5)")
    s.add_argument("--out", default="results/paper", help="output folder (default results/paper)")
    s.add_argument("--html", metavar="FILE", help="also export the 20 %% adaptive run as HTML")
    s.add_argument("--no-beyond", action="store_true", help="skip the 'beyond the paper' part")
    s.add_argument("--arms", action="store_true", help="beyond the paper: also the tuned preset on the larger arms")
    s.add_argument("--no-report", action="store_true", help="skip report.html (claims, figures, replays)")

    s = sub.add_parser("view", help="replay a saved result in Meshcat (127.0.0.1) or export it as HTML")
    s.add_argument("result", help="a result.npz written by run")
    s.add_argument("--html", metavar="FILE", help="write a self-contained HTML file instead of serving")
    s.add_argument("--fps", type=float, default=30.0)
    s.add_argument("--port", type=int, default=None, help="web port on 127.0.0.1 (default: first free from 7000)")
    robot_flags(s)

    s = sub.add_parser("sweep", help="run a sweep file (grid / random draws) over a base scenario")
    s.add_argument("sweep", help="sweep TOML file")
    plugin_flag(s)
    s.add_argument("--out", help="output folder (default: results/<sweep name>)")
    s.add_argument("--workers", type=int, default=None, help="local worker processes (default: all cores)")
    s.add_argument("--scheduler", help="Dask scheduler address (tcp://host:port) instead of local processes")
    s.add_argument("--resume", action="store_true", help="skip runs already in the results table")
    robot_flags(s)
    s.add_argument("--no-report", action="store_true", help="skip report.html (summary, plots, a few replays)")
    return p


def main(argv=None) -> int:
    """Entry point; returns the exit code."""
    args = _parser().parse_args(argv)
    try:
        from afcontrol.cli import commands

        if getattr(args, "plugin", None):
            from afcontrol.controllers import load_plugins

            load_plugins(args.plugin)
        return getattr(commands, "cmd_" + args.command)(args)
    except AfcontrolError as exc:
        print(f"afcontrol: error: {_one_line(exc)}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("afcontrol: interrupted", file=sys.stderr)
        return 130


def _one_line(exc: BaseException) -> str:
    return " ".join(line.strip() for line in str(exc).splitlines())


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
