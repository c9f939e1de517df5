"""A robot's own copy of a factor it shares with another robot: :class:`SeenCopy`.

For every pair of linked robots and horizon step, each robot owns a *directed copy* of a
``pairs`` term's factor ``(own_k, other_k)`` that sends only to its own variable (see
:mod:`~gbp_gtsam.scenarios.planning.batched`). While the radio link is up the copy is the
factor itself; while it is down it sees the other robot where it last heard of it
(``seen``), not at its current mean. :class:`SeenCopy` wraps any binary kind on two robot
states that way; the inter-robot factor has its own, with a fused rank-1 path
(:class:`~gbp_gtsam.factors.SeenInterRobot`).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from gbp_gtsam.factors import FactorKind, Linearization
from gbp_gtsam.factors.inter_robot_seen import seen_other

Array = np.ndarray
Params = Mapping[str, Array]

#: the params a copy adds to its kind's: ``stale`` ``()`` (bool: the link is down) and
#: ``seen`` ``(4,)`` (the other robot's state as last heard)
COPY_PARAMS: dict[str, tuple[int, ...]] = {"stale": (), "seen": (4,)}


@dataclass(frozen=True)
class SeenCopy(FactorKind):
    """``base`` linearised at the other robot's state as last received (module docstring).

    Per-instance params: ``base``'s, plus :data:`COPY_PARAMS`.
    """

    base: FactorKind
    name: ClassVar[str] = "seen_copy"

    @property
    def param_shapes(self) -> dict[str, tuple[int, ...]]:  # type: ignore[override]
        # per instance: the base kind's params and the copy's own (a class attribute of the
        # FactorKind contract, shadowed here as the built-in kinds do)
        return {**self.base.param_shapes, **COPY_PARAMS}

    @property
    def dims(self) -> tuple[int, ...]:
        return self.base.dims

    @property
    def residual_dim(self) -> int:
        return self.base.residual_dim

    #: the other robot's state ``(B, 4)`` as this copy sees it
    other = staticmethod(seen_other)

    def _base(self, xs: Sequence[Array], params: Params) -> tuple[tuple[Array, Array], Params]:
        own = {k: v for k, v in params.items() if k not in COPY_PARAMS}
        return (np.asarray(xs[0], dtype=float), self.other(xs, params)), own

    def error(self, xs: Sequence[Array], params: Params) -> tuple[Array, tuple[Array, ...]]:
        return self.base.error(*self._base(xs, params))

    def information(self, params: Params, batch: int) -> Array:
        own = {k: v for k, v in params.items() if k not in COPY_PARAMS}
        return self.base.information(own, batch)

    def skip(self, xs: Sequence[Array], params: Params) -> Array | None:
        return self.base.skip(*self._base(xs, params))

    def linearize(
        self, xs: Sequence[Array], params: Params, x0: Array | None = None
    ) -> Linearization:
        return self.base.linearize(*self._base(xs, params))
