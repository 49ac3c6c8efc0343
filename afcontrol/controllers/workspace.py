"""Pack many small arrays into one buffer for a numba kernel.

Calling a numba function costs about 60-80 ns per array argument; a
controller step that needs twenty arrays would spend more on the call than on
the arithmetic. :class:`Workspace` lays every array out in ONE 8-byte-word
buffer, seen as float64 (``ws``) and as int64 (``iws``, the same memory),
whose header holds each piece's (offset, d0, d1, d2) in words. The kernel
takes ``ws`` alone, gets ``iws = header(ws)``, and fetches pieces
with :func:`f1`, :func:`f2`, :func:`f3` (float) and :func:`i1`, :func:`i2`
(int) by slot; Python keeps writable views of the same memory.

Slots are named: a kernel's module declares its layout once, the float
pieces' names then the int pieces', and takes its slot constants from
:func:`slot_numbers`; :class:`Workspace` built with that layout places each
piece by name and refuses a missing, repeated or undeclared piece, so a slot
constant always points at the piece of its name, whatever the order of the
``add_float`` calls.

The pieces are :func:`borrowed_view` s of the buffer, not slices and
reshapes of it, which would each cost an atomic reference count (see there).
"""

from __future__ import annotations

from collections.abc import Sequence

import numba
import numpy as np
from numba import types
from numba.core import cgutils
from numba.extending import intrinsic
from numba.np.arrayobj import make_array, populate_array


def slot_numbers(floats: Sequence[str], ints: Sequence[str]) -> dict[str, int]:
    """Slot of each named piece: the float pieces in the declared order, then the int pieces."""
    names = list(floats) + list(ints)
    if len(set(names)) != len(names):
        raise ValueError(f"workspace layout names a piece twice: {sorted(n for n in set(names) if names.count(n) > 1)}")
    return {name: k for k, name in enumerate(names)}


class Workspace:
    """Builder of the packed buffer, for a declared layout.

    Usage: ``w = Workspace(FLOATS, INTS); w.add_float("alpha", a); ...; w.build()``;
    then ``w.ws`` (pass it to the kernel), ``w.iws`` and ``w.view(name)``. The
    slot of a piece is ``slot_numbers(FLOATS, INTS)[name]``.

    Args:
        floats: Names of the float pieces, in slot order.
        ints: Names of the int pieces, in slot order (after the float pieces).
    """

    def __init__(self, floats: Sequence[str], ints: Sequence[str] = ()):
        self.slots = slot_numbers(floats, ints)
        self._float_names, self._int_names = tuple(floats), tuple(ints)
        self._floats: dict[str, np.ndarray] = {}
        self._ints: dict[str, np.ndarray] = {}
        self._views: dict[str, np.ndarray] = {}

    def _add(self, name: str, value, kind: str) -> int:
        declared, store = ((self._float_names, self._floats) if kind == "float" else (self._int_names, self._ints))
        if name not in declared:
            raise ValueError(f"workspace: {name!r} is not a declared {kind} piece; declared: {', '.join(declared)}")
        if name in store:
            raise ValueError(f"workspace: {kind} piece {name!r} added twice")
        store[name] = np.asarray(value, dtype=np.float64 if kind == "float" else np.int64)
        return self.slots[name]

    def add_float(self, name: str, value) -> int:
        """Add the float piece ``name`` (up to 3-D); returns its slot."""
        return self._add(name, value, "float")

    def add_int(self, name: str, value) -> int:
        """Add the int piece ``name`` (up to 2-D); returns its slot."""
        return self._add(name, value, "int")

    def build(self) -> "Workspace":
        """Allocate the buffer and copy every piece in: header, float pieces, int pieces, in slot order."""
        missing = [n for n in self._float_names + self._int_names if n not in self._floats and n not in self._ints]
        if missing:
            raise ValueError(f"workspace: declared pieces never added: {', '.join(missing)}")
        nf, ni = len(self._float_names), len(self._int_names)
        pieces = [(self.slots[name], name, self._floats[name], np.float64) for name in self._float_names]
        pieces += [(self.slots[name], name, self._ints[name], np.int64) for name in self._int_names]
        self.iws = np.zeros(4 * (nf + ni) + sum(a.size for _, _, a, _ in pieces), dtype=np.int64)
        self.ws = self.iws.view(np.float64)
        off = 4 * (nf + ni)
        for slot, name, a, dtype in pieces:
            dims = (list(a.shape) + [1, 1, 1])[:3] if a.ndim else [1, 1, 1]
            self.iws[4 * slot: 4 * slot + 4] = [off, *dims]
            buf = self.ws if dtype is np.float64 else self.iws
            buf[off:off + a.size] = a.ravel()
            self._views[name] = buf[off:off + a.size].reshape(a.shape)
            off += a.size
        self.n_float_slots = nf
        return self

    def view(self, name: str) -> np.ndarray:
        """Writable view of a piece, with its original shape."""
        return self._views[name]


@intrinsic
def borrowed_view(typingctx, buf, offset, shape, dtype):
    """The words ``buf[offset : offset + prod(shape)]`` as a C-contiguous ``shape`` array of ``dtype``.

    For numba code only. ``buf`` is a 1-D C-contiguous array of 8-byte words, ``dtype`` an 8-byte
    numba/numpy scalar type (float64 or int64). The view holds NO reference
    to ``buf`` (its meminfo is null): it is valid while ``buf`` is, i.e. inside
    the kernel that received ``buf``, and must not be returned or stored. In
    exchange it costs nothing: numba's slices and reshapes of ``buf`` would
    each take an atomic reference count (and reshape a C helper call), about
    a third of the adaptive fuzzy step on the 2-link arm. No bounds check.
    """
    if not (isinstance(buf, types.Array) and buf.ndim == 1 and buf.layout == "C" and buf.dtype.bitwidth == 64
            and isinstance(offset, types.Integer) and isinstance(shape, types.UniTuple)
            and isinstance(shape.dtype, types.Integer) and isinstance(dtype, types.NumberClass)
            and dtype.instance_type.bitwidth == 64):
        return None
    nd = shape.count
    retty = types.Array(dtype.instance_type, nd, "C")

    def codegen(context, builder, sig, args):
        src = make_array(sig.args[0])(context, builder, args[0])
        out = make_array(sig.return_type)(context, builder)
        start = builder.gep(src.data, [context.cast(builder, args[1], sig.args[1], types.intp)])
        dims = [context.cast(builder, d, sig.args[2].dtype, types.intp)
                for d in cgutils.unpack_tuple(builder, args[2], nd)]
        strides = [src.itemsize]  # C order: the last axis moves by one word
        for d in dims[:0:-1]:
            strides.insert(0, builder.mul(strides[0], d))
        populate_array(out, data=builder.bitcast(start, out.data.type), shape=dims, strides=strides,
                       itemsize=src.itemsize, meminfo=None, parent=None)
        return out._getvalue()

    return retty(buf, offset, shape, dtype), codegen


@numba.njit(cache=True, inline="always")
def header(ws):
    """The whole buffer as int64 words (the header and the int pieces), a borrowed view."""
    return borrowed_view(ws, 0, (ws.shape[0],), np.int64)


@numba.njit(cache=True, inline="always")
def f1(ws, iws, k):
    return borrowed_view(ws, iws[4 * k], (iws[4 * k + 1],), np.float64)


@numba.njit(cache=True, inline="always")
def f2(ws, iws, k):
    return borrowed_view(ws, iws[4 * k], (iws[4 * k + 1], iws[4 * k + 2]), np.float64)


@numba.njit(cache=True, inline="always")
def f3(ws, iws, k):
    return borrowed_view(ws, iws[4 * k], (iws[4 * k + 1], iws[4 * k + 2], iws[4 * k + 3]), np.float64)


@numba.njit(cache=True, inline="always")
def i1(iws, k):
    return borrowed_view(iws, iws[4 * k], (iws[4 * k + 1],), np.int64)


@numba.njit(cache=True, inline="always")
def i2(iws, k):
    return borrowed_view(iws, iws[4 * k], (iws[4 * k + 1], iws[4 * k + 2]), np.int64)
