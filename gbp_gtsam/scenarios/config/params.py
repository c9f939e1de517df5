"""The planner's parameters: one frozen definition per concern, one validator.

Every parameter the planner reads is a field of exactly one of these dataclasses, with one
name and one default (the paper's, section IV-B, where the paper gives one) and metadata
(``doc``, ``unit``, accepted range or choices) that the single validator
(:func:`check_value`) reads:

* :class:`RunSpec`: the scenario file's top-level keys (seed, duration, mode, planner,
  solver, ...);
* :class:`MapSpec`: how the map is rasterised (``[map]`` beside the geometry that
  :meth:`~gbp_gtsam.scenarios.world.Map.from_dict` reads);
* :class:`RobotsSpec`: who spawns where and when, their size and speed (``[robots]``);
* :class:`PlanningSpec`: GBP and the timestep loop (``[planning]``);
* :class:`TrackingSpec`: how the global path is followed, WT and PT (``[tracking]``).

The same validator serves the TOML loader
(:func:`gbp_gtsam.scenarios.config.scenario.load_scenario`),
``gbp-gtsam run --set SECTION.KEY=VALUE``, :meth:`Scenario.replace` and the Python API's
:class:`~gbp_gtsam.scenarios.planning.config.PlannerConfig`; :func:`check_combinations`
checks what single values cannot (the horizon against the time unit ``r / (2 v)``).
:func:`parameter_table` renders the metadata as the Markdown table of docs/scenarios.md.
"""

# long module: every parameter is declared here once, with its metadata, beside the one
# validator that reads it: the declarations are the file's length.

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from gbp_gtsam.gaussian import RANK_TOL
from gbp_gtsam.scenarios.config.errors import ScenarioError as ScenarioError  # (re-exported)
from gbp_gtsam.scenarios.config.errors import did_you_mean
from gbp_gtsam.scenarios.config.factors import PlanningFactor
from gbp_gtsam.scenarios.config.limits import (
    MAX_HORIZON_VARIABLES,
    about_horizon_variables,
    horizon_variables,
    longest_horizon,
    too_big,
)
from gbp_gtsam.scenarios.config.streams import ACCEPTED as STREAMS_ACCEPTED
from gbp_gtsam.scenarios.config.streams import Stream
from gbp_gtsam.scenarios.config.timesteps import time_unit
from gbp_gtsam.solvers.schedule import SCHEDULES, schedule

#: Old names (PlannerConfig's, or a key that moved to another section) -> the one name now.
RENAMED: dict[str, str] = {
    "T_horizon": "planning.horizon",
    "dt_sim": "planning.dt",
    "gamma": "planning.comms_failure",
    "T_I": "planning.internal_iterations",
    "T_E": "planning.external_iterations",
    "sigma_interrobot": "planning.sigma_inter_robot",
    "d_obstacle": "planning.obstacle_distance",
    "d_safe_multiplier": "planning.safety_multiplier",
    "on_arrival": "robots.despawn",
    "map_resolution": "map.resolution",
    "planning.map_resolution": "map.resolution",
    **{
        f"planning.{k}": f"tracking.{k}"
        for k in (
            "waypoint_threshold",
            "sigma_tracking",
            "r_switch",
            "d_a",
            "s_v",
            "tracking_jacobian",
            "tracking_switch",
            "tracking_corner",
            "tracking_delay",
        )
    },
}


def param(
    default: Any,
    doc: str,
    *,
    unit: str = "",
    lo: float | None = None,
    hi: float | None = None,
    open_lo: bool = False,
    open_hi: bool = False,
    choices: tuple[str, ...] | None = None,
    optional: bool = False,
    kind: type | None = None,
    items: type | None = None,
) -> Any:
    """A dataclass field carrying its documentation, unit and accepted values.

    ``optional``: ``None`` (the default, i.e. the key left out) is accepted besides values
    of ``kind`` (``float`` unless given). ``lo``/``hi`` bound numbers (``open_*``: strictly).
    ``items``: a list field's entries are of this type, each coerced by its ``coerce(value,
    where)`` (e.g. :class:`~gbp_gtsam.scenarios.config.factors.PlanningFactor`).
    """
    return field(
        default=default,
        metadata={
            "doc": doc,
            "unit": unit,
            "lo": lo,
            "hi": hi,
            "open_lo": open_lo,
            "open_hi": open_hi,
            "choices": choices,
            "optional": optional,
            "kind": kind or type(default),
            "items": items,
        },
    )


def accepted(f: dataclasses.Field[Any]) -> str:
    """What field ``f`` accepts, in words (``"a number in (0, 1]"``, ``"one of a, b"``)."""
    m = f.metadata
    kind = m["kind"]
    if m["choices"]:
        return "one of " + ", ".join(m["choices"])
    if m.get("items") is PlanningFactor:
        return "a list of tables {kind, on, options, params} (docs/adding-a-factor.md)"
    if m.get("items") is Stream:
        return STREAMS_ACCEPTED
    if kind is bool:
        return "true or false"
    if kind is str:
        return "a string"
    if kind is tuple:
        return "a list of [x, y] points (m)"
    what = "an integer" if kind is int else "a number"
    lo, hi = m["lo"], m["hi"]
    if lo is not None and hi is not None:
        rng = f"{'(' if m['open_lo'] else '['}{lo:g}, {hi:g}{')' if m['open_hi'] else ']'}"
        what += f" in {rng}"
    elif lo is not None:
        what += f" {'>' if m['open_lo'] else '>='} {lo:g}"
    elif hi is not None:
        what += f" {'<' if m['open_hi'] else '<='} {hi:g}"
    if m["optional"]:
        what += " (or left out)"
    return what


def _fail(name: str, value: Any, f: dataclasses.Field[Any]) -> ScenarioError:
    unit = f" {f.metadata['unit']}" if f.metadata["unit"] else ""
    return ScenarioError(f"{name} = {value!r}: expected {accepted(f)}{unit}")


def check_value(f: dataclasses.Field[Any], value: Any, where: str = "") -> Any:
    """Validate one value against field ``f``'s metadata; returns the coerced value.

    Raises:
        ScenarioError: ``"{where}{name} = {value!r}: expected ..."``.
    """
    m = f.metadata
    name = f"{where}{f.name}"
    kind = m["kind"]
    if value is None and m["optional"]:
        return None
    if kind is bool:
        if not isinstance(value, bool | np.bool_):
            raise _fail(name, value, f)
        return bool(value)
    if kind is int:
        if isinstance(value, bool) or not isinstance(value, int | np.integer):
            raise _fail(name, value, f)
        value = int(value)
    elif kind is float:
        if isinstance(value, bool) or not isinstance(value, int | float | np.number):
            raise _fail(name, value, f)
        value = float(value)
        if not math.isfinite(value):
            raise _fail(name, value, f)
    elif kind is str:
        if not isinstance(value, str):
            raise _fail(name, value, f)
    elif kind is tuple:
        if not isinstance(value, list | tuple):
            raise _fail(name, value, f)
        if m.get("items") is not None:
            items = tuple(m["items"].coerce(v, f"{name}[{i}]") for i, v in enumerate(value))
            m["items"].check_all(items, name)
            return items
        return _as_points(value, name)
    if m["choices"] and value not in m["choices"]:
        raise _fail(name, value, f)
    lo, hi = m["lo"], m["hi"]
    if lo is not None and (value < lo or (m["open_lo"] and value == lo)):
        raise _fail(name, value, f)
    if hi is not None and (value > hi or (m["open_hi"] and value == hi)):
        raise _fail(name, value, f)
    return value


def _as_points(value: Any, name: str) -> tuple[tuple[float, float], ...]:
    if len(value) == 0:
        return ()
    for i, point in enumerate(value):  # numbers only: true or "30" is no coordinate
        if not isinstance(point, list | tuple) or not all(
            isinstance(c, int | float | np.integer | np.floating) and not isinstance(c, bool)
            for c in point
        ):
            raise ScenarioError(
                f"{name}[{i}] = {point!r}: expected a point [x, y] of two numbers (m)"
            )
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ScenarioError(f"{name} = {value!r}: expected a list of [x, y] points") from None
    if arr.ndim != 2 or arr.shape[1] != 2 or not np.all(np.isfinite(arr)):
        raise ScenarioError(f"{name} = {value!r}: expected a list of finite [x, y] points")
    return tuple((float(x), float(y)) for x, y in arr)


def unknown_key(where: str, key: str, known: list[str]) -> ScenarioError:
    """The error of an unknown key: names its new name if it was renamed or moved."""
    full = f"{where}{key}"
    new = RENAMED.get(full) or RENAMED.get(key)
    if new is not None:
        return ScenarioError(f"{full}: renamed; use {new} (see docs/scenarios.md)")
    return ScenarioError(
        f"{full}: unknown key{did_you_mean(key, known)}; expected one of "
        f"{', '.join(sorted(known))}"
    )


def build(cls: type, table: Any, where: str) -> Any:
    """Instantiate spec ``cls`` from a table, validating every key (``where``: "robots.")."""
    if not isinstance(table, Mapping):
        raise ScenarioError(f"{where.rstrip('.') or 'top level'}: expected a table, got {table!r}")
    fields = {f.name: f for f in dataclasses.fields(cls)}
    for k in table:
        if k not in fields:
            raise unknown_key(where, k, list(fields))
    return cls(**{k: check_value(fields[k], v, where) for k, v in table.items()})


def _validate(obj: Any, where: str) -> None:
    """Check every field of a spec instance (the Python API path: no file, same rules)."""
    for f in dataclasses.fields(obj):
        value = check_value(f, getattr(obj, f.name), where)
        if value != getattr(obj, f.name) or type(value) is not type(getattr(obj, f.name)):
            object.__setattr__(obj, f.name, value)  # coerced (e.g. an int given for a float)


def optional_length(doc: str) -> Any:
    """A length parameter (m) that may be left out (None): a number > 0 otherwise."""
    return param(None, doc, unit="m", lo=0.0, open_lo=True, optional=True, kind=float)


class _Spec:
    """Validates its fields on construction with the one validator."""

    SECTION = ""

    def __post_init__(self) -> None:
        _validate(self, f"{self.SECTION}." if self.SECTION else "")


#: Every factor's σ lies in [SIGMA_MIN, SIGMA_MAX]: its precision 1/σ² and σ² stay finite
#: with room for the products of message passing (σ_d = 1e-300 made the potentials
#: non-finite, 1e200 overflowed; every σ at 1e-20 and 1e20 runs, tests/scenarios/
#: config/test_params.py). Strengths that run but make robots non-physical (σ_d >= 3 in
#: the junction) are the guard's to flag.
SIGMA_MIN, SIGMA_MAX = 1e-20, 1e20


@dataclass(frozen=True)
class RunSpec(_Spec):
    """The run: the scenario file's top-level keys."""

    name: str = param("", "scenario name (default: the file's stem)")
    description: str = param("", "one line saying what the scenario is")
    seed: int = param(0, "seed of every random choice (spawns, RRT*, radios)", lo=0)
    duration: float = param(60.0, "simulated time", unit="s", lo=0.0, open_lo=True)
    mode: str = param(
        "local",
        "how the global path is followed: straight to the goal ('local'), waypoint tracking "
        "('wt'), path tracking ('pt', wt plus tracking factors) or the ORCA baseline on the "
        "same waypoints ('orca', no GBP)",
        choices=("wt", "pt", "local", "orca"),
    )
    planner: str = param(
        "straight",
        "global planner: RRT* ('rrtstar'), the structured lane planner ('sp', tile maps) or "
        "the straight line",
        choices=("rrtstar", "sp", "straight"),
    )
    solver: str = param(
        "gbp",
        "distributed GBP, or the centralised LM reference in the loop ('lm')",
        choices=("gbp", "lm"),
    )
    record_gap: bool = param(False, "record per timestep the gap to the joint LM optimum")


@dataclass(frozen=True)
class MapSpec(_Spec):
    """How the map is rasterised for the obstacle factor (``[map]``, beside its geometry)."""

    SECTION = "map"
    resolution: float = param(0.25, "distance-field pixel size", unit="m", lo=0.0, open_lo=True)
    max_field_mb: float = param(
        1024.0,
        "refuse a map whose distance field (bounds / resolution) would need more memory",
        unit="MB",
        lo=0.0,
        open_lo=True,
    )


@dataclass(frozen=True)
class RobotsSpec(_Spec):
    """Who spawns where and when, where they go, their size and speed (``[robots]``)."""

    SECTION = "robots"
    layout: str = param(
        "circle",
        "spawn layout: a circle (antipodal goals), the map's entries/dead ends, explicit, or "
        "streams ([[robots.streams]]: hand-written routes, each robot's path its stream's "
        "polyline)",
        choices=("circle", "junction", "dead-ends", "explicit", "streams"),
    )
    count: int = param(10, "number of robots in the run", lo=1, hi=100_000)
    radius: float = param(2.0, "robot radius r_R", unit="m", lo=0.0, open_lo=True)
    v_target: float = param(5.0, "target speed v_t", unit="m/s", lo=0.0, open_lo=True)
    circle_radius: float = param(
        25.0, "circle layout: radius of the start circle", unit="m", lo=0.0, open_lo=True
    )
    circle_rule: str = param(
        "radius",
        "circle layout: the start circle's radius is circle_radius (radius), or gbpplanner's "
        "formation (gbpplanner): max(0.25 W, sqrt(5 r / (2 - 2 cos(2 pi / N)))) for a map W m "
        "wide, N robots of radius r",
        choices=("radius", "gbpplanner"),
    )
    spawn_rate: float = param(0.0, "robots per second (0: all at t = 0)", unit="1/s", lo=0.0)
    despawn: bool = param(True, "a robot leaves the simulation at its goal (false: it stays)")
    arrive_tol: float | None = optional_length(
        "a robot within this distance of its goal has arrived (left out: its radius)"
    )
    arrive_rule: str = param(
        "goal",
        "when a robot has arrived: within arrive_tol of its goal ('goal'), or on crossing its "
        "exit's cross-section ('exit_line': the line through its goal across the whole width "
        "of the exit corridor, perpendicular to it, crossed heading out; junction layout on "
        "a map with border entries, as magics despawns robots past the map's edge)",
        choices=("goal", "exit_line"),
    )
    arrive_variable: int = param(
        0,
        "which of the robot's planned variables must come within arrive_tol of its goal: "
        "0 its current state; k > 0 the mean of horizon variable k (magics' collaborative "
        "complex runs: 5, with arrive_tol = 10 m); at most K - 1, the horizon state",
        lo=0,
    )
    two_way: bool = param(
        True,
        "dead-ends layout: a robot spawns on the half of a dead end's corridor leading out "
        "and ends on the half leading in (right-hand traffic, a quarter of the corridor width "
        "off its centre line, as magics' complex scenario); false: both at its centre",
    )
    lane_spread: float = param(
        0.0,
        "junction layout: each robot keeps a place across its lane drawn uniformly from a "
        "band this wide around the lane's centre, its whole path offset by it (magics: 5 m "
        "lanes, robots placed at random across them; 0: every robot on the lane's centre)",
        unit="m",
        lo=0.0,
    )
    starts: tuple[tuple[float, float], ...] = param(
        (), "explicit layout: start points [[x, y], ...]", unit="m"
    )
    goals: tuple[tuple[float, float], ...] = param(
        (), "explicit layout: goal points [[x, y], ...]", unit="m"
    )
    streams: tuple[Stream, ...] = param(
        (),
        "streams layout: [[robots.streams]] tables, each a start, waypoints, a period (s), "
        "a count and a delay (s); robot k of a stream is due at delay + k · period, its "
        "global path the polyline start → waypoints (no global planner), its goal the last "
        "waypoint; robots.count must be the streams' total",
        items=Stream,
    )
    streams_unit: str = param(
        "m",
        "streams layout: the streams' points in metres ('m') or map-normalised "
        "('normalised': (u, v) in [0, 1]² over the map's bounds, u east, v north; magics' "
        "formation files)",
        choices=("m", "normalised"),
    )


@dataclass(frozen=True)
class PlanningSpec(_Spec):
    """GBP and the timestep loop (``[planning]``; defaults: the paper's, section IV-B)."""

    SECTION = "planning"
    horizon: float = param(
        5.0,
        "time horizon t_{K-1}; at least one time unit r / (2 v)",
        unit="s",
        lo=0.0,
        open_lo=True,
    )
    dt: float = param(0.1, "simulation timestep", unit="s", lo=0.0, open_lo=True)
    r_comms: float = param(20.0, "communication radius r_comms", unit="m", lo=0.0, open_lo=True)
    comms_failure: float = param(
        0.0, "probability γ a robot's radio is off for a timestep", lo=0.0, hi=1.0
    )
    comms_failure_model: str = param(
        "bernoulli",
        "radios off: each with probability γ ('bernoulli', magics) or exactly round(γ N) "
        "('exact', gbpplanner)",
        choices=("bernoulli", "exact"),
    )
    internal_iterations: int = param(10, "T_I: internal iterations per timestep", lo=0,
                                     hi=10_000)
    external_iterations: int = param(10, "T_E: external iterations per timestep", lo=0,
                                     hi=10_000)
    schedule: str = param(
        "interleave-evenly", "order of the internal and external iterations", choices=SCHEDULES
    )
    sigma_dynamics: float = param(0.1, "σ of the dynamics factor f_d", lo=SIGMA_MIN, hi=SIGMA_MAX)
    sigma_pose: float = param(
        1e-15, "σ of the pose (anchor) factor f_p", lo=SIGMA_MIN, hi=SIGMA_MAX
    )
    sigma_inter_robot: float = param(
        0.005, "σ of the inter-robot factor f_i", lo=SIGMA_MIN, hi=SIGMA_MAX
    )
    sigma_obstacle: float = param(
        0.005, "σ of the obstacle factor f_o", lo=SIGMA_MIN, hi=SIGMA_MAX
    )
    safety_multiplier: float = param(
        2.2, "d_safe = multiplier · r (inter-robot factor)", lo=0.0, open_lo=True, hi=100.0
    )
    obstacle_distance: float = param(
        2.0, "activation distance d_o of the obstacle factor", unit="m", lo=0.0, open_lo=True
    )
    obstacle_from: str = param(
        "edge",
        "obstacle_distance counts from the robot's edge or its centre (the references)",
        choices=("edge", "centre"),
    )
    obstacle_field: str = param(
        "sdf",
        "what the obstacle factor reads: the signed distance field, h = max(0, 1 - d / d_o) "
        "('sdf'), or magics' potential, the map's pixels dilated by obstacle_expansion and "
        "blurred by a Gaussian of obstacle_blur, h in [0, 1] at the robot's centre, 0 outside "
        "the image ('blurred_image'; obstacle_distance and obstacle_from then unused)",
        choices=("sdf", "blurred_image"),
    )
    obstacle_blur: float = param(
        1.0,
        "obstacle_field 'blurred_image': standard deviation of the Gaussian blur (magics' "
        "junction: 1 m, blur 0.01 of a 200-pixel 100 m tile)",
        unit="m",
        lo=0.0,
        open_lo=True,
        hi=1e4,
    )
    obstacle_blur_support: float = param(
        2.0,
        "obstacle_field 'blurred_image': the blur kernel is cut at this many standard "
        "deviations (2: the image crate's blur magics calls)",
        lo=0.0,
        open_lo=True,
        hi=10.0,
    )
    obstacle_expansion: float = param(
        0.0,
        "obstacle_field 'blurred_image': obstacles dilated by this much before the blur "
        "(magics' Structured Junction Twoway, ours: 0.5 m, expansion 0.01 of a 100 m tile "
        "split over two walls; its one-way Structured Junction: 1.25 m, expansion 0.025)",
        unit="m",
        lo=0.0,
        hi=1e4,
    )
    damping: float = param(
        0.0, "message damping α of every factor (0: the paper's, undamped)", lo=0.0, hi=0.99
    )
    inter_robot_damping: float | None = param(
        None,
        "damping α of the inter-robot messages only (left out: as damping)",
        lo=0.0,
        hi=0.99,
        optional=True,
        kind=float,
    )
    obstacle_damping: float | None = param(
        None,
        "damping α of the obstacle messages only (left out: as damping)",
        lo=0.0,
        hi=0.99,
        optional=True,
        kind=float,
    )
    rank_tolerance: float = param(
        RANK_TOL,
        "a belief's pivot below this fraction of its largest diagonal entry is rounding "
        "noise (gaussian.RANK_TOL)",
        lo=0.0,
        hi=1.0,
        open_hi=True,
    )
    horizon_leash: float = param(
        1.2,
        "the horizon state waits while more than this many v·T ahead of the robot "
        "(0: never waits, as gbpplanner and magics)",
        lo=0.0,
        hi=1e6,  # (1e300 overflowed its square: a leash that long never holds)
    )
    warm_start: bool = param(True, "a new robot's anchored chain is solved before it plans")
    motion: str = param(
        "interpolate",
        "how the state moves in a timestep: the plan at dt ('interpolate') or the "
        "references' first-step extrapolation ('first_step')",
        choices=("interpolate", "first_step"),
    )
    external_updates: str = param(
        "inter_robot",
        "factors an external iteration updates: 'inter_robot' (magics) or 'all' (gbpplanner)",
        choices=("inter_robot", "all"),
    )
    horizon_speed: str = param(
        "exponential",
        "horizon state speed: 'exponential' min(v, distance) (both references) or 'arrive' "
        "min(v, distance / dt)",
        choices=("exponential", "arrive"),
    )
    start_at_rest: bool = param(True, "robots start at rest (both references)")
    down_link: str = param(
        "recompute",
        "a down link's copies 'recompute' from the stale view (magics) or 'freeze' (gbpplanner)",
        choices=("recompute", "freeze"),
    )
    link_handshake: bool = param(
        False, "a new inter-robot factor needs both radios on (the references: no)"
    )
    guard_speed_factor: float = param(
        3.0, "the guard flags a robot faster than this many times v_target", lo=0.0, open_lo=True
    )
    guard_margin: float = param(
        10.0, "the guard flags a robot this far outside the map's bounds", unit="m", lo=0.0
    )
    factors: tuple[PlanningFactor, ...] = param(
        (),
        "factor kinds of your own on every robot's horizon graph ([[planning.factors]]: kind "
        "= \"module:Class\", on = all | interior | last | steps | pairs, options, params); "
        "naming a module runs its code: only modules already importable are loaded",
        items=PlanningFactor,
    )

    def passes(self) -> tuple[np.ndarray, np.ndarray]:
        """Per iteration of a timestep, whether it runs an internal and an external pass
        (``schedule`` over ``internal_iterations`` and ``external_iterations``)."""
        return schedule(self.schedule, self.internal_iterations, self.external_iterations)


@dataclass(frozen=True)
class TrackingSpec(_Spec):
    """Following the global path: waypoints (WT) and the tracking factor (PT) (``[tracking]``)."""

    SECTION = "tracking"
    waypoint_threshold: float = param(
        1.0, "the horizon state has reached a waypoint within this", unit="m", lo=0.0,
        open_lo=True,
    )
    sigma_tracking: float = param(
        0.15, "σ of the tracking factor f_t", lo=SIGMA_MIN, hi=SIGMA_MAX
    )
    r_switch: float = param(
        1.0, "switch radius r_switch of the tracking factor", unit="m", lo=0.0, open_lo=True
    )
    d_a: float = param(
        2.0, "saturation distance d_a of the tracking factor", unit="m", lo=0.0, open_lo=True
    )
    s_v: float = param(
        5.0, "forward-pull divisor s_v of the tracking factor", unit="s", lo=0.0, open_lo=True
    )
    tracking_jacobian: str = param(
        "paper",
        "the tracking factor's Jacobian: the paper's eq. 5 ('paper', not a derivative) or "
        "the derivative of h ('exact')",
        choices=("paper", "exact"),
    )
    tracking_switch: str = param(
        "projection_or_passed",
        "when a tracking factor moves to the next segment: within r_switch of the waypoint "
        "('radius', the paper), also once past the segment's end ('radius_or_passed'), its "
        "projection within r_switch of the end ('projection', magics), or that projection "
        "within r_switch of the end or past it ('projection_or_passed')",
        choices=("radius", "radius_or_passed", "projection", "projection_or_passed"),
    )
    tracking_corner: str = param(
        "printed",
        "eq. 3's corner rule: as printed, 'toward_corner', or magics' reading ('magics')",
        choices=("printed", "toward_corner", "magics"),
    )
    tracking_delay: int = param(
        10, "internal iterations a new robot's tracking factors stay off (magics: 10)", lo=0,
        hi=1_000_000,
    )


@dataclass(frozen=True)
class RRTStarSpec(_Spec):
    """The RRT* global planner (``[rrtstar]``, read with ``planner = "rrtstar"``;
    :class:`~gbp_gtsam.scenarios.world.planners.RRTStar`)."""

    SECTION = "rrtstar"
    iterations: int = param(3000, "iteration budget of one path", lo=1, hi=10_000_000)
    step: float | None = optional_length(
        "steering step, and cap of the neighbour radius (magics: 5 m); left out: 4 % of the "
        "map's diagonal"
    )
    smooth: bool = param(True, "shortcut the tree's path (new edges checked as the tree's)")
    first_solution: bool = param(
        False, "stop at the first goal connection (magics) instead of improving the tree"
    )
    check_spacing: float | None = optional_length(
        "check edges only at their ends and at points this far apart (magics: its nodes, "
        "5 m apart); left out: every point of every edge"
    )
    margin: float = param(
        0.0,
        "planning clearance beyond the robot's radius (magics: 1 m, a collision radius of "
        "3 m for its robots of 2 m)",
        unit="m",
        lo=0.0,
    )

    def options(self) -> dict[str, Any]:
        """The :class:`RRTStar` fields these values set."""
        return {
            "max_iterations": self.iterations,
            "step": self.step,
            "smooth": self.smooth,
            "first_solution": self.first_solution,
            "check_spacing": self.check_spacing,
        }


#: section name (as in the file and ``--set``; "" = top level) -> its spec class
SECTIONS: dict[str, type] = {
    "": RunSpec,
    "map": MapSpec,
    "robots": RobotsSpec,
    "planning": PlanningSpec,
    "tracking": TrackingSpec,
    "rrtstar": RRTStarSpec,
}


def section_of(name: str) -> str:
    """The section (``"planning"``, ``""`` for top level...) that defines parameter ``name``.

    Raises:
        ScenarioError: an unknown name (naming its new name if it was renamed).
    """
    for section, cls in SECTIONS.items():
        if name in {f.name for f in dataclasses.fields(cls)}:
            return section
    known = [f.name for cls in SECTIONS.values() for f in dataclasses.fields(cls)]
    raise unknown_key("", name, known)


def check_combinations(
    radius: float, v_target: float, horizon: float, where: str = "", arrive_variable: int = 0
) -> None:
    """What single values cannot show: the horizon must hold one time unit ``r / (2 v)``,
    and ``robots.arrive_variable`` must name one of the ``K`` planned variables.

    Raises:
        ScenarioError: naming the key, its value and the accepted range.
    """
    t0 = time_unit(radius, v_target)
    if not (t0 > 0 and math.isfinite(horizon / t0)):  # r / (2 v) underflowed to 0
        raise ScenarioError(
            f"{where}robots.radius = {radius!r}, robots.v_target = {v_target!r}: the time "
            f"unit r / (2 v) = {t0!r} s is too small for planning.horizon = {horizon!r} s; "
            "expected a radius and speed of a robot"
        )
    H = math.floor(horizon / t0 + 1e-9)
    if H < 1:
        raise ScenarioError(
            f"{where}planning.horizon = {horizon!r}: expected >= one time unit "
            f"robots.radius / (2 robots.v_target) = {radius:g} / (2 · {v_target:g}) = "
            f"{t0:g} s"
        )
    K = horizon_variables(H)
    if K > MAX_HORIZON_VARIABLES:
        raise too_big(
            f"{where}planning.horizon", horizon, "horizon variables per robot K about",
            about_horizon_variables(H), "MAX_HORIZON_VARIABLES",
            f"expected planning.horizon <= {longest_horizon(t0):g} s in steps of {t0:g} s",
        )
    if arrive_variable > K - 1:
        raise ScenarioError(
            f"{where}robots.arrive_variable = {arrive_variable!r}: expected 0 to {K - 1} "
            f"(this horizon has K = {K} variables: planning.horizon = {horizon:g} s in "
            f"steps of {t0:g} s)"
        )


def parameter_table(section: str) -> str:
    """The Markdown table ``| key | default | unit | accepted | meaning |`` of a section."""
    rows = ["| key | default | unit | accepted | meaning |", "|---|---|---|---|---|"]
    for f in dataclasses.fields(SECTIONS[section]):
        d = f.default
        shown = (
            "(left out)" if d is None
            else "[]" if d == ()
            else ('"' + d + '"' if d else '""') if isinstance(d, str)
            else str(d).lower() if isinstance(d, bool)
            else f"{d:g}" if isinstance(d, float)
            else str(d)
        )
        doc = f.metadata["doc"].replace("|", "\\|")
        rows.append(
            f"| `{f.name}` | `{shown}` | {f.metadata['unit']} | {accepted(f)} | {doc} |"
        )
    return "\n".join(rows)
