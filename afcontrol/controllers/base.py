"""The controller interface every controller implements.

A controller is built from the NOMINAL robot model only (it cannot reach the
plant) and the control period dt. Each call ``compute(t, q, v, q_d, v_d, a_d)``
returns the joint torque τ (nv,) in N·m. Its diagnostics are a flat float
buffer ``diag`` refreshed by every call, with a layout ``diag_layout`` mapping
names to (offset, shape), so a simulator can log all of them with one copy.
That layout is declared once per class (:class:`DiagLayout`, the class
attribute ``DIAG``); the controller's kernel takes its offsets from the same
declaration.

A registered controller's law is one numba function over its packed workspace
(:mod:`afcontrol.controllers.laws`), called by the controller's ``compute`` for a
single run and by the compiled step of :mod:`afcontrol.simulation.fused` for batches.
"""

from __future__ import annotations

import numbers
from abc import ABC, abstractmethod
from typing import ClassVar

import numpy as np

from afcontrol.errors import GainError


class DiagLayout:
    """The names and shapes of a controller's diagnostics, in order: n-vectors first, then scalars.

    Vector k (0-based) occupies ``diag[k n : (k + 1) n]``, scalar j ``diag[V n + j]`` (V vectors);
    :meth:`offset` gives (a, b) with offset = a·n + b, which numba kernels take as constants.
    """

    def __init__(self, vectors: tuple[str, ...], scalars: tuple[str, ...] = ()):
        self.vectors, self.scalars = tuple(vectors), tuple(scalars)
        if len(set(self.vectors + self.scalars)) != len(self.vectors) + len(self.scalars):
            raise ValueError(f"diagnostic names must be unique, got {self.vectors + self.scalars}")

    def offset(self, name: str) -> tuple[int, int]:
        """(a, b): the entry ``name`` starts at a·n + b in ``diag``."""
        if name in self.vectors:
            return self.vectors.index(name), 0
        return len(self.vectors), self.scalars.index(name)

    def size(self, n: int) -> int:
        """Length of ``diag`` for n joints."""
        return len(self.vectors) * n + len(self.scalars)

    def entries(self, n: int) -> dict[str, tuple[int, ...]]:
        """{name: shape} in order, for n joints."""
        return {**{k: (n,) for k in self.vectors}, **{k: () for k in self.scalars}}

    def __repr__(self) -> str:
        return f"DiagLayout({self.vectors}, {self.scalars})"


class Controller(ABC):
    """Base class of all controllers.

    Attributes:
        name: Registry name (class attribute).
        robot: The nominal :class:`~afcontrol.model.RobotModel`.
        dt: Control period (s).
        diag: Latest diagnostics, flat (D,) float array.
        diag_layout: ``{name: (offset, shape)}`` into ``diag``, from the class's ``DIAG``.
    """

    name: ClassVar[str] = ""
    #: The tuned preset (``preset = "tuned"``), or None: a function of plain values
    #: ``tune(robot, trajectory, timing, **inputs)`` returning an object with ``params`` (constructor keywords)
    #: and ``explain()``. Its keyword names say which inputs it takes (see
    #: :func:`afcontrol.scenario.design.tuned_settings`).
    tune: ClassVar = None
    #: Keys of a scenario's [controller.params] that only the tuned preset reads (not constructor keywords).
    tuning_keys: ClassVar[tuple[str, ...]] = ()
    #: The diagnostics' layout, declared once (a plugin may instead call ``_set_layout`` with its own entries).
    DIAG: ClassVar[DiagLayout] = DiagLayout(())

    def __init__(self, robot, dt: float):
        if not (isinstance(dt, numbers.Real) and not isinstance(dt, bool) and np.isfinite(dt) and dt > 0):
            raise GainError(f"{type(self).__name__}: control period dt must be positive and finite (s), got {dt!r}")
        self.robot = robot
        self.dt = float(dt)
        self.n = robot.nv
        self._data = robot.model.createData()  # the controller's own scratch data
        self.tau = np.zeros(self.n)
        self.diag_layout: dict[str, tuple[int, tuple[int, ...]]] = {}
        self.diag = np.zeros(0)
        self._e = np.zeros(self.n)
        self._qc = np.zeros(self.n)
        self._qdc = np.zeros(self.n)

    def _set_layout(self, entries: dict[str, tuple[int, ...]] | None = None) -> None:
        """Lay out ``diag`` from ``entries`` ({name: shape}), by default the class's ``DIAG`` for n joints."""
        if entries is None:
            entries = self.DIAG.entries(self.n)
        off, layout = 0, {}
        for key, shape in entries.items():
            layout[key] = (off, shape)
            off += int(np.prod(shape)) if shape else 1
        self.diag_layout = layout
        self.diag = np.zeros(off)

    def diagnostic(self, key: str) -> np.ndarray:
        """A view of one diagnostic in ``diag``."""
        off, shape = self.diag_layout[key]
        size = int(np.prod(shape)) if shape else 1
        return self.diag[off:off + size].reshape(shape)

    @property
    def diagnostics(self) -> dict[str, np.ndarray]:
        """Copies of the latest diagnostics by name."""
        return {k: self.diagnostic(k).copy() for k in self.diag_layout}

    def _coords(self, q, q_d):
        """Joint coordinates of q and of q_d such that qc − qdc = e = q ⊖ q_d (both (nv,))."""
        r = self.robot
        if r.is_vector_space:
            return q, q_d
        import pinocchio as pin

        self._e[:] = pin.difference(r.model, q_d, q)
        self._qc[:] = r.coordinates(q)
        np.subtract(self._qc, self._e, out=self._qdc)
        return self._qc, self._qdc

    @classmethod
    def check_batch(cls, controllers) -> None:
        """Refuse members of this class that cannot share one batch (beyond their workspace layout); nothing here."""

    @abstractmethod
    def reset(self) -> None:
        """Forget any internal state (adaptive weights, previous velocity)."""

    @abstractmethod
    def compute(self, t: float, q, v, q_d, v_d, a_d) -> np.ndarray:
        """Torque τ (nv,), N·m, for measured q (nq,), v (nv,) and reference q_d (nq,), v_d, a_d (nv,).

        Returns an internal buffer, overwritten by the next call: copy it to keep it.
        """

    @abstractmethod
    def params(self) -> dict:
        """Parameters as JSON-able data."""

    def __repr__(self) -> str:
        p = ", ".join(f"{k}={v!r}" for k, v in self.params().items() if not isinstance(v, list) or len(v) <= 4)
        return f"{type(self).__name__}({p})"
