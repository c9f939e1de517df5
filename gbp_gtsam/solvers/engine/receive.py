"""Receiving: the variable → factor messages a group's factors take in.

A factor's incoming message on a slot is the belief of the slot's variable minus the
*echo* message (by default the factor's own message to that variable), from the
beliefs of the previous iteration. A message whose ``refresh`` entry is False keeps
its stale value (e.g. across a radio link that is down). Every update path receives
through :func:`refresh_incoming`.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from gbp_gtsam.solvers.engine.state import GroupState
from gbp_gtsam.solvers.engine.types import FloatArray, Incoming, IntArray, RefreshMap

if TYPE_CHECKING:
    from gbp_gtsam.solvers.engine.coordinator import GBPEngine


def refresh_incoming(
    eng: GBPEngine,
    gs: GroupState,
    rows: IntArray | None,
    refresh: RefreshMap,
    store: bool = True,
) -> dict[int, Incoming]:
    """Variable → factor messages of the ``rows`` of ``gs`` about to update (None: all).

    ``refresh``: per class index, an ``(N_c,)`` mask (False keeps the stored incoming
    message). ``store``: write them to the class's ``inc`` array. Returns, per slot
    whose incoming messages are used (some other slot sends), the messages of ``rows``
    (packed ``Λ`` ``(T, n)``, ``η`` ``(d, n)``).
    """
    out = {}
    a = len(gs.cls)
    for s, c in enumerate(gs.cls):
        if a > 1 and not gs.needs_inc[s]:
            continue  # no other slot ever sends: this incoming message is never used
        cl = eng.classes[c]
        mask = None if refresh is None else refresh.get(c)
        m: IntArray | slice
        if rows is None:
            m = slice(gs.off[s], gs.off[s] + gs.g.size)
        else:
            m = gs.off[s] + rows
        tgt, echo = cl.target[m], cl.echo[m]
        # (np.take: a gather along the batch axis ~2x faster than fancy indexing)
        src = m if cl.echo_is_self or gs.echo_self[s] else echo
        x: FloatArray = np.take(cl.bel, tgt, axis=1)
        if isinstance(src, slice):
            x -= cl.msg[:, src]
        else:
            x -= np.take(cl.msg, src, axis=1)
        if mask is not None:
            keep = np.flatnonzero(~np.asarray(mask[m], dtype=bool))
            if keep.size:
                mk = keep + m.start if isinstance(m, slice) else m[keep]
                x[:, keep] = np.take(cl.inc, mk, axis=1)
        if store:
            cl.inc[:, m] = x
        T = cl.T
        out[s] = (x[:T], x[T:])
    return out
