"""Scenario descriptions: frozen dataclasses loaded from TOML with validation.

A scenario file has top-level keys ``name``, ``description``, ``seed``, ``duration``
(simulated seconds), ``mode`` (``wt`` | ``pt`` | ``local``), ``planner``
(``rrtstar`` | ``sp`` | ``straight``) and three tables: ``[map]`` (see
:meth:`~gbp_gtsam.scenarios.maps.Map.from_dict`), ``[robots]`` (:class:`RobotsSpec`:
who spawns where, when, and goes where) and ``[planning]`` (:class:`PlanningSpec`:
the GBP planner's parameters; defaults are the paper's, section IV-B).

Every error names the file, the key, the value and what was expected, and is raised
before anything runs: unknown keys, wrong types, values out of range, spawn points
inside an obstacle, goals no global path reaches.

Shipped scenarios live in ``gbp_gtsam/scenarios/data/*.toml``; :func:`load_scenario`
takes a shipped name or a path to a user's own file.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from gbp_gtsam.scenarios.maps import Map


class ScenarioError(ValueError):
    """A scenario file is malformed; the message names file, key, value and expectation."""


def _spec(
    default: Any,
    doc: str,
    *,
    lo: float | None = None,
    hi: float | None = None,
    choices: tuple[str, ...] | None = None,
    open_lo: bool = False,
) -> Any:
    """A dataclass field with its validation rule and documentation."""
    return field(
        default=default,
        metadata={"doc": doc, "lo": lo, "hi": hi, "choices": choices, "open_lo": open_lo},
    )


def _check_field(f: dataclasses.Field, value: Any, where: str) -> Any:
    """Validate one value against its field's type and metadata; returns the coerced value."""
    default = f.default
    meta = f.metadata
    name = f"{where}{f.name}"
    if isinstance(default, bool):
        if not isinstance(value, bool):
            raise ScenarioError(f"{name} = {value!r}: expected true or false")
    elif isinstance(default, int):
        if isinstance(value, bool) or not isinstance(value, int):
            raise ScenarioError(f"{name} = {value!r}: expected an integer")
    elif isinstance(default, float):
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ScenarioError(f"{name} = {value!r}: expected a number")
        value = float(value)
        if not math.isfinite(value):
            raise ScenarioError(f"{name} = {value!r}: expected a finite number")
    elif isinstance(default, str):
        if not isinstance(value, str):
            raise ScenarioError(f"{name} = {value!r}: expected a string")
    elif isinstance(default, tuple) or default is None:
        if not isinstance(value, list | tuple):
            raise ScenarioError(f"{name} = {value!r}: expected a list")
        value = _as_points(value, name)
    choices = meta.get("choices")
    if choices and value not in choices:
        raise ScenarioError(f"{name} = {value!r}: expected one of {', '.join(choices)}")
    lo, hi = meta.get("lo"), meta.get("hi")
    if lo is not None and (value < lo or (meta.get("open_lo") and value == lo)):
        rel = ">" if meta.get("open_lo") else ">="
        raise ScenarioError(f"{name} = {value!r}: expected a value {rel} {lo}")
    if hi is not None and value > hi:
        raise ScenarioError(f"{name} = {value!r}: expected a value <= {hi}")
    return value


def _as_points(value: Any, name: str) -> tuple[tuple[float, float], ...]:
    if len(value) == 0:
        return ()
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ScenarioError(f"{name} = {value!r}: expected a list of [x, y] points") from None
    if arr.ndim != 2 or arr.shape[1] != 2 or not np.all(np.isfinite(arr)):
        raise ScenarioError(f"{name} = {value!r}: expected a list of finite [x, y] points")
    return tuple((float(x), float(y)) for x, y in arr)


def _build(cls: type, table: Any, where: str) -> Any:
    """Instantiate dataclass ``cls`` from a TOML table, validating every key."""
    if not isinstance(table, Mapping):
        raise ScenarioError(f"{where.rstrip('.')}: expected a table, got {table!r}")
    fields = {f.name: f for f in dataclasses.fields(cls)}
    unknown = sorted(set(table) - set(fields))
    if unknown:
        raise ScenarioError(
            f"{where}{unknown[0]}: unknown key; expected one of {', '.join(sorted(fields))}"
        )
    kwargs = {k: _check_field(fields[k], v, where) for k, v in table.items()}
    return cls(**kwargs)


@dataclass(frozen=True)
class RobotsSpec:
    """Who spawns where and when, and where they go (metres, seconds)."""

    layout: str = _spec(
        "circle", "spawn layout", choices=("circle", "junction", "dead-ends", "explicit")
    )
    count: int = _spec(10, "number of robots in the run", lo=1, hi=100_000)
    radius: float = _spec(2.0, "robot radius r_R (m)", lo=0.0, open_lo=True)
    v_target: float = _spec(5.0, "target speed (m/s)", lo=0.0, open_lo=True)
    circle_radius: float = _spec(
        25.0, "circle layout: radius of the start circle (m)", lo=0.0, open_lo=True
    )
    spawn_rate: float = _spec(0.0, "robots per second (0 = all at t = 0)", lo=0.0)
    despawn: bool = _spec(True, "robots leave the simulation at their goal")
    arrive_tolerance: float = _spec(
        0.0, "a robot has arrived within this distance of its goal (m; 0: its radius)", lo=0.0
    )
    starts: tuple = _spec((), "explicit layout: start points [[x, y], ...]")
    goals: tuple = _spec((), "explicit layout: goal points [[x, y], ...]")


@dataclass(frozen=True)
class PlanningSpec:
    """Parameters of the GBP planner (defaults: the paper's, section IV-B)."""

    horizon: float = _spec(5.0, "time horizon t_{K-1} (s)", lo=0.0, open_lo=True)
    dt: float = _spec(0.1, "simulation timestep (s)", lo=0.0, open_lo=True)
    r_comms: float = _spec(20.0, "communication radius (m)", lo=0.0)
    comms_failure: float = _spec(
        0.0, "probability a robot's radio is off in a timestep", lo=0.0, hi=1.0
    )
    internal_iterations: int = _spec(10, "T_I per timestep", lo=0, hi=10_000)
    external_iterations: int = _spec(10, "T_E per timestep", lo=0, hi=10_000)
    schedule: str = _spec(
        "interleave-evenly",
        "order of internal/external iterations",
        choices=(
            "interleave-evenly",
            "soon-as-possible",
            "late-as-possible",
            "centred",
            "half-beginning-half-end",
        ),
    )
    sigma_dynamics: float = _spec(0.1, "σ of the dynamics factor", lo=0.0, open_lo=True)
    sigma_pose: float = _spec(1e-15, "σ of the pose (anchor) factor", lo=0.0, open_lo=True)
    sigma_inter_robot: float = _spec(0.005, "σ of the inter-robot factor", lo=0.0, open_lo=True)
    sigma_obstacle: float = _spec(0.005, "σ of the obstacle factor", lo=0.0, open_lo=True)
    sigma_tracking: float = _spec(0.15, "σ of the tracking factor", lo=0.0, open_lo=True)
    safety_multiplier: float = _spec(2.2, "d_safe = multiplier · r", lo=0.0, open_lo=True)
    obstacle_distance: float = _spec(
        2.0, "activation distance d_o of the obstacle factor (m)", lo=0.0, open_lo=True
    )
    obstacle_from: str = _spec(
        "edge",
        "obstacle_distance counts from the robot's edge or its centre",
        choices=("edge", "centre"),
    )
    waypoint_threshold: float = _spec(
        1.0, "a waypoint counts as reached within this (m)", lo=0.0, open_lo=True
    )
    map_resolution: float = _spec(0.25, "distance-field pixel size (m)", lo=0.0, open_lo=True)
    damping: float = _spec(
        0.0, "message damping α of every factor (0: the paper's, undamped)", lo=0.0, hi=0.99
    )
    inter_robot_damping: float = _spec(
        -1.0,
        "damping α of the inter-robot messages only (-1: the same as damping)",
        lo=-1.0,
        hi=0.99,
    )
    obstacle_damping: float = _spec(
        -1.0,
        "damping α of the obstacle messages only (-1: the same as damping)",
        lo=-1.0,
        hi=0.99,
    )
    horizon_leash: float = _spec(
        1.2,
        "the horizon state waits while more than this many v·T ahead of the robot "
        "(0: never waits, as gbpplanner and magics)",
        lo=0.0,
    )
    warm_start: bool = _spec(True, "a new robot's anchored chain is solved before it plans")
    motion: str = _spec(
        "interpolate",
        "how the state moves in a timestep: the plan at dt ('interpolate') or the "
        "references' first-step extrapolation ('first_step')",
        choices=("interpolate", "first_step"),
    )
    tracking_jacobian: str = _spec(
        "paper",
        "the tracking factor's Jacobian: the paper's eq. 5 ('paper', not a derivative) or "
        "the derivative of h ('exact')",
        choices=("paper", "exact"),
    )
    tracking_switch: str = _spec(
        "radius_or_passed",
        "when a tracking factor moves to the next segment: within r_switch of the waypoint "
        "('radius', the paper), also once past the segment's end ('radius_or_passed'), or "
        "its projection within r_switch ('projection', magics)",
        choices=("radius", "radius_or_passed", "projection"),
    )
    tracking_corner: str = _spec(
        "printed",
        "eq. 3's corner rule: as printed, 'toward_corner', or magics' reading (the corner)",
        choices=("printed", "toward_corner", "magics"),
    )
    r_switch: float = _spec(1.0, "tracking factor switch radius r_switch (m)", lo=0.0, open_lo=True)
    d_a: float = _spec(2.0, "tracking factor saturation distance d_a (m)", lo=0.0, open_lo=True)
    s_v: float = _spec(5.0, "tracking factor forward-pull divisor s_v (s)", lo=0.0, open_lo=True)
    external_updates: str = _spec(
        "inter_robot",
        "factors an external iteration updates: 'inter_robot' (magics) or 'all' (gbpplanner)",
        choices=("inter_robot", "all"),
    )
    horizon_speed: str = _spec(
        "exponential",
        "horizon state speed: 'exponential' min(v, distance) (both references) or 'arrive' "
        "min(v, distance / dt)",
        choices=("exponential", "arrive"),
    )
    start_at_rest: bool = _spec(True, "robots start at rest (both references)")
    tracking_delay: int = _spec(
        10, "internal iterations a new robot's tracking factors stay off (magics: 10)", lo=0
    )
    down_link: str = _spec(
        "recompute",
        "a down link's copies 'recompute' from the stale view (magics) or 'freeze' (gbpplanner)",
        choices=("recompute", "freeze"),
    )
    link_handshake: bool = _spec(
        False, "a new inter-robot factor needs both radios on (the references: no)"
    )
    comms_failure_model: str = _spec(
        "bernoulli",
        "radios off: each with probability γ ('bernoulli', magics) or exactly round(γ N) "
        "('exact', gbpplanner)",
        choices=("bernoulli", "exact"),
    )
    guard_speed_factor: float = _spec(
        3.0, "the guard flags a robot faster than this many times v_target", lo=0.0, open_lo=True
    )


@dataclass(frozen=True)
class Scenario:
    """A whole scenario: map, robots, planning parameters, mode and global planner."""

    name: str
    map: Map
    robots: RobotsSpec = field(default_factory=RobotsSpec)
    planning: PlanningSpec = field(default_factory=PlanningSpec)
    description: str = ""
    seed: int = 0
    duration: float = 60.0
    mode: str = "local"
    planner: str = "straight"
    source: str = "<scenario>"

    MODES = ("wt", "pt", "local")
    PLANNERS = ("rrtstar", "sp", "straight")

    @classmethod
    def from_dict(
        cls, d: Mapping[str, Any], source: str = "<scenario>", check: bool = True
    ) -> Scenario:
        """Build and validate a scenario from plain data (parsed TOML).

        Raises:
            ScenarioError: naming ``source``, the key, the bad value and what was expected.
        """
        try:
            return cls._from_dict(d, source, check)
        except ScenarioError as exc:
            raise ScenarioError(f"{source}: {exc}") from None

    @classmethod
    def _check_top(cls, d: Mapping[str, Any], source: str) -> dict[str, Any]:
        """Validate the top-level scalar keys; returns them with defaults filled in."""
        name = d.get("name", Path(source).stem)
        if not isinstance(name, str):
            raise ScenarioError(f"name = {name!r}: expected a string")
        seed = d.get("seed", 0)
        if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
            raise ScenarioError(f"seed = {seed!r}: expected a non-negative integer")
        duration = d.get("duration", 60.0)
        if (
            isinstance(duration, bool)
            or not isinstance(duration, int | float)
            or not duration > 0
            or not math.isfinite(duration)
        ):
            raise ScenarioError(f"duration = {duration!r}: expected a number > 0 (seconds)")
        mode = d.get("mode", "local")
        if mode not in cls.MODES:
            raise ScenarioError(f"mode = {mode!r}: expected one of {', '.join(cls.MODES)}")
        planner = d.get("planner", "straight")
        if planner not in cls.PLANNERS:
            raise ScenarioError(f"planner = {planner!r}: expected one of {', '.join(cls.PLANNERS)}")
        description = d.get("description", "")
        if not isinstance(description, str):
            raise ScenarioError(f"description = {description!r}: expected a string")
        return {
            "name": name,
            "seed": seed,
            "duration": float(duration),
            "mode": mode,
            "planner": planner,
            "description": description,
        }

    @classmethod
    def _from_dict(cls, d: Mapping[str, Any], source: str, check: bool) -> Scenario:
        top = {
            "name",
            "description",
            "seed",
            "duration",
            "mode",
            "planner",
            "map",
            "robots",
            "planning",
        }
        unknown = sorted(set(d) - top)
        if unknown:
            raise ScenarioError(
                f"{unknown[0]}: unknown key; expected one of {', '.join(sorted(top))}"
            )
        if "map" not in d:
            raise ScenarioError("map: missing table [map]")
        scalars = cls._check_top(d, source)
        try:
            world = Map.from_dict(d["map"], source="map")
        except ValueError as exc:
            raise ScenarioError(str(exc)) from None
        robots = _build(RobotsSpec, d.get("robots", {}), "robots.")
        planning = _build(PlanningSpec, d.get("planning", {}), "planning.")
        scenario = cls(map=world, robots=robots, planning=planning, source=source, **scalars)
        if check:
            scenario.check()
        return scenario

    def replace(self, **changes: Any) -> Scenario:
        """A validated copy with top-level keys or ``robots__X`` / ``planning__X`` changed.

        Example: ``scenario.replace(mode="pt", robots__count=5, planning__comms_failure=0.3)``.
        """
        try:
            top = {k: v for k, v in changes.items() if "__" not in k}
            unknown = sorted(
                set(top) - {"name", "description", "seed", "duration", "mode", "planner"}
            )
            if unknown:
                raise ScenarioError(f"{unknown[0]}: not a replaceable top-level key")
            current = {
                k: getattr(self, k)
                for k in ("name", "description", "seed", "duration", "mode", "planner")
            }
            scalars = self._check_top({**current, **top}, self.source)
            tables = {}
            for section, spec in (("robots", RobotsSpec), ("planning", PlanningSpec)):
                base = dataclasses.asdict(getattr(self, section))
                base.update(
                    {
                        k.split("__", 1)[1]: v
                        for k, v in changes.items()
                        if k.startswith(f"{section}__")
                    }
                )
                tables[section] = _build(spec, base, f"{section}.")
        except ScenarioError as exc:
            raise ScenarioError(f"{self.source}: {exc}") from None
        out = dataclasses.replace(self, **scalars, **tables)
        out.check()
        return out

    # -- checks ---------------------------------------------------------------------------
    def spawn_candidates(self) -> tuple[np.ndarray, np.ndarray]:
        """All possible ``(starts, goals)`` points ``(n, 2)`` of the layout."""
        r = self.robots
        if r.layout == "circle":
            ang = 2 * np.pi * np.arange(r.count) / r.count
            starts = r.circle_radius * np.stack([np.cos(ang), np.sin(ang)], axis=1)
            return starts, -starts
        if r.layout == "explicit":
            return np.asarray(r.starts, float).reshape(-1, 2), np.asarray(r.goals, float).reshape(
                -1, 2
            )
        if r.layout == "junction":  # two-way entries: in on the inbound lane, out on the outbound
            return self.map.entries()
        ends = self.map.dead_ends()
        return ends, ends

    def check(self) -> None:
        """Reject spawn points inside obstacles and goals no global path reaches."""
        r = self.robots
        if r.layout == "explicit":
            if len(r.starts) == 0 or len(r.starts) != len(r.goals):
                raise ScenarioError(
                    f"{self.source}: robots.starts/robots.goals: expected two lists of the same "
                    f"non-zero length, got {len(r.starts)} and {len(r.goals)}"
                )
            if len(r.starts) != r.count:
                raise ScenarioError(
                    f"{self.source}: robots.count = {r.count}: expected {len(r.starts)} "
                    "(the number of explicit starts)"
                )
        if r.layout == "dead-ends" and len(self.map.dead_ends()) < 2:
            raise ScenarioError(
                f"{self.source}: robots.layout = {r.layout!r}: the map has "
                f"{len(self.map.dead_ends())} entries/dead ends, expected at least 2"
            )
        if r.layout == "junction" and len(self.map.entries()[0]) < 2:
            raise ScenarioError(
                f"{self.source}: robots.layout = 'junction': the map has "
                f"{len(self.map.entries()[0])} border entries (corridors running into the "
                "grid's edge), expected at least 2"
            )
        starts, goals = self.spawn_candidates()
        for label, pts in (("start", starts), ("goal", goals)):
            bad = np.flatnonzero(self.map.collides_circle(pts, r.radius))
            if bad.size:
                p = pts[bad[0]]
                key = {"circle": "robots.circle_radius", "explicit": f"robots.{label}s"}.get(
                    r.layout, "map"
                )
                raise ScenarioError(
                    f"{self.source}: {key}: {label} point ({p[0]:.2f}, {p[1]:.2f}) m is inside "
                    f"or within the robot radius {r.radius} m of an obstacle"
                )
        if self.mode != "local" or self.planner != "straight":
            self._check_reachable(starts, goals)

    def _check_reachable(self, starts: np.ndarray, goals: np.ndarray) -> None:
        from gbp_gtsam.scenarios.planners import NoPathFound, get_planner

        if self.planner == "rrtstar":
            return  # sampled per robot at run time (its budget decides), not checked here
        planner = get_planner(self.planner)
        rng = np.random.default_rng(self.seed)
        pairs = (
            [(s, g) for s, g in zip(starts, goals, strict=True)]
            if self.robots.layout in ("circle", "explicit")
            else [(s, g) for i, s in enumerate(starts) for j, g in enumerate(goals) if i != j]
        )
        for s, g in pairs:
            try:
                planner.plan(s, g, self.map, rng, self.robots.radius)
            except NoPathFound as exc:
                raise ScenarioError(
                    f"{self.source}: planner = {self.planner!r}: goal ({g[0]:.2f}, {g[1]:.2f}) "
                    f"is unreachable from start ({s[0]:.2f}, {s[1]:.2f}): {exc}"
                ) from None
            except ValueError as exc:  # e.g. the structured planner on a map without tiles
                raise ScenarioError(f"{self.source}: planner = {self.planner!r}: {exc}") from None

    def to_dict(self) -> dict[str, Any]:
        """Plain data (JSON-friendly) of the scenario, the map as its name."""
        return {
            "name": self.name,
            "description": self.description,
            "seed": self.seed,
            "duration": self.duration,
            "mode": self.mode,
            "planner": self.planner,
            "source": self.source,
            "map": self.map.name,
            "robots": {
                k: (list(map(list, v)) if isinstance(v, tuple) else v)
                for k, v in dataclasses.asdict(self.robots).items()
            },
            "planning": dataclasses.asdict(self.planning),
        }


def shipped_scenarios() -> list[str]:
    """Names of the scenarios shipped in ``gbp_gtsam/scenarios/data``."""
    data = resources.files("gbp_gtsam.scenarios") / "data"
    return sorted(p.name[:-5] for p in data.iterdir() if p.name.endswith(".toml"))


def load_scenario(name_or_path: str | Path, check: bool = True) -> Scenario:
    """Load a shipped scenario by name, or a user's TOML file by path.

    Raises:
        ScenarioError: unknown name (listing the shipped ones), unreadable or invalid TOML,
            or any invalid entry (naming the file and key).
    """
    path = Path(name_or_path)
    if path.suffix != ".toml":
        shipped = shipped_scenarios()
        if str(name_or_path) not in shipped:
            raise ScenarioError(
                f"unknown scenario {str(name_or_path)!r}: expected a .toml file or one of "
                f"{', '.join(shipped)}"
            )
        res = resources.files("gbp_gtsam.scenarios") / "data" / f"{name_or_path}.toml"
        text, source = res.read_text(encoding="utf-8"), f"{name_or_path}.toml"
    else:
        try:
            text = path.read_text(encoding="utf-8")
        except OSError as exc:
            raise ScenarioError(f"{path}: cannot read the scenario file: {exc.strerror}") from None
        source = str(path)
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"{source}: not valid TOML: {exc}") from None
    return Scenario.from_dict(data, source=source, check=check)
