"""One declaration of a robot's horizon graph: :class:`HorizonModel`.

A robot plans ``K`` variables ``x_0 .. x_{K-1}`` (``[x, y, vx, vy]``, m and m/s) at the
horizon's timesteps. Its factor graph is

* the **chain**: two pose anchors (``x_0`` at the robot's state, ``x_{K-1}`` at its horizon
  state, :attr:`HorizonModel.anchor`) and a dynamics factor on every step ``(k, k+1)``
  (:attr:`HorizonModel.dynamics`, linear);
* the **terms** (:class:`HorizonTerm`): factor kinds placed on the horizon, on every variable
  (``all``), the interior ``1..K-2`` (``interior``), the horizon state (``last``), the steps
  ``(k, k+1)`` (``steps``) or shared by two linked robots (``pairs``: variable ``k`` of both,
  ``k = 1..K-1``, as the inter-robot factor is).

The batched planner (:mod:`~gbp_gtsam.scenarios.planning.batched`), the centralised joint
graph (:mod:`~gbp_gtsam.scenarios.planning.joint`) and the per-robot runtime
(:mod:`gbp_gtsam.runtime.robot`) build their graphs from a model and name none of its
factors; the model of a configuration is
:func:`~gbp_gtsam.scenarios.planning.terms.horizon_model`: the paper's terms
(:mod:`~gbp_gtsam.scenarios.planning.terms`) and the user's own (``planning.factors``).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from gbp_gtsam.factors import DynamicsFactor, FactorKind, PoseFactor
from gbp_gtsam.scenarios.config.factors import PLACEMENTS, PlanningFactor, repeated_params
from gbp_gtsam.scenarios.planning.copies import SeenCopy

Array = np.ndarray

#: the unary placements, in the order their messages are summed into the beliefs
UNARY = ("all", "interior", "last")


class HorizonRobot(Protocol):
    """What a term reads of a robot it is built for (a planner's ``Robot``, or one
    robot's own planner in the runtime): read-only members, so any robot whose attributes
    are of these types (or narrower: a path it always has) is one. A term may write into
    ``segments`` in place (the tracking factor's current segments), never rebind it."""

    @property
    def radius(self) -> float:
        """Bounding-circle radius, m."""
        ...

    @property
    def path(self) -> Array | None:
        """``(n, 2)`` global path (m), or None (local mode)."""
        ...

    @property
    def segments(self) -> Array | None:
        """``(K,)`` the tracking factor's current segment per horizon variable, or None."""
        ...


def variables(on: str, K: int) -> Array:
    """The horizon variables ``(n,)`` a placement puts one instance on (for ``steps`` the
    first variable of each ``(k, k+1)``, for ``pairs`` each robot's ``k``)."""
    if on == "all":
        return np.arange(K)
    if on == "interior":
        return np.arange(1, max(K - 1, 1))
    if on == "last":
        return np.array([K - 1])
    if on == "steps":
        return np.arange(max(K - 1, 0))
    if on == "pairs":
        return np.arange(1, K)
    raise ValueError(f"unknown placement {on!r}; expected one of {', '.join(PLACEMENTS)}")


@dataclass(frozen=True)
class HorizonTerm:
    """A factor kind on the horizon (see the module docstring).

    Attributes:
        name: the factor group's name (unique in a model).
        on: the placement, one of :data:`~gbp_gtsam.scenarios.config.factors.PLACEMENTS`.
        kind: the factor kind (a term whose kind depends on the robots overrides
            :meth:`bind`).
        params: per-instance params, the same for every instance.
        damping: message damping of its messages (None: the planner's ``damping``).
        delay: internal iterations a new robot's instances stay off (None: none; a
            delayed term also makes the planner count a robot's internal passes).
        reach: ``pairs`` only: the per-instance param (m) beyond which the kind sends
            nothing (its ``skip`` is "the two positions are this far apart or more");
            the batched planner then updates only the copies within reach.
    """

    name: str
    on: str
    kind: FactorKind
    params: Mapping[str, Any] = field(default_factory=dict)
    damping: float | None = None
    delay: int | None = None
    reach: str | None = None

    @property
    def unary(self) -> bool:
        """One robot variable per instance."""
        return self.on in UNARY

    def bind(self, robots: Sequence[HorizonRobot]) -> FactorKind:
        """The kind of these robots' instances (default: :attr:`kind`)."""
        return self.kind

    def reference(self, robots: Sequence[HorizonRobot]) -> FactorKind:
        """The kind of the centralised joint LM graph (default: :meth:`bind`'s)."""
        return self.bind(robots)

    def copy(self, kind: FactorKind) -> FactorKind:
        """``pairs``: the kind of a robot's directed copy of ``kind`` (default:
        :class:`~gbp_gtsam.scenarios.planning.copies.SeenCopy`)."""
        return SeenCopy(kind)

    def instance_params(self, robots: Sequence[HorizonRobot], ks: Array) -> dict[str, Array]:
        """Params of the instances of ``robots`` on variables ``ks``, robot-major:
        ``(len(robots) * len(ks), *shape)`` each (default: :attr:`params` repeated)."""
        return self._repeat(len(robots) * len(ks))

    def pair_params(self, radius_a: Array, radius_b: Array) -> dict[str, Array]:
        """Params of one instance per pair of robots with radii ``radius_a``, ``radius_b``
        ``(P,)`` m: ``(P, *shape)`` each (default: :attr:`params` repeated)."""
        return self._repeat(len(radius_a))

    def keep(self, robots: Sequence[HorizonRobot], params: Mapping[str, Array]) -> None:
        """After a solve: carry what the instances hold (``params`` as the solve ended,
        robot-major) into ``robots`` for the next timestep (default: nothing)."""

    def _repeat(self, n: int) -> dict[str, Array]:
        return repeated_params(self.kind, self.params, n)

    @classmethod
    def of(cls, factor: PlanningFactor) -> HorizonTerm:
        """The term of a user's :class:`PlanningFactor` (``planning.factors``)."""
        return cls(factor.name, factor.on, factor.kind, dict(factor.params))


@dataclass(frozen=True)
class HorizonModel:
    """A robot's horizon graph: the anchored chain and the terms (module docstring).

    Attributes:
        anchor: the pose factor pinning ``x_0`` and ``x_{K-1}`` (per-instance ``target``).
        dynamics: the linear kind on every step ``(k, k+1)`` (per-instance ``dt``, s).
        terms: the other factors, in the order their groups are laid out (a robot's own
            terms first, then the ``pairs`` terms, each in this order).
    """

    anchor: PoseFactor
    dynamics: DynamicsFactor
    terms: tuple[HorizonTerm, ...] = ()

    def __post_init__(self) -> None:
        names = [t.name for t in self.terms]
        dup = sorted({n for n in names if names.count(n) > 1} | ({"pose", "dynamics"} & set(names)))
        if dup:
            raise ValueError(f"horizon terms need distinct names; {', '.join(dup)} used twice")
        for t in self.terms:
            if t.on not in PLACEMENTS:
                raise ValueError(f"term {t.name!r}: unknown placement {t.on!r}")
            if t.reach is not None and t.on != "pairs":
                raise ValueError(f"term {t.name!r}: reach applies to 'pairs' terms only")

    @property
    def own(self) -> tuple[HorizonTerm, ...]:
        """The terms on one robot's variables (every placement but ``pairs``), in order."""
        return tuple(t for t in self.terms if t.on != "pairs")

    @property
    def pairs(self) -> tuple[HorizonTerm, ...]:
        """The terms shared by linked robots (``pairs``), in order."""
        return tuple(t for t in self.terms if t.on == "pairs")

    def term(self, name: str) -> HorizonTerm | None:
        """The term called ``name`` (None without one)."""
        return next((t for t in self.terms if t.name == name), None)

    @property
    def delayed(self) -> bool:
        """Whether a term is delayed for new robots (the planner then counts passes)."""
        return any(t.delay is not None for t in self.terms)
