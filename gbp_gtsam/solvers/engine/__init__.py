"""The batched GBP message-passing engine over stacked factor groups.

One iteration (synchronous flooding, or only the factors a schedule names):
variable → factor messages are refreshed as belief minus the echo message, factors
are relinearized as the policy says, every updated factor computes its outgoing
messages by Schur complement (batched over the factors of a group), and beliefs are
summed back by scatter-add.

The package, in the order an iteration runs:

* :mod:`.coordinator`: :class:`GBPEngine`, which owns the state, runs
  :meth:`GBPEngine.iterate` (its map comment says which update path runs when) and is
  the public API (groups by label, parameters, receptions, potentials, results);
* :mod:`.state`: the storage (variable classes, group states); :mod:`.layout`:
  where messages live; :mod:`.options`: :class:`EngineOptions`;
* :mod:`.recentre`: manifold origins moved to the means;
* :mod:`.linearize`: potentials from factor kinds (and their fast paths) and GTSAM
  factors;
* :mod:`.receive`: variable → factor messages;
* :mod:`.updates`: the five update paths (generic, rank-1, fused rank-1, pair,
  support kernel), one module each;
* :mod:`.noise`: cancellation noise of the messages;
* :mod:`.beliefs`: beliefs and the Newton step of the means.
"""

from gbp_gtsam.solvers.engine.coordinator import GBPEngine, GroupRef
from gbp_gtsam.solvers.engine.noise import NOISE_FLOOR, noise_levels
from gbp_gtsam.solvers.engine.options import EngineOptions, GBPDivergenceError
from gbp_gtsam.solvers.engine.state import GroupState, VariableClass

__all__ = [
    "NOISE_FLOOR",
    "EngineOptions",
    "GBPDivergenceError",
    "GBPEngine",
    "GroupRef",
    "GroupState",
    "VariableClass",
    "noise_levels",
]
