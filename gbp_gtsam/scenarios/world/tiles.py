"""Corridor tiles and the centre lines through them.

:class:`Tiles` is a grid of box-drawing characters (``─ │ ┌ ┐ └ ┘ ├ ┤ ┬ ┴ ┼``, dead ends
``╴ ╶ ╵ ╷``, space = solid). Each tile of ``tile_size`` metres holds a corridor of
``corridor_width`` (a fraction of the tile) from its centre to every side it opens on
(:data:`TILE_OPENINGS`); row 0 is the top (north) and the grid is centred on ``center``.
:class:`Centerlines` is the undirected graph of the corridors' centre lines
(:meth:`Centerlines.from_tiles`), whose degree-1 nodes are the spawn and goal areas and from
which :mod:`gbp_gtsam.scenarios.world.planners.lanes` derives its directed lane graph.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from gbp_gtsam.scenarios.world.geometry import Array, right_of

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
#: Unit vector (x, y) of each side.
SIDE_VECTORS: dict[str, tuple[float, float]] = {
    "N": (0.0, 1.0),
    "E": (1.0, 0.0),
    "S": (0.0, -1.0),
    "W": (-1.0, 0.0),
}
#: Grid step (drow, dcol) to the neighbour on each side (row 0 is north).
SIDE_STEPS: dict[str, tuple[int, int]] = {"N": (-1, 0), "E": (0, 1), "S": (1, 0), "W": (0, -1)}
#: The side facing each side.
OPPOSITE_SIDE: dict[str, str] = {"N": "S", "S": "N", "E": "W", "W": "E"}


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

    @classmethod
    def empty(cls) -> Centerlines:
        """No centre lines (an open world)."""
        return cls(np.zeros((0, 2)), np.zeros((0, 2), int), np.zeros(0, int))

    @classmethod
    def from_tiles(cls, tiles: Tiles) -> Centerlines:
        """The centre lines of ``tiles``: a node at every corridor tile's centre, an edge to
        each neighbour it opens onto, and an entry node (with its edge) for every opening
        onto the grid's border, half a corridor width inside the border."""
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
                dr, dc = SIDE_STEPS[side]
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
        return cls(
            np.array(nodes, float).reshape(-1, 2),
            e,
            np.flatnonzero(degree == 1),
            np.array(entries, int),
        )

    def outward(self, ends: Array) -> Array:
        """Unit vectors ``(k, 2)`` from each degree-1 node of ``ends`` (indices ``(k,)``) to
        it from its one neighbour: along its corridor, out of the dead end or the map."""
        if not len(ends):
            return np.zeros((0, 2))
        out = []
        for e in ends:
            (row,) = np.flatnonzero((self.edges == e).any(axis=1))
            inner = self.edges[row][self.edges[row] != e][0]
            d = self.nodes[e] - self.nodes[inner]
            out.append(d / np.linalg.norm(d))
        return np.array(out)

    def abreast(self, ends: Array, offset: float) -> tuple[Array, Array]:
        """Lane points ``(in, out)``, each ``(k, 2)`` (m), ``offset`` m either side of the
        degree-1 nodes ``ends`` (indices ``(k,)``): with right-hand traffic ``in`` is on the
        lane heading away from the node's end, ``out`` on the lane heading toward it."""
        if not len(ends):
            return np.zeros((0, 2)), np.zeros((0, 2))
        right = right_of(self.outward(ends))
        points = self.nodes[ends]
        return points - offset * right, points + offset * right
