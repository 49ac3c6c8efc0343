"""What a worker process runs: members in, result-table rows out (plain JSON-able dicts).

:func:`run_members` is the task function for both engines (local processes
and Dask): it takes payloads (:func:`payload`) and returns one row per
member. It never raises for a member's own failure: a build error (bad
parameters) or a diverged run becomes a row with ``status`` "error" or
"diverged" and the message in ``error``. A finished run's ``status`` is
"completed" and its ``flags`` ("saturated", "not tracking", comma-separated,
or empty) come from :func:`afcontrol.metrics.compute_metrics`, which decides
both; a diverged row has no metrics.

Metric columns: for every per-joint metric of :mod:`afcontrol.metrics`
(``ARRAY_FIELDS``) the row has one aggregate over the joints and the value
per joint, ``<metric>_1 ... <metric>_n``. Aggregates: RMS quantities
(``rms_error``, ``rms_error_window``, ``rms_torque``) are the RMS over the
joints, i.e. over every sample of every joint; maxima (``max_error``,
``max_error_window``, ``peak_torque``) the maximum; ``iae`` and
``total_variation`` the sum; ``chattering`` the mean over the joints;
``r2_window`` the worst (smallest) joint.
"""

from __future__ import annotations

import math
import os
import socket
import sys
import time

#: How each per-joint metric is aggregated over the joints.
AGGREGATES = {"rms_error": "rms", "max_error": "max", "rms_error_window": "rms", "max_error_window": "max",
              "iae": "sum", "rms_torque": "rms", "peak_torque": "max", "chattering": "mean",
              "total_variation": "sum", "r2_window": "min", "saturated_fraction": "max",
              "peak_applied_torque": "max"}

#: Row fields a worker fills (besides the metrics), in table order.
RUN_FIELDS = ("status", "flags", "error", "controller", "robot", "n_joints", "control_steps", "sim_steps", "wall_time",
              "worker")


def payload(sweep, member, plugins=()) -> dict:
    """The JSON-able task data of one member; ``plugins``: controller plugin specs the worker loads first."""
    return {"run_id": member.run_id, "index": member.index, "scenario": member.scenario,
            "path": sweep.scenario_path, "window": list(sweep.window) if sweep.window else None,
            "plugins": list(plugins)}


def load_worker_plugins(p: dict) -> None:
    """Load the plugin specs of a payload in this process (once per spec; a worker runs many members)."""
    if p.get("plugins"):
        from afcontrol.controllers import load_plugins

        load_plugins(p["plugins"])


def run_members(payloads, batch: bool = False) -> list[dict]:
    """Run members; returns one row dict per payload, in order.

    Args:
        payloads: From :func:`payload`.
        batch: Simulate members that share robot, reference, timing and
            controller class together (:mod:`afcontrol.batch`); the others,
            and any batch that cannot be formed, run one by one.
    """
    from afcontrol.scenario import build, scenario_from_dict

    rows: list = [None] * len(payloads)
    setups = {}
    for i, p in enumerate(payloads):
        t0 = time.perf_counter()
        try:
            load_worker_plugins(p)
            setups[i] = build(scenario_from_dict(p["scenario"], path=p["path"]))
        except Exception as exc:  # a bad member: a row, not a crash
            rows[i] = _error_row(p, exc, time.perf_counter() - t0)
    if batch and len(setups) > 1:
        _run_batched(payloads, setups, rows)
    for i, setup in setups.items():
        if rows[i] is None:
            rows[i] = _run_one(payloads[i], setup)
    return rows


def _run_one(p, setup) -> dict:
    from afcontrol.scenario import run_setup

    t0 = time.perf_counter()
    try:
        result = run_setup(setup, progress=False)
        return result_row(p, setup, result, time.perf_counter() - t0)
    except Exception as exc:
        return _error_row(p, exc, time.perf_counter() - t0, setup)


def _run_batched(payloads, setups, rows) -> None:
    from afcontrol.batch import batch_key, run_setups_batched

    groups: dict[str, list[int]] = {}
    for i, s in setups.items():
        groups.setdefault(batch_key(s), []).append(i)
    for idx in groups.values():
        if len(idx) < 2:
            continue
        t0 = time.perf_counter()
        try:
            results = run_setups_batched([setups[i] for i in idx], progress=False)
        except Exception:  # not batchable (controller class, joints, payloads...): run them one by one
            continue
        share = (time.perf_counter() - t0) / len(idx)
        for i, res in zip(idx, results):
            try:
                rows[i] = result_row(payloads[i], setups[i], res, share)
            except Exception as exc:
                rows[i] = _error_row(payloads[i], exc, share, setups[i])


def result_row(p, setup, result, wall: float) -> dict:
    """The row of a finished run: status and flags (from the metrics), sizes, and the metrics (none if diverged)."""
    from afcontrol.metrics import COMPLETED, DIVERGED, compute_metrics

    steps = int(result.metadata.get("timing", {}).get("control_steps_done", result.t.size))
    row = _base_row(p, setup, wall)
    row.update(control_steps=steps, sim_steps=steps * setup.timing.substeps)
    if result.t.size == 0:
        row.update(status=DIVERGED, error=result.message)
        return row
    metrics = compute_metrics(result, window=p["window"])
    row.update(status=metrics.status, flags=", ".join(metrics.flags))
    if metrics.status != COMPLETED:
        row["error"] = result.message
        return row
    m = metrics.to_dict()
    for name in AGGREGATES:
        values = m.get(name)
        row[name] = _aggregate(values, AGGREGATES[name])
        row[name + "[]"] = values
    return row


def _base_row(p, setup=None, wall=math.nan) -> dict:
    row = {"run_id": p["run_id"], "status": "error", "flags": "", "error": "", "wall_time": wall,
           "worker": f"{socket.gethostname()}:{os.getpid()}", "control_steps": 0, "sim_steps": 0}
    if setup is not None:
        row.update(controller=setup.controller.name, robot=setup.robot.name, n_joints=setup.robot.nv)
    else:
        sc = p["scenario"]
        row.update(controller=(sc.get("controller") or {}).get("name", "adaptive_fuzzy"), robot="", n_joints=0)
    return row


def _error_row(p, exc, wall, setup=None) -> dict:
    from afcontrol.errors import AfcontrolError

    row = _base_row(p, setup, wall)
    msg = " ".join(line.strip() for line in str(exc).splitlines())
    row["error"] = msg if isinstance(exc, AfcontrolError) else f"{type(exc).__name__}: {msg}"
    return row


def _aggregate(values, how: str):
    if values is None:
        return None
    xs = [x for x in values if x is not None]
    if len(xs) != len(values) or not xs:
        return None
    if how == "rms":
        return math.sqrt(sum(x * x for x in xs) / len(xs))
    if how == "max":
        return max(xs)
    if how == "min":
        return min(xs)
    if how == "sum":
        return math.fsum(xs)
    return math.fsum(xs) / len(xs)


def warm_up(p: dict | None = None, ready=None, parent=None) -> None:
    """Prepare a fresh worker: import the simulation stack and, given a payload, simulate two control steps of it
    (as a batch of two when the payload says ``"batch": true``: a batched sweep's route).

    numba loads its cached kernels at their first call; doing that here keeps
    it out of the first real run (and out of throughput figures). Errors are
    ignored: the member itself will report them. ``ready``: a queue that
    receives this process's pid when done. ``parent``: the read end of a pipe
    whose only write end the sweep's main process holds (:func:`exit_with_parent`).
    """
    import copy

    if parent is not None:
        exit_with_parent(parent)

    if p is not None:
        try:
            load_worker_plugins(p)
            from afcontrol.scenario import build, run_setup, scenario_from_dict

            data = copy.deepcopy(p["scenario"])
            timing = data.setdefault("timing", {})
            timing["duration"] = 2 * (timing.get("dt_control") or timing.get("dt_sim", 0.001))
            setups = [build(scenario_from_dict(data, path=p["path"])) for _ in range(2 if p.get("batch") else 1)]
            if len(setups) == 2:  # a batched sweep: its members run on the batch's compiled step
                from afcontrol.batch import run_setups_batched

                try:
                    run_setups_batched(setups, progress=False)
                    setups = []
                except Exception:  # not batchable: the members will run one by one
                    setups = setups[:1]
            for setup in setups:
                run_setup(setup, progress=False)
        except Exception:  # the tasks will report it
            pass
    if ready is not None:
        ready.put(os.getpid())


def exit_with_parent(conn) -> None:
    """End this worker as soon as the sweep's main process is gone, even if it was killed (SIGKILL).

    A daemon thread blocks reading ``conn`` (a ``multiprocessing`` Connection, read end of a pipe
    whose only write end the main process holds; nothing is ever sent): when the main process
    dies, the kernel closes the write end, the read returns EOF and the thread ends the process
    with ``os._exit`` at once, whatever the worker was computing. The worker's own parent is the
    forkserver, not the main process, so ``os.getppid()`` would not tell; on Linux
    ``PR_SET_PDEATHSIG`` additionally kills the worker if the forkserver dies.
    """
    import threading

    def wait() -> None:
        try:
            while True:
                conn.recv_bytes()
        except (EOFError, OSError):
            pass
        os._exit(3)

    threading.Thread(target=wait, name="afcontrol-exit-with-parent", daemon=True).start()
    if sys.platform.startswith("linux"):
        try:
            import ctypes
            import signal

            ctypes.CDLL(None, use_errno=True).prctl(1, int(signal.SIGKILL), 0, 0, 0)  # PR_SET_PDEATHSIG = 1
        except (OSError, AttributeError):
            pass


def idle() -> int:
    """A task that does nothing (makes a process pool start its workers); returns the pid."""
    return os.getpid()
