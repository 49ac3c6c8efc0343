"""Pack many small arrays into one float and one int buffer for a numba kernel.

Calling a numba function costs about 55 ns per array argument; a controller
step that needs twenty arrays would spend more on the call than on the
arithmetic. :class:`Workspace` lays every array out in one float64 buffer
(``ws``) and one int64 buffer (``iws``) whose header holds each piece's
(offset, d0, d1, d2). The kernel fetches pieces with :func:`f1`, :func:`f2`,
:func:`f3`, :func:`i1`, :func:`i2` (slot k = order of addition), and Python
keeps writable views of the same memory.
"""

from __future__ import annotations

import numba
import numpy as np


class Workspace:
    """Builder of the packed buffers.

    Usage: ``w = Workspace(); w.add_float("alpha", a); ...; w.build()``; then
    ``w.ws``, ``w.iws`` and ``w.view(name)``.
    """

    def __init__(self):
        self._floats: list[tuple[str, np.ndarray]] = []
        self._ints: list[tuple[str, np.ndarray]] = []
        self._views: dict[str, np.ndarray] = {}

    def add_float(self, name: str, value) -> int:
        """Add a float piece (up to 3-D); returns its slot."""
        self._floats.append((name, np.asarray(value, dtype=np.float64)))
        return len(self._floats) - 1

    def add_int(self, name: str, value) -> int:
        """Add an int piece (up to 2-D); returns its slot."""
        self._ints.append((name, np.asarray(value, dtype=np.int64)))
        return len(self._ints) - 1

    def build(self) -> "Workspace":
        nf, ni = len(self._floats), len(self._ints)
        header = 4 * (nf + ni)
        sizes_f = [a.size for _, a in self._floats]
        sizes_i = [a.size for _, a in self._ints]
        self.ws = np.zeros(max(1, sum(sizes_f)))
        self.iws = np.zeros(header + sum(sizes_i), dtype=np.int64)
        off = 0
        for k, (name, a) in enumerate(self._floats):
            dims = (list(a.shape) + [1, 1, 1])[:3] if a.ndim else [1, 1, 1]
            self.iws[4 * k: 4 * k + 4] = [off, *dims]
            self.ws[off:off + a.size] = a.ravel()
            self._views[name] = self.ws[off:off + a.size].reshape(a.shape)
            off += a.size
        off = header
        for k, (name, a) in enumerate(self._ints):
            slot = nf + k
            dims = (list(a.shape) + [1, 1, 1])[:3] if a.ndim else [1, 1, 1]
            self.iws[4 * slot: 4 * slot + 4] = [off, *dims]
            self.iws[off:off + a.size] = a.ravel()
            self._views[name] = self.iws[off:off + a.size].reshape(a.shape)
            off += a.size
        self.n_float_slots = nf
        return self

    def view(self, name: str) -> np.ndarray:
        """Writable view of a piece, with its original shape."""
        return self._views[name]


@numba.njit(cache=True, inline="always")
def f1(ws, iws, k):
    o = iws[4 * k]
    return ws[o:o + iws[4 * k + 1]]


@numba.njit(cache=True, inline="always")
def f2(ws, iws, k):
    o = iws[4 * k]
    d0 = iws[4 * k + 1]
    d1 = iws[4 * k + 2]
    return ws[o:o + d0 * d1].reshape((d0, d1))


@numba.njit(cache=True, inline="always")
def f3(ws, iws, k):
    o = iws[4 * k]
    d0 = iws[4 * k + 1]
    d1 = iws[4 * k + 2]
    d2 = iws[4 * k + 3]
    return ws[o:o + d0 * d1 * d2].reshape((d0, d1, d2))


@numba.njit(cache=True, inline="always")
def i1(iws, k):
    o = iws[4 * k]
    return iws[o:o + iws[4 * k + 1]]


@numba.njit(cache=True, inline="always")
def i2(iws, k):
    o = iws[4 * k]
    d0 = iws[4 * k + 1]
    d1 = iws[4 * k + 2]
    return iws[o:o + d0 * d1].reshape((d0, d1))
