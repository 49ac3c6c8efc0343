"""Shared fixtures: the paper's two-link arm, the Panda, the continuous double pendulum.

The models are session-scoped: loading the Panda takes about 0.5 s. Tests must
not mutate them (the plant tests check that nothing does).
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

from afcontrol import load_robot

REPO = Path(__file__).resolve().parents[1]
TWO_LINK_URDF = REPO / "urdf" / "two_link.urdf"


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


def raises_exactly(exc_type, message: str):
    """``pytest.raises`` that demands the whole message, word for word."""
    return pytest.raises(exc_type, match="^" + re.escape(message) + "$")


def random_state(robot, rng: np.random.Generator, spread: float = 0.5):
    """A configuration (nq,) near the reference pose and a velocity (nv,) in [-2, 2] rad/s."""
    coords = robot.coordinates(robot.q_ref) + rng.uniform(-spread, spread, robot.nv)
    return robot.configuration(coords), rng.uniform(-2.0, 2.0, robot.nv)
