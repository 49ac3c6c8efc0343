"""Shared fixtures: the paper's two-link arm, the Panda, the continuous double pendulum.

The models are session-scoped: loading the Panda takes about 0.5 s. Tests must
not mutate them (the plant tests check that nothing does).
"""

from __future__ import annotations

import importlib.util
import os
import re
import time
from functools import lru_cache
from pathlib import Path

import numpy as np
import pytest

from afcontrol import load_robot

REPO = Path(__file__).resolve().parents[1]
TWO_LINK_URDF = REPO / "urdf" / "two_link.urdf"

#: Seconds the calibration loop takes on one idle core of the reference machine (2 cores, 2026).
CALIBRATION_SECONDS = 0.03
#: Largest factor :func:`slowness` returns (a limit must still end a hung test).
MAX_SLOWNESS = 20.0


def _calibration_loop() -> float:
    """Wall seconds of a fixed pure-Python workload (best of 3)."""
    best = float("inf")
    for _ in range(3):
        start = time.perf_counter()
        acc = 0
        for k in range(200_000):
            acc += k * k % 7
        best = min(best, time.perf_counter() - start)
    return best


@lru_cache(maxsize=None)
def _measured_slowness() -> float:
    return _calibration_loop() / CALIBRATION_SECONDS


def slowness() -> float:
    """How many times slower than an idle reference machine this one runs now (>= 1, at most MAX_SLOWNESS).

    ``$AFCONTROL_TIME_FACTOR`` (a number >= 1) sets it; otherwise it is the
    largest of: a small CPU calibration loop's time over its reference time
    (measured once per session), and the 1-minute load average per core
    (read at each call, so a machine that gets busy later is seen).
    """
    given = os.environ.get("AFCONTROL_TIME_FACTOR")
    if given:
        return min(max(float(given), 1.0), MAX_SLOWNESS)
    try:
        load = os.getloadavg()[0] / (os.cpu_count() or 1)
    except OSError:
        load = 1.0
    return min(max(1.0, _measured_slowness(), load), MAX_SLOWNESS)


def margin(seconds: float) -> float:
    """A time limit of ``seconds`` on an idle machine, scaled by :func:`slowness` for this one.

    Every test that waits on a browser, a server, a child process or a kill uses it.
    """
    return seconds * slowness()


@pytest.fixture(scope="session")
def two_link():
    """The paper's arm (section 4): point masses m1 = m2 = 1 kg at the tips of links l1 = l2 = 1 m."""
    return load_robot(TWO_LINK_URDF)


@pytest.fixture(scope="session")
def panda():
    """Franka Panda, 7 arm joints (fingers locked)."""
    return load_robot("panda")


@pytest.fixture(scope="session")
def pendulum_continuous():
    """example-robot-data's double pendulum with continuous joints (nq = 4, nv = 2)."""
    return load_robot("double_pendulum_continuous")


@pytest.fixture(params=["two_link", "panda"])
def robot(request):
    """Each of the two arms in turn."""
    return request.getfixturevalue(request.param)


def load_script(name: str):
    """The module of ``scripts/<name>.py`` (scripts are not a package), executed once per call."""
    spec = importlib.util.spec_from_file_location(name, REPO / "scripts" / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def raises_exactly(exc_type, message: str):
    """``pytest.raises`` that demands the whole message, word for word."""
    return pytest.raises(exc_type, match="^" + re.escape(message) + "$")


def random_state(robot, rng: np.random.Generator, spread: float = 0.5):
    """A configuration (nq,) near the reference pose and a velocity (nv,) in [-2, 2] rad/s."""
    coords = robot.coordinates(robot.q_ref) + rng.uniform(-spread, spread, robot.nv)
    return robot.configuration(coords), rng.uniform(-2.0, 2.0, robot.nv)
