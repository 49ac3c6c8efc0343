"""Sweeps and Monte Carlo studies over scenarios, on local processes or a Dask cluster.

``load_sweep(path)`` checks a sweep file and expands its members;
``run_sweep(sweep, out, workers=..., scheduler=..., resume=...)`` runs them and
appends one row per run to ``results.csv`` as each finishes, then writes the
per-controller summary and plots. See :mod:`afcontrol.sweep.schema` for the
file format.
"""

from afcontrol.sweep.runner import SweepReport, run_sweep
from afcontrol.sweep.schema import Member, Sweep, load_sweep, sweep_from_dict
from afcontrol.sweep.summary import summarize, write_summary
from afcontrol.sweep.table import read_rows
from afcontrol.sweep.worker import run_members

__all__ = ["Member", "Sweep", "SweepReport", "load_sweep", "read_rows", "run_members", "run_sweep", "summarize",
           "sweep_from_dict", "write_summary"]
