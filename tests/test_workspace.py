"""The packed workspace of the numba kernels: named slots (checked) and borrowed views on the installed numba."""

from __future__ import annotations

import sys
from importlib.metadata import version

import numba
import numpy as np
from packaging.requirements import Requirement

from afcontrol.controllers import AdaptiveFuzzyController
from afcontrol.controllers import adaptive_fuzzy as afc
from afcontrol.controllers.workspace import Workspace, borrowed_view, f1, f2, f3, header, i1, i2, slot_numbers

from conftest import REPO, raises_exactly

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib


def test_installed_numba_is_inside_the_declared_range():
    deps = tomllib.loads((REPO / "pyproject.toml").read_text(encoding="utf-8"))["project"]["dependencies"]
    req = next(Requirement(d) for d in deps if Requirement(d).name == "numba")
    assert req.specifier.contains(version("numba")), (str(req.specifier), version("numba"))
    assert any(s.operator == "<" for s in req.specifier), "numba needs an upper bound: borrowed_view uses its internals"


@numba.njit
def _read(ws, k1, k2, k3, ki1, ki2):
    iws = header(ws)
    return f1(ws, iws, k1).copy(), f2(ws, iws, k2).copy(), f3(ws, iws, k3).copy(), i1(iws, ki1).copy(), \
        i2(iws, ki2).copy()


@numba.njit
def _write(ws, k):
    iws = header(ws)
    v = f2(ws, iws, k)
    v[1, 0] = 42.0


@numba.njit
def _view(buf, offset):
    return borrowed_view(buf, offset, (2, 3), np.float64).sum()


def test_borrowed_views_read_and_write_the_named_pieces():
    a, b, c = np.arange(3.0), np.arange(6.0).reshape(3, 2) + 10, np.arange(24.0).reshape(2, 3, 4) + 100
    m, g = np.array([7, 8]), np.array([[1, 2, 3], [4, 5, 6]])
    w = Workspace(("a", "b", "c"), ("m", "g"))
    # added out of the declared order: each piece still lands in the slot of its name
    assert [w.add_int("g", g), w.add_float("c", c), w.add_float("a", a), w.add_int("m", m), w.add_float("b", b)] \
        == [4, 2, 0, 3, 1]
    w.build()
    s = w.slots
    got = _read(w.ws, s["a"], s["b"], s["c"], s["m"], s["g"])
    for x, y in zip(got, (a, b, c, m, g)):
        np.testing.assert_array_equal(x, y)
    _write(w.ws, s["b"])
    assert w.view("b")[1, 0] == 42.0  # the kernel's view is the Python view's memory
    assert _view(np.arange(10.0), 2) == sum(range(2, 8))


def test_the_layout_is_checked():
    with raises_exactly(ValueError, "workspace layout names a piece twice: ['x']"):
        slot_numbers(("x", "y"), ("x",))
    w = Workspace(("x", "y"), ("k",))
    with raises_exactly(ValueError, "workspace: 'z' is not a declared float piece; declared: x, y"):
        w.add_float("z", 1.0)
    with raises_exactly(ValueError, "workspace: 'x' is not a declared int piece; declared: k"):
        w.add_int("x", 1)
    w.add_float("x", 1.0)
    with raises_exactly(ValueError, "workspace: float piece 'x' added twice"):
        w.add_float("x", 2.0)
    with raises_exactly(ValueError, "workspace: declared pieces never added: y, k"):
        w.build()


def test_adaptive_fuzzy_slot_constants_point_at_their_pieces(two_link):
    ctrl = AdaptiveFuzzyController(two_link, 1e-3, alpha=[30.0, 40.0], k_sl=[2.0, 3.0])
    assert list(afc._S) == list(afc.AFC_FLOATS + afc.AFC_INTS)
    assert (afc._ALPHA, afc._KSL, afc._TH1, afc._DIAG, afc._FLAGS, afc._SHARE_Q) == tuple(
        afc._S[k] for k in ("alpha", "k_sl", "theta1", "diag", "flags", "share_q"))
    ws = ctrl._ws
    iws = ws.view(np.int64)
    for name, slot in afc._S.items():
        off, d0, d1, d2 = iws[4 * slot: 4 * slot + 4]
        view = ctrl._w.view(name)
        assert view.size == d0 * d1 * d2, name
        base = ws if name in afc.AFC_FLOATS else iws
        assert np.shares_memory(view, base[off:off + view.size]), name
    np.testing.assert_array_equal(ctrl._w.view("k_sl"), [2.0, 3.0])
    np.testing.assert_array_equal(np.diag(ctrl._w.view("alpha")), [30.0, 40.0])
