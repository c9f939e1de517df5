"""Vectorised 2-D distance primitives: points, segments, boxes and polygons, in metres.

Conventions: points are ``(n, 2)`` arrays of ``(x, y)`` metres, x east, y north. Boxes are
``(xmin, xmax, ymin, ymax)``. Obstacles are closed sets (a point on a wall has distance 0).
Every function compares all of its first argument's rows with all of its second's, so the
results are ``(n, m)``; :func:`chunked` bounds the memory of such calls on many points.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np

Array = np.ndarray

#: rows per call of :func:`chunked`
CHUNK = 4096


def _cross(u: Array, v: Array) -> Array:
    out: Array = u[..., 0] * v[..., 1] - u[..., 1] * v[..., 0]
    return out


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
    out: Array = np.hypot(px - ax - t * dx, py - ay - t * dy)
    return out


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
    out: Array = np.hypot(dx, dy)
    return out


def box_depth(points: Array, boxes: Array) -> Array:
    """Distance from points inside a box to its boundary, ``(n, m)`` (negative outside)."""
    p = np.asarray(points, float)
    bx = np.asarray(boxes, float).reshape(-1, 4)
    x, y = p[:, 0:1], p[:, 1:2]
    out: Array = np.minimum(
        np.minimum(x - bx[None, :, 0], bx[None, :, 1] - x),
        np.minimum(y - bx[None, :, 2], bx[None, :, 3] - y),
    )
    return out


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
    out: Array = np.count_nonzero(straddles & (x < x_cross), axis=1) % 2 == 1
    return out


def polygon_distance(points: Array, vertices: Array) -> Array:
    """Unsigned distance from points ``(n, 2)`` to a solid polygon ``(v, 2)``: ``(n,)``, 0 in it."""
    v = np.asarray(vertices, float)
    edge = point_segment_distance(points, v, np.roll(v, -1, axis=0)).min(axis=1)
    return np.where(points_in_polygon(points, v), 0.0, edge)


def chunked(fn: Callable[..., Array], *arrays: Array) -> Array:
    """``fn(*arrays)`` computed on at most :data:`CHUNK` rows at a time and concatenated.

    ``arrays`` share their first dimension and ``fn`` works row by row (its result's row
    ``i`` depends on row ``i`` of the arrays only), so the result equals one call's.
    """
    n = len(arrays[0])
    if n <= CHUNK:
        return fn(*arrays)
    return np.concatenate([fn(*(x[i : i + CHUNK] for x in arrays)) for i in range(0, n, CHUNK)])


def as_points(points: Array | Sequence[float]) -> Array:
    """``points`` as an ``(n, 2)`` float array (one point ``(2,)`` becomes ``(1, 2)``).

    Raises:
        ValueError: any other shape.
    """
    p = np.asarray(points, float)
    if p.ndim == 1:
        p = p.reshape(1, 2)
    if p.ndim != 2 or p.shape[1] != 2:
        raise ValueError(f"points must have shape (n, 2), got {p.shape}")
    return p


def merge_cells(solid: Array, xs: Array, ys: Array) -> Array:
    """Cover the True cells of ``solid`` (row 0 = top) with few boxes ``(k, 4)``.

    ``xs`` ascending column boundaries ``(W+1,)``, ``ys`` descending row boundaries ``(H+1,)``.
    Runs of cells in a row are merged, then identical runs in consecutive rows; the boxes
    come sorted.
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


def right_of(d: Array) -> Array:
    """The right normals ``(d_y, -d_x)`` of directions ``d`` ``(..., 2)`` (unit for unit
    ``d``): the side right-hand traffic keeps to when heading along ``d``."""
    d = np.asarray(d, dtype=float)
    return np.stack([d[..., 1], -d[..., 0]], axis=-1)
