"""What a timestep's topology looks like, recorded for viewers: links and radios.

:func:`link_snapshot` turns the simulator's slot-indexed links
(:class:`~gbp_gtsam.scenarios.simulation.simulator.Links`) and radio states into robot ids, so a
record
stays valid after robots despawn (slots move).
"""

from __future__ import annotations

from typing import NamedTuple, TypeAlias

import numpy as np
import numpy.typing as npt

#: Robot ids as recorded (``int32``).
Int32Array: TypeAlias = npt.NDArray[np.int32]
#: Slots and robot ids.
IntArray: TypeAlias = npt.NDArray[np.int64]
#: Links up, radios on.
BoolArray: TypeAlias = npt.NDArray[np.bool_]


class LinkSnapshot(NamedTuple):
    """One timestep's inter-robot links and radios, by robot id.

    Attributes:
        pairs: ``(P, 2)`` int32 robot ids ``(a, b)``, ``a < b``, sorted: every unordered pair
            with an inter-robot factor this timestep.
        up: ``(P,)`` bool, True when both radios are on (messages flow), False when the
            factor is kept with stale messages.
        radio_off: ``(R,)`` int32 sorted ids of the robots whose radio is off.
    """

    pairs: Int32Array
    up: BoolArray
    radio_off: Int32Array


EMPTY = LinkSnapshot(np.zeros((0, 2), np.int32), np.zeros(0, bool), np.zeros(0, np.int32))


def link_snapshot(
    rid: IntArray, a: IntArray, b: IntArray, up: BoolArray, radio: BoolArray
) -> LinkSnapshot:
    """Snapshot of ordered slot pairs ``(a, b)`` (both directions present) by robot id.

    Args:
        rid: ``(N,)`` robot id of each slot.
        a, b: ``(P2,)`` slots of the ordered pairs (each unordered pair appears twice).
        up: ``(P2,)`` both radios on.
        radio: ``(N,)`` bool, radio on per slot.
    """
    rid = np.asarray(rid, np.int64)
    if rid.size == 0:
        return EMPTY
    ra, rb = rid[np.asarray(a, np.int64)], rid[np.asarray(b, np.int64)]
    keep = ra < rb
    pairs = np.stack([ra[keep], rb[keep]], axis=1).astype(np.int32)
    order = np.lexsort((pairs[:, 1], pairs[:, 0]))
    off = np.sort(rid[~np.asarray(radio, bool)]).astype(np.int32)
    return LinkSnapshot(pairs[order], np.asarray(up, bool)[keep][order], off)
