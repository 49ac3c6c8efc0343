"""Do two Pinocchio models have the same joints? (names, types, axes, tree)

Used where a second model stands for the same arm, e.g. a true plant read
from its own (identified) URDF: its masses, inertias and placements may
differ from the nominal model's, its joints may not.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from afcontrol.model.mimic import mimic_pairs


def joint_axis(model: pin.Model, jid: int) -> tuple[float, float, float]:
    """The unit axis of a 1-DoF joint in its own frame (revolute or prismatic)."""
    jm = model.joints[jid]
    short = jm.shortname()
    for letter, axis in (("X", (1.0, 0.0, 0.0)), ("Y", (0.0, 1.0, 0.0)), ("Z", (0.0, 0.0, 1.0))):
        if short.endswith(letter) and "Unaligned" not in short:
            return axis
    extracted = jm.extract()
    if hasattr(extracted, "axis"):
        return tuple(float(x) for x in np.asarray(extracted.axis, float))
    return (float("nan"),) * 3


def _kind(short: str) -> str:
    if short == "JointModelMimic":
        return "mimic"
    if "UB" in short:
        return "continuous"
    return "prismatic" if short.startswith("JointModelP") else "revolute"


def joint_mismatch(model: pin.Model, other: pin.Model) -> str:
    """The first way ``other``'s joints differ from ``model``'s, or ``""`` when they agree.

    Compared in order: the number of joints, then joint by joint its name, its
    kind (revolute, continuous, prismatic, mimic), its axis (to 1e-9; for a
    mimic joint its leader, multiplier and offset instead) and its parent
    joint. Messages read e.g. ``"joint 2 is named 'elbow', expected 'joint2'"``.
    """
    n, m = model.njoints - 1, other.njoints - 1
    if n != m:
        return f"it has {m} movable joints, expected {n} ({', '.join(model.names[1:])})"
    for j in range(1, n + 1):
        name, got = model.names[j], other.names[j]
        if name != got:
            return f"joint {j} is named {got!r}, expected {name!r}"
        a, b = _kind(model.joints[j].shortname()), _kind(other.joints[j].shortname())
        if a != b:
            return f"joint {name!r} is {b}, expected {a}"
        if a == "mimic":
            law = {f: (model.names[lead], k, c) for f, lead, k, c in mimic_pairs(model)}[j]
            got = {f: (other.names[lead], k, c) for f, lead, k, c in mimic_pairs(other)}[j]
            if law[0] != got[0] or not np.allclose(law[1:], got[1:], rtol=0.0, atol=1e-12):
                return (f"joint {name!r} mimics {got[0]!r} with multiplier {got[1]:g} and offset {got[2]:g}, "
                        f"expected {law[0]!r}, {law[1]:g} and {law[2]:g}")
        else:
            ax, bx = np.asarray(joint_axis(model, j)), np.asarray(joint_axis(other, j))
            if not np.allclose(ax, bx, rtol=0.0, atol=1e-9):
                return f"joint {name!r} has axis {bx.tolist()}, expected {ax.tolist()}"
        pa, pb = model.names[model.parents[j]], other.names[other.parents[j]]
        if pa != pb:
            return f"joint {name!r} hangs from {pb!r}, expected {pa!r}"
    return ""
