"""Benchmark one control step of each controller against the raw Pinocchio calls it needs.

Medians over many calls, in one run: the 2-link arm (625-rule full bases) and
the 7-joint panda (per_joint bases, and the opt-in coupled bases). The raw call of every controller is one
RNEA (the feedback linearization τ = h0 + M0 u is a single rnea(q, q̇, u));
PD + gravity needs one computeGeneralizedGravity.

    python scripts/bench_controllers.py [--calls 20000]
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import pinocchio as pin

import afcontrol
from afcontrol.controllers import REGISTRY, make_controller


def median_us(fn, calls: int, repeats: int = 7) -> float:
    """Median over ``repeats`` of the mean time of ``calls`` calls (µs)."""
    fn()
    out = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        for _ in range(calls):
            fn()
        out.append((time.perf_counter() - t0) / calls * 1e6)
    return float(np.median(out))


def bench_robot(source: str, calls: int) -> list[tuple]:
    robot = afcontrol.load_robot(source)
    rng = np.random.default_rng(0)
    n = robot.nv
    q = robot.q_ref + rng.uniform(-0.1, 0.1, n)
    v, qd, vd, ad = rng.normal(size=n), q + 0.01, rng.normal(size=n), rng.normal(size=n)
    data = robot.model.createData()
    raw_rnea = median_us(lambda: pin.rnea(robot.model, data, q, v, ad), calls)
    raw_grav = median_us(lambda: pin.computeGeneralizedGravity(robot.model, data, q), calls)
    rows = []
    for name in REGISTRY:
        c = make_controller(name, robot, 1e-3)
        c.reset()
        step = median_us(lambda: c.compute(0.0, q, v, qd, vd, ad), calls)
        raw = raw_grav if name == "pd_gravity" else raw_rnea
        rows.append((robot.name, n, name, repr(c).split("(")[0], step, raw, step / raw))
    if n > 2:  # the opt-in coupled rule bases (n (2n - 1) groups per estimator instead of n)
        c = make_controller("adaptive_fuzzy", robot, 1e-3, layout="coupled")
        c.reset()
        step = median_us(lambda: c.compute(0.0, q, v, qd, vd, ad), calls)
        rows.append((robot.name, n, "adaptive_fuzzy[coupled]", "AdaptiveFuzzyController", step, raw_rnea,
                     step / raw_rnea))
    return rows


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--calls", type=int, default=20000)
    args = ap.parse_args(argv)
    print(f"{'robot':10s} {'n':>2s} {'controller':24s} {'step (us)':>10s} {'raw (us)':>9s} {'ratio':>6s}")
    for src in ("urdf/two_link.urdf", "panda"):
        for robot, n, name, _, step, raw, ratio in bench_robot(src, args.calls):
            print(f"{robot:10s} {n:2d} {name:24s} {step:10.2f} {raw:9.2f} {ratio:6.2f}")


if __name__ == "__main__":
    main()
