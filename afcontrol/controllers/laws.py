"""The compiled laws of the registered controllers, listed: :data:`LAWS`, and a law's code, :func:`law_code`.

Each registered controller class names its law (``law``, a numba function
``law(qc, qdc, v, vd, ad, ws)``, see :mod:`afcontrol.controllers.kernels`).
:data:`LAWS` lists them; a law's code is its position there. The batch's
compiled step (:mod:`afcontrol.simulation.fused`) takes the law as a function
value and calls it on each member's workspace, so one compiled step serves
every law (and a batch compiles only its own law). A controller whose law is
not listed (a plugin written in Python) runs on the single simulator's Python
loop only.
"""

from __future__ import annotations

import numba

from afcontrol.controllers.adaptive_fuzzy import afc_step
from afcontrol.controllers.kernels import computed_torque_law, pd_gravity_law, robust_law
from afcontrol.controllers.slotine_kernels import slotine_li_step

#: The compiled laws; the code of a law is its index.
LAWS = (afc_step, robust_law, computed_torque_law, pd_gravity_law, slotine_li_step)


def law_code(controller) -> int:
    """The code of a controller's (or controller class's) compiled law (its index in :data:`LAWS`), or -1 if none."""
    cls = controller if isinstance(controller, type) else type(controller)
    law = getattr(cls, "law", None)
    for code, f in enumerate(LAWS):
        if law is f:
            return code
    return -1


@numba.njit(cache=True, nogil=True, inline="always")
def law_rows(law, Q, V, ref, WS, layout, active, DIAG, U, W, C):  # pragma: no cover - compiled
    """``law`` (one of :data:`LAWS`, a function value) on every active member's workspace row WS[b], then its
    diagnostics and drive copied out.

    Q, V (B, n): the state the law sees; ref (3, n): q_d, q̇_d, q̈_d; layout: [offset of diag, D, offset of
    drive] in a row; active (B,): members still running; DIAG (B, D), U, W, C (B, n): the outputs.
    """
    d0, D, o = layout[0], layout[1], layout[2]
    B, n = Q.shape
    for b in range(B):
        if not active[b]:
            continue
        ws = WS[b]
        law(Q[b], ref[0], V[b], ref[1], ref[2], ws)
        for j in range(D):
            DIAG[b, j] = ws[d0 + j]
        for i in range(n):
            U[b, i] = ws[o + i]
            W[b, i] = ws[o + n + i]
            C[b, i] = ws[o + 2 * n + i]
