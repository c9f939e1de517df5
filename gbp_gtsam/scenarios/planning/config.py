"""The distributed planner's parameters as one flat, frozen object: :class:`PlannerConfig`.

:class:`PlannerConfig` declares nothing of its own: its fields are the fields the planner
reads from :class:`~gbp_gtsam.scenarios.config.params.RunSpec` (``seed``, ``mode``, ``solver``,
``record_gap``), :class:`~gbp_gtsam.scenarios.config.params.RobotsSpec` (``radius``, ``v_target``,
``despawn``, ``arrive_tol``) and all of :class:`~gbp_gtsam.scenarios.config.params.PlanningSpec`
and :class:`~gbp_gtsam.scenarios.config.params.TrackingSpec`, with their names, defaults and
metadata, and it is validated by the same validator as a scenario file. A scenario's is
:meth:`PlannerConfig.from_scenario`; the Python API builds one by keyword::

    PlannerConfig(radius=1.0, v_target=2.0, horizon=10.0, internal_iterations=4)

An old name (``T_horizon``, ``T_I``, ``gamma``, ...) is rejected naming the new one.
"""

from __future__ import annotations

import dataclasses
from typing import TYPE_CHECKING, Any

from gbp_gtsam.scenarios.config.params import (
    RENAMED,
    SECTIONS,
    ScenarioError,
    check_combinations,
    check_value,
    unknown_key,
)

if TYPE_CHECKING:
    from collections.abc import Sequence

    from gbp_gtsam.factors import TrackingFactor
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

#: section -> the names the planner reads from it (None: every field)
PLANNER_FIELDS: dict[str, tuple[str, ...] | None] = {
    "": ("seed", "mode", "solver", "record_gap"),
    "robots": ("radius", "v_target", "despawn", "arrive_tol", "arrive_variable"),
    "planning": None,
    "tracking": None,
}


def _planner_fields() -> list[tuple[str, Any, dataclasses.Field]]:
    out = []
    for section, names in PLANNER_FIELDS.items():
        for f in dataclasses.fields(SECTIONS[section]):
            if names is None or f.name in names:
                meta = {**f.metadata, "section": section}
                out.append((f.name, f.type, dataclasses.field(default=f.default, metadata=meta)))
    return out


class _Methods:
    def __post_init__(self) -> None:
        try:
            for f in dataclasses.fields(self):  # type: ignore[arg-type]
                where = f"{f.metadata['section']}." if f.metadata["section"] else ""
                value = check_value(f, getattr(self, f.name), where)
                object.__setattr__(self, f.name, value)
            check_combinations(
                self.radius,  # type: ignore[attr-defined]
                self.v_target,  # type: ignore[attr-defined]
                self.horizon,  # type: ignore[attr-defined]
                arrive_variable=self.arrive_variable,  # type: ignore[attr-defined]
            )
        except ScenarioError as exc:
            raise ScenarioError(f"PlannerConfig: {exc}") from None

    @property
    def tolerance(self) -> float:
        """Arrival distance (m): ``arrive_tol``, or the robot radius when left out."""
        tol = self.arrive_tol  # type: ignore[attr-defined]
        return self.radius if tol is None else tol  # type: ignore[attr-defined]

    def tracking_factor(self, paths: Sequence[Any], **overrides: Any) -> TrackingFactor:
        """The tracking factor of robots following ``paths`` (each ``(n, 2)`` m) with this
        config's tracking settings; ``overrides``: TrackingFactor fields to set otherwise."""
        from gbp_gtsam.factors import TrackingFactor

        kw: dict[str, Any] = dict(
            r_switch=self.r_switch,  # type: ignore[attr-defined]
            d_a=self.d_a,  # type: ignore[attr-defined]
            s_v=self.s_v,  # type: ignore[attr-defined]
            sigma=self.sigma_tracking,  # type: ignore[attr-defined]
            jacobian=self.tracking_jacobian,  # type: ignore[attr-defined]
            switch=self.tracking_switch,  # type: ignore[attr-defined]
            corner=self.tracking_corner,  # type: ignore[attr-defined]
        )
        kw.update(overrides)
        return TrackingFactor(list(paths), **kw)

    @classmethod
    def from_scenario(cls, scenario: Scenario) -> PlannerConfig:
        """The planner's parameters of ``scenario`` (the values its sections hold)."""
        kw = {}
        for f in dataclasses.fields(cls):  # type: ignore[arg-type]
            section = f.metadata["section"]
            owner = scenario.run if section == "" else getattr(scenario, section)
            kw[f.name] = getattr(owner, f.name)
        return cls(**kw)  # type: ignore[return-value]

    @classmethod
    def gbpplanner_circle(cls, **changes: Any) -> PlannerConfig:
        """gbpplanner's circle parameters (r = 1 m, v = 2 m/s, a 10 s horizon,
        σ_i = 0.01, robots stay at their goal) with ``changes``: the defaults of
        ``PlannerConfig`` before the parameters were unified on the paper's."""
        return cls(**{**GBPPLANNER_CIRCLE, **changes})  # type: ignore[return-value]


_Fields = dataclasses.make_dataclass(
    "_PlannerConfigFields", _planner_fields(), bases=(_Methods,), frozen=True
)
_NAMES = frozenset(f.name for f in dataclasses.fields(_Fields))


class PlannerConfig(_Fields):  # type: ignore[misc,valid-type]
    """Parameters of the distributed planner (SI units: m, s, m/s), keyword-only.

    The fields, defaults and accepted ranges are those of the scenario sections (see
    docs/scenarios.md, "Parameters"); ``section`` in each field's metadata names its
    section. Raises :class:`ScenarioError` (a ``ValueError``) naming ``section.key`` on a
    bad value, and ``TypeError`` naming the new name on an old or unknown keyword.
    """

    def __init__(self, **kwargs: Any) -> None:
        for k in kwargs:
            if k not in _NAMES:
                new = RENAMED.get(k)
                if new is not None:
                    raise TypeError(
                        f"PlannerConfig({k}=...): renamed; use {new.split('.')[-1]}= "
                        f"({new} in a scenario file)"
                    )
                raise TypeError(f"PlannerConfig: {unknown_key('', k, sorted(_NAMES))}")
        super().__init__(**kwargs)
