"""Run a sweep: plan, resume, execute on an engine, append rows as they finish, summarize.

Output folder (default ``results/<sweep name>``):

* ``results.csv``: one row per run, appended and flushed as each run
  finishes (:mod:`afcontrol.sweep.table`); ``results.parquet`` at the end when
  ``outputs.table = "parquet"``;
* ``plan.json``: every member's run_id and parameters;
* ``summary.md``, ``summary.json``, ``error_vs_<param>.png`` (:mod:`afcontrol.sweep.summary`).

Nothing is written before the sweep file, the engine and the output folder
have been checked. ``resume=True`` keeps the rows already in the table and
runs only the members whose run_id is missing.
"""

from __future__ import annotations

import json
import sys
import time
from dataclasses import dataclass
from pathlib import Path

from afcontrol.errors import ConfigError, SimulationError
from afcontrol.output import default_out, write_bytes_atomic
from afcontrol.metrics import COMPLETED
from afcontrol.sweep.table import ResultsTable, read_rows, row_cells, table_columns, write_parquet
from afcontrol.simulation.precompile import start_helper, stop_process
from afcontrol.sweep.worker import payload, run_members


@dataclass(frozen=True)
class SweepReport:
    """What a :func:`run_sweep` call did.

    Attributes:
        out: Output folder; table: the CSV table.
        total: Members of the sweep; done_before: already in the table (resume).
        ran: Members run by this call; failed: of those, how many are failed rows.
        sim_steps: Integration steps simulated by this call; wall: its wall time (s).
        engine: Description of the engine.
        summary: Per-controller summary (:func:`afcontrol.sweep.summary.summarize`).
        files: Summary files written.
    """

    out: Path
    table: Path
    total: int
    done_before: int
    ran: int
    failed: int
    sim_steps: int
    wall: float
    engine: str
    summary: dict
    files: tuple

    @property
    def steps_per_second(self) -> float:
        """Simulated integration steps per wall-clock second of this call."""
        return self.sim_steps / self.wall if self.wall > 0 else float("nan")


def _any_compiled_law(members) -> bool:
    """Whether some member's controller has a compiled law (so that its batch runs on the compiled step)."""
    from afcontrol.controllers.laws import law_code
    from afcontrol.controllers.registry import controller_class
    from afcontrol.scenario.schema import ControllerSection

    for name in {(m.scenario.get("controller") or {}).get("name", ControllerSection.name) for m in members}:
        try:
            if law_code(controller_class(name)) >= 0:
                return True
        except Exception:  # noqa: BLE001 - an unknown controller: its members report it
            continue
    return False


def run_sweep(sweep, out=None, *, workers: int | None = None, scheduler: str | None = None, resume: bool = False,
              progress: bool = True, echo=print, page: bool = False, plugins=()) -> SweepReport:
    """Run (or resume) a loaded :class:`~afcontrol.sweep.schema.Sweep`.

    Args:
        sweep: From :func:`~afcontrol.sweep.schema.load_sweep`.
        out: Output folder; default ``results/<sweep name>``.
        workers: Local worker processes (default all cores); ignored with ``scheduler``.
        scheduler: Dask scheduler address: run on that cluster instead.
        resume: Continue the table in ``out`` (skip the run_ids it holds).
        progress: Show a progress bar (done/total, rate) on stderr.
        echo: Where the one-line messages go (``print``, or a no-op).
        page: Also write ``report.html`` (:func:`afcontrol.report.write_sweep_page`: reruns a few members).
        plugins: Controller plugin specs (.py paths or module names, as ``--plugin``): loaded here and
            in every worker (with each task; on Dask also by a worker plugin), never named by the sweep file.

    Raises:
        ConfigError: A table already exists without ``resume``, it belongs to
            another sweep, the engine cannot be reached, or an output format
            needs a missing package.
        SimulationError: The engine itself failed (a worker died); finished rows are kept.
    """
    from afcontrol.controllers import load_plugins
    from afcontrol.controllers.registry import canonical_spec

    plugins = [canonical_spec(p) for p in plugins or ()]
    load_plugins(plugins)
    out = default_out(sweep.name, out)
    columns = table_columns(sweep.param_columns, _max_joints(sweep))
    table = ResultsTable(out / "results.csv", columns)
    if table.path.exists() and not resume:
        raise ConfigError(f"{table.path} already exists: pass --resume to continue that sweep, or choose another --out")
    if sweep.table == "parquet":
        _require_parquet()
    existing = table.existing()
    done = {r["run_id"] for r in existing}
    pending = [m for m in sweep.members if m.run_id not in done]
    total = len(sweep.members)
    done_before = total - len(pending)

    engine = helper = None
    if pending:
        warm = dict(payload(sweep, pending[0], plugins), batch=sweep.batch > 1)
        if not scheduler and _any_compiled_law(pending):  # the local workers will compile the compiled step
            helper = start_helper(single=sweep.batch == 1)  # (a batch's, or single runs'): its leaves now
        try:
            if scheduler:
                from afcontrol.sweep.engines import DaskEngine

                engine = DaskEngine(scheduler, warm=warm, plugins=plugins)
            else:
                from afcontrol.sweep.engines import LocalEngine

                engine = LocalEngine(workers, warm=warm)
        except BaseException:
            stop_process(helper, kill=True)
            raise
    try:
        out.mkdir(parents=True, exist_ok=True)
        _write_plan(sweep, out / "plan.json")
    except OSError as exc:
        if engine is not None:
            engine.close(cancel=True)
        stop_process(helper, kill=True)
        raise ConfigError(f"cannot write the sweep's output folder {str(out)!r}: {exc}") from None
    where = engine.description if engine else ""
    if pending:
        echo(f"sweep {sweep.name}: {total} runs ({sweep.shape()}); {done_before} already done, running "
             f"{len(pending)} on {where}")
    else:
        echo(f"sweep {sweep.name}: {total} runs ({sweep.shape()}); all {total} already done")

    ran = failed = steps = 0
    start = time.perf_counter()
    if pending:
        tasks, members_of = _tasks(sweep, pending, plugins)
        bar = None
        if progress:
            from tqdm import tqdm

            bar = tqdm(total=total, initial=done_before, unit="run", desc=sweep.name, file=sys.stderr,
                       mininterval=0.5, smoothing=0.1)
        ok = False
        try:
            with table:
                for i, rows in engine.run(run_members, tasks):
                    for member, row in zip(members_of[i], rows):
                        table.append(row_cells(row, member.params, member.index, columns))
                        ran += 1
                        failed += row.get("status") != COMPLETED
                        steps += int(row.get("sim_steps") or 0)
                    if bar is not None:
                        bar.update(len(rows))
                        elapsed = time.perf_counter() - start
                        bar.set_postfix_str(f"{steps / elapsed:.3g} steps/s" if elapsed > 0 else "")
            ok = True
        except (KeyboardInterrupt, ConfigError):
            raise
        except Exception as exc:
            raise SimulationError(f"the sweep's engine ({engine.description}) failed: {type(exc).__name__}: {exc}; "
                                  f"the {done_before + ran} finished runs are in {table.path}: run again with "
                                  f"--resume to continue") from None
        finally:
            if bar is not None:
                bar.close()
            engine.close(cancel=not ok)
            stop_process(helper, kill=not ok)
    wall = time.perf_counter() - start

    plan_ids = {m.run_id for m in sweep.members}
    rows = [r for r in read_rows(table.path) if r["run_id"] in plan_ids] if table.path.exists() else []
    rows.sort(key=lambda r: r["member"])
    from afcontrol.sweep.summary import summarize, write_summary

    files = write_summary(rows, sweep.param_columns, out, title=f"sweep {sweep.name}", plots=sweep.plots)
    if sweep.table == "parquet" and table.path.exists():
        files.append(write_parquet(table.path, out / "results.parquet"))
    if page and rows:
        from afcontrol.report import write_or_warn, write_sweep_page

        written = write_or_warn(write_sweep_page, sweep, rows, out / "report.html", plugins=plugins)
        if written is not None:
            files.append(written[0])
    report = SweepReport(out=out, table=table.path, total=total, done_before=done_before, ran=ran, failed=failed,
                         sim_steps=steps, wall=wall, engine=where, summary=summarize(rows), files=tuple(files))
    rate = f"{report.steps_per_second:.3g} simulated steps/s" if ran else "nothing to do"
    echo(f"ran {ran} runs ({failed} failed) in {wall:.1f} s: {rate}; {len(rows)}/{total} in {table.path}")
    return report


def _tasks(sweep, pending, plugins=()):
    """Task argument tuples and their members: one member per task, or batches of compatible members."""
    if sweep.batch <= 1:
        return [([payload(sweep, m, plugins)], False) for m in pending], [[m] for m in pending]
    groups: dict[str, list] = {}
    for m in pending:
        sc = m.scenario
        key = json.dumps([sc.get("robot"), sc.get("trajectory"), sc.get("timing"),
                          (sc.get("controller") or {}).get("name")], sort_keys=True, default=str)
        groups.setdefault(key, []).append(m)
    tasks, members_of = [], []
    for ms in groups.values():
        for i in range(0, len(ms), sweep.batch):
            chunk = ms[i:i + sweep.batch]
            tasks.append(([payload(sweep, m, plugins) for m in chunk], True))
            members_of.append(chunk)
    return tasks, members_of


def _max_joints(sweep) -> int:
    """Largest joint count among the members' robots (each distinct [robot] table is loaded once)."""
    from afcontrol.scenario import scenario_from_dict
    from afcontrol.scenario.build import build_robot

    seen: dict[str, int] = {}
    for m in sweep.members:
        key = json.dumps(m.scenario.get("robot"), sort_keys=True, default=str)
        if key not in seen:
            try:
                seen[key] = build_robot(scenario_from_dict(m.scenario, path=sweep.scenario_path)).nv
            except Exception:
                seen[key] = 0  # the member will fail and say why
    return max(seen.values(), default=0)


def _write_plan(sweep, path: Path) -> None:
    plan = {"name": sweep.name, "sweep": str(Path(sweep.path).resolve()), "scenario": sweep.scenario_path,
            "seed": sweep.seed, "window": list(sweep.window) if sweep.window else None,
            "members": [{"member": m.index, "run_id": m.run_id, "params": m.params} for m in sweep.members]}
    write_bytes_atomic(path, (json.dumps(plan, indent=1) + "\n").encode("utf-8"))


def _require_parquet() -> None:
    missing = []
    for mod in ("pandas", "pyarrow"):
        try:
            __import__(mod)
        except ImportError:
            missing.append(mod)
    if missing:
        raise ConfigError(f"outputs.table = 'parquet' needs {' and '.join(missing)}: pip install 'afcontrol[sweep]'")
