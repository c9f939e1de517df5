"""The :class:`Map`: a world's description in metres and its exact geometry.

A :class:`Map` is a small, frozen, hashable description: corridor **tiles**
(:class:`~gbp_gtsam.scenarios.world.tiles.Tiles`; free space is the corridors, everything else
and everything outside the grid is obstacle) and/or obstacle **polygons** and **boxes** in an
open world with ``bounds``. From it come exact geometry (:meth:`Map.clearance`,
:meth:`Map.collides_circle`, :meth:`Map.segment_clear`: vectorised, used by the planners and
the metrics), the occupancy image and the distance field (:meth:`Map.occupancy`,
:meth:`Map.distance_field`, worked out in :mod:`~gbp_gtsam.scenarios.world.raster`), and the
corridor structure of a tile map: its centre lines (:meth:`Map.centerlines`), the dead ends that
serve as spawn and goal areas (:meth:`Map.dead_ends`) and their two-way lanes
(:meth:`Map.entries`, :meth:`Map.two_way_ends`). Reading a map from plain data is
:mod:`~gbp_gtsam.scenarios.world.parse` (:meth:`Map.from_dict`).

Conventions: points are ``(n, 2)`` arrays of ``(x, y)`` metres, x east, y north. Boxes are
``(xmin, xmax, ymin, ymax)``. Obstacles are closed sets (a point on a wall has clearance 0).
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np

from gbp_gtsam.scenarios.world import raster
from gbp_gtsam.scenarios.world.exits import ExitLines
from gbp_gtsam.scenarios.world.geometry import (
    Array,
    as_points,
    box_depth,
    box_distance,
    chunked,
    merge_cells,
    point_segment_distance,
    segment_box_distance,
    segment_segment_distance,
)
from gbp_gtsam.scenarios.world.image import ImageObstacles
from gbp_gtsam.scenarios.world.parse import map_fields
from gbp_gtsam.scenarios.world.parse_image import image_map_fields
from gbp_gtsam.scenarios.world.tiles import Centerlines, Tiles

if TYPE_CHECKING:
    from gbp_gtsam.factors import DistanceField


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
        image: obstacles from an occupancy image (its occupied pixels, closed squares;
            ``bounds`` is then the image's extent), or None.
        lanes: explicit lanes for the structured planner, each ``(points, direction)``:
            a polyline of ``(x, y)`` and ``"forward"``, ``"backward"`` or ``"both"``
            (empty: lanes are derived from the tiles).
    """

    name: str
    bounds: tuple[float, float, float, float]
    tiles: Tiles | None = None
    polygons: tuple[tuple[tuple[float, float], ...], ...] = ()
    boxes: tuple[tuple[float, float, float, float], ...] = ()
    walled: bool = False
    image: ImageObstacles | None = None
    lanes: tuple[tuple[tuple[tuple[float, float], ...], str], ...] = ()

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
    def from_dict(
        cls, d: Mapping[str, Any], source: str = "<map>", base: Path | None = None
    ) -> Map:
        """Build and validate a map from plain data (e.g. parsed TOML).

        Keys: ``name`` (str), ``tiles`` (table: ``grid`` list of str, ``tile_size`` m,
        ``corridor_width`` fraction, optional ``center`` [x, y]), ``bounds``
        [xmin, xmax, ymin, ymax] (required without tiles, not allowed with them),
        ``polygons`` (list of vertex lists [[x, y], ...]), ``boxes`` (list of
        [xmin, xmax, ymin, ymax]), ``walled`` (bool, open worlds only), ``lanes`` (list of
        ``{points, direction}``); or an image map's keys (``image`` or ``ros_yaml`` and their
        options, :mod:`~gbp_gtsam.scenarios.world.parse_image`; files relative to ``base``,
        default the working directory).

        Raises:
            ValueError: naming ``source``, the key, the bad value and what was expected.
        """
        if isinstance(d, Mapping) and ("image" in d or "ros_yaml" in d):
            return cls(**image_map_fields(d, source, base))
        return cls(**map_fields(d, source))

    # ---- derived geometry (cached) ------------------------------------------------------

    @cached_property
    def _cells(self) -> tuple[Array, Array, Array] | None:
        return None if self.tiles is None else self.tiles.cells()

    @cached_property
    def obstacle_boxes(self) -> Array:
        """``(k, 4)`` all obstacle boxes: the tiles' walls (merged), an image's occupied pixels
        (merged) and the extra boxes."""
        parts = [np.array(self.boxes, float).reshape(-1, 4)]
        if self.image is not None:
            parts.insert(0, self.image.boxes)
        if self._cells is not None:
            solid, xs, ys = self._cells
            parts.insert(0, merge_cells(solid, xs, ys))
        return np.concatenate(parts)

    @cached_property
    def free_boxes(self) -> Array | None:
        """``(k, 4)`` boxes whose union is the tiles' corridors, or None for an open world."""
        if self._cells is None:
            return None
        solid, xs, ys = self._cells
        return merge_cells(~solid, xs, ys)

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
        inside: Array = np.add.reduceat(crossings, first, axis=1) % 2 == 1
        return inside

    def _polygon_distance(self, p: Array) -> Array:
        """Unsigned distance to the union of the polygons, ``(n,)``."""
        a, b, _ = self._poly_edges
        d = point_segment_distance(p, a, b).min(axis=1)
        return np.where(self._in_polygons(p).any(axis=1), 0.0, d)

    def _polygon_depth(self, p: Array) -> Array:
        """Largest depth into a polygon containing the point, ``(n,)`` (0 if in none)."""
        a, b, first = self._poly_edges
        per_poly = np.minimum.reduceat(point_segment_distance(p, a, b), first, axis=1)
        depth: Array = np.where(self._in_polygons(p), per_poly, 0.0).max(axis=1)
        return depth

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
        extra boxes (exact unless they overlap each other or the walls) and for an image's
        pixels (the deepest of the boxes covering them: a lower bound). 0 on boundaries.
        """
        p = as_points(points)
        return chunked(self._clearance, p)

    def obstacle_distance(self, points: Array) -> Array:
        """Unsigned distance from points ``(n, 2)`` to the obstacles, ``(n,)`` m, 0 inside.

        Equal to ``max(clearance, 0)`` but cheaper (no penetration depth).
        """
        p = as_points(points)
        return chunked(self._obstacle_distance, p)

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
        a, b = as_points(a), as_points(b)
        a, b = np.broadcast_arrays(a, b)
        return chunked(self._segment_distance, a, b)

    def segment_clear(self, a: Array, b: Array, clearance: float = 0.0) -> Array:
        """Whether every point of each segment ``a_i b_i`` is at least ``clearance`` from obstacles.

        Returns ``(n,)`` bool. With ``clearance == 0`` a segment touching a wall is not clear.
        """
        a, b = np.broadcast_arrays(as_points(a), as_points(b))
        cap = max(float(clearance), 0.0) + 1e-9
        d = chunked(lambda x, y: self._segment_distance(x, y, cap), a, b)
        return d > 0 if clearance <= 0 else d >= clearance

    # ---- images ------------------------------------------------------------------------

    def image_extent(self, resolution: float) -> tuple[float, float, float, float]:
        """Extent ``(xmin, xmax, ymin, ymax)`` (m) of the image at ``resolution`` m/pixel.

        Pixels are square, exactly ``resolution`` wide; the image is the smallest one covering
        :attr:`bounds`, centred on them (equal to the bounds when their sides are multiples
        of ``resolution``).
        """
        return raster.image_extent(self.bounds, resolution)

    def image_shape(self, resolution: float) -> tuple[int, int]:
        """``(H, W)`` square pixels of ``resolution`` metres covering :attr:`bounds`."""
        return raster.image_shape(self.bounds, resolution)

    def pixel_centers(self, resolution: float) -> tuple[Array, Array]:
        """Pixel centres: ``x`` ``(W,)`` ascending, ``y`` ``(H,)`` descending (row 0 at the top)."""
        return raster.pixel_centers(self.bounds, resolution)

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
        return raster.occupancy(self, resolution)

    def distance_field(self, resolution: float) -> DistanceField:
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
        twice its largest inscribed depth (sampled at a quarter pixel); for an image's
        obstacles, any part of them the field's occupancy loses
        (:meth:`ImageObstacles.lost_obstacle`).

        Raises:
            ThinWallError: naming the map, the obstacle, its thickness and the resolution.
        """
        raster.check_resolution(self, resolution)

    # ---- corridor structure -------------------------------------------------------------

    @cached_property
    def _centerlines(self) -> Centerlines:
        if self.tiles is None:
            return Centerlines.empty()
        return Centerlines.from_tiles(self.tiles)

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
        ends: Array = c.nodes[c.terminals].copy()
        return ends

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
        if self.tiles is None:
            return np.zeros((0, 2)), np.zeros((0, 2))
        return self._centerlines.abreast(self._centerlines.entries, self.tiles.width_m / 4)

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
            return np.zeros((0, 2)), np.zeros((0, 2))
        half = self.tiles.width_m / 2
        offset = min(half / 2, max(half - clearance, 0.0))
        return self._centerlines.abreast(self._centerlines.terminals, offset)

    def entry_directions(self) -> Array:
        """Unit vectors ``(k, 2)`` along each border entry's corridor, pointing out of the map
        (rows as in :meth:`entries`); empty for maps without border entries."""
        return self._centerlines.outward(self._centerlines.entries)

    def exit_lines(self) -> ExitLines:
        """The border entries' cross-sections (:mod:`~gbp_gtsam.scenarios.world.exits`): the
        segment through each entry's centre-line point, perpendicular to its corridor and as
        wide as it (rows as in :meth:`entries`); empty for maps without border entries."""
        if self.tiles is None:
            return ExitLines.empty()
        c = self._centerlines
        k = len(c.entries)
        return ExitLines(
            c.nodes[c.entries].reshape(k, 2),
            c.outward(c.entries).reshape(k, 2),
            np.full(k, self.tiles.width_m / 2),
        )


def map_from_dict(d: Mapping[str, Any], source: str = "<map>") -> Map:
    """:meth:`Map.from_dict` as a function."""
    return Map.from_dict(d, source)
