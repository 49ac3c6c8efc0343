"""Text summary of a robot model (used by ``afcontrol inspect``)."""

from __future__ import annotations

import numpy as np


def _fmt(x: float) -> str:
    if np.isinf(x):
        return "inf" if x > 0 else "-inf"
    return f"{x:.3f}"


def summary_text(robot) -> str:
    """Describe joints, limits, masses and meshes of a :class:`~afcontrol.model.RobotModel`."""
    lines = [f"robot: {robot.name}", f"source: {robot.origin}",
             f"controlled joints: {robot.nv} (nq = {robot.nq}, nv = {robot.nv})"]
    if robot.locked:
        locked = ", ".join(f"{k} = {v:.4g}" for k, v in robot.locked.items())
        lines.append(f"locked joints: {locked}")
    lines.append(f"{'joint':28s} {'type':22s} {'lower':>9s} {'upper':>9s} {'vel':>8s} {'effort':>8s} {'mass kg':>8s}")
    masses = robot.link_masses()
    for j in robot.joints:
        kind = j.type + (" (continuous)" if j.continuous else "")
        lines.append(f"{j.name:28s} {kind:22s} {_fmt(j.lower):>9s} {_fmt(j.upper):>9s} "
                     f"{_fmt(j.velocity):>8s} {_fmt(j.effort):>8s} {masses[j.name]:8.3f}")
    if robot.mimic:
        lines.append(f"mimic joints (not controlled, each moves with its leader): {len(robot.mimic)}")
        for m in robot.mimic:
            lines.append(f"  {m.name:26s} {m.kind:10s} {m.law:34s} limits [{_fmt(m.lower)}, {_fmt(m.upper)}] "
                         f"mass {masses[m.name]:.3f} kg")
    lines.append(f"total moving mass: {robot.total_mass:.3f} kg")
    g = robot.model.gravity.linear
    lines.append(f"gravity: [{g[0]:.3g}, {g[1]:.3g}, {g[2]:.3g}] m/s^2")
    nvis = 0 if robot.visual_model is None else robot.visual_model.ngeoms
    lines.append(f"visual meshes: {'yes' if robot.has_visual_meshes else 'no (simple geometry only)'}, "
                 f"{nvis} visual geometries")
    if robot.missing_meshes:
        lines.append(f"missing meshes: {len(robot.missing_meshes)} ({', '.join(m for m, _ in robot.missing_meshes)})")
    if robot.rejected_meshes:
        lines.append(f"refused mesh files (not meshes): {len(robot.rejected_meshes)} "
                     f"({', '.join(f'{m} {why}' for m, why in robot.rejected_meshes)})")
    return "\n".join(lines)
