"""The distributed planner's parameters: :class:`PlannerConfig`, the scenario sections it reads.

:class:`PlannerConfig` declares nothing of its own: it is composed of the sections of a
scenario the planner reads, :class:`~gbp_gtsam.scenarios.config.params.RunSpec` (``seed``,
``mode``, ``solver``, ``record_gap``), :class:`~gbp_gtsam.scenarios.config.params.RobotsSpec`
(``radius``, ``v_target``, ``despawn``, ``arrive_tol``, ``arrive_rule``,
``arrive_variable``),
:class:`~gbp_gtsam.scenarios.config.params.PlanningSpec` and
:class:`~gbp_gtsam.scenarios.config.params.TrackingSpec`, each validated by the scenario
files' validator, and components read the section they need (``config.planning.dt``,
``config.tracking.r_switch``). A scenario's is :meth:`PlannerConfig.from_scenario`; the
Python API builds one from sections or by keyword, each keyword going to its section::

    PlannerConfig(radius=1.0, v_target=2.0, horizon=10.0, internal_iterations=4)

An old name (``T_horizon``, ``T_I``, ``gamma``, ...) is rejected naming the new one. Reading
a field through the config itself (``config.horizon``, the flat layout before 0.2) still
works for one minor version, with a ``DeprecationWarning``.
"""

from __future__ import annotations

import dataclasses
import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from gbp_gtsam.factors import TrackingFactor
from gbp_gtsam.scenarios.config.errors import ScenarioError
from gbp_gtsam.scenarios.config.params import (
    RENAMED,
    PlanningSpec,
    RobotsSpec,
    RunSpec,
    TrackingSpec,
    check_combinations,
    unknown_key,
)

if TYPE_CHECKING:
    from gbp_gtsam.scenarios.config.scenario import Scenario

#: gbpplanner's circle (``circle.toml``), which PlannerConfig's defaults were until they
#: became the paper's (section IV-B) like the scenario files'
GBPPLANNER_CIRCLE: dict[str, Any] = {
    "radius": 1.0,
    "v_target": 2.0,
    "horizon": 10.0,
    "sigma_inter_robot": 0.01,
    "despawn": False,
}

#: section attribute -> (its spec class, the names the planner reads from it; None: every field)
PLANNER_SECTIONS: dict[str, tuple[type, tuple[str, ...] | None]] = {
    "run": (RunSpec, ("seed", "mode", "solver", "record_gap")),
    "robots": (
        RobotsSpec,
        ("radius", "v_target", "despawn", "arrive_tol", "arrive_rule", "arrive_variable"),
    ),
    "planning": (PlanningSpec, None),
    "tracking": (TrackingSpec, None),
}


def _keyword_sections() -> dict[str, str]:
    """Keyword name -> the section attribute holding it (the planner's fields only)."""
    out = {}
    for attr, (cls, names) in PLANNER_SECTIONS.items():
        for f in dataclasses.fields(cls):
            if names is None or f.name in names:
                out[f.name] = attr
    return out


#: every keyword PlannerConfig takes -> its section attribute
KEYWORDS: dict[str, str] = _keyword_sections()


@dataclass(frozen=True, init=False)
class PlannerConfig:
    """Parameters of the distributed planner (SI units: m, s, m/s), by section.

    Args:
        run, robots, planning, tracking: the sections (default: the scenario files'
            defaults); ``run`` and ``robots`` are read for the planner's fields only.
        **values: planner fields by name (``radius=1.0``, ``horizon=10.0``), each set in
            its section (see docs/scenarios.md, "Parameters").

    Raises:
        ScenarioError: naming ``section.key`` on a bad value or combination.
        TypeError: an old or unknown keyword (naming the new name).
    """

    run: RunSpec
    robots: RobotsSpec
    planning: PlanningSpec
    tracking: TrackingSpec

    def __init__(
        self,
        run: RunSpec | None = None,
        robots: RobotsSpec | None = None,
        planning: PlanningSpec | None = None,
        tracking: TrackingSpec | None = None,
        **values: Any,
    ) -> None:
        given = {"run": run, "robots": robots, "planning": planning, "tracking": tracking}
        changes: dict[str, dict[str, Any]] = {attr: {} for attr in PLANNER_SECTIONS}
        for k, v in values.items():
            if k not in KEYWORDS:
                new = RENAMED.get(k)
                if new is not None:
                    raise TypeError(
                        f"PlannerConfig({k}=...): renamed; use {new.split('.')[-1]}= "
                        f"({new} in a scenario file)"
                    )
                raise TypeError(f"PlannerConfig: {unknown_key('', k, sorted(KEYWORDS))}")
            changes[KEYWORDS[k]][k] = v
        try:
            for attr, (cls, _) in PLANNER_SECTIONS.items():
                spec = given[attr]
                if spec is None:
                    spec = cls()
                if changes[attr]:
                    spec = dataclasses.replace(spec, **changes[attr])  # validated anew
                object.__setattr__(self, attr, spec)
            r = self.robots
            check_combinations(
                r.radius, r.v_target, self.planning.horizon, arrive_variable=r.arrive_variable
            )
        except ScenarioError as exc:
            raise ScenarioError(f"PlannerConfig: {exc}") from None

    @classmethod
    def from_scenario(cls, scenario: Scenario) -> PlannerConfig:
        """The planner's parameters of ``scenario`` (its sections)."""
        return cls(scenario.run, scenario.robots, scenario.planning, scenario.tracking)

    @classmethod
    def gbpplanner_circle(cls, **changes: Any) -> PlannerConfig:
        """gbpplanner's circle parameters (r = 1 m, v = 2 m/s, a 10 s horizon,
        σ_i = 0.01, robots stay at their goal) with ``changes``: the defaults of
        ``PlannerConfig`` before the parameters were unified on the paper's."""
        return cls(**{**GBPPLANNER_CIRCLE, **changes})

    def replace(self, **values: Any) -> PlannerConfig:
        """A validated copy with planner fields changed by name (as the constructor)."""
        return PlannerConfig(self.run, self.robots, self.planning, self.tracking, **values)

    def value(self, name: str) -> Any:
        """The planner field ``name`` read from its section (``value("horizon")`` is
        ``planning.horizon``); raises ``KeyError`` for a name the planner does not read."""
        return getattr(getattr(self, KEYWORDS[name]), name)

    # -- derived --------------------------------------------------------------------------
    def timesteps(self) -> tuple[float, np.ndarray]:
        """The horizon's time unit ``t0`` (s) and its variables' steps ``(K,)`` (ints of
        ``t0``): :func:`~gbp_gtsam.scenarios.planning.robots.horizon_timesteps`."""
        from gbp_gtsam.scenarios.config.timesteps import horizon_timesteps

        r = self.robots
        return horizon_timesteps(r.radius, r.v_target, self.planning.horizon)

    @property
    def tolerance(self) -> float:
        """Arrival distance (m): ``robots.arrive_tol``, or the robot radius when left out."""
        tol = self.robots.arrive_tol
        return self.robots.radius if tol is None else tol

    def tracking_factor(self, paths: Sequence[np.ndarray], **overrides: Any) -> TrackingFactor:
        """The tracking factor of robots following ``paths`` (each ``(n, 2)`` m) with the
        ``[tracking]`` settings; ``overrides``: TrackingFactor fields to set otherwise."""
        return tracking_factor(self.tracking, paths, **overrides)

    if not TYPE_CHECKING:  # (type checkers see the sections only)

        def __getattr__(self, name: str) -> Any:
            attr = KEYWORDS.get(name)
            if attr is None:
                raise AttributeError(f"PlannerConfig has no attribute {name!r}")
            warnings.warn(
                f"PlannerConfig.{name}: read config.{attr}.{name} (the flat layout works "
                "until gbp_gtsam 0.3)",
                DeprecationWarning,
                stacklevel=2,
            )
            return getattr(object.__getattribute__(self, attr), name)


def tracking_factor(
    tracking: TrackingSpec, paths: Sequence[np.ndarray], **overrides: Any
) -> TrackingFactor:
    """The tracking factor of robots following ``paths`` (each ``(n, 2)`` m) with the
    settings of ``tracking``; ``overrides``: TrackingFactor fields to set otherwise."""
    kw: dict[str, Any] = dict(
        r_switch=tracking.r_switch,
        d_a=tracking.d_a,
        s_v=tracking.s_v,
        sigma=tracking.sigma_tracking,
        jacobian=tracking.tracking_jacobian,
        switch=tracking.tracking_switch,
        corner=tracking.tracking_corner,
    )
    kw.update(overrides)
    return TrackingFactor(list(paths), **kw)
