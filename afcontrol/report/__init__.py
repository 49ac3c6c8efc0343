"""One page per run: ``report.html``, the arm in 3D beside its ghost, the plots under one time cursor, the numbers.

Optional (it needs meshcat, like :mod:`afcontrol.viz`); nothing in the core
imports it. Each page is a single self-contained file that opens from disk,
offline, in any current browser: the Meshcat scene of
:func:`afcontrol.viz.export_html`, uPlot (vendored, ``vendor/``) for the
plots, the run's data, all inlined and gzip-compressed.

* :func:`write_run_report`: ``afcontrol run``.
* :func:`write_compare_report`: ``afcontrol compare`` (one arm per controller, switchable).
* :func:`write_paper_report`: ``afcontrol paper`` (claims, figures, each case's replay).
* :func:`write_sweep_report`: ``afcontrol sweep`` (summary, error-vs-parameter plots, a few members' replays).

In the page, ``window.afReport`` holds the state (``ready``, ``time``,
``frame``, ``run``, the uPlot instances ``plots``) for scripts and tests.
"""

from afcontrol.report.reports import (DEFAULT_FPS, MAX_FRAMES, SWEEP_REPLAYS, write_compare_report,
                                      write_paper_report, write_run_report, write_sweep_page, write_sweep_report)

__all__ = ["DEFAULT_FPS", "MAX_FRAMES", "SWEEP_REPLAYS", "check_report_available", "write_compare_report",
           "write_or_warn", "write_paper_report", "write_run_report", "write_sweep_page", "write_sweep_report"]

#: The line a command prints (on stderr) when its report.html could not be written; the run's other outputs stay.
NOT_WRITTEN = "afcontrol: warning: report.html not written: {why}"


def check_report_available() -> None:
    """Raise a one-line ConfigError when the report cannot be written (meshcat missing).

    Looks the packages up without importing them (importing meshcat takes most of a second; the page imports it
    when it is built).
    """
    from importlib.util import find_spec

    from afcontrol.errors import ConfigError

    def installed(name: str) -> bool:
        try:
            return find_spec(name) is not None
        except (ImportError, ValueError):  # ValueError: a module set to None in sys.modules (blocked)
            return False

    if not (installed("meshcat") and installed("umsgpack")):
        raise ConfigError("report.html needs meshcat: pip install 'afcontrol[viz]', or pass --no-report")


def write_or_warn(write, *args, **kwargs):
    """``write(*args, **kwargs)`` (one of the ``write_*`` functions); when the page cannot be built or written,
    print :data:`NOT_WRITTEN` on stderr (one line) and return None. (:func:`check_report_available` only looks
    meshcat up: an installation that fails to import is found here.)

    Every command that writes a report (``run``, ``compare``, ``paper``, ``sweep``) goes through it: a failing
    page never changes the command's exit code and never costs the run's other outputs.
    """
    import sys

    from afcontrol.errors import VisualizationError

    try:
        return write(*args, **kwargs)
    except (VisualizationError, OSError, ImportError) as exc:  # ImportError: meshcat found but broken
        why = " ".join(str(exc).split()) or type(exc).__name__
        print(NOT_WRITTEN.format(why=why), file=sys.stderr)
        return None
