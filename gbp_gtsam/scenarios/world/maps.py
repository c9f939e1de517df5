"""Map description → occupancy image, exact colliders, corridor centre lines.

A :class:`Map` is a small, frozen, hashable description in metres:

* **tiles** (:class:`Tiles`): a grid of box-drawing characters (``─ │ ┌ ┐ └ ┘ ├ ┤ ┬ ┴ ┼``,
  dead ends ``╴ ╶ ╵ ╷``, space = solid). Each tile of ``tile_size`` metres holds a corridor
  of ``corridor_width`` (a fraction of the tile) from its centre to every side it opens on.
  Free space is the corridors; everything else, and everything outside the grid, is obstacle.
  Row 0 is the top (north). The grid is centred on ``center``.
* **polygons** and **boxes**: obstacles in metres, in an open world with ``bounds``
  (or added to a tile map).

From it come the occupancy image (:meth:`Map.occupancy`), the distance field
(:meth:`Map.distance_field`), and exact geometry: :meth:`Map.clearance`,
:meth:`Map.collides_circle`, :meth:`Map.segment_clear` (vectorised, used by the planners and
the metrics). The tile layout also yields the corridor centre lines
(:meth:`Map.centerlines`) from which :mod:`gbp_gtsam.scenarios.world.planners.lanes` derives its
directed lane graph, and the dead ends (:meth:`Map.dead_ends`) that serve as spawn and goal
areas.

Conventions: points are ``(n, 2)`` arrays of ``(x, y)`` metres, x east, y north. Boxes are
``(xmin, xmax, ymin, ymax)``. Obstacles are closed sets (a point on a wall has clearance 0).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from functools import cached_property
from typing import Any, ClassVar

import numpy as np

from gbp_gtsam.scenarios.world.planners.offset import right_of

Array = np.ndarray

#: Sides a tile character opens on (N, E, S, W).
TILE_OPENINGS: dict[str, str] = {
    " ": "",
    "─": "EW",
    "│": "NS",
    "┌": "ES",
    "┐": "SW",
    "└": "NE",
    "┘": "NW",
    "├": "NES",
    "┤": "NSW",
    "┬": "ESW",
    "┴": "NEW",
    "┼": "NESW",
    "╴": "W",
    "╶": "E",
    "╵": "N",
    "╷": "S",
}
#: Unit vector (x, y) and grid step (drow, dcol) of each side.
SIDE_VECTORS: dict[str, tuple[float, float]] = {
    "N": (0.0, 1.0),
    "E": (1.0, 0.0),
    "S": (0.0, -1.0),
    "W": (-1.0, 0.0),
}
_SIDE_STEPS: dict[str, tuple[int, int]] = {"N": (-1, 0), "E": (0, 1), "S": (1, 0), "W": (0, -1)}
_OPPOSITE = {"N": "S", "S": "N", "E": "W", "W": "E"}
_CHUNK = 4096


# ---------------------------------------------------------------------------------------------
# vectorised geometry helpers
# ---------------------------------------------------------------------------------------------


def _cross(u: Array, v: Array) -> Array:
    return u[..., 0] * v[..., 1] - u[..., 1] * v[..., 0]


def point_segment_distance(points: Array, a: Array, b: Array) -> Array:
    """Distance from every point to every segment.

    Args:
        points: ``(n, 2)``.
        a, b: ``(m, 2)`` segment end points.

    Returns:
        ``(n, m)`` Euclidean distances (metres).
    """
    p = np.asarray(points, float)
    a = np.asarray(a, float)
    b = np.asarray(b, float)
    px, py = p[:, 0:1], p[:, 1:2]
    ax, ay = a[None, :, 0], a[None, :, 1]
    dx, dy = b[None, :, 0] - ax, b[None, :, 1] - ay
    dd = dx * dx + dy * dy
    t = ((px - ax) * dx + (py - ay) * dy) / np.where(dd > 0, dd, 1.0)
    t = np.clip(t, 0.0, 1.0)
    return np.hypot(px - ax - t * dx, py - ay - t * dy)


def segment_segment_distance(a: Array, b: Array, c: Array, d: Array) -> Array:
    """Distance between segments ``a_i b_i`` (``(n, 2)``) and ``c_j d_j`` (``(m, 2)``): ``(n, m)``.

    Zero where they cross; otherwise the smallest end-point-to-segment distance (in 2-D the
    closest pair of two disjoint segments always involves an end point).
    """
    a, b, c, d = (np.asarray(x, float) for x in (a, b, c, d))
    ab = (b - a)[:, None, :]
    cd = (d - c)[None, :, :]
    o1 = _cross(ab, c[None] - a[:, None])
    o2 = _cross(ab, d[None] - a[:, None])
    o3 = _cross(cd, a[:, None] - c[None])
    o4 = _cross(cd, b[:, None] - c[None])
    crossing = (o1 * o2 < 0) & (o3 * o4 < 0)
    dist = np.minimum(
        np.minimum(point_segment_distance(a, c, d), point_segment_distance(b, c, d)),
        np.minimum(point_segment_distance(c, a, b).T, point_segment_distance(d, a, b).T),
    )
    return np.where(crossing, 0.0, dist)


def box_distance(points: Array, boxes: Array) -> Array:
    """Unsigned distance from points ``(n, 2)`` to closed boxes ``(m, 4)``: ``(n, m)``, 0 inside."""
    p = np.asarray(points, float)
    bx = np.asarray(boxes, float).reshape(-1, 4)
    x, y = p[:, 0:1], p[:, 1:2]
    dx = np.maximum(np.maximum(bx[None, :, 0] - x, x - bx[None, :, 1]), 0.0)
    dy = np.maximum(np.maximum(bx[None, :, 2] - y, y - bx[None, :, 3]), 0.0)
    return np.hypot(dx, dy)


def box_depth(points: Array, boxes: Array) -> Array:
    """Distance from points inside a box to its boundary, ``(n, m)`` (negative outside)."""
    p = np.asarray(points, float)
    bx = np.asarray(boxes, float).reshape(-1, 4)
    x, y = p[:, 0:1], p[:, 1:2]
    return np.minimum(
        np.minimum(x - bx[None, :, 0], bx[None, :, 1] - x),
        np.minimum(y - bx[None, :, 2], bx[None, :, 3] - y),
    )


def _slab(a: Array, d: Array, lo: Array, hi: Array) -> tuple[Array, Array]:
    """Parameter interval ``[t0, t1]`` where ``a + t d`` lies in ``[lo, hi]`` (one axis)."""
    parallel = d == 0
    ds = np.where(parallel, 1.0, d)
    t1 = (lo - a) / ds
    t2 = (hi - a) / ds
    inside = (a >= lo) & (a <= hi)
    tmin = np.where(parallel, np.where(inside, -np.inf, np.inf), np.minimum(t1, t2))
    tmax = np.where(parallel, np.where(inside, np.inf, -np.inf), np.maximum(t1, t2))
    return tmin, tmax


def segment_box_distance(a: Array, b: Array, boxes: Array) -> Array:
    """Distance between segments ``a_i b_i`` (``(n, 2)``) and closed boxes ``(m, 4)``: ``(n, m)``.

    Zero where the segment touches the box (slab clipping); otherwise the smallest of the end
    points' distances to the box and the box corners' distances to the segment.
    """
    a = np.asarray(a, float)
    b = np.asarray(b, float)
    bx = np.asarray(boxes, float).reshape(-1, 4)
    d = b - a
    tx0, tx1 = _slab(a[:, 0:1], d[:, 0:1], bx[None, :, 0], bx[None, :, 1])
    ty0, ty1 = _slab(a[:, 1:2], d[:, 1:2], bx[None, :, 2], bx[None, :, 3])
    t0 = np.maximum(np.maximum(tx0, ty0), 0.0)
    t1 = np.minimum(np.minimum(tx1, ty1), 1.0)
    hit = t0 <= t1
    dist = np.minimum(box_distance(a, bx), box_distance(b, bx))
    corners = np.concatenate([bx[:, [0, 2]], bx[:, [0, 3]], bx[:, [1, 2]], bx[:, [1, 3]]])
    to_corners = point_segment_distance(corners, a, b).reshape(4, len(bx), len(a)).min(axis=0)
    return np.where(hit, 0.0, np.minimum(dist, to_corners.T))


def points_in_polygon(points: Array, vertices: Array) -> Array:
    """Even-odd point-in-polygon test: ``(n,)`` bool (boundary points may go either way)."""
    p = np.asarray(points, float)
    v = np.asarray(vertices, float)
    w = np.roll(v, -1, axis=0)
    x, y = p[:, 0:1], p[:, 1:2]
    y0, y1 = v[None, :, 1], w[None, :, 1]
    straddles = (y0 > y) != (y1 > y)
    with np.errstate(divide="ignore", invalid="ignore"):
        x_cross = v[None, :, 0] + (y - y0) * (w[None, :, 0] - v[None, :, 0]) / (y1 - y0)
    return np.count_nonzero(straddles & (x < x_cross), axis=1) % 2 == 1


class ThinWallError(ValueError):
    """An obstacle thinner than the distance field's pixels (:meth:`Map.check_resolution`)."""


def polygon_distance(points: Array, vertices: Array) -> Array:
    """Unsigned distance from points ``(n, 2)`` to a solid polygon ``(v, 2)``: ``(n,)``, 0 in it."""
    v = np.asarray(vertices, float)
    edge = point_segment_distance(points, v, np.roll(v, -1, axis=0)).min(axis=1)
    return np.where(points_in_polygon(points, v), 0.0, edge)


def _chunked(fn: Callable[..., Array], *arrays: Array) -> Array:
    n = len(arrays[0])
    if n <= _CHUNK:
        return fn(*arrays)
    return np.concatenate([fn(*(x[i : i + _CHUNK] for x in arrays)) for i in range(0, n, _CHUNK)])


def _as_points(points: Array | Sequence[float]) -> Array:
    p = np.asarray(points, float)
    if p.ndim == 1:
        p = p.reshape(1, 2)
    if p.ndim != 2 or p.shape[1] != 2:
        raise ValueError(f"points must have shape (n, 2), got {p.shape}")
    return p


def _merge_cells(solid: Array, xs: Array, ys: Array) -> Array:
    """Cover the True cells of ``solid`` (row 0 = top) with few boxes ``(k, 4)``.

    ``xs`` ascending column boundaries ``(W+1,)``, ``ys`` descending row boundaries ``(H+1,)``.
    Runs of cells in a row are merged, then identical runs in consecutive rows.
    """
    boxes: list[tuple[float, float, float, float]] = []
    open_runs: dict[tuple[int, int], int] = {}  # (j0, j1) -> first row
    n_rows = solid.shape[0]
    for i in range(n_rows + 1):
        runs: set[tuple[int, int]] = set()
        if i < n_rows:
            row = np.concatenate([[False], solid[i], [False]])
            edges = np.flatnonzero(np.diff(row.astype(np.int8)))
            runs = {(int(edges[k]), int(edges[k + 1])) for k in range(0, len(edges), 2)}
        for run in [r for r in open_runs if r not in runs]:
            i0 = open_runs.pop(run)
            boxes.append((xs[run[0]], xs[run[1]], ys[i], ys[i0]))
        for run in runs:
            open_runs.setdefault(run, i)
    return np.array(sorted(boxes), float).reshape(-1, 4)


# ---------------------------------------------------------------------------------------------
# the description
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Tiles:
    """A grid of corridor tiles.

    Attributes:
        grid: rows of tile characters (see :data:`TILE_OPENINGS`), row 0 = north; all rows of
            equal length.
        tile_size: side of one square tile (m).
        corridor_width: corridor width as a fraction of ``tile_size``, in (0, 1).
        center: position of the grid's centre (m).
    """

    grid: tuple[str, ...]
    tile_size: float
    corridor_width: float
    center: tuple[float, float] = (0.0, 0.0)

    @property
    def shape(self) -> tuple[int, int]:
        """``(rows, cols)``."""
        return len(self.grid), len(self.grid[0])

    @property
    def width_m(self) -> float:
        """Corridor width in metres."""
        return self.corridor_width * self.tile_size

    @property
    def bounds(self) -> tuple[float, float, float, float]:
        """``(xmin, xmax, ymin, ymax)`` of the grid (m)."""
        rows, cols = self.shape
        w, h = cols * self.tile_size, rows * self.tile_size
        cx, cy = self.center
        return (cx - w / 2, cx + w / 2, cy - h / 2, cy + h / 2)

    def openings(self, row: int, col: int) -> str:
        """Sides (subset of ``"NESW"``) tile ``(row, col)`` opens on."""
        return TILE_OPENINGS[self.grid[row][col]]

    def tile_center(self, row: int, col: int) -> tuple[float, float]:
        """Centre (m) of tile ``(row, col)``."""
        xmin, _, _, ymax = self.bounds
        return (xmin + (col + 0.5) * self.tile_size, ymax - (row + 0.5) * self.tile_size)

    def cells(self) -> tuple[Array, Array, Array]:
        """The tiles as a ``3·rows × 3·cols`` grid of cells, each wholly free or solid.

        Returns:
            ``solid`` ``(3R, 3C)`` bool (row 0 = top), column boundaries ``xs`` ``(3C+1,)``
            ascending, row boundaries ``ys`` ``(3R+1,)`` descending (m).
        """
        rows, cols = self.shape
        solid = np.ones((3 * rows, 3 * cols), bool)
        for r in range(rows):
            for c in range(cols):
                sides = self.openings(r, c)
                if not sides:
                    continue
                block = solid[3 * r : 3 * r + 3, 3 * c : 3 * c + 3]
                block[1, 1] = False
                block[0, 1] = "N" not in sides
                block[2, 1] = "S" not in sides
                block[1, 0] = "W" not in sides
                block[1, 2] = "E" not in sides
        xmin, _, _, ymax = self.bounds
        t = self.tile_size
        gap = (1.0 - self.corridor_width) / 2 * t
        within = np.array([0.0, gap, t - gap])
        xs = np.concatenate([xmin + c * t + within for c in range(cols)] + [[xmin + cols * t]])
        ys = np.concatenate([ymax - r * t - within for r in range(rows)] + [[ymax - rows * t]])
        return solid, xs, ys


@dataclass(frozen=True)
class Centerlines:
    """Corridor centre lines of a tile map: an undirected graph.

    Attributes:
        nodes: ``(n, 2)`` positions (m): tile centres, then border entries.
        edges: ``(e, 2)`` node index pairs (each corridor piece once).
        terminals: indices of degree-1 nodes (dead-end tile centres and border entries): the
            spawn and goal areas.
        entries: indices of the border entries (a subset of ``terminals``, in node order).
    """

    nodes: Array = field(repr=False)
    edges: Array = field(repr=False)
    terminals: Array = field(repr=False)
    entries: Array = field(repr=False, default_factory=lambda: np.zeros(0, int))


@dataclass(frozen=True)
class Map:
    """A world: tiles and/or obstacle polygons and boxes, in metres.

    Attributes:
        name: label used in messages and plots.
        bounds: ``(xmin, xmax, ymin, ymax)``: the sampling region, and the image extent.
        tiles: corridor tiles, or None for an open world.
        polygons: obstacle polygons, each a tuple of ``(x, y)`` vertices (either orientation).
        boxes: extra axis-aligned obstacle boxes ``(xmin, xmax, ymin, ymax)``.
        walled: whether everything outside ``bounds`` is obstacle (always True with tiles).
    """

    name: str
    bounds: tuple[float, float, float, float]
    tiles: Tiles | None = None
    polygons: tuple[tuple[tuple[float, float], ...], ...] = ()
    boxes: tuple[tuple[float, float, float, float], ...] = ()
    walled: bool = False

    # ---- constructors -------------------------------------------------------------------

    @classmethod
    def from_tiles(
        cls,
        grid: Sequence[str],
        tile_size: float,
        corridor_width: float,
        *,
        center: tuple[float, float] = (0.0, 0.0),
        polygons: Iterable[Iterable[Sequence[float]]] = (),
        boxes: Iterable[Sequence[float]] = (),
        name: str = "tiles",
    ) -> Map:
        """A walled tile map (see :class:`Tiles`), validated."""
        d: dict[str, Any] = {
            "name": name,
            "tiles": {
                "grid": list(grid),
                "tile_size": tile_size,
                "corridor_width": corridor_width,
                "center": list(center),
            },
            "polygons": [list(p) for p in polygons],
            "boxes": [list(b) for b in boxes],
        }
        return cls.from_dict(d, source=name)

    @classmethod
    def open(
        cls,
        bounds: Sequence[float],
        polygons: Iterable[Iterable[Sequence[float]]] = (),
        *,
        boxes: Iterable[Sequence[float]] = (),
        walled: bool = False,
        name: str = "open",
    ) -> Map:
        """An open world within ``bounds`` with obstacle ``polygons`` and ``boxes`` (m)."""
        d = {
            "name": name,
            "bounds": list(bounds),
            "polygons": [[list(v) for v in p] for p in polygons],
            "boxes": [list(b) for b in boxes],
            "walled": walled,
        }
        return cls.from_dict(d, source=name)

    @classmethod
    def junction(cls, tile_size: float = 100.0, corridor_width: float = 0.16) -> Map:
        """One 4-way crossing: a single ``┼`` tile (magics: 100 m, corridors 0.16 of the tile).

        Its four border entries are the spawn/goal areas (:meth:`dead_ends`).
        """
        return cls.from_tiles(["┼"], tile_size, corridor_width, name="junction")

    #: The complex building: 10 × 7 tiles. A ring hallway with a cross through the middle,
    #: T and 4-way junctions, bends, a side loop where two corridors merge (bottom right), and
    #: nine dead ends (stubs at the outer walls and one into a room) as spawn/goal areas.
    COMPLEX_GRID: ClassVar[tuple[str, ...]] = (
        "  ╷   ╷   ",
        "╶┬┴─┬─┴─┐ ",
        " │  │ ╷ ├╴",
        "╶┼──┼─┴─┤ ",
        " │  │┌─┐├╴",
        " └─┬┴┴─┼┘ ",
        "   ╵   ╵  ",
    )

    @classmethod
    def complex(cls, tile_size: float = 25.0, corridor_width: float = 0.5) -> Map:
        """A maze-like building (:attr:`COMPLEX_GRID`, 25 m tiles, corridors half a tile wide)."""
        return cls.from_tiles(cls.COMPLEX_GRID, tile_size, corridor_width, name="complex")

    @classmethod
    def from_dict(cls, d: Mapping[str, Any], source: str = "<map>") -> Map:
        """Build and validate a map from plain data (e.g. parsed TOML).

        Keys: ``name`` (str), ``tiles`` (table: ``grid`` list of str, ``tile_size`` m,
        ``corridor_width`` fraction, optional ``center`` [x, y]), ``bounds``
        [xmin, xmax, ymin, ymax] (required without tiles, not allowed with them),
        ``polygons`` (list of vertex lists [[x, y], ...]), ``boxes`` (list of
        [xmin, xmax, ymin, ymax]), ``walled`` (bool, open worlds only).

        Raises:
            ValueError: naming ``source``, the key, the bad value and what was expected.
        """
        return _parse_map(d, source)

    # ---- derived geometry (cached) ------------------------------------------------------

    @cached_property
    def _cells(self) -> tuple[Array, Array, Array] | None:
        return None if self.tiles is None else self.tiles.cells()

    @cached_property
    def obstacle_boxes(self) -> Array:
        """``(k, 4)`` all obstacle boxes: the tiles' walls (merged) and the extra boxes."""
        parts = [np.array(self.boxes, float).reshape(-1, 4)]
        if self._cells is not None:
            solid, xs, ys = self._cells
            parts.insert(0, _merge_cells(solid, xs, ys))
        return np.concatenate(parts)

    @cached_property
    def free_boxes(self) -> Array | None:
        """``(k, 4)`` boxes whose union is the tiles' corridors, or None for an open world."""
        if self._cells is None:
            return None
        solid, xs, ys = self._cells
        return _merge_cells(~solid, xs, ys)

    @cached_property
    def polygon_arrays(self) -> tuple[Array, ...]:
        """The obstacle polygons as ``(v, 2)`` arrays."""
        return tuple(np.array(p, float) for p in self.polygons)

    @cached_property
    def _poly_edges(self) -> tuple[Array, Array, Array]:
        """All polygons' edges stacked: starts ``(E, 2)``, ends ``(E, 2)``, first edge of each."""
        polys = self.polygon_arrays
        if not polys:
            return np.zeros((0, 2)), np.zeros((0, 2)), np.zeros(0, int)
        a = np.concatenate(polys)
        b = np.concatenate([np.roll(v, -1, axis=0) for v in polys])
        first = np.cumsum([0] + [len(v) for v in polys[:-1]])
        return a, b, first

    def _in_polygons(self, p: Array) -> Array:
        """``(n, P)`` even-odd inside test for every polygon."""
        a, b, first = self._poly_edges
        x, y = p[:, 0:1], p[:, 1:2]
        y0, y1 = a[None, :, 1], b[None, :, 1]
        straddles = (y0 > y) != (y1 > y)
        with np.errstate(divide="ignore", invalid="ignore"):
            x_cross = a[None, :, 0] + (y - y0) * (b[None, :, 0] - a[None, :, 0]) / (y1 - y0)
        crossings = (straddles & (x < x_cross)).astype(np.int64)
        return np.add.reduceat(crossings, first, axis=1) % 2 == 1

    def _polygon_distance(self, p: Array) -> Array:
        """Unsigned distance to the union of the polygons, ``(n,)``."""
        a, b, _ = self._poly_edges
        d = point_segment_distance(p, a, b).min(axis=1)
        return np.where(self._in_polygons(p).any(axis=1), 0.0, d)

    def _polygon_depth(self, p: Array) -> Array:
        """Largest depth into a polygon containing the point, ``(n,)`` (0 if in none)."""
        a, b, first = self._poly_edges
        per_poly = np.minimum.reduceat(point_segment_distance(p, a, b), first, axis=1)
        return np.where(self._in_polygons(p), per_poly, 0.0).max(axis=1)

    def _segment_polygon_distance(self, a: Array, b: Array) -> Array:
        """Distance from segments to the union of the polygons, ``(n,)``."""
        ea, eb, _ = self._poly_edges
        d = segment_segment_distance(a, b, ea, eb).min(axis=1)
        return np.where(self._in_polygons(a).any(axis=1), 0.0, d)

    # ---- exact queries ------------------------------------------------------------------

    def _wall_distance(self, p: Array) -> Array:
        """Distance from inside points to the bounds' edges (negative outside)."""
        return box_depth(p, np.array(self.bounds))[:, 0]

    def _obstacle_distance(self, p: Array) -> Array:
        """Unsigned distance to the obstacle set, ``(n,)``; 0 inside or on it."""
        d = np.full(len(p), np.inf)
        if len(self.obstacle_boxes):
            d = np.minimum(d, box_distance(p, self.obstacle_boxes).min(axis=1))
        if self.polygons:
            d = np.minimum(d, self._polygon_distance(p))
        if self.walled:
            d = np.minimum(d, np.maximum(self._wall_distance(p), 0.0))
        return d

    def _depth(self, p: Array) -> Array:
        """Penetration depth of points inside obstacles, ``(n,)``, >= 0."""
        depth = np.zeros(len(p))
        if self.free_boxes is not None:
            depth = box_distance(p, self.free_boxes).min(axis=1)
            extra = np.array(self.boxes, float).reshape(-1, 4)
        else:
            extra = self.obstacle_boxes
        if len(extra):
            depth = np.maximum(depth, box_depth(p, extra).max(axis=1))
        if self.polygons:
            depth = np.maximum(depth, self._polygon_depth(p))
        if self.walled:
            depth = np.maximum(depth, -self._wall_distance(p))
        return depth

    def _clearance(self, p: Array) -> Array:
        d = self._obstacle_distance(p)
        inside = d <= 0.0
        if np.any(inside):
            d = d.copy()
            d[inside] = -self._depth(p[inside])
        return d

    def clearance(self, points: Array) -> Array:
        """Signed distance from points ``(n, 2)`` to the nearest obstacle: ``(n,)`` metres.

        Exact in free space. Inside obstacles it is minus the penetration depth: exact for tile
        walls and out-of-bounds, the depth into the deepest single collider for polygons and
        extra boxes (exact unless they overlap each other or the walls). 0 on boundaries.
        """
        p = _as_points(points)
        return _chunked(self._clearance, p)

    def obstacle_distance(self, points: Array) -> Array:
        """Unsigned distance from points ``(n, 2)`` to the obstacles, ``(n,)`` m, 0 inside.

        Equal to ``max(clearance, 0)`` but cheaper (no penetration depth).
        """
        p = _as_points(points)
        return _chunked(self._obstacle_distance, p)

    def collides_circle(self, points: Array, radius: float | Array) -> Array:
        """Whether discs of ``radius`` (m, scalar or ``(n,)``) at ``points`` overlap an obstacle.

        Returns ``(n,)`` bool: ``clearance < radius``.
        """
        r = np.asarray(radius, float)
        if np.all(r > 0):
            return self.obstacle_distance(points) < r
        return self.clearance(points) < r

    def _segment_distance(self, a: Array, b: Array, cap: float = np.inf) -> Array:
        """Segment-to-obstacle distances; boxes farther than ``cap`` from all the segments'
        bounding box are skipped (the result is then exact only where it is below ``cap``)."""
        d = np.full(len(a), np.inf)
        boxes = self.obstacle_boxes
        if np.isfinite(cap) and len(boxes):
            lo = np.minimum(a.min(axis=0), b.min(axis=0)) - cap
            hi = np.maximum(a.max(axis=0), b.max(axis=0)) + cap
            near = (
                (boxes[:, 0] <= hi[0])
                & (boxes[:, 1] >= lo[0])
                & (boxes[:, 2] <= hi[1])
                & (boxes[:, 3] >= lo[1])
            )
            boxes = boxes[near]
        if len(boxes):
            d = np.minimum(d, segment_box_distance(a, b, boxes).min(axis=1))
        if self.polygons:
            d = np.minimum(d, self._segment_polygon_distance(a, b))
        if self.walled:
            # distance to the outside of a convex region is concave along a segment:
            # its minimum is at an end point
            wall = np.minimum(self._wall_distance(a), self._wall_distance(b))
            d = np.minimum(d, np.maximum(wall, 0.0))
        return d

    def segment_distance(self, a: Array, b: Array) -> Array:
        """Exact distance from segments ``a_i b_i`` (``(n, 2)`` each) to the obstacles: ``(n,)``.

        0 where a segment touches or crosses an obstacle.
        """
        a, b = _as_points(a), _as_points(b)
        a, b = np.broadcast_arrays(a, b)
        return _chunked(self._segment_distance, a, b)

    def segment_clear(self, a: Array, b: Array, clearance: float = 0.0) -> Array:
        """Whether every point of each segment ``a_i b_i`` is at least ``clearance`` from obstacles.

        Returns ``(n,)`` bool. With ``clearance == 0`` a segment touching a wall is not clear.
        """
        a, b = np.broadcast_arrays(_as_points(a), _as_points(b))
        cap = max(float(clearance), 0.0) + 1e-9
        d = _chunked(lambda x, y: self._segment_distance(x, y, cap), a, b)
        return d > 0 if clearance <= 0 else d >= clearance

    # ---- images ------------------------------------------------------------------------

    def image_extent(self, resolution: float) -> tuple[float, float, float, float]:
        """Extent ``(xmin, xmax, ymin, ymax)`` (m) of the image at ``resolution`` m/pixel.

        Pixels are square, exactly ``resolution`` wide; the image is the smallest one covering
        :attr:`bounds`, centred on them (equal to the bounds when their sides are multiples
        of ``resolution``).
        """
        h, w = self.image_shape(resolution)
        xmin, xmax, ymin, ymax = self.bounds
        cx, cy = (xmin + xmax) / 2, (ymin + ymax) / 2
        hw, hh = w * resolution / 2, h * resolution / 2
        return (cx - hw, cx + hw, cy - hh, cy + hh)

    def image_shape(self, resolution: float) -> tuple[int, int]:
        """``(H, W)`` square pixels of ``resolution`` metres covering :attr:`bounds`."""
        if not resolution > 0:
            raise ValueError(f"resolution must be positive (m/pixel), got {resolution!r}")
        xmin, xmax, ymin, ymax = self.bounds
        h = max(1, math.ceil((ymax - ymin) / resolution - 1e-9))
        return (h, max(1, math.ceil((xmax - xmin) / resolution - 1e-9)))

    def pixel_centers(self, resolution: float) -> tuple[Array, Array]:
        """Pixel centres: ``x`` ``(W,)`` ascending, ``y`` ``(H,)`` descending (row 0 at the top)."""
        h, w = self.image_shape(resolution)
        xmin, xmax, ymin, ymax = self.image_extent(resolution)
        x = xmin + (np.arange(w) + 0.5) * (xmax - xmin) / w
        y = ymax - (np.arange(h) + 0.5) * (ymax - ymin) / h
        return x, y

    def occupancy(self, resolution: float) -> tuple[Array, tuple[float, float, float, float]]:
        """Rasterise the obstacles at pixel centres.

        Args:
            resolution: metres per (square) pixel.

        Returns:
            ``occupied`` ``(H, W)`` bool, row 0 at the top, True where the pixel centre lies in
            an obstacle (agrees with ``clearance(centre) <= 0``; outside the bounds of a walled
            map everything is obstacle), and ``extent = (xmin, xmax, ymin, ymax)`` (m), see
            :meth:`image_extent`.
        """
        xc, yc = self.pixel_centers(resolution)
        occ = np.zeros((len(yc), len(xc)), bool)
        for x0, x1, y0, y1 in self.obstacle_boxes:
            cols = np.flatnonzero((xc >= x0) & (xc <= x1))
            rows = np.flatnonzero((yc >= y0) & (yc <= y1))
            if len(cols) and len(rows):
                occ[rows[0] : rows[-1] + 1, cols[0] : cols[-1] + 1] = True
        for poly in self.polygon_arrays:
            cols = np.flatnonzero((xc >= poly[:, 0].min()) & (xc <= poly[:, 0].max()))
            rows = np.flatnonzero((yc >= poly[:, 1].min()) & (yc <= poly[:, 1].max()))
            if len(cols) and len(rows):
                gx, gy = np.meshgrid(xc[cols], yc[rows])
                pts = np.column_stack([gx.ravel(), gy.ravel()])
                inside = _chunked(lambda q, poly=poly: polygon_distance(q, poly), pts) <= 0
                occ[np.ix_(rows, cols)] |= inside.reshape(len(rows), len(cols))
        if self.walled:
            bx0, bx1, by0, by1 = self.bounds
            occ[:, (xc <= bx0) | (xc >= bx1)] = True
            occ[(yc <= by0) | (yc >= by1), :] = True
        return occ, tuple(float(v) for v in self.image_extent(resolution))  # type: ignore[return-value]

    def distance_field(self, resolution: float) -> Any:
        """A :class:`gbp_gtsam.factors.DistanceField` built from :meth:`occupancy`.

        Raises:
            ThinWallError: an obstacle thinner than ``resolution`` (its pixels would not
                hold it: robots are driven through it).
        """
        from gbp_gtsam.factors import DistanceField  # lazy: lives in the factors package

        self.check_resolution(resolution)
        occupied, extent = self.occupancy(resolution)
        return DistanceField.from_occupancy(occupied, extent=extent)

    def check_resolution(self, resolution: float) -> None:
        """Refuse obstacles thinner than the distance field's pixel ``resolution`` (m).

        Thickness: for tiles, the wall between two neighbouring corridors
        (``tile_size · (1 − corridor_width)``); for a box its smaller side; for a polygon
        twice its largest inscribed depth (sampled at a quarter pixel).

        Raises:
            ThinWallError: naming the map, the obstacle, its thickness and the resolution.
        """
        thin: list[str] = []
        if self.tiles is not None:
            wall = self.tiles.tile_size - self.tiles.width_m
            if wall < resolution:
                thin.append(f"tile walls ({wall:.3g} m between neighbouring corridors)")
        for i, (x0, x1, y0, y1) in enumerate(self.boxes):
            w = min(x1 - x0, y1 - y0)
            if w < resolution:
                thin.append(f"boxes[{i}] ({w:.3g} m thick)")
        for i, poly in enumerate(self.polygon_arrays):
            lo, hi = poly.min(axis=0), poly.max(axis=0)
            step = max(resolution / 4, float(np.max(hi - lo)) / 400)
            gx, gy = np.meshgrid(np.arange(lo[0], hi[0] + step, step),
                                 np.arange(lo[1], hi[1] + step, step))
            pts = np.column_stack([gx.ravel(), gy.ravel()])
            pts = pts[points_in_polygon(pts, poly)]
            depth = 0.0
            if len(pts):
                edge = _chunked(
                    lambda q, v=poly: point_segment_distance(q, v, np.roll(v, -1, axis=0)).min(1),
                    pts,
                )
                depth = float(edge.max())
            if 2 * depth < resolution:
                thin.append(f"polygons[{i}] (about {2 * depth:.3g} m thick)")
        if thin:
            raise ThinWallError(
                f"map {self.name!r}: {'; '.join(thin)} thinner than map.resolution = "
                f"{resolution:g} m; the distance field cannot hold it (robots would be driven "
                "through): make the obstacle thicker or map.resolution smaller"
            )

    # ---- corridor structure -------------------------------------------------------------

    @cached_property
    def _centerlines(self) -> Centerlines:
        return _build_centerlines(self.tiles) if self.tiles is not None else Centerlines(
            np.zeros((0, 2)), np.zeros((0, 2), int), np.zeros(0, int)
        )

    def centerlines(self) -> Centerlines:
        """Corridor centre lines of the tiles (empty for an open world)."""
        return self._centerlines

    def dead_ends(self) -> Array:
        """Spawn/goal areas ``(k, 2)`` (m): dead-end tile centres and border entries.

        A border entry (a corridor running into the grid's edge, as in the junction) sits on
        the corridor's centre line, half a corridor width inside the border. Empty for open
        worlds.
        """
        c = self._centerlines
        return c.nodes[c.terminals].copy()

    def entries(self) -> tuple[Array, Array]:
        """The border entries as two-way roads: ``(inbound, outbound)``, each ``(k, 2)`` (m).

        Row ``i`` of both belongs to the same border entry (in :meth:`dead_ends`' order of the
        entries). Traffic keeps to the right, each lane in the middle of its half of the
        corridor (a quarter of the corridor width from the centre line, as the structured
        planner's lanes): ``inbound[i]`` is on the lane heading into the map, ``outbound[i]``
        on the lane heading out, both abreast of the entry's centre-line point (half a
        corridor width inside the border). A robot spawned at an inbound point and leaving by
        another entry's outbound point never meets the robots leaving by its own entry
        head-on. Dead-end tiles are not entries (their corridor ends at a wall; see
        :meth:`two_way_ends`). Empty for maps without border entries.
        """
        return self._two_way(self._centerlines.entries)

    def two_way_ends(self, clearance: float = 0.0) -> tuple[Array, Array]:
        """Every spawn/goal area (:meth:`dead_ends`' rows) as a two-way road:
        ``(leaving, arriving)``, each ``(k, 2)`` (m).

        ``leaving[i]`` is on the half of terminal ``i``'s corridor that leads away from it,
        ``arriving[i]`` on the half that leads into it (right-hand traffic, abreast of the
        terminal's centre-line point), so robots leaving an area do not meet the robots
        arriving there head-on, as in the paper's simulator (magics' complex scenario spawns
        and ends its streams on opposite halves of each dead end). The points are a quarter
        of the corridor width off the centre line, or less so that they keep ``clearance`` m
        (e.g. the robot's radius plus the obstacle factor's reach) from the corridor's walls;
        on the centre line if the corridor is narrower than ``2 clearance``. For border
        entries with ``clearance <= width / 4`` these are :meth:`entries`.
        """
        if self.tiles is None:
            return self._two_way(self._centerlines.terminals)
        half = self.tiles.width_m / 2
        offset = min(half / 2, max(half - clearance, 0.0))
        return self._two_way(self._centerlines.terminals, offset)

    def entry_directions(self) -> Array:
        """Unit vectors ``(k, 2)`` along each border entry's corridor, pointing out of the map
        (rows as in :meth:`entries`); empty for maps without border entries."""
        return self._outward(self._centerlines.entries)

    def _outward(self, nodes: Array) -> Array:
        """Unit vectors ``(k, 2)`` from each degree-1 centre-line node's neighbour to it."""
        c = self._centerlines
        if self.tiles is None or not len(nodes):
            return np.zeros((0, 2))
        out = []
        for e in nodes:
            (row,) = np.flatnonzero((c.edges == e).any(axis=1))
            inner = c.edges[row][c.edges[row] != e][0]
            d = c.nodes[e] - c.nodes[inner]
            out.append(d / np.linalg.norm(d))
        return np.array(out)

    def _two_way(self, nodes: Array, offset: float | None = None) -> tuple[Array, Array]:
        """``(in, out)`` lane points ``offset`` m (default: a quarter of the corridor width)
        abreast of degree-1 nodes: ``in`` heading away from the node's end, ``out`` toward
        it."""
        if self.tiles is None or not len(nodes):
            return np.zeros((0, 2)), np.zeros((0, 2))
        q = self.tiles.width_m / 4 if offset is None else offset
        right = right_of(self._outward(nodes))
        points = self._centerlines.nodes[nodes]
        return points - q * right, points + q * right


# ---------------------------------------------------------------------------------------------
# building the centre lines
# ---------------------------------------------------------------------------------------------


def _build_centerlines(tiles: Tiles) -> Centerlines:
    rows, cols = tiles.shape
    index: dict[tuple[int, int], int] = {}
    nodes: list[tuple[float, float]] = []
    for r in range(rows):
        for c in range(cols):
            if tiles.openings(r, c):
                index[(r, c)] = len(nodes)
                nodes.append(tiles.tile_center(r, c))
    edges: list[tuple[int, int]] = []
    entries: list[int] = []
    inset = tiles.tile_size / 2 - tiles.width_m / 2
    for (r, c), i in index.items():
        for side in tiles.openings(r, c):
            dr, dc = _SIDE_STEPS[side]
            nb = (r + dr, c + dc)
            if nb in index:
                if side in "ES":  # each corridor piece once
                    edges.append((i, index[nb]))
            else:  # opening onto the grid's border: an entry
                ux, uy = SIDE_VECTORS[side]
                x, y = nodes[i]
                nodes.append((x + ux * inset, y + uy * inset))
                edges.append((i, len(nodes) - 1))
                entries.append(len(nodes) - 1)
    e = np.array(edges, int).reshape(-1, 2)
    degree = np.bincount(e.ravel(), minlength=len(nodes))
    return Centerlines(
        np.array(nodes, float).reshape(-1, 2),
        e,
        np.flatnonzero(degree == 1),
        np.array(entries, int),
    )


# ---------------------------------------------------------------------------------------------
# parsing plain data
# ---------------------------------------------------------------------------------------------


def _bad(source: str, key: str, value: Any, expected: str) -> ValueError:
    return ValueError(f"{source}: key '{key}': expected {expected}, got {value!r}")


def _check_keys(source: str, where: str, d: Mapping[str, Any], allowed: Iterable[str]) -> None:
    allowed = tuple(allowed)
    for k in d:
        if k not in allowed:
            raise ValueError(
                f"{source}: unknown key '{where}{k}' (expected one of {', '.join(allowed)})"
            )


def _number(source: str, key: str, v: Any, *, positive: bool = False) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise _bad(source, key, v, "a finite number" + (" > 0" if positive else ""))
    if positive and v <= 0:
        raise _bad(source, key, v, "a number > 0")
    return float(v)


def _point(source: str, key: str, v: Any) -> tuple[float, float]:
    if not isinstance(v, (list, tuple)) or len(v) != 2:
        raise _bad(source, key, v, "a point [x, y] in metres")
    return (_number(source, key, v[0]), _number(source, key, v[1]))


def _box(source: str, key: str, v: Any) -> tuple[float, float, float, float]:
    if not isinstance(v, (list, tuple)) or len(v) != 4:
        raise _bad(source, key, v, "[xmin, xmax, ymin, ymax] in metres")
    b = tuple(_number(source, key, x) for x in v)
    if not (b[0] < b[1] and b[2] < b[3]):
        raise _bad(source, key, v, "[xmin, xmax, ymin, ymax] with xmin < xmax and ymin < ymax")
    return b  # type: ignore[return-value]


def _parse_tiles(source: str, d: Any) -> Tiles:
    if not isinstance(d, Mapping):
        raise _bad(source, "tiles", d, "a table with grid, tile_size, corridor_width")
    _check_keys(source, "tiles.", d, ("grid", "tile_size", "corridor_width", "center"))
    for k in ("grid", "tile_size", "corridor_width"):
        if k not in d:
            raise ValueError(f"{source}: missing key 'tiles.{k}'")
    grid = d["grid"]
    if (
        not isinstance(grid, (list, tuple))
        or not grid
        or not all(isinstance(r, str) for r in grid)
    ):
        raise _bad(source, "tiles.grid", grid, "a non-empty list of strings (rows, north first)")
    widths = {len(r) for r in grid}
    if len(widths) != 1 or 0 in widths:
        raise _bad(source, "tiles.grid", grid, "rows of equal, non-zero length")
    for r, row in enumerate(grid):
        for c, ch in enumerate(row):
            if ch not in TILE_OPENINGS:
                raise _bad(
                    source,
                    f"tiles.grid[{r}][{c}]",
                    ch,
                    f"a tile character, one of {''.join(TILE_OPENINGS)!r}",
                )
    size = _number(source, "tiles.tile_size", d["tile_size"], positive=True)
    width = _number(source, "tiles.corridor_width", d["corridor_width"], positive=True)
    if not width < 1:
        raise _bad(source, "tiles.corridor_width", d["corridor_width"], "a fraction in (0, 1)")
    center = _point(source, "tiles.center", d.get("center", (0.0, 0.0)))
    tiles = Tiles(tuple(grid), size, width, center)
    rows, cols = tiles.shape
    if not any(tiles.openings(r, c) for r in range(rows) for c in range(cols)):
        raise _bad(source, "tiles.grid", grid, "at least one corridor tile")
    for r in range(rows):
        for c in range(cols):
            for side in tiles.openings(r, c):
                dr, dc = _SIDE_STEPS[side]
                rr, cc = r + dr, c + dc
                if 0 <= rr < rows and 0 <= cc < cols and _OPPOSITE[side] not in tiles.openings(
                    rr, cc
                ):
                    raise ValueError(
                        f"{source}: key 'tiles.grid': tile {grid[r][c]!r} at row {r}, column {c}"
                        f" opens {side} but its neighbour {grid[rr][cc]!r} at row {rr}, column"
                        f" {cc} does not open {_OPPOSITE[side]}"
                    )
    return tiles


def _parse_map(d: Mapping[str, Any], source: str) -> Map:
    if not isinstance(d, Mapping):
        raise ValueError(f"{source}: expected a table (dict) describing a map, got {d!r}")
    _check_keys(source, "", d, ("name", "tiles", "bounds", "polygons", "boxes", "walled"))
    name = d.get("name", source)
    if not isinstance(name, str):
        raise _bad(source, "name", name, "a string")
    tiles = _parse_tiles(source, d["tiles"]) if "tiles" in d else None
    if tiles is not None:
        if "bounds" in d:
            raise ValueError(
                f"{source}: key 'bounds' is not allowed with 'tiles' (the grid sets the bounds)"
            )
        if "walled" in d and d["walled"] is not True:
            raise _bad(source, "walled", d["walled"], "true (tile maps are always walled)")
        bounds = tiles.bounds
        walled = True
    else:
        if "bounds" not in d:
            raise ValueError(f"{source}: missing key 'bounds' (needed without 'tiles')")
        bounds = _box(source, "bounds", d["bounds"])
        walled = d.get("walled", False)
        if not isinstance(walled, bool):
            raise _bad(source, "walled", walled, "true or false")
    polys_in = d.get("polygons", [])
    if not isinstance(polys_in, (list, tuple)):
        raise _bad(source, "polygons", polys_in, "a list of polygons (lists of [x, y])")
    polygons = []
    for i, poly in enumerate(polys_in):
        key = f"polygons[{i}]"
        if not isinstance(poly, (list, tuple)) or len(poly) < 3:
            raise _bad(source, key, poly, "a list of at least 3 vertices [x, y]")
        polygons.append(tuple(_point(source, key, v) for v in poly))
    boxes_in = d.get("boxes", [])
    if not isinstance(boxes_in, (list, tuple)):
        raise _bad(source, "boxes", boxes_in, "a list of [xmin, xmax, ymin, ymax]")
    boxes = tuple(_box(source, f"boxes[{i}]", b) for i, b in enumerate(boxes_in))
    return Map(
        name=name,
        bounds=tuple(float(v) for v in bounds),  # type: ignore[arg-type]
        tiles=tiles,
        polygons=tuple(polygons),
        boxes=boxes,
        walled=walled,
    )
