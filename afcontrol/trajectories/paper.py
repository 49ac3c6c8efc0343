"""The reference trajectory of the paper's section 4."""

from __future__ import annotations

from typing import Any

import numpy as np

from afcontrol.trajectories.sinusoid import Sinusoid


class PaperTrajectory(Sinusoid):
    """q_d1 = sin t, q_d2 = 2 sin t (section 4, two-link arm), n = 2.

    Hence q̇_d = [cos t, 2 cos t] and q̈_d = [−sin t, −2 sin t], in rad, rad/s
    and rad/s². It is ``Sinusoid(amplitude=[1, 2], frequency=1/(2π))``; the
    angular frequency 2π f evaluates to exactly 1.0 in floating point.
    """

    kind = "paper"
    keys = {}
    joints = 2

    def __init__(self) -> None:
        super().__init__(amplitude=[1.0, 2.0], frequency=1.0 / (2.0 * np.pi))

    def to_dict(self) -> dict[str, Any]:
        """Return ``{"kind": "paper", ...}`` with the equivalent sinusoid parameters."""
        return {**super().to_dict(), "kind": "paper"}

    def __repr__(self) -> str:
        return "PaperTrajectory()"
