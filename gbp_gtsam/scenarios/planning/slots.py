"""Where the batched planner keeps the directed copies of the ``pairs`` terms: a slot table.

Every ordered pair of linked robots owns one *slot*; slot ``p`` holds its ``K - 1`` copies of
each ``pairs`` term, rows ``p * (K-1) + k - 1`` for ``k = 1..K-1`` (pair-major). A slot table
is a :class:`~gbp_gtsam.scenarios.planning.links.Links` over the slots: robots ``a`` and
``b``, the pair's ``code`` (-1: a free slot), its ``twin`` (the slot of the reverse pair; a
free slot is its own) and whether its link is ``up``. A fresh table has spare free slots
for pairs that come later (:func:`fresh_slots`); while the robots stay the same the links
of a timestep are fitted into the kept table (:func:`fit_slots`), so that every copy that
stays keeps its messages where they are. :class:`NearCopies` finds the copies within a
term's reach (the inter-robot factor's ``d_safe``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gbp_gtsam.scenarios.planning.links import Links

Array = np.ndarray


def fresh_slots(links: Links) -> Links:
    """A fresh slot table for ``links``: one slot per ordered pair, then spare free slots
    (code -1, link up, its own twin) for pairs that come later."""
    P = links.a.size
    spare = P // 8 + 8
    free = np.arange(P, P + spare)
    z = np.zeros(spare, dtype=np.int64)
    return Links(
        np.concatenate([links.a, z]),
        np.concatenate([links.b, z]),
        np.concatenate([links.code, z - 1]),
        np.concatenate([links.twin, free]),
        np.concatenate([links.up, np.ones(spare, bool)]),
    )


@dataclass(frozen=True)
class Fit:
    """``links`` fitted into a kept slot table: the new ``table``, per link its ``slot``,
    which links kept theirs (``found``), the ``gone`` slots (alive before, unlinked now)
    and the slots taken by ``new`` links."""

    table: Links
    slot: Array
    found: Array
    gone: Array
    new: Array

    def redo(self) -> Array:
        """The slots whose copies are redefined: the gone ones, then the new links'."""
        return np.concatenate([np.flatnonzero(self.gone), self.slot[self.new]])


def fit_slots(old: Links, links: Links) -> Fit | None:
    """Fit ``links`` into the slot table ``old``: pairs that stay keep their slots, pairs
    that went free theirs, new pairs take free ones. None when the free slots do not
    suffice (or far outnumber the pairs: time to compact)."""
    n_slots = old.code.size
    alive = old.code >= 0
    order = np.argsort(old.code)
    sc = old.code[order]
    pos = np.minimum(np.searchsorted(sc, links.code), n_slots - 1)
    found = sc[pos] == links.code if n_slots else np.zeros(links.code.size, bool)
    slot = np.where(found, order[pos], -1) if n_slots else np.full(links.code.size, -1)
    gone = alive.copy()
    gone[slot[found]] = False  # alive slots of pairs that are no longer linked
    free = np.flatnonzero(~alive | gone)
    new = np.flatnonzero(~found)
    if new.size > free.size or free.size - new.size > max(64, links.a.size):
        return None
    slot[new] = free[: new.size]
    code = np.full(n_slots, -1, dtype=np.int64)
    code[slot] = links.code
    a, b = old.a.copy(), old.b.copy()
    a[slot], b[slot] = links.a, links.b
    twin = np.arange(n_slots)
    twin[slot] = slot[links.twin]
    up = np.ones(n_slots, dtype=bool)
    up[slot] = links.up
    return Fit(Links(a, b, code, twin, up), slot, found, gone, new)


def copy_layout(table: Links, slots: Array, K: int) -> dict[str, Array]:
    """The copies of ``slots`` of ``table`` (pair-major, ``m = K - 1`` per slot): their
    ``rows``, variables ``var`` ``(n, 2)`` (own, other), ``send`` ``(n, 2)`` (a copy sends to
    its own variable only; a free slot's copies send nothing) and ``echo`` ``(n, 2)`` (the
    message a slot's incoming one subtracts: its twin's, a free slot's own)."""
    m = K - 1
    ks = np.arange(1, K)
    alive = np.repeat(table.code[slots] >= 0, m)
    rows = (slots[:, None] * m + ks - 1).ravel()
    var = np.stack(
        [table.a[slots, None] * K + ks, table.b[slots, None] * K + ks], axis=-1
    ).reshape(-1, 2)
    twin_rows = (table.twin[slots, None] * m + ks - 1).ravel()
    echo = np.stack([rows * 2, np.where(alive, twin_rows * 2, rows * 2 + 1)], axis=-1)
    send = np.zeros((rows.size, 2), dtype=bool)
    send[:, 0] = alive
    return {"rows": rows, "var": var, "send": send, "echo": echo}


class NearCopies:
    """The copies within reach (a distance with a hair of margin) at given means.

    Copies are stored pair-major (copy ``p * m + k - 1`` pairs variable ``k`` of robots
    ``la[p]`` and ``lb[p]``), so the test gathers whole robot rows (``np.take`` along
    the robot axis is ~5x faster than a gather per copy). A down link's other end is
    where it was last heard of (``seen``), fixed for the timestep.
    """

    def __init__(
        self, N: int, K: int, la: Array, lb: Array, reach2: Array, down: Array, seen: Array
    ) -> None:
        self.N, self.K, self.la, self.lb = N, K, la, lb
        m = K - 1
        self.reach2 = reach2.reshape(la.size, m)
        self.down = np.flatnonzero(down)  # pairs whose link is down
        self.seen_xy = seen.reshape(la.size, m, 4)[self.down, :, :2].transpose(2, 0, 1).copy()

    def within(self, mean: Array) -> Array:
        """Indices of the copies within reach at ``mean`` ``(4, V)``."""
        X = mean[0].reshape(self.N, self.K)[:, 1:]
        Y = mean[1].reshape(self.N, self.K)[:, 1:]
        dx = np.take(X, self.la, 0)
        dy = np.take(Y, self.la, 0)
        if self.down.size:  # the other end where it was heard of (rows of a down pair)
            bx, by = np.take(X, self.lb, 0), np.take(Y, self.lb, 0)
            bx[self.down], by[self.down] = self.seen_xy[0], self.seen_xy[1]
            dx -= bx
            dy -= by
        else:
            dx -= np.take(X, self.lb, 0)
            dy -= np.take(Y, self.lb, 0)
        dx *= dx
        dy *= dy
        dx += dy
        return np.flatnonzero(dx < self.reach2)
