"""The exits of a map as cross-sections: where a robot leaving by a border entry has left.

An exit's *cross-section* is the segment across its corridor through the entry's centre-line
point (half a corridor width inside the grid's border, :meth:`Map.dead_ends`),
perpendicular to the corridor and as wide as it. A robot whose goal lies on it has left when
its motion over a timestep crosses it heading out of the map, at a point of the segment (the
rule ``robots.arrive_rule = "exit_line"``; magics despawns robots past the map's edge). A
robot pushed onto the other half of its exit corridor passes its goal metres away, but it
still crosses the segment.

Conventions: points ``(n, 2)`` m, x east, y north.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gbp_gtsam.scenarios.world.geometry import Array

#: A goal within this distance (m) of a cross-section's line, and inside its width, is on it.
ON_LINE_TOL = 1e-6


@dataclass(frozen=True, eq=False)
class ExitLines:
    """``k`` exit cross-sections.

    Attributes:
        points: ``(k, 2)`` m, each exit's centre-line point (the segment's middle).
        directions: ``(k, 2)`` unit vectors along each corridor, pointing out of the map.
        half_widths: ``(k,)`` m, half of each corridor's width (the segment's half-length).
    """

    points: Array
    directions: Array
    half_widths: Array

    def __post_init__(self) -> None:
        k = len(self.points)
        if (
            np.shape(self.points) != (k, 2)
            or np.shape(self.directions) != (k, 2)
            or np.shape(self.half_widths) != (k,)
        ):
            raise ValueError(
                "ExitLines: expected points (k, 2), directions (k, 2) and half_widths (k,), "
                f"got {np.shape(self.points)}, {np.shape(self.directions)}, "
                f"{np.shape(self.half_widths)}"
            )
        norm = np.linalg.norm(self.directions, axis=1) if k else np.ones(0)
        if not (np.all(np.abs(norm - 1) < 1e-9) and np.all(self.half_widths > 0)):
            raise ValueError(
                "ExitLines: expected unit directions and positive half widths, got "
                f"|u| = {norm.tolist()}, half widths {np.asarray(self.half_widths).tolist()}"
            )

    @classmethod
    def empty(cls) -> ExitLines:
        """No exits (an open world, or a map without border entries)."""
        return cls(np.zeros((0, 2)), np.zeros((0, 2)), np.zeros(0))

    def __len__(self) -> int:
        return len(self.points)

    def _along_across(self, p: Array, exit_index: Array) -> tuple[Array, Array]:
        """Coordinates of points ``p`` ``(n, 2)`` in the frames of exits ``exit_index``
        ``(n,)``: along the corridor (outward positive) and across it (m)."""
        c, u = self.points[exit_index], self.directions[exit_index]
        d = p - c
        along = d[:, 0] * u[:, 0] + d[:, 1] * u[:, 1]
        across = d[:, 1] * u[:, 0] - d[:, 0] * u[:, 1]  # along (-u_y, u_x)
        return along, across

    def of_goals(self, goals: Array) -> Array:
        """For each goal ``(n, 2)`` m, the index of the exit whose cross-section it lies on
        (within :data:`ON_LINE_TOL` of the line, inside the corridor's width), or -1."""
        goals = np.asarray(goals, float).reshape(-1, 2)
        out = np.full(len(goals), -1, dtype=np.int64)
        for e in range(len(self)):
            idx = np.full(len(goals), e, dtype=np.int64)
            along, across = self._along_across(goals, idx)
            on = (np.abs(along) <= ON_LINE_TOL) & (
                np.abs(across) <= self.half_widths[e] + ON_LINE_TOL
            )
            out[on & (out < 0)] = e
        return out

    def index_of(self, goal: Array) -> int:
        """The row whose cross-section the ``goal`` ``(2,)`` m lies on (:meth:`of_goals`).

        Raises:
            ValueError: no exits, or the goal on none of them.
        """
        if not len(self):
            raise ValueError(
                "robots.arrive_rule = 'exit_line': there are no exit cross-sections (the "
                "simulator's exits: a map with border entries); expected arrive_rule = 'goal' "
                "without them"
            )
        e = int(self.of_goals(np.asarray(goal, float).reshape(1, 2))[0])
        if e < 0:
            raise ValueError(
                f"robots.arrive_rule = 'exit_line': goal {np.asarray(goal).tolist()} m lies on "
                "no exit's cross-section (the line across an exit corridor through its exit "
                "point)"
            )
        return e

    def run_out(self, row: int, goal: Array) -> Array:
        """Where a robot leaving by exit ``row`` through ``goal`` ``(2,)`` m (on its line)
        drives on to, ``(2,)`` m: half-way from the line to the corridor's end at the
        border (a quarter of the corridor's width past the line, along it)."""
        out: Array = np.asarray(goal, float) + self.directions[row] * self.half_widths[row] / 2
        return out

    def crossed(self, exit_index: Array, before: Array, after: Array) -> Array:
        """Which robots ``(n,)`` crossed their exit's cross-section heading out of the map
        moving in a straight line from ``before`` to ``after`` ``(n, 2)`` m: from strictly
        inside the line to on or past it, at a point within the corridor's width.
        ``exit_index`` ``(n,)``: each robot's exit (:meth:`of_goals`; -1: none, never
        crossed)."""
        exit_index = np.asarray(exit_index, dtype=np.int64)
        has = exit_index >= 0
        idx = np.where(has, exit_index, 0)
        if not len(self):
            return np.zeros(len(exit_index), dtype=bool)
        s0, l0 = self._along_across(np.asarray(before, float), idx)
        s1, l1 = self._along_across(np.asarray(after, float), idx)
        through = has & (s0 < 0) & (s1 >= 0)
        w = np.where(through, s0 / np.where(through, s0 - s1, 1.0), 0.0)  # in (0, 1]
        at = l0 + w * (l1 - l0)  # where across the corridor it crossed the line
        inside: Array = through & (np.abs(at) <= self.half_widths[idx])
        return inside
