"""Scenario descriptions: a map and the parameter sections, loaded from TOML and validated.

A scenario file has top-level keys (:class:`~gbp_gtsam.scenarios.config.params.RunSpec`:
``name``, ``description``, ``seed``, ``duration``, ``mode``, ``planner``, ``solver``,
``record_gap``; ``mode = "orca"`` runs the ORCA baseline,
:mod:`~gbp_gtsam.scenarios.simulation.orca`)
and five tables: ``[map]`` (the geometry of
:meth:`~gbp_gtsam.scenarios.world.Map.from_dict` plus :class:`MapSpec`), ``[robots]``
(:class:`RobotsSpec`), ``[planning]`` (:class:`PlanningSpec`, GBP and the loop) and
``[tracking]`` (:class:`TrackingSpec`), ``[rrtstar]`` (:class:`RRTStarSpec`, the RRT*
planner). Each parameter has one name and one default (the
paper's, section IV-B), defined once in :mod:`gbp_gtsam.scenarios.config.params`.

Every error names the file, the key, the value and what was expected, and is raised
before anything runs (:meth:`Scenario.check`): unknown or renamed keys, wrong types, values
out of range, a horizon shorter than one time unit, spawn points or goals inside an
obstacle or outside the map, a start equal to its goal when following a path, goals no
global path reaches, a distance field too large for memory. Robots that cannot spawn
within the duration give a :class:`ScenarioWarning`.

Shipped scenarios live in ``gbp_gtsam/scenarios/config/data/*.toml``; :func:`load_scenario`
takes a shipped name or a path to a user's own file.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
import warnings
from collections.abc import Mapping
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from gbp_gtsam.scenarios.config.errors import ScenarioError, did_you_mean
from gbp_gtsam.scenarios.config.exit_rule import check_exit_rule
from gbp_gtsam.scenarios.config.limits import (
    MAX_NESTING,
    check_edge_checks,
    check_nesting,
    check_run_size,
    machine_megabytes,
    read_scenario_bytes,
)
from gbp_gtsam.scenarios.config.params import (
    SECTIONS,
    MapSpec,
    PlanningSpec,
    RobotsSpec,
    RRTStarSpec,
    RunSpec,
    TrackingSpec,
    build,
    check_combinations,
    unknown_key,
)
from gbp_gtsam.scenarios.config.presets import gbpplanner_circle_radius
from gbp_gtsam.scenarios.config.streams import check_layout, stream_paths
from gbp_gtsam.scenarios.world import Map

__all__ = [
    "MapSpec",
    "PlanningSpec",
    "RobotsSpec",
    "RunSpec",
    "Scenario",
    "ScenarioError",
    "ScenarioWarning",
    "RRTStarSpec",
    "TrackingSpec",
    "load_scenario",
    "shipped_scenarios",
]

#: Bytes of memory per distance-field pixel while it is built (occupancy, signed distance,
#: padding and scipy's temporaries): the peak measured with tracemalloc is 42 B/pixel on the
#: junction, complex and circle_obstacles maps at 0.25 and 0.1 m (2026-12-18), rounded up;
#: tests/scenarios/config/test_params.py re-measures it.
FIELD_BYTES_PER_PIXEL = 48


class ScenarioWarning(UserWarning):
    """A scenario that runs but not as it reads (e.g. robots due after the duration)."""


_TABLES = ("map", "robots", "planning", "tracking", "rrtstar")
_RUN_KEYS = tuple(f.name for f in dataclasses.fields(RunSpec))


@dataclass(frozen=True)
class Scenario:
    """A whole scenario: the map and the parameter sections (see the module docstring).

    The top-level keys are :attr:`run`'s fields, also readable as attributes
    (``scenario.mode``, ``scenario.seed``, ...).
    """

    map: Map
    run: RunSpec = field(default_factory=RunSpec)
    robots: RobotsSpec = field(default_factory=RobotsSpec)
    planning: PlanningSpec = field(default_factory=PlanningSpec)
    tracking: TrackingSpec = field(default_factory=TrackingSpec)
    rrtstar: RRTStarSpec = field(default_factory=RRTStarSpec)
    map_spec: MapSpec = field(default_factory=MapSpec)
    source: str = "<scenario>"

    MODES = RunSpec.__dataclass_fields__["mode"].metadata["choices"]
    PLANNERS = RunSpec.__dataclass_fields__["planner"].metadata["choices"]

    # the run's keys as attributes
    name = property(lambda self: self.run.name)
    description = property(lambda self: self.run.description)
    seed = property(lambda self: self.run.seed)
    duration = property(lambda self: self.run.duration)
    mode = property(lambda self: self.run.mode)
    planner = property(lambda self: self.run.planner)
    solver = property(lambda self: self.run.solver)
    record_gap = property(lambda self: self.run.record_gap)

    @classmethod
    def from_dict(
        cls, d: Mapping[str, Any], source: str = "<scenario>", check: bool = True
    ) -> Scenario:
        """Build and validate a scenario from plain data (parsed TOML).

        Raises:
            ScenarioError: naming ``source``, the key, the bad value and what was expected.
        """
        try:
            scenario = cls._from_dict(d, source)
        except ScenarioError as exc:
            raise ScenarioError(f"{source}: {exc}") from None
        if check:
            scenario.check()
        return scenario

    @classmethod
    def _from_dict(cls, d: Mapping[str, Any], source: str) -> Scenario:
        if not isinstance(d, Mapping):
            raise ScenarioError(f"expected a table of keys, got {d!r}")
        for k in d:
            if k not in _TABLES and k not in _RUN_KEYS:
                raise unknown_key("", k, [*_RUN_KEYS, *_TABLES])
        if "map" not in d:
            raise ScenarioError("map: missing table [map]")
        top = {k: v for k, v in d.items() if k in _RUN_KEYS}
        top.setdefault("name", Path(source).stem)
        run = build(RunSpec, top, "")
        geometry = d["map"]
        if not isinstance(geometry, Mapping):
            raise ScenarioError(f"map: expected a table, got {geometry!r}")
        spec_keys = {f.name for f in dataclasses.fields(MapSpec)}
        if "map_resolution" in geometry:
            raise unknown_key("map.", "map_resolution", [])
        map_spec = build(MapSpec, {k: v for k, v in geometry.items() if k in spec_keys}, "map.")
        try:
            world = Map.from_dict(
                {k: v for k, v in geometry.items() if k not in spec_keys},
                source="map",
                base=Path(source).parent,
            )
        except ValueError as exc:
            raise ScenarioError(str(exc)) from None
        sections = {s: build(SECTIONS[s], d.get(s, {}), f"{s}.") for s in _TABLES[1:]}
        return cls(map=world, run=run, map_spec=map_spec, source=source, **sections)

    def replace(self, **changes: Any) -> Scenario:
        """A validated copy with top-level keys or ``SECTION__KEY`` values changed.

        ``SECTION`` is ``map``, ``robots``, ``planning``, ``tracking`` or ``rrtstar``;
        ``map__KEY``
        changes :class:`MapSpec` keys (not the geometry). Example:
        ``scenario.replace(mode="pt", robots__count=5, planning__comms_failure=0.3)``.
        """
        attrs = {"": "run", "map": "map_spec", "robots": "robots", "planning": "planning",
                 "tracking": "tracking", "rrtstar": "rrtstar"}
        tables: dict[str, dict[str, Any]] = {s: {} for s in attrs}
        try:
            for key, value in changes.items():
                section, sep, name = key.partition("__")
                if not sep:
                    section, name = "", key
                if section not in attrs:
                    raise ScenarioError(
                        f"{section}.{name}: unknown section {section!r}"
                        f"{did_you_mean(section, [s for s in attrs if s])}; expected one of "
                        f"{', '.join(s for s in attrs if s)} or a top-level key"
                    )
                tables[section][name] = value
            out = {}
            for section, new in tables.items():
                if not new:
                    continue
                spec = getattr(self, attrs[section])
                base = {f.name: getattr(spec, f.name) for f in dataclasses.fields(spec)}
                for k in new:
                    if k not in base:
                        raise unknown_key(f"{section}." if section else "", k, list(base))
                out[attrs[section]] = build(
                    SECTIONS[section], {**base, **new}, f"{section}." if section else ""
                )
        except ScenarioError as exc:
            raise ScenarioError(f"{self.source}: {exc}") from None
        scenario = dataclasses.replace(self, **out)
        scenario.check()
        return scenario

    # -- checks ---------------------------------------------------------------------------
    def spawn_candidates(self) -> tuple[np.ndarray, np.ndarray]:
        """All possible ``(starts, goals)`` points ``(n, 2)`` of the layout."""
        r = self.robots
        if r.layout == "circle":
            ang = 2 * np.pi * np.arange(r.count) / r.count
            starts = self.circle_radius() * np.stack([np.cos(ang), np.sin(ang)], axis=1)
            return starts, -starts
        if r.layout == "explicit":
            return np.asarray(r.starts, float).reshape(-1, 2), np.asarray(r.goals, float).reshape(
                -1, 2
            )
        if r.layout == "streams":  # each stream's start, and its last waypoint as the goal
            paths = self.stream_paths()
            return np.array([p[0] for p in paths]), np.array([p[-1] for p in paths])
        if r.layout == "junction":  # two-way entries: in on the inbound lane, out on the outbound
            return self.map.entries()
        if r.two_way:  # leave by the outbound half of a dead end, arrive on the inbound half
            return self.map.two_way_ends(self.wall_clearance())
        ends = self.map.dead_ends()
        return ends, ends

    def stream_paths(self) -> list[np.ndarray]:
        """The streams layout: each ``[[robots.streams]]`` route ``(n_i, 2)`` in metres."""
        return stream_paths(self.robots.streams, self.robots.streams_unit, self.map.bounds)

    def circle_radius(self) -> float:
        """The circle layout's start radius (m): ``robots.circle_radius``, or with
        ``robots.circle_rule = "gbpplanner"`` gbpplanner's formation,
        ``max(0.25 W, sqrt(5 r / (2 - 2 cos(2 pi / N))))`` for the map's width ``W`` (its
        ``WORLD_SZ``), ``N`` robots of radius ``r`` (about 5 r of arc between neighbours;
        one robot: ``0.25 W``)."""
        r = self.robots
        if r.circle_rule == "radius":
            return r.circle_radius
        xmin, xmax, _, _ = self.map.bounds
        return gbpplanner_circle_radius(r.count, r.radius, xmax - xmin)

    def wall_clearance(self) -> float:
        """Centre-to-wall distance (m) below which the obstacle factor acts on a robot:
        ``radius + obstacle_distance`` (distance from the edge) or ``obstacle_distance``
        (from the centre, at least the radius)."""
        p, r = self.planning, self.robots.radius
        if p.obstacle_from == "edge":
            return r + p.obstacle_distance
        return max(p.obstacle_distance, r)

    def check(self) -> None:
        """Every combination the planner needs, before anything runs.

        Raises:
            ScenarioError: naming the file, the key, the value and the accepted range.
        Warns:
            ScenarioWarning: robots due to spawn after the duration (they never run).
        """
        try:
            self._check()
        except ScenarioError as exc:
            raise ScenarioError(f"{self.source}: {exc}") from None

    def _check(self) -> None:
        r = self.robots
        check_combinations(r.radius, r.v_target, self.planning.horizon,
                           arrive_variable=r.arrive_variable)
        self._check_sizes()
        self._check_orca()
        if r.layout == "explicit":
            if len(r.starts) == 0 or len(r.starts) != len(r.goals):
                raise ScenarioError(
                    f"robots.starts/robots.goals: expected two lists of the same "
                    f"non-zero length, got {len(r.starts)} and {len(r.goals)}"
                )
            if len(r.starts) != r.count:
                raise ScenarioError(
                    f"robots.count = {r.count}: expected {len(r.starts)} "
                    "(the number of explicit starts)"
                )
        if r.layout == "dead-ends" and len(self.map.dead_ends()) < 2:
            raise ScenarioError(
                f"robots.layout = {r.layout!r}: the map has "
                f"{len(self.map.dead_ends())} entries/dead ends, expected at least 2"
            )
        if r.layout == "junction" and len(self.map.entries()[0]) < 2:
            raise ScenarioError(
                f"{self.source}: robots.layout = 'junction': the map has "
                f"{len(self.map.entries()[0])} border entries (corridors running into the "
                "grid's edge), expected at least 2"
            )
        check_layout(r, self.map, self.map_spec, self.duration, self.source, ScenarioWarning)
        self._check_lanes()
        starts, goals = self.spawn_candidates()
        key = {"circle": "robots.circle_radius" if r.circle_rule == "radius"
               else "robots.circle_rule"}.get(r.layout, "robots.layout")
        xmin, xmax, ymin, ymax = self.map.bounds
        for label, pts in (("start", starts), ("goal", goals)):
            where = f"robots.{label}s" if r.layout == "explicit" else key
            out = np.flatnonzero(
                (pts[:, 0] < xmin) | (pts[:, 0] > xmax) | (pts[:, 1] < ymin) | (pts[:, 1] > ymax)
            )
            if out.size:
                p = pts[out[0]]
                raise ScenarioError(
                    f"{where}: {label} point ({p[0]:.2f}, {p[1]:.2f}) m is outside the map's "
                    f"bounds [{xmin:g}, {xmax:g}] x [{ymin:g}, {ymax:g}] m"
                )
            bad = np.flatnonzero(self.map.collides_circle(pts, r.radius))
            if bad.size:
                p = pts[bad[0]]
                raise ScenarioError(
                    f"{where if r.layout in ('circle', 'explicit') else 'map'}: {label} point "
                    f"({p[0]:.2f}, {p[1]:.2f}) m is inside or within the robot radius "
                    f"{r.radius} m of an obstacle"
                )
        if self.mode != "local" and r.layout == "explicit":
            same = np.flatnonzero(np.linalg.norm(starts - goals, axis=1) < 1e-9)
            if same.size:
                p = starts[same[0]]
                raise ScenarioError(
                    f"robots.goals: robot {same[0]}'s goal equals its start ({p[0]:.2f}, "
                    f"{p[1]:.2f}) m: a zero-length path cannot be followed in mode "
                    f"{self.mode!r}; expected a goal away from the start (or mode = 'local')"
                )
        if self.has_obstacles():
            from gbp_gtsam.scenarios.world import ThinWallError

            try:  # a wall thinner than the field's pixels would be driven through
                self.map.check_resolution(self.map_spec.resolution)
            except ThinWallError as exc:
                raise ScenarioError(f"map.resolution: {exc}") from None
        if (self.mode != "local" or self.planner != "straight") and r.layout != "streams":
            self._check_reachable(starts, goals)  # (streams: their polylines, checked above)
        if r.spawn_rate > 0 and (r.count - 1) / r.spawn_rate >= self.duration:
            never = r.count - math.ceil(self.duration * r.spawn_rate - 1e-9)
            warnings.warn(
                f"{self.source}: robots.spawn_rate = {r.spawn_rate:g} /s with robots.count = "
                f"{r.count}: {never} robot(s) are due after duration = {self.duration:g} s "
                "and never spawn",
                ScenarioWarning,
                stacklevel=3,
            )

    def _check_orca(self) -> None:
        """The ORCA baseline runs no GBP: an LM solver or an LM gap would be ignored."""
        if self.mode != "orca":
            return
        if self.solver != "gbp":
            raise ScenarioError(
                f"solver = {self.solver!r}: mode = 'orca' (the ORCA baseline) solves no factor "
                "graph; expected solver = 'gbp' (the default) or another mode"
            )
        if self.record_gap:
            raise ScenarioError(
                "record_gap = true: mode = 'orca' (the ORCA baseline) has no factor graph to "
                "compare with the joint LM optimum; expected record_gap = false or another mode"
            )

    def _check_sizes(self) -> None:
        """Every size of the run bounded before the work (``config/limits.py``): timesteps,
        robot-steps, variables, RRT*'s edge checks, the distance field's memory."""
        from gbp_gtsam.scenarios.config.timesteps import horizon_timesteps

        K = len(horizon_timesteps(self.robots.radius, self.robots.v_target,
                                  self.planning.horizon)[1])
        check_run_size(self.robots.count, self.duration, self.planning.dt, K)
        if self.planner == "rrtstar":
            xmin, xmax, ymin, ymax = self.map.bounds
            check_edge_checks(self.rrtstar.check_spacing, math.hypot(xmax - xmin, ymax - ymin))
        self._check_field_size()

    def _check_lanes(self) -> None:
        """A lane spread needs the junction layout's lanes and must keep robots in them;
        the exit rule needs the map's exits (:func:`check_exit_rule`)."""
        check_exit_rule(self)
        r = self.robots
        if r.lane_spread == 0.0:
            return
        if r.layout != "junction":
            raise ScenarioError(
                f"robots.lane_spread = {r.lane_spread:g}: only the 'junction' layout has lanes "
                f"to spread robots across; expected 0 with robots.layout = {r.layout!r}"
            )
        lane = self.map.tiles.width_m / 4 if self.map.tiles is not None else 0.0
        widest = 2.0 * (lane - r.radius)
        if r.lane_spread > widest + 1e-9:
            raise ScenarioError(
                f"robots.lane_spread = {r.lane_spread:g} m: a robot of radius {r.radius:g} m "
                f"would leave its lane (half-width {lane:g} m: a quarter of the corridor); "
                f"expected at most 2 · ({lane:g} - {r.radius:g}) = {max(widest, 0.0):g} m"
            )

    def has_obstacles(self) -> bool:
        """Whether the planner needs the map's distance field (any obstacle or wall)."""
        w = self.map
        return bool(
            w.tiles is not None or w.polygons or w.boxes or w.walled or w.image is not None
        )

    def field_megabytes(self) -> float:
        """Estimated memory (MB) to build the distance field at ``map.resolution``."""
        h, w = self._field_shape()
        return h * w * FIELD_BYTES_PER_PIXEL / 1e6

    def _field_shape(self) -> tuple[float, float]:
        """The field's ``(H, W)`` pixels as floats (``inf`` past float range, no overflow)."""
        xmin, xmax, ymin, ymax = self.map.bounds
        res = self.map_spec.resolution
        h, w = (ymax - ymin) / res, (xmax - xmin) / res
        if math.isfinite(h) and math.isfinite(w) and max(h, w) < 1e15:
            hi, wi = self.map.image_shape(res)
            return float(hi), float(wi)
        return h, w

    def _check_field_size(self) -> None:
        if not self.has_obstacles():
            return
        mb, asked = self.field_megabytes(), self.map_spec.max_field_mb
        machine = machine_megabytes()
        limit = asked if machine is None else min(asked, machine)
        if mb > limit:
            if limit < asked:  # map.max_field_mb above what this machine has
                raise ScenarioError(
                    f"map.max_field_mb = {asked:g}: the distance field would need about "
                    f"{mb:,.0f} MB at map.resolution = {self.map_spec.resolution:g} m, more "
                    f"than this machine's memory ({machine:,.0f} MB, MemTotal); expected a "
                    "coarser map.resolution or a smaller map"
                )
            h, w = self._field_shape()
            xmin, xmax, ymin, ymax = self.map.bounds
            size = (
                f"map.tiles.tile_size = {self.map.tiles.tile_size:g} m"
                if self.map.tiles is not None
                else f"map.bounds = [{xmin:g}, {xmax:g}, {ymin:g}, {ymax:g}] m"
            )
            if self.map.image is not None:
                size = (f"the image {self.map.image.source!r} over {xmax - xmin:g} x "
                        f"{ymax - ymin:g} m")
            raise ScenarioError(
                f"map.resolution = {self.map_spec.resolution:g} m: the distance field would "
                f"be {h:.0f} x {w:.0f} pixels, about {mb:,.0f} MB ({size}); expected at most "
                f"map.max_field_mb = {limit:g} MB: use a coarser resolution or a smaller map"
            )

    def _check_reachable(self, starts: np.ndarray, goals: np.ndarray) -> None:
        from gbp_gtsam.scenarios.world import NoPathFound

        pairs = (
            [(s, g) for s, g in zip(starts, goals, strict=True)]
            if self.robots.layout in ("circle", "explicit")
            else [(s, g) for i, s in enumerate(starts) for j, g in enumerate(goals) if i != j]
        )
        if self.planner == "rrtstar":
            self._check_connected(pairs)
            return  # RRT* itself samples per robot at run time (its budget decides)
        planner = self.global_planner()
        rng = np.random.default_rng(self.seed)
        clearance = self.planning_clearance()
        for s, g in pairs:
            try:
                planner.plan(s, g, self.map, rng, clearance)
            except NoPathFound as exc:
                raise ScenarioError(
                    f"planner = {self.planner!r}: goal ({g[0]:.2f}, {g[1]:.2f}) "
                    f"is unreachable from start ({s[0]:.2f}, {s[1]:.2f}): {exc}"
                ) from None
            except ValueError as exc:  # e.g. the structured planner on a map without tiles
                raise ScenarioError(f"planner = {self.planner!r}: {exc}") from None

    def global_planner(self) -> Any:
        """The global planner ``planner`` names, with the ``[rrtstar]`` options for RRT*
        (a :class:`~gbp_gtsam.scenarios.world.planners.GlobalPlanner`)."""
        from gbp_gtsam.scenarios.world import get_planner

        options = self.rrtstar.options() if self.planner == "rrtstar" else {}
        return get_planner(self.planner, **options)

    def planning_clearance(self) -> float:
        """How far (m) a global path keeps from the obstacles: the robot's radius, plus
        ``rrtstar.margin`` with RRT*."""
        extra = self.rrtstar.margin if self.planner == "rrtstar" else 0.0
        return self.robots.radius + extra

    def _check_connected(self, pairs: list[tuple[np.ndarray, np.ndarray]]) -> None:
        """RRT*: each goal must lie in its start's free region at the robot's clearance."""
        if not self.has_obstacles():
            return
        from scipy import ndimage

        res = self.map_spec.resolution
        occupied, extent = self.map.occupancy(res)
        clearance = self.planning_clearance()
        free = ndimage.distance_transform_edt(~occupied) * res > clearance
        labels, _ = ndimage.label(free)
        h, w = occupied.shape

        def label(p: np.ndarray) -> int:
            col = min(w - 1, max(0, int((p[0] - extent[0]) / res)))
            row = min(h - 1, max(0, int((extent[3] - p[1]) / res)))
            return int(labels[row, col])

        for s, g in pairs:
            ls, lg = label(s), label(g)
            if ls and lg and ls != lg:
                raise ScenarioError(
                    f"planner = 'rrtstar': goal ({g[0]:.2f}, {g[1]:.2f}) is unreachable from "
                    f"start ({s[0]:.2f}, {s[1]:.2f}) at a clearance of {clearance:g} m "
                    f"(robots.radius + rrtstar.margin; no free corridor joins them at "
                    f"map.resolution = {res:g} m)"
                )

    def to_dict(self) -> dict[str, Any]:
        """Plain data (JSON-friendly): every section's values, the map as its name."""
        def plain(spec: Any) -> dict[str, Any]:
            out: dict[str, Any] = {}
            for f in dataclasses.fields(spec):
                v = getattr(spec, f.name)
                if f.name in ("factors", "streams"):  # tables, as the file writes them
                    if v:  # (left out when there are none: the planner's own factors only)
                        out[f.name] = [x.to_dict() for x in v]
                    continue
                if f.name == "streams_unit" and not spec.streams:
                    continue  # (no streams: nothing in that unit)
                out[f.name] = list(map(list, v)) if isinstance(v, tuple) else v
            return out

        return {
            **plain(self.run),
            "source": self.source,
            "map": {"name": self.map.name, **plain(self.map_spec)},
            "robots": plain(self.robots),
            "planning": plain(self.planning),
            "tracking": plain(self.tracking),
            "rrtstar": plain(self.rrtstar),
        }


def shipped_scenarios() -> list[str]:
    """Names of the scenarios shipped in ``gbp_gtsam/scenarios/config/data``."""
    data = resources.files("gbp_gtsam.scenarios.config") / "data"
    return sorted(p.name[:-5] for p in data.iterdir() if p.name.endswith(".toml"))


def _decode(raw: bytes, source: str) -> str:
    """The file's text; a binary or non-UTF-8 file is a clean error."""
    if b"\x00" in raw:
        raise ScenarioError(f"{source}: a binary file (NUL bytes), expected a TOML text file")
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = raw[: exc.start].count(b"\n") + 1
        raise ScenarioError(
            f"{source}: not UTF-8 text (byte 0x{raw[exc.start]:02x} on line {line}); "
            "expected a TOML file encoded as UTF-8"
        ) from None


def load_scenario(name_or_path: str | Path, check: bool = True) -> Scenario:
    """Load a shipped scenario by name, or a user's TOML file by path.

    Raises:
        ScenarioError: unknown name (listing the shipped ones), unreadable, binary, non-UTF-8
            or invalid TOML, or any invalid entry (naming the file and key).
    """
    path = Path(name_or_path)
    if path.suffix != ".toml":
        shipped = shipped_scenarios()
        if str(name_or_path) not in shipped:
            raise ScenarioError(
                f"unknown scenario {str(name_or_path)!r}"
                f"{did_you_mean(str(name_or_path), shipped)}: expected a .toml file or one of "
                f"{', '.join(shipped)}"
            )
        res = resources.files("gbp_gtsam.scenarios.config") / "data" / f"{name_or_path}.toml"
        raw, source = res.read_bytes(), f"{name_or_path}.toml"
    else:
        raw, source = read_scenario_bytes(path), str(path)
    text = _decode(raw, source)
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"{source}: not valid TOML: {exc}") from None
    except RecursionError:  # tomllib recurses once per nested table or array
        raise ScenarioError(
            f"{source}: nested too deep for the TOML reader (more than {MAX_NESTING} tables "
            "or arrays deep, gbp_gtsam.scenarios.config.limits); expected a scenario table"
        ) from None
    check_nesting(data, source)
    return Scenario.from_dict(data, source=source, check=check)
