"""Who talks to whom in a timestep: radios and the robot pairs with an inter-robot factor.

The first step of the planner's timestep (scenario → robots → **links** → engine → means →
motion → record): :func:`draw_radios` switches radios off with the communication failure
rate γ, :func:`find_links` pairs the robots within ``r_comms`` (both directions, one
inter-robot factor copy per direction), and :class:`Links` is the result the engine is
built from.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TypeAlias

import numpy as np
import numpy.typing as npt
from scipy.spatial import cKDTree

#: Positions (m).
Array: TypeAlias = npt.NDArray[np.float64]
#: Slots, robot ids and pair codes.
IntArray: TypeAlias = npt.NDArray[np.int64]
#: Radios and links (True = on, up).
BoolArray: TypeAlias = npt.NDArray[np.bool_]

#: an ordered pair's code is ``rid_a * PAIR_CODE + rid_b`` (robot ids below 2**31)
PAIR_CODE = 1 << 31


@dataclass
class Links:
    """Ordered robot pairs with an inter-robot factor, sorted by ``(rid_a, rid_b)``.

    ``a``, ``b``: ``(P,)`` robot slots; ``code``: ``(P,)`` ``rid_a * PAIR_CODE + rid_b``;
    ``twin``: ``(P,)`` index of the pair ``(b, a)``; ``up``: ``(P,)`` both radios on.
    """

    a: IntArray
    b: IntArray
    code: IntArray
    twin: IntArray
    up: BoolArray


def no_links() -> Links:
    """The empty pair set."""
    e = np.zeros(0, dtype=np.int64)
    return Links(e, e, e, e, np.zeros(0, bool))


def find_links(
    positions: Array,
    rid: IntArray,
    r_comms: float,
    radio: BoolArray,
    existing: IntArray | None = None,
) -> Links:
    """The ordered pairs of robots within ``r_comms`` (m) of each other.

    ``positions`` ``(N, 2)`` m and ``rid`` ``(N,)`` of the robots (slot order), ``radio``
    ``(N,)`` this timestep's radios (True = on). With ``existing`` (the codes of the pairs
    that had a factor last timestep) a new pair needs a handshake: it is linked only if
    both radios are on, while an existing pair persists (the rule is symmetric, so twins
    stay together); without it every pair in range is linked.
    """
    if rid.size < 2:
        return no_links()
    near = cKDTree(positions).query_pairs(r_comms, output_type="ndarray")
    i, j = near[:, 0], near[:, 1]
    a = np.concatenate([i, j])
    b = np.concatenate([j, i])
    code = rid[a] * PAIR_CODE + rid[b]
    if existing is not None:
        keep = np.isin(code, existing) | (radio[a] & radio[b])
        a, b, code = a[keep], b[keep], code[keep]
    order = np.argsort(code)
    a, b, code = a[order], b[order], code[order]
    twin = np.searchsorted(code, rid[b] * PAIR_CODE + rid[a])
    return Links(a, b, code, twin, radio[a] & radio[b])


def draw_radios(rng: np.random.Generator, n: int, gamma: float, model: str) -> BoolArray:
    """This timestep's radios ``(n,)`` (True = on): each off with probability ``gamma``
    (``model`` "bernoulli"), or exactly ``round(gamma n)`` of them, chosen at random
    ("exact"). No draw is taken from ``rng`` when ``gamma <= 0`` or ``n == 0``."""
    if gamma <= 0 or n == 0:
        return np.ones(n, bool)
    if model == "bernoulli":
        return rng.random(n) >= gamma
    on = np.ones(n, bool)
    on[rng.permutation(n)[: int(round(gamma * n))]] = False
    return on
