"""Reference read from a CSV file of timed joint positions."""

from __future__ import annotations

import csv
import math
import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from afcontrol.errors import ConfigError, TrajectoryError
from afcontrol.kinds import Key
from afcontrol.trajectories._validation import as_joint_names
from afcontrol.trajectories.spline import END_CONDITIONS, Spline

#: Header prefix of a velocity column: ``qd_<joint>`` (rad/s).
VELOCITY_PREFIX = "qd_"


class CsvTrajectory(Spline):
    """Positions tabulated at strictly increasing times, interpolated smoothly.

    The file layout is a header row ``t,<joint 1>,...,<joint n>`` followed by
    one row per instant: time in s, then one position per joint in rad. The
    header names become :attr:`joint_names`. Velocity columns
    ``qd_<joint>`` (rad/s, for every joint or none, anywhere after ``t``) make
    the reference pass through those velocities too: a cubic Hermite spline
    (C¹), so the ends need not be at rest.

    Velocities and accelerations come from the same clamped spline as
    :class:`Spline` (``degree=3``: C², zero velocity at the first and last
    row; the first and last rows are held outside the table). An
    *interpolating* spline is used rather than a smoothing spline because a
    CSV reference is planned data (exported from a planner or a script), not
    a measurement: the tracked reference must pass exactly through the
    tabulated poses, and a smoothing spline would need a noise level that a
    reference file does not have. Filter noisy recorded data before writing it.
    The clamped ends mean the table should start and end at rest; give
    velocity columns or ``end="not-a-knot"`` (see :class:`Spline`) otherwise.

    Args:
        times: Row times, shape (K,), K >= 2, strictly increasing, s.
        positions: Joint positions, shape (K, n), rad.
        joint_names: n distinct names, one per column.
        path: The file the table was read from, if any (kept for metadata).
        end: ``"clamped"`` or ``"not-a-knot"`` (see :class:`Spline`).
        velocities: Joint velocities at the rows, shape (K, n), rad/s, or ``None``.

    Attributes:
        joint_names: The joint names, tuple of n str.
        path: The source file, or ``None`` for a table built from arrays.

    Raises:
        DimensionError: If the shapes or the number of names do not match.
        TrajectoryError: If a value is not finite or the times do not increase.
        ConfigError: If a joint name is empty or repeated.
    """

    kind = "csv"
    keys = {"file": Key("path"), "end_condition": Key("choice", "clamped", choices=END_CONDITIONS)}

    @classmethod
    def from_keys(cls, robot, file: Path, end_condition: str) -> "CsvTrajectory":
        """The CSV ``file`` (already resolved against the scenario's folder), checked against the robot's joint count."""
        traj = cls.from_file(file, end=end_condition)
        if traj.n != robot.nv:
            raise ConfigError(f"trajectory file {str(file)!r} has {traj.n} joint columns, the robot has {robot.nv}")
        return traj

    def __init__(
        self,
        times: ArrayLike,
        positions: ArrayLike,
        joint_names: Sequence[str],
        *,
        path: str | os.PathLike[str] | None = None,
        end: str = "clamped",
        velocities: ArrayLike | None = None,
    ) -> None:
        owner = type(self).__name__
        self._setup(owner, times, positions, 3, points_name="positions", end=end, velocities=velocities)
        self.joint_names = as_joint_names(joint_names, self.n, owner)
        self.path = None if path is None else Path(path)

    @property
    def positions(self) -> np.ndarray:
        """The tabulated positions, shape (K, n), rad (read-only)."""
        return self._points

    @classmethod
    def from_file(cls, path: str | os.PathLike[str], *, end: str = "clamped") -> CsvTrajectory:
        """Read a trajectory CSV (comma separated, UTF-8, header row first).

        Blank lines are skipped. Row numbers in messages are line numbers in
        the file, the header being row 1.

        Args:
            path: The CSV file.
            end: End condition without velocity columns (see :class:`Spline`).

        Returns:
            The interpolated trajectory, with ``path`` and ``joint_names`` set.

        Raises:
            TrajectoryError: If the file is missing or unreadable, the header
                is missing (first row not starting with ``t``), a row has the
                wrong number of cells, a cell is not a finite number, the times
                do not strictly increase or there are fewer than 2 data rows.
                The message names the file and, where it applies, the row and
                column, e.g. ``"trajectory CSV 'ref.csv', row 3, column 'q2':
                'abc' is not a number"``.
        """
        source = Path(path)
        where = f"trajectory CSV '{source}'"
        try:
            with source.open(newline="", encoding="utf-8-sig") as handle:
                reader = csv.reader(handle)
                rows = [(reader.line_num, row) for row in reader]
        except FileNotFoundError:
            raise TrajectoryError(f"{where}: file not found") from None
        except (OSError, UnicodeDecodeError, csv.Error) as error:
            raise TrajectoryError(f"{where}: cannot be read ({error})") from None
        rows = [(number, row) for number, row in rows if any(cell.strip() for cell in row)]
        if not rows:
            raise TrajectoryError(
                f"{where}: file is empty, expected a header row 't,<joint names>'"
            )

        header_number, header = rows[0]
        header = [cell.strip() for cell in header]
        if header[0] != "t":
            raise TrajectoryError(
                f"{where}, row {header_number}: expected a header row starting with 't' "
                f"(e.g. 't,joint1,joint2'), got {','.join(header)!r}"
            )
        names = header[1:]
        if not names:
            raise TrajectoryError(
                f"{where}, row {header_number}: the header names no joint column after 't'"
            )
        for column, name in enumerate(names, start=2):
            if not name:
                raise TrajectoryError(
                    f"{where}, row {header_number}: column {column} has an empty name"
                )
        for column, name in enumerate(names, start=2):
            if names.index(name) + 2 != column:
                raise TrajectoryError(
                    f"{where}, row {header_number}: joint name {name!r} appears more than once"
                )

        data = rows[1:]
        if len(data) < 2:
            raise TrajectoryError(
                f"{where}: needs at least 2 data rows after the header, got {len(data)}"
            )
        table = np.empty((len(data), len(header)))
        for k, (number, row) in enumerate(data):
            if len(row) != len(header):
                raise TrajectoryError(
                    f"{where}, row {number}: expected {len(header)} cells "
                    f"(t and {len(names)} joints), got {len(row)}"
                )
            for column, (label, cell) in enumerate(zip(header, row)):
                try:
                    value = float(cell)
                except ValueError:
                    raise TrajectoryError(
                        f"{where}, row {number}, column {label!r}: {cell.strip()!r} is not a number"
                    ) from None
                if not math.isfinite(value):
                    raise TrajectoryError(
                        f"{where}, row {number}, column {label!r}: {cell.strip()!r} is not finite"
                    )
                table[k, column] = value
            if k > 0 and table[k, 0] <= table[k - 1, 0]:
                raise TrajectoryError(
                    f"{where}, row {number}: time {float(table[k, 0])!r} s is not greater than "
                    f"{float(table[k - 1, 0])!r} s on row {data[k - 1][0]}"
                )
        speed = [k for k, name in enumerate(names) if name.startswith(VELOCITY_PREFIX)]
        if not speed:
            return cls(table[:, 0], table[:, 1:], names, path=source, end=end)
        joints = [name for name in names if not name.startswith(VELOCITY_PREFIX)]
        for k in speed:
            if names[k][len(VELOCITY_PREFIX):] not in joints:
                raise TrajectoryError(f"{where}, row {header_number}: velocity column {names[k]!r} names no "
                                      f"position column (joints: {', '.join(joints)})")
        missing = [j for j in joints if VELOCITY_PREFIX + j not in names]
        if missing:
            raise TrajectoryError(f"{where}, row {header_number}: velocity columns must be given for every joint "
                                  f"or none; missing {VELOCITY_PREFIX + missing[0]!r}")
        if end != "clamped":
            raise TrajectoryError(f"{where}: velocity columns fix the end velocities; end = {end!r} does not apply")
        q = table[:, [1 + names.index(j) for j in joints]]
        v = table[:, [1 + names.index(VELOCITY_PREFIX + j) for j in joints]]
        return cls(table[:, 0], q, joints, path=source, velocities=v)

    def to_file(self, path: str | os.PathLike[str]) -> None:
        """Write the table in the layout :meth:`from_file` reads (exact float round trip).

        Args:
            path: Destination CSV file; overwritten.
        """
        with Path(path).open("w", newline="", encoding="utf-8") as handle:
            writer = csv.writer(handle)
            vel = [] if self.velocities is None else [VELOCITY_PREFIX + j for j in self.joint_names]
            writer.writerow(["t", *self.joint_names, *vel])
            speeds = self.velocities if self.velocities is not None else np.zeros((self.times.shape[0], 0))
            for t, row, vrow in zip(self.times, self._points, speeds):
                writer.writerow([repr(float(t)), *(repr(float(q)) for q in row), *(repr(float(v)) for v in vrow)])

    def to_dict(self) -> dict[str, Any]:
        """Return ``{"kind": "csv", "path", "joint_names", "times", "positions", ...}``."""
        return {
            "kind": "csv",
            "n": self.n,
            "path": None if self.path is None else str(self.path),
            "joint_names": list(self.joint_names),
            "degree": self.degree,
            "end": self.end,
            "times": self.times.tolist(),
            "positions": self._points.tolist(),
            **({} if self.velocities is None else {"velocities": self.velocities.tolist()}),
        }

    def __repr__(self) -> str:
        source = "arrays" if self.path is None else repr(str(self.path))
        return (
            f"CsvTrajectory({source}, joints={list(self.joint_names)}, {self.times.shape[0]} rows, "
            f"t in [{self.times[0]:g}, {self.times[-1]:g}] s)"
        )
