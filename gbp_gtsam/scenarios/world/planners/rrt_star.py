"""RRT* (Karaman & Frazzoli 2011) on a :class:`~gbp_gtsam.scenarios.world.map.Map`.

Per iteration: sample (the goal with probability ``goal_bias``, else uniform in the map
bounds, rejecting samples closer than the clearance to obstacles), steer from the nearest
node by at most ``step``, reject the new node if its clearance is below the robot's, gather
the nodes within ``r_n = min(γ (log n / n)^(1/2), step)``,
choose the cheapest collision-free parent, then rewire the neighbours through the new node
when cheaper, propagating the cost change to their descendants. Every edge is checked with
:meth:`Map.segment_clear` at the robot's clearance. Nodes that can see the goal within
``step`` are remembered; the tree keeps improving until the budget runs out, and the best
goal connection is then smoothed by collision-checked shortcuts.

Neighbour queries use a ``cKDTree`` rebuilt whenever the nodes added since the last build
exceed a quarter of the tree (those few are searched by brute force), so a few thousand
iterations take well under a second on corridor maps.

Two options give a planner like magics' (the paper's simulator): ``first_solution`` stops
at the first goal connection, and ``check_spacing`` checks an edge only at points that far
apart (magics' RRT* checks its nodes, its smoothing points a step apart), so an edge can
pass a wall's corner closer than the clearance between those points.

Determinism: randomness comes only from the ``Generator``; with ``max_seconds=None`` (the
default) the same seed gives the same path. A time budget makes the result depend on speed.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np
from scipy.spatial import cKDTree

from gbp_gtsam.scenarios.world.planners.base import NoPathFound, as_point

if TYPE_CHECKING:
    from gbp_gtsam.scenarios.world.map import Map


def path_length(path: np.ndarray) -> float:
    """Length (m) of a polyline ``(n, 2)``."""
    return float(np.linalg.norm(np.diff(path, axis=0), axis=1).sum())


def edges_clear(
    world: Map, a: np.ndarray, b: np.ndarray, clearance: float, spacing: float | None = None
) -> np.ndarray:
    """Whether each edge ``a_i b_i`` (``(n, 2)`` m) is clear at ``clearance``: every point
    (``spacing`` None, :meth:`Map.segment_clear`), or only its ends and the points
    ``spacing`` m apart between them. Returns ``(n,)`` bool."""
    if spacing is None:
        return world.segment_clear(a, b, clearance)
    a, b = np.broadcast_arrays(np.asarray(a, float), np.asarray(b, float))
    if len(a) == 0:
        return np.zeros(0, bool)
    length = np.linalg.norm(b - a, axis=1)
    per = np.maximum(np.ceil(length / spacing), 1.0)  # each edge's number of pieces
    # edge i is checked at fractions j / per_i, j = 0..per_i (padded by repeating its end)
    frac = np.minimum(np.arange(int(per.max()) + 1)[None, :] / per[:, None], 1.0)
    pts = a[:, None, :] + frac[:, :, None] * (b - a)[:, None, :]
    d = world.obstacle_distance(pts.reshape(-1, 2)).reshape(len(a), -1)
    clear: np.ndarray = np.all(d >= max(clearance, 1e-12), axis=1)
    return clear


def shortcut(
    path: np.ndarray, world: Map, clearance: float, spacing: float | None = None
) -> np.ndarray:
    """Greedy shortcut smoothing: from each kept vertex jump to the farthest visible one.

    Every new edge passes :func:`edges_clear` at ``clearance`` (``spacing``: see there); by
    the triangle inequality the result is never longer than ``path`` ``(n, 2)``.
    """
    out = [0]
    i = 0
    n = len(path)
    while i < n - 1:
        rest = path[i + 1 :]
        ok = edges_clear(
            world, np.repeat(path[i : i + 1], len(rest), axis=0), rest, clearance, spacing
        )
        ok[0] = True  # the original edge, already known to be clear
        i = i + 1 + int(np.flatnonzero(ok)[-1])
        out.append(i)
    return path[out].copy()


@dataclass(frozen=True)
class RRTStarResult:
    """Everything one RRT* run produced (for tests and plots).

    Attributes:
        path: ``(n, 2)`` smoothed path, start to goal (m).
        raw_path: ``(m, 2)`` the tree's best path before smoothing.
        cost: length of ``path`` (m); ``raw_cost`` that of ``raw_path``.
        nodes: ``(k, 2)`` tree nodes; ``parents`` ``(k,)`` (root's is -1); ``costs`` ``(k,)``
            path length from the root through the tree (m).
        iterations: iterations run; ``first_solution`` the iteration of the first goal
            connection.
    """

    path: np.ndarray = field(repr=False)
    raw_path: np.ndarray = field(repr=False)
    cost: float
    raw_cost: float
    nodes: np.ndarray = field(repr=False)
    parents: np.ndarray = field(repr=False)
    costs: np.ndarray = field(repr=False)
    iterations: int
    first_solution: int


@dataclass(frozen=True)
class RRTStar:
    """RRT* configuration; :meth:`plan` follows the :class:`GlobalPlanner` interface.

    Attributes:
        max_iterations: iteration budget (None: time budget only).
        max_seconds: wall-clock budget in seconds (None: iterations only, deterministic).
        step: steering step and cap on the neighbour radius (m); None: 4 % of the bounds'
            diagonal.
        goal_bias: probability of sampling the goal.
        gamma: neighbour-radius constant (m); None: the theoretical lower bound
            ``2 (1 + 1/d)^(1/d) (area / π)^(1/d)`` with d = 2 and the bounds' area, times 1.1.
        smooth: apply :func:`shortcut` to the final path.
        first_solution: stop at the first goal connection (magics) instead of improving
            the tree until the budget ends.
        check_spacing: check edges only at their ends and at points this far apart (m;
            magics: its nodes); None: every point of every edge.
    """

    max_iterations: int | None = 3000
    max_seconds: float | None = None
    step: float | None = None
    goal_bias: float = 0.05
    gamma: float | None = None
    smooth: bool = True
    first_solution: bool = False
    check_spacing: float | None = None

    def __post_init__(self) -> None:
        if self.check_spacing is not None and not (
            math.isfinite(self.check_spacing) and self.check_spacing > 0
        ):
            raise ValueError(
                f"RRTStar.check_spacing = {self.check_spacing!r}: expected a number > 0 or None"
            )

    def plan(
        self,
        start: np.ndarray,
        goal: np.ndarray,
        world: Map,
        rng: np.random.Generator,
        clearance: float,
    ) -> np.ndarray:
        """``(n, 2)`` collision-free polyline from ``start`` to ``goal`` (m)."""
        return self.solve(start, goal, world, rng, clearance).path

    def _budget(self) -> str:
        parts = []
        if self.max_iterations is not None:
            parts.append(f"{self.max_iterations} iterations")
        if self.max_seconds is not None:
            parts.append(f"{self.max_seconds} s")
        return "RRT* budget of " + " / ".join(parts)

    def _step_and_gamma(self, world: Map) -> tuple[float, float]:
        """The steering step and the neighbour-radius constant (m) on ``world``."""
        xmin, xmax, ymin, ymax = world.bounds
        step = self.step if self.step is not None else 0.04 * math.hypot(xmax - xmin, ymax - ymin)
        area = (xmax - xmin) * (ymax - ymin)
        gamma = self.gamma if self.gamma is not None else 1.1 * 2 * math.sqrt(1.5 * area / math.pi)
        return step, gamma

    def solve(
        self,
        start: np.ndarray,
        goal: np.ndarray,
        world: Map,
        rng: np.random.Generator,
        clearance: float,
    ) -> RRTStarResult:
        """Run RRT* and return the path with the tree and statistics."""
        if self.max_iterations is None and self.max_seconds is None:
            raise ValueError("RRTStar needs max_iterations and/or max_seconds")
        start = as_point(start, "start")
        goal = as_point(goal, "goal")
        budget = self._budget()
        for name, p in (("start", start), ("goal", goal)):
            c = float(world.clearance(p)[0])
            if c < clearance:
                raise NoPathFound(start, goal, budget, f"{name} clearance {c:.3f} < {clearance}")
        spacing = self.check_spacing
        if bool(edges_clear(world, start[None], goal[None], clearance, spacing)[0]):
            path = np.stack([start, goal])
            cost = path_length(path)
            return RRTStarResult(
                path, path, cost, cost, start[None], np.array([-1]), np.zeros(1), 0, 0
            )

        tree = _Tree(start)
        goal_links, first_solution, it = self._grow(tree, goal, world, rng, clearance, budget)
        if not goal_links:
            raise NoPathFound(start, goal, budget, f"{tree.n} tree nodes, none reaching the goal")
        raw = tree.best_path(np.array(goal_links), goal)
        path = shortcut(raw, world, clearance, spacing) if self.smooth else raw
        n = tree.n
        return RRTStarResult(
            path=path,
            raw_path=raw,
            cost=path_length(path),
            raw_cost=path_length(raw),
            nodes=tree.nodes[:n].copy(),
            parents=tree.parent[:n].copy(),
            costs=tree.cost[:n].copy(),
            iterations=it,
            first_solution=first_solution,
        )

    def _grow(
        self,
        tree: _Tree,
        goal: np.ndarray,
        world: Map,
        rng: np.random.Generator,
        clearance: float,
        budget: str,
    ) -> tuple[list[int], int, int]:
        """Run the iterations on ``tree`` until the budget ends (or, with
        :attr:`first_solution`, the goal is first reached).

        Returns:
            the nodes with a clear edge to the goal within ``step``, the iteration of the
            first of them (-1: none) and the iterations run.
        """
        spacing = self.check_spacing
        xmin, xmax, ymin, ymax = world.bounds
        lo = np.array([xmin, ymin])
        hi = np.array([xmax, ymax])
        step, gamma = self._step_and_gamma(world)
        goal_links: list[int] = []  # nodes with a clear edge to the goal within `step`
        first_solution = -1
        pool: list[np.ndarray] = []  # free samples not used yet
        t_start = time.perf_counter()
        it = 0
        while True:
            if self.max_iterations is not None and it >= self.max_iterations:
                break
            if self.max_seconds is not None and time.perf_counter() - t_start > self.max_seconds:
                break
            it += 1
            if rng.random() < self.goal_bias:
                target = goal
            else:
                free = _free_sample(pool, rng, world, lo, hi, clearance)
                if free is None:
                    raise NoPathFound(  # (the tree's root is the start)
                        tree.nodes[0], goal, budget, f"no free space found at clearance {clearance}"
                    )
                target = free
            k = tree.extend(target, world, clearance, step, gamma, spacing)
            if k is None:
                continue
            x_new = tree.nodes[k]
            if np.hypot(*(goal - x_new)) <= step and edges_clear(
                world, x_new[None], goal[None], clearance, spacing
            )[0]:
                goal_links.append(k)
                if first_solution < 0:
                    first_solution = it
                if self.first_solution:
                    break
            tree.reindex()
        return goal_links, first_solution, it


def _free_sample(
    pool: list[np.ndarray],
    rng: np.random.Generator,
    world: Map,
    lo: np.ndarray,
    hi: np.ndarray,
    clearance: float,
) -> np.ndarray | None:
    """The next uniform sample of the bounds ``[lo, hi]`` at least ``clearance`` from the
    obstacles, drawn in batches of 256 into ``pool``; None if 64 batches found none."""
    for _ in range(64):
        if pool:
            break
        cand_pts = lo + rng.random((256, 2)) * (hi - lo)
        ok = world.obstacle_distance(cand_pts) >= max(clearance, 1e-12)
        pool.extend(cand_pts[ok][::-1])
    else:
        return None
    return pool.pop()


class _Tree:
    """The growing RRT* tree: node positions ``(n, 2)``, cost-to-come, parents, children.

    Neighbour queries use a ``cKDTree`` over the first :attr:`n_indexed` nodes and a
    linear scan over the ones added since (:meth:`reindex` rebuilds it).
    """

    def __init__(self, root: np.ndarray) -> None:
        self.cap = 1024
        self.nodes = np.empty((self.cap, 2))
        self.cost = np.empty(self.cap)
        self.parent = np.empty(self.cap, int)
        self.nodes[0], self.cost[0], self.parent[0] = root, 0.0, -1
        self.children: list[list[int]] = [[]]
        self.n = 1
        self.index = cKDTree(self.nodes[:1])
        self.n_indexed = 1

    def near(self, x: np.ndarray, r: float) -> np.ndarray:
        """Indices of the nodes within ``r`` of ``x``."""
        idx = np.asarray(self.index.query_ball_point(x, r), int)
        if self.n > self.n_indexed:
            extra = np.arange(self.n_indexed, self.n)
            extra = extra[np.linalg.norm(self.nodes[self.n_indexed : self.n] - x, axis=1) <= r]
            idx = np.concatenate([idx, extra])
        return idx

    def nearest(self, x: np.ndarray) -> int:
        """Index of the node nearest to ``x``."""
        d, i = self.index.query(x)
        if self.n > self.n_indexed:
            dd = np.linalg.norm(self.nodes[self.n_indexed : self.n] - x, axis=1)
            j = int(np.argmin(dd))
            if dd[j] < d:
                return self.n_indexed + j
        return int(i)

    def extend(
        self,
        target: np.ndarray,
        world: Map,
        clearance: float,
        step: float,
        gamma: float,
        spacing: float | None = None,
    ) -> int | None:
        """Steer from the nearest node toward ``target`` by at most ``step``, connect the
        new node to its cheapest clear neighbour and rewire through it; its index, or None
        when no node is added (``target`` reached already, in collision, no clear edge)."""
        i_near = self.nearest(target)
        delta = target - self.nodes[i_near]
        dist = float(np.hypot(*delta))
        if dist < 1e-9:
            return None
        x_new = self.nodes[i_near] + delta * min(1.0, step / dist)
        if world.obstacle_distance(x_new)[0] < max(clearance, 1e-12):
            return None
        n = self.n
        radius = min(gamma * math.sqrt(math.log(n + 1) / (n + 1)), step)
        cand = self.near(x_new, radius)
        if i_near not in cand:
            cand = np.append(cand, i_near)
        d_cand = np.linalg.norm(self.nodes[cand] - x_new, axis=1)
        keep = d_cand > 1e-9
        cand, d_cand = cand[keep], d_cand[keep]
        if len(cand) == 0:
            return None
        ends = np.repeat(x_new[None], len(cand), axis=0)
        clear = edges_clear(world, self.nodes[cand], ends, clearance, spacing)
        if not clear.any():
            return None
        via = np.where(clear, self.cost[cand] + d_cand, np.inf)
        best = int(np.argmin(via))
        k = self._add(x_new, via[best], cand[best])
        better = clear & (self.cost[k] + d_cand < self.cost[cand] - 1e-12)
        self._rewire(k, cand[better], d_cand[better])
        return k

    def _add(self, x: np.ndarray, cost: float, parent: int) -> int:
        """Append a node (growing the arrays by doubling); its index."""
        if self.n == self.cap:
            self.cap *= 2
            self.nodes = np.resize(self.nodes, (self.cap, 2))
            self.cost = np.resize(self.cost, self.cap)
            self.parent = np.resize(self.parent, self.cap)
        k = self.n
        self.nodes[k], self.cost[k], self.parent[k] = x, cost, parent
        self.children.append([])
        self.children[parent].append(k)
        self.n += 1
        return k

    def _rewire(self, k: int, nodes: np.ndarray, dists: np.ndarray) -> None:
        """Make ``k`` the parent of ``nodes`` (``dists`` from ``k``), propagating each
        saving to the node's whole subtree."""
        for j, dj in zip(nodes, dists, strict=True):
            old = self.parent[j]
            self.children[old].remove(j)
            self.parent[j] = k
            self.children[k].append(j)
            delta_c = self.cost[k] + dj - self.cost[j]
            stack = [j]
            while stack:
                q = stack.pop()
                self.cost[q] += delta_c
                stack.extend(self.children[q])

    def reindex(self) -> None:
        """Rebuild the k-d tree once the unindexed nodes exceed a quarter of the tree."""
        if self.n - self.n_indexed > max(32, self.n_indexed // 4):
            self.index = cKDTree(self.nodes[: self.n])
            self.n_indexed = self.n

    def best_path(self, links: np.ndarray, goal: np.ndarray) -> np.ndarray:
        """``(m, 2)`` root → goal through the cheapest of the nodes ``links`` that see it."""
        total = self.cost[links] + np.linalg.norm(self.nodes[links] - goal, axis=1)
        i = int(links[np.argmin(total)])
        chain = [goal]
        while i >= 0:
            chain.append(self.nodes[i].copy())
            i = self.parent[i]
        return np.array(chain[::-1])
