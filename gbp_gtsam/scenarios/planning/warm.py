"""New robots' warm start: the exact marginals of their anchored chains, :class:`WarmChains`.

A robot new to the batched engine (:mod:`~gbp_gtsam.scenarios.planning.batched`) gets, before
it plans, the exact beliefs of its own linear chain (two pose anchors, ``K - 1`` dynamics
factors): ``K - 1`` iterations of GBP on that tree. The chain engine of ``n`` new robots is
the same every time but for its anchors' targets and start means, so one is kept per ``n``
and put back to the state of a new one before each use (zero messages, every flag as built):
a spawn costs its chain's iterations, not an engine's construction. The anchors' messages
are their potentials (set before the first iteration); undamped, an anchor's update writes
the same numbers again, so the iterations update the dynamics factors only (damped, every
group updates, as a new engine's iterations would).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from gbp_gtsam.solvers.engine import EngineOptions, GBPEngine
from gbp_gtsam.solvers.graph import FactorGroup, Variables

Array = np.ndarray

#: how many chain engines are kept (one per number of robots new in a timestep)
KEEP = 8


class WarmChains:
    """The anchored chains of new robots, solved exactly (see the module docstring).

    Args:
        K: variables per horizon.
        chain_groups: ``(n, targets (2 n, 4)) -> [anchors, dynamics]`` of ``n`` robots.
        load_linear: loads the dynamics potentials of ``n`` robots into an engine.
        reset_anchors: sets the anchors' potentials and messages at their targets.
        options: the engine options (damping decides whether the anchors update).
        rng: the engine's generator (unused: the planner has no dropout).
    """

    def __init__(
        self,
        K: int,
        chain_groups: Callable[[int, Array], list[FactorGroup]],
        load_linear: Callable[[GBPEngine, int], None],
        reset_anchors: Callable[[GBPEngine], None],
        options: EngineOptions,
        rng: np.random.Generator,
    ) -> None:
        self.K = K
        self._groups = chain_groups
        self._load_linear = load_linear
        self._reset_anchors = reset_anchors
        self._options = options
        self._rng = rng
        self._kept: dict[int, GBPEngine] = {}

    def solve(self, start: Array, targets: Array) -> tuple[Array, Array, Array]:
        """The chains of ``n`` robots from means ``start`` ``(n K, 4)`` and anchor targets
        ``targets`` ``(2 n, 4)`` (start and horizon state per robot): the dynamics
        factors' messages on slots 0 and 1 ``(T + d, n (K - 1))`` and the means ``(4,
        n K)``, each a new array."""
        n = targets.shape[0] // 2
        chain = self._engine(n, start, targets)
        self._reset_anchors(chain)
        chain.refresh_beliefs(means=False)
        # the anchors' messages are their potentials already: undamped, an update of
        # theirs writes the same numbers (a unary message is its potential)
        fixed = chain.groups[0].damping == 0.0
        update = {0: np.zeros(2 * n, dtype=bool)} if fixed else None
        for _ in range(self.K - 1):  # the chain's diameter: exact on a tree
            chain.iterate(update=update, means=False)
        mean = chain.classes[0].mean.copy()
        return chain.messages(1, 0), chain.messages(1, 1), mean

    def _engine(self, n: int, start: Array, targets: Array) -> GBPEngine:
        """The chain engine of ``n`` robots in the state of a new one at ``start`` and
        ``targets`` (before its anchors are reset)."""
        chain = self._kept.get(n)
        if chain is None:
            V = n * self.K
            chain = GBPEngine(
                Variables(np.arange(V, dtype=np.int64), np.full(V, 4), np.ones(V, bool), start),
                self._groups(n, targets),
                self._options,
                rng=self._rng,
            )
            self._load_linear(chain, n)
            if len(self._kept) < KEEP:
                self._kept[n] = chain
            return chain
        chain.restart(start)
        chain.set_group_params(0, target=targets)
        return chain
