"""Benchmark whole runs: real-time factors, `afcontrol paper`, and the simulator against a plain loop.

In one run on this machine:
  * real-time factor (simulated s / wall s) of the 2-link paper run and the 7-joint panda run
    (scripts/scenarios/panda.toml) under computed torque and under the adaptive controller (RK4, 1 kHz), on
    the compiled loop (the default) and on the Python loop (``step="python"``);
  * wall time of `afcontrol paper` (a fresh process, figures included), without and with "beyond the paper";
  * the same panda computed-torque task (10 s at 1 kHz, semi-implicit Euler, 20 % error) run by
    afcontrol's simulator (with its logging, f and plant model) and by a plain Python loop over
    Pinocchio calls; ratio = simulator / loop (target <= 1.0), for the default and for the Python loop.

    python scripts/bench_simulation.py [--skip-paper]
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pinocchio as pin

import afcontrol
from afcontrol.controllers import make_controller
from afcontrol.plant import Plant, ScaleError
from afcontrol.scenario import build, load_scenario, run_setup
from afcontrol.simulation import Timing, simulate
from afcontrol.trajectories import Sinusoid

REPO = Path(__file__).resolve().parents[1]


def rtf_pairs(scenario: Path, controller: str, pairs: int = 7) -> tuple[float, float, float]:
    """Real-time factors of ``pairs`` runs on each loop, alternating compiled and Python (after a warm-up run of
    each): (median compiled, median Python, median of the pairs' ratios). Pairing keeps the ratio meaningful when
    the machine's speed drifts."""
    setup = lambda: build(load_scenario(scenario), controller=controller)  # noqa: E731
    for step in ("compiled", "python"):
        run_setup(setup(), progress=False, step=step)  # warm-up
    fast, slow = [], []
    for _ in range(pairs):
        for step, out in (("compiled", fast), ("python", slow)):
            out.append(run_setup(setup(), progress=False, step=step).metadata["real_time_factor"])
    ratios = [f / s for f, s in zip(fast, slow)]
    return float(np.median(fast)), float(np.median(slow)), float(np.median(ratios))


def plain_loop(robot, plant_model, traj, T: float, dt: float, alpha: float, beta: float) -> float:
    """The computed-torque task written directly: returns wall time (s)."""
    model, data = robot.model, robot.model.createData()
    pdata = plant_model.createData()
    A, w, ph, off = traj.amplitude, 2 * np.pi * traj.frequency, traj.phase, traj.offset
    q = off + A * np.sin(ph)
    v = A * w * np.cos(ph)
    t0 = time.perf_counter()
    for k in range(int(round(T / dt))):
        t = k * dt
        s = np.sin(w * t + ph)
        qd = off + A * s
        vd = A * w * np.cos(w * t + ph)
        ad = -A * w * w * s
        u = ad - alpha * (v - vd) - beta * (q - qd)
        tau = pin.rnea(model, data, q, v, u)
        a = pin.aba(plant_model, pdata, q, v, tau)
        v = v + dt * a
        q = q + dt * v
    return time.perf_counter() - t0


def loop_vs_simulator(step: str = "auto", repeats: int = 7) -> tuple[float, float, float]:
    """(median simulator s, median plain-loop s, median of the pairs' ratios) over ``repeats`` alternating pairs."""
    robot = afcontrol.load_robot("panda")
    n = robot.nv
    traj = Sinusoid(np.full(n, 0.2), np.full(n, 0.25), np.linspace(0, 1, n), robot.coordinates(robot.q_ref))
    T, dt = 10.0, 1e-3
    plant = Plant(robot, error=ScaleError(0.2))
    q0 = traj.evaluate(0.0)
    sims, loops = [], []
    for _ in range(repeats):
        ctrl = make_controller("computed_torque", robot, dt, alpha=100.0, beta=100.0)
        t0 = time.perf_counter()
        simulate(robot, plant, ctrl, traj, Timing(T, dt), q0=q0.qd, v0=q0.vd, integrator="euler", progress=False,
                 step=step)
        sims.append(time.perf_counter() - t0)
        loops.append(plain_loop(robot, plant.model, traj, T, dt, 100.0, 100.0))
    ratios = [a / b for a, b in zip(sims, loops)]
    return float(np.median(sims)), float(np.median(loops)), float(np.median(ratios))


def paper_wall(beyond: bool) -> float:
    with tempfile.TemporaryDirectory() as tmp:
        cmd = [sys.executable, "-m", "afcontrol.cli.main", "paper", "--out", tmp]
        if not beyond:
            cmd.append("--no-beyond")
        t0 = time.perf_counter()
        subprocess.run(cmd, check=True, capture_output=True, timeout=900)
        return time.perf_counter() - t0


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--skip-paper", action="store_true")
    args = ap.parse_args(argv)
    scen = REPO / "scripts" / "scenarios"
    print("real-time factor (simulated / wall, medians of 7 alternating pairs), RK4 at 1 kHz, 10 s: compiled loop "
          "(the default), Python loop (step='python'), median of the pairs' ratios")
    for name, path in (("2-link paper (20 %)", scen / "paper_afc_20.toml"), ("panda (7 joints)", scen / "panda.toml")):
        for c in ("computed_torque", "adaptive_fuzzy"):
            fast, slow, ratio = rtf_pairs(path, c)
            print(f"  {name:22s} {c:16s} {fast:8.1f}x {slow:8.1f}x  {ratio:5.2f}")
    for step in ("auto", "python"):
        sim, loop, ratio = loop_vs_simulator(step)
        print(f"panda computed torque, 10 s at 1 kHz, semi-implicit Euler (medians of 7 alternating pairs): "
              f"simulator ({step}) {sim:.3f} s, plain loop {loop:.3f} s, ratio {ratio:.3f} (target <= 1.0; "
              f"issue 11: <= 0.375, half of the 0.75 it was)")
    if not args.skip_paper:
        print(f"afcontrol paper (no beyond): {paper_wall(False):.1f} s wall (target < 10 s)")
        print(f"afcontrol paper (with beyond the paper): {paper_wall(True):.1f} s wall")


if __name__ == "__main__":
    main()
