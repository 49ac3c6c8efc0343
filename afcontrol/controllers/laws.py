"""The compiled laws: one numba entry point, :func:`apply_law`, that runs any registered controller's law.

Each registered controller class names its law (``law``, a numba function
``law(qc, qdc, v, vd, ad, ws)``, see :mod:`afcontrol.controllers.kernels`).
:data:`LAWS` lists them; a law's code is its position there. The batch's
compiled step (:mod:`afcontrol.simulation.fused`) calls ``apply_law(code, ...)``
on each member's workspace, so one compiled step serves every law. A
controller whose law is not listed (a plugin written in Python) runs on the
single simulator's Python loop only.
"""

from __future__ import annotations

import numba

from afcontrol.controllers.adaptive_fuzzy import afc_step
from afcontrol.controllers.kernels import computed_torque_law, pd_gravity_law, robust_law
from afcontrol.controllers.slotine_kernels import slotine_li_step

#: The compiled laws; the code of a law is its index.
LAWS = (afc_step, robust_law, computed_torque_law, pd_gravity_law, slotine_li_step)
_AFC, _ROBUST, _CT, _PD, _SL = range(len(LAWS))


def law_code(controller) -> int:
    """The code of a controller's (or controller class's) compiled law in :func:`apply_law`, or -1 if it has none."""
    cls = controller if isinstance(controller, type) else type(controller)
    law = getattr(cls, "law", None)
    for code, f in enumerate(LAWS):
        if law is f:
            return code
    return -1


@numba.njit(cache=True, nogil=True)
def apply_law(code, qc, qdc, v, vd, ad, ws):  # pragma: no cover - compiled
    """Run law ``code`` of :data:`LAWS` on the workspace ``ws`` (writes its diagnostics and drive)."""
    if code == _AFC:
        afc_step(qc, qdc, v, vd, ad, ws)
    elif code == _ROBUST:
        robust_law(qc, qdc, v, vd, ad, ws)
    elif code == _CT:
        computed_torque_law(qc, qdc, v, vd, ad, ws)
    elif code == _SL:
        slotine_li_step(qc, qdc, v, vd, ad, ws)
    else:
        pd_gravity_law(qc, qdc, v, vd, ad, ws)
