"""Robot streams: robots entering one after another on a hand-written route
(``[[robots.streams]]``, ``robots.layout = "streams"``).

A stream is a start, a list of waypoints, a period, a count and a delay::

    [robots]
    layout = "streams"
    streams_unit = "normalised"     # or "m" (the default)
    [[robots.streams]]
    start = [0.07, 0.515]
    waypoints = [[0.54, 0.515], [0.54, 0.915]]
    period = 8.0                    # s between two of its robots
    count = 10                      # robots it sends
    delay = 2.0                     # s before its first

Its robot ``k`` (``k = 0 .. count - 1``) is due at ``delay + k · period`` seconds; its
global path is the polyline start → waypoints (no global planner), its goal the last
waypoint. This is how magics (the paper's simulator) writes the scenario of the paper's
collaborative structured-planner runs, "Collaborative Complex": 19 such streams, with
points in *map-normalised* coordinates, ``(u, v)`` in ``[0, 1]²`` over the map's bounds,
``u`` east and ``v`` north (``streams_unit = "normalised"``):
``x = xmin + u · (xmax − xmin)``, ``y = ymin + v · (ymax − ymin)``.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from gbp_gtsam.scenarios.config.errors import ScenarioError, did_you_mean

#: what a ``[[robots.streams]]`` table holds, in words (errors and the parameter table)
ACCEPTED = ("a list of tables {start, waypoints, period, count, delay} (docs/scenarios.md, "
            "\"Robot streams\")")
#: the keys of a stream's table, and what each accepts
KEYS: dict[str, str] = {
    "start": "a point [x, y] of two finite numbers",
    "waypoints": "a non-empty list of points [x, y] of two finite numbers",
    "period": "a number > 0 (s)",
    "count": "an integer in [1, 100000]",
    "delay": "a number >= 0 (s)",
}
#: the most robots one stream may send (the run's own total is bounded by config/limits.py)
MAX_STREAM_COUNT = 100_000


@dataclass(frozen=True)
class Stream:
    """One stream of robots (see the module docstring); points in the scenario's
    ``robots.streams_unit`` (metres, or map-normalised).

    Attributes:
        start: ``(x, y)`` where its robots spawn.
        waypoints: ``((x, y), ...)`` its route after the start; the last is the goal.
        period: seconds between two of its robots (> 0).
        count: how many robots it sends (>= 1).
        delay: seconds before its first robot (>= 0).
    """

    start: tuple[float, float]
    waypoints: tuple[tuple[float, float], ...]
    period: float
    count: int = 1
    delay: float = 0.0

    def __post_init__(self) -> None:
        Stream.coerce(self.to_dict(), "stream")  # the same rules from Python as from a file

    def due_times(self) -> list[float]:
        """When its robots are due (s): ``delay + k · period`` for ``k < count``."""
        return [self.delay + k * self.period for k in range(self.count)]

    def points(self) -> np.ndarray:
        """``(1 + len(waypoints), 2)``: the start, then the waypoints (its unit)."""
        return np.array([self.start, *self.waypoints], dtype=float)

    def to_dict(self) -> dict[str, Any]:
        """The table a scenario file writes for this stream."""
        return {
            "start": list(self.start),
            "waypoints": [list(w) for w in self.waypoints],
            "period": self.period,
            "count": self.count,
            "delay": self.delay,
        }

    # -- from a scenario file ----------------------------------------------------------------
    @classmethod
    def coerce(cls, value: Any, where: str) -> Stream:
        """A :class:`Stream` from itself or from a ``[[robots.streams]]`` table.

        Raises:
            ScenarioError: ``"{where}.KEY = VALUE: expected ..."``.
        """
        if isinstance(value, Stream):
            return value
        if not isinstance(value, Mapping):
            raise ScenarioError(f"{where} = {value!r}: expected a table with "
                                f"{', '.join(KEYS)}")
        for k in value:
            if k not in KEYS:
                raise ScenarioError(f"{where}.{k}: unknown key{did_you_mean(str(k), KEYS)}; "
                                    f"expected one of {', '.join(KEYS)}")
        for k in ("start", "waypoints", "period"):
            if k not in value:
                raise ScenarioError(f"{where}.{k}: missing (expected {KEYS[k]})")
        start = _point(value["start"], f"{where}.start")
        wps = value["waypoints"]
        if not isinstance(wps, list | tuple) or len(wps) == 0:
            raise ScenarioError(f"{where}.waypoints = {wps!r}: expected {KEYS['waypoints']}")
        waypoints = tuple(_point(w, f"{where}.waypoints[{j}]") for j, w in enumerate(wps))
        period = _number(value["period"], f"{where}.period", KEYS["period"], lambda x: x > 0)
        delay = _number(value.get("delay", 0.0), f"{where}.delay", KEYS["delay"],
                        lambda x: x >= 0)
        count = value.get("count", 1)
        if (isinstance(count, bool) or not isinstance(count, int | np.integer)
                or not 1 <= count <= MAX_STREAM_COUNT):
            raise ScenarioError(f"{where}.count = {count!r}: expected {KEYS['count']}")
        out = object.__new__(cls)  # (validated above: skip __post_init__'s second pass)
        for name, v in (("start", start), ("waypoints", waypoints), ("period", period),
                        ("count", int(count)), ("delay", delay)):
            object.__setattr__(out, name, v)
        return out

    @staticmethod
    def check_all(streams: tuple[Stream, ...], where: str) -> None:
        """The streams together: nothing to check across them (each start may be shared,
        as magics' streams share their dead ends; the spawn queue orders them)."""


def _point(value: Any, where: str) -> tuple[float, float]:
    ok = (
        isinstance(value, list | tuple)
        and len(value) == 2
        and all(isinstance(c, int | float | np.integer | np.floating) and not isinstance(c, bool)
                for c in value)
        and all(math.isfinite(float(c)) for c in value)
    )
    if not ok:
        raise ScenarioError(f"{where} = {value!r}: expected {KEYS['start']}")
    return float(value[0]), float(value[1])


def _number(value: Any, where: str, expected: str, ok: Any) -> float:
    if (isinstance(value, bool) or not isinstance(value, int | float | np.number)
            or not math.isfinite(float(value)) or not ok(float(value))):
        raise ScenarioError(f"{where} = {value!r}: expected {expected}")
    return float(value)


def _shown(p: np.ndarray) -> str:
    return f"[{float(p[0]):g}, {float(p[1]):g}]"


def to_metres(points: np.ndarray, unit: str, bounds: tuple[float, float, float, float]
              ) -> np.ndarray:
    """Points ``(n, 2)`` in ``unit`` (``"m"`` or ``"normalised"``) as metres, given the
    map's ``bounds`` ``(xmin, xmax, ymin, ymax)`` (m)."""
    if unit == "m":
        return np.asarray(points, dtype=float)
    xmin, xmax, ymin, ymax = bounds
    p = np.asarray(points, dtype=float)
    return np.stack([xmin + p[:, 0] * (xmax - xmin), ymin + p[:, 1] * (ymax - ymin)], axis=1)


def stream_paths(streams: tuple[Stream, ...], unit: str,
                 bounds: tuple[float, float, float, float]) -> list[np.ndarray]:
    """Each stream's global path ``(n_i, 2)`` in metres: its start, then its waypoints."""
    return [to_metres(s.points(), unit, bounds) for s in streams]


def check_streams(
    streams: tuple[Stream, ...], unit: str, world: Any, radius: float, resolution: float
) -> None:
    """Every point of every stream on the map and clear of obstacles by the robot's radius,
    and every leg (start → waypoint → ...) of positive length and clear along its length
    (sampled at ``resolution`` m).

    Raises:
        ScenarioError: naming ``robots.streams[i].start`` / ``.waypoints[j]``, the point
            (in the file's unit and in metres) and what was expected.
    """
    xmin, xmax, ymin, ymax = world.bounds
    for i, (s, path) in enumerate(zip(streams, stream_paths(streams, unit, world.bounds),
                                      strict=True)):
        names = [f"robots.streams[{i}].start"] + [
            f"robots.streams[{i}].waypoints[{j}]" for j in range(len(s.waypoints))]
        raw = s.points()
        for name, p, q in zip(names, path, raw, strict=True):
            shown = _shown(q) + ("" if unit == "m" else f" ({unit}; {p[0]:.2f}, "
                                                              f"{p[1]:.2f} m)")
            if not (xmin <= p[0] <= xmax and ymin <= p[1] <= ymax):
                bound = ("[0, 1] x [0, 1]" if unit != "m"
                         else f"[{xmin:g}, {xmax:g}] x [{ymin:g}, {ymax:g}] m")
                raise ScenarioError(f"{name} = {shown}: outside the map; expected a point "
                                    f"in {bound}")
            if bool(world.collides_circle(p[None], radius)[0]):
                raise ScenarioError(f"{name} = {shown}: inside or within the robot radius "
                                    f"{radius:g} m of an obstacle; expected a free point")
        for j in range(len(path) - 1):
            a, b = path[j], path[j + 1]
            length = float(np.linalg.norm(b - a))
            if length < 1e-9:
                raise ScenarioError(f"{names[j + 1]} = {_shown(raw[j + 1])}: the same point as "
                                    f"{names[j].split('.')[-1]}; expected a leg of positive "
                                    "length")
            n = max(2, int(math.ceil(length / resolution)) + 1)
            pts = a + np.linspace(0.0, 1.0, n)[:, None] * (b - a)
            hit = np.flatnonzero(world.collides_circle(pts, radius))
            if hit.size:
                c = pts[hit[0]]
                raise ScenarioError(
                    f"{names[j + 1]} = {_shown(raw[j + 1])}: the leg from "
                    f"{names[j].split('.', 2)[-1]} runs into an obstacle at ({c[0]:.2f}, "
                    f"{c[1]:.2f}) m (robot radius {radius:g} m); expected a straight leg "
                    "clear of the walls"
                )


def check_layout(robots: Any, world: Any, map_spec: Any, duration: float, source: str,
                 warning: type[Warning]) -> None:
    """The streams layout's rules on a ``[robots]`` section (a ``RobotsSpec``): streams
    given, and only with ``layout = "streams"``; no other layout's keys (starts, goals,
    spawn_rate, lane_spread); ``robots.count`` the streams' total; every point and leg on
    the map and clear (:func:`check_streams`, sampled at ``map_spec.resolution``). Robots
    due at or after ``duration`` s give a ``warning`` naming ``source``.

    Raises:
        ScenarioError: naming the key, its value and what was expected.
    """
    r = robots
    if r.layout != "streams":
        if r.streams:
            raise ScenarioError(
                f"robots.streams: {len(r.streams)} stream(s) given with robots.layout = "
                f"{r.layout!r}; expected robots.layout = 'streams' (or no streams)"
            )
        return
    if not r.streams:
        raise ScenarioError("robots.streams: none given; expected at least one "
                            "[[robots.streams]] table with robots.layout = 'streams'")
    for key, value, unset in (("starts", r.starts, ()), ("goals", r.goals, ()),
                              ("spawn_rate", r.spawn_rate, 0.0),
                              ("lane_spread", r.lane_spread, 0.0)):
        if value != unset:
            raise ScenarioError(
                f"robots.{key} = {value!r}: another layout's key; expected it left out with "
                "robots.layout = 'streams' (each stream has its own start, waypoints, period, "
                "count and delay)"
            )
    total = sum(s.count for s in r.streams)
    if r.count != total:
        raise ScenarioError(
            f"robots.count = {r.count}: expected {total}, the streams' total "
            f"({' + '.join(str(s.count) for s in r.streams)})"
        )
    check_streams(r.streams, r.streams_unit, world, r.radius, map_spec.resolution)
    late = sum(t >= duration for s in r.streams for t in s.due_times())
    if late:
        warnings.warn(f"{source}: robots.streams: {late} robot(s) are due at or after "
                      f"duration = {duration:g} s and never spawn", warning, stacklevel=5)
