"""Tracking factor (the paper's section III-C, eqs. 1-5): pull a horizon variable onto
and along a global path.

For an instance on polyline ``p_0 … p_{n-1}`` (0-based here; the paper counts from 1)
with current segment ``i`` (from ``p_i`` to ``p_{i+1}``), position ``x`` and velocity
``v``:

* eq. 1, projection on the *line* of segment ``i`` (as printed: not clamped to the
  segment): ``P_i = p_i + ((x - p_i)·l_i / |l_i|²) l_i``, ``l_i = p_{i+1} - p_i``;
* eq. 2, corner condition (only for ``i >= 1``):
  ``q = |P_i - p_i| < r_switch  and  |P_{i-1} - p_i| < r_switch``;
* eq. 3, measurement point: ``x_meas = x + ½((P_i - x) - (P_{i-1} - x))`` if ``q``
  (as printed, i.e. ``x + ½(P_i - P_{i-1})``), else ``x_meas = P_i + d |v| / s_v``,
  ``d = l_i / |l_i|``;
* eq. 4: ``h = min(1, |x - x_meas| / d_a)``, ``z = 0``.

The corner formula of eq. 3 as printed gives ``x_meas - x = ½(P_i - P_{i-1})``, which
for a right-angle turn points along the turn (toward the new segment and forward), not
at the corner; the text says the corner case "pulls the system toward the corner". The
reading ``x + ½((P_i - x) + (P_{i-1} - x))`` does that (for a right angle it is exactly
halfway to the corner). ``corner="printed"`` (default) is the equation as printed,
``corner="toward_corner"`` the other reading, ``corner="magics"`` the paper authors'
simulator: ``x + (P_i - x) + (P_{i-1} - x) = P_i + P_{i-1} - x``, the corner itself for a
right angle, with ``q`` also requiring ``|P_i - p_i| > 0.01 r_switch``.

Jacobians (``jacobian=``):

* ``"paper"`` (default): eq. 5 with the sign that pulls toward the path,
  ``J = [(x - x_meas)/h, 0, 0]``. As printed, eq. 5 is ``(x_meas - x)/h``: with
  residual ``h >= 0`` a Gauss-Newton step ``-J h / |J|²`` would then move the variable
  *away* from ``x_meas``; magics codes ``(x - x_meas)/h`` and so do we. This is not the
  derivative of ``h`` (below the clamp its norm is ``d_a`` instead of ``≤ 1/d_a``) and it
  keeps pulling where ``h`` is clamped at 1. ``J = 0`` where ``h = 0``.
* ``"exact"``: ``dh/d[x, v]`` with the segment index held fixed (for LM and validation):
  ``(r̂ᵀ ∂r/∂x, r̂ᵀ ∂r/∂v) / d_a`` with ``r = x - x_meas``; ``0`` where the clamp is
  active (``|r| > d_a``; at ``|r| = d_a`` the unclamped side is used); ``0`` at
  ``|r| = 0`` (the cone's tip: the zero subgradient, the factor is satisfied there);
  ``∂r/∂v = 0`` at ``v = 0`` (kink of ``|v|``) and in the corner case. At the edges of
  the ``q`` region ``h`` jumps; there is no derivative.

Segment index (per-instance param ``segment``):

* :meth:`TrackingFactor.advance`, called by the GBP solver before every
  relinearisation, increments ``segment`` by **one** where the variable is within
  ``r_switch`` of the segment's end waypoint ``p_{i+1}`` (``switch="radius"``, the paper's
  rule; ``"radius_or_passed"`` also once the projection is past the segment's end;
  ``"projection"``, magics: where the *projection* ``P_i`` is within ``r_switch`` of
  ``p_{i+1}``; ``"projection_or_passed"``: once ``P_i`` is within ``r_switch`` of
  ``p_{i+1}`` or past it, i.e. ``(x - p_i)·l_i / |l_i| > |l_i| - r_switch``, magics' rule
  without its blind spot beyond ``p_{i+1} + r_switch``) and ``i+1`` is not the last
  waypoint; it never decreases. The rules differ for a variable pushed sideways off the
  path: ``"radius"`` holds it on the old segment's line for ever, ``"radius_or_passed"``
  until it is past the segment's end, the projection rules switch it as they would on
  the path (docs/results: the junction gridlocks with the first two). So a variable
  passes at most one waypoint per relinearisation, and a path that doubles back is
  followed leg by leg (a point close to a later leg is not captured by it).
* Across timesteps the instance keeps its ``segment``: horizon variables have fixed
  relative times, so the same instance keeps tracking forward.
* A new path: build params with :meth:`TrackingFactor.reset` (segment 0) for the new
  ``path`` id (a kind holds all its paths; make a new kind for paths not in it).
* The ``gtsam.CustomFactor`` (``custom_factor``) uses ``segment`` as given: LM sees a
  fixed segment and never advances it within a solve.

Paths are validated at construction: at least two points, finite, no repeated
consecutive points; otherwise :class:`ValueError` naming the path and the problem.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import ClassVar

import numpy as np

from gbp_gtsam.factors.kind import Array, FactorKind, Params, planar_scalar_potentials

_JACOBIANS = ("paper", "exact")
_CORNERS = ("printed", "toward_corner", "magics")
_SWITCHES = ("radius", "radius_or_passed", "projection", "projection_or_passed")


def _as_index(value: int | Array, what: str) -> Array:
    arr = np.asarray(value).reshape(-1)
    if arr.dtype.kind == "f":
        if not np.all(np.isfinite(arr)) or np.any(arr != np.round(arr)):
            raise ValueError(f"tracking factor: {what} must be integers, got {arr!r}")
    elif arr.dtype.kind not in "iub":
        raise ValueError(f"tracking factor: {what} must be integers, got dtype {arr.dtype}")
    return arr.astype(np.intp)


@dataclass(frozen=True, eq=False)
class TrackingFactor(FactorKind):
    """Unary path-tracking factor on ``[x, y, vx, vy]`` variables.

    Args:
        paths: the global paths, a sequence of ``(n_j, 2)`` polylines in metres (a single
            ``(n, 2)`` array is one path). Stored as a padded table; instances select
            one with their ``path`` param.
        r_switch: waypoint switching / corner radius (m), default 1.
        d_a: distance (m) at which the pull saturates, default 2.
        s_v: forward-pull divisor (s), default 5: the pull ahead is ``|v| / s_v`` metres.
        sigma: ``σ_t`` of the scalar residual, default 0.15.
        jacobian: ``"paper"`` (eq. 5, sign toward the path) or ``"exact"``.
        corner: ``"printed"`` (eq. 3 as printed), ``"toward_corner"`` or ``"magics"``.
        switch: ``"radius"`` (the paper), ``"radius_or_passed"``, ``"projection"`` (magics)
            or ``"projection_or_passed"``.

    Per-instance params: ``path`` ``()`` int, index into ``paths``; ``segment`` ``()``
    int, current segment ``0 <= segment <= n_path - 2``.
    """

    paths: Sequence[Array] | Array
    r_switch: float = 1.0
    d_a: float = 2.0
    s_v: float = 5.0
    sigma: float = 0.15
    jacobian: str = "paper"
    corner: str = "printed"
    switch: str = "radius"
    table: Array = field(init=False, repr=False)
    lengths: Array = field(init=False, repr=False)
    unit: Array = field(init=False, repr=False)

    name: ClassVar[str] = "tracking"
    param_shapes: ClassVar[dict[str, tuple[int, ...]]] = {"path": (), "segment": ()}

    def __post_init__(self) -> None:
        paths = self.paths
        if isinstance(paths, np.ndarray) and paths.ndim == 2:
            paths = [paths]
        polylines = []
        for j, raw in enumerate(paths):
            pts = np.asarray(raw, dtype=float)
            if pts.ndim != 2 or pts.shape[1] != 2:
                raise ValueError(f"tracking factor: path {j} must be (n, 2), got {pts.shape}")
            if pts.shape[0] < 2:
                raise ValueError(
                    f"tracking factor: path {j} has {pts.shape[0]} point(s); at least two needed"
                )
            if not np.all(np.isfinite(pts)):
                bad = np.flatnonzero(~np.all(np.isfinite(pts), axis=1))
                raise ValueError(f"tracking factor: path {j} has non-finite points at {bad}")
            seg_len = np.linalg.norm(np.diff(pts, axis=0), axis=1)
            if np.any(seg_len == 0.0):
                bad = np.flatnonzero(seg_len == 0.0)
                raise ValueError(
                    f"tracking factor: path {j} repeats consecutive points at indices {bad}"
                    " and their successors (zero-length segment)"
                )
            polylines.append(pts)
        if not polylines:
            raise ValueError("tracking factor: no paths given")
        for name in ("r_switch", "d_a", "s_v", "sigma"):
            val = getattr(self, name)
            if not (np.isfinite(val) and val > 0):
                raise ValueError(f"tracking factor: {name} must be positive, got {val}")
        if self.jacobian not in _JACOBIANS:
            raise ValueError(
                f"tracking factor: jacobian must be one of {_JACOBIANS}, got {self.jacobian!r}"
            )
        if self.switch not in _SWITCHES:
            raise ValueError(
                f"tracking factor: switch must be one of {_SWITCHES}, got {self.switch!r}"
            )
        if self.corner not in _CORNERS:
            raise ValueError(
                f"tracking factor: corner must be one of {_CORNERS}, got {self.corner!r}"
            )
        lengths = np.array([p.shape[0] for p in polylines], dtype=np.intp)
        table = np.zeros((len(polylines), int(lengths.max()), 2))
        for j, pts in enumerate(polylines):
            table[j, : pts.shape[0]] = pts
            table[j, pts.shape[0] :] = pts[-1]
        # unit direction of every segment (eq. 1's l_i / |l_i|), computed once; the padding
        # (zero-length "segments" past a path's end) is never indexed
        seg_vec = table[:, 1:] - table[:, :-1]
        seg_len = np.sqrt(seg_vec[..., 0] * seg_vec[..., 0] + seg_vec[..., 1] * seg_vec[..., 1])
        unit = seg_vec / np.where(seg_len > 0, seg_len, 1.0)[..., None]
        table.setflags(write=False)
        lengths.setflags(write=False)
        unit.setflags(write=False)
        object.__setattr__(self, "paths", tuple(polylines))
        object.__setattr__(self, "table", table)
        object.__setattr__(self, "lengths", lengths)
        object.__setattr__(self, "unit", unit)

    @property
    def dims(self) -> tuple[int, ...]:
        return (4,)

    @property
    def residual_dim(self) -> int:
        return 1

    # -- per-instance state ----------------------------------------------------------------
    def reset(self, path: int | Array) -> dict[str, Array]:
        """Params for instances starting on ``path`` (int or ``(B,)`` ints): segment 0."""
        p = _as_index(path, "path")
        self._indices(p, np.zeros_like(p))
        return {"path": p, "segment": np.zeros_like(p)}

    def _indices(self, path: Array, segment: Array) -> tuple[Array, Array]:
        path = _as_index(path, "path")
        segment = _as_index(segment, "segment")
        if np.any((path < 0) | (path >= self.lengths.shape[0])):
            raise ValueError(
                f"tracking factor: path ids must be in [0, {self.lengths.shape[0]}), got {path}"
            )
        last = self.lengths[path] - 2
        if np.any((segment < 0) | (segment > last)):
            raise ValueError(
                f"tracking factor: segment out of range: {segment} (max per instance {last})"
            )
        return path, segment

    def advance(self, xs: Sequence[Array], params: Params) -> dict[str, Array]:
        """Move each instance to the next segment when within ``r_switch`` of its end.

        With ``switch="projection_or_passed"`` it moves on once its projection on segment
        ``i`` is within ``r_switch`` of the end or beyond it, however far it is from the line.
        With ``switch="radius_or_passed"`` an instance also moves on once its projection
        on segment ``i`` lies beyond the segment's end (``(x - p_i)·l_i ≥ |l_i|²``): a
        variable that cut the corner by more than ``r_switch`` is not held on the old
        segment's line for ever (the paper's rule, ``"radius"``, would hold it).

        Returns ``{"path", "segment"}`` ``(B,)`` ints (path unchanged).
        """
        x = np.asarray(xs[0], dtype=float)
        path, seg = self._indices(params["path"], params["segment"])
        start = self.table[path, seg]
        end = self.table[path, seg + 1]
        if self.switch == "projection":
            seg_vec = end - start
            t = np.einsum("bi,bi->b", x[:, :2] - start, seg_vec) / np.einsum(
                "bi,bi->b", seg_vec, seg_vec
            )
            proj = start + t[:, None] * seg_vec
            near = np.linalg.norm(proj - end, axis=1) < self.r_switch
        elif self.switch == "projection_or_passed":
            seg_vec = end - start
            length = np.sqrt(np.einsum("bi,bi->b", seg_vec, seg_vec))
            along = np.einsum("bi,bi->b", x[:, :2] - start, seg_vec) / length
            near = along > length - self.r_switch
        else:
            near = np.linalg.norm(x[:, :2] - end, axis=1) < self.r_switch
        if self.switch == "radius_or_passed":
            seg_vec = end - start
            along = np.einsum("bi,bi->b", x[:, :2] - start, seg_vec)
            near |= along >= np.einsum("bi,bi->b", seg_vec, seg_vec)
        can = seg + 1 <= self.lengths[path] - 2
        return {"path": path, "segment": np.where(near & can, seg + 1, seg)}

    # -- measurement -----------------------------------------------------------------------
    def _geometry(
        self, px: Array, py: Array, vx: Array, vy: Array, path: Array, seg: Array
    ) -> dict[str, Array]:
        """Eqs. 1-4 on coordinate rows ``(B,)`` (the one implementation of the
        measurement: :meth:`measure` and the engine's fast path both read it). ``path``
        and ``seg`` are taken as valid indices. Returns the rows of the segment direction
        ``d`` and the previous one ``dp`` (0 on the first segment), the speed, the corner
        condition ``q`` and ``r = x_pos - x_meas``, ``h``."""
        table = self.table
        a = table[path, seg]
        prev = table[path, np.maximum(seg - 1, 0)]
        has_prev = seg > 0
        d = self.unit[path, seg]  # (b - a) / |b - a|
        dx, dy = d[:, 0], d[:, 1]
        ax, ay = a[:, 0], a[:, 1]
        t = (px - ax) * dx + (py - ay) * dy
        projx, projy = ax + t * dx, ay + t * dy
        dp = np.where(has_prev[:, None], self.unit[path, np.maximum(seg - 1, 0)], 0.0)
        dpx, dpy = dp[:, 0], dp[:, 1]
        qx, qy = prev[:, 0], prev[:, 1]
        tp = (px - qx) * dpx + (py - qy) * dpy
        ppx, ppy = qx + tp * dpx, qy + tp * dpy
        ox, oy = projx - ax, projy - ay
        on = np.sqrt(ox * ox + oy * oy)
        ox, oy = ppx - ax, ppy - ay
        q = has_prev & (on < self.r_switch) & (np.sqrt(ox * ox + oy * oy) < self.r_switch)
        if self.corner == "magics":
            q &= on > 0.01 * self.r_switch
        speed = np.sqrt(vx * vx + vy * vy)
        pull = speed / self.s_v
        mx, my = projx + dx * pull, projy + dy * pull  # on the line, ahead
        if self.corner == "magics":
            cx, cy = projx + ppx - px, projy + ppy - py
        else:
            sign = -1.0 if self.corner == "printed" else 1.0
            cx = px + 0.5 * ((projx - px) + sign * (ppx - px))
            cy = py + 0.5 * ((projy - py) + sign * (ppy - py))
        xmx, xmy = np.where(q, cx, mx), np.where(q, cy, my)  # x_meas
        rx, ry = px - xmx, py - xmy
        h = np.minimum(1.0, np.sqrt(rx * rx + ry * ry) / self.d_a)
        return {
            "dx": dx, "dy": dy, "dpx": dpx, "dpy": dpy, "speed": speed, "q": q,
            "xmx": xmx, "xmy": xmy, "rx": rx, "ry": ry, "h": h,
        }  # fmt: skip

    def measure(self, xs: Sequence[Array], params: Params) -> dict[str, Array]:
        """Intermediate quantities of eqs. 1-4, all batched.

        Returns a dict with ``x_meas`` ``(B, 2)``, ``r = x_pos - x_meas`` ``(B, 2)``,
        ``h`` ``(B,)``, ``q`` ``(B,)`` bool, ``dr_dx`` and ``dr_dv`` ``(B, 2, 2)``.
        """
        x = np.asarray(xs[0], dtype=float)
        vel = x[:, 2:]
        path, seg = self._indices(params["path"], params["segment"])
        g = self._geometry(x[:, 0], x[:, 1], x[:, 2], x[:, 3], path, seg)
        q, speed = g["q"], g["speed"]
        d = np.stack([g["dx"], g["dy"]], axis=1)
        dp = np.stack([g["dpx"], g["dpy"]], axis=1)
        r = np.stack([g["rx"], g["ry"]], axis=1)
        x_meas = np.stack([g["xmx"], g["xmy"]], axis=1)

        eye = np.eye(2)
        ddT = np.einsum("bi,bj->bij", d, d)
        dpdpT = np.einsum("bi,bj->bij", dp, dp)
        vhat = np.where((speed > 0)[:, None], vel / np.where(speed > 0, speed, 1.0)[:, None], 0.0)
        if self.corner == "printed":  # r = -(P_i - P_{i-1}) / 2
            dr_corner = -0.5 * (ddT - dpdpT)
        elif self.corner == "magics":  # r = 2 x - P_i - P_{i-1}
            dr_corner = 2.0 * eye - ddT - dpdpT
        else:  # r = x - (P_i + P_{i-1}) / 2
            dr_corner = eye - 0.5 * (ddT + dpdpT)
        dr_dx = np.where(q[:, None, None], dr_corner, eye - ddT)
        dr_dv = np.where(q[:, None, None], 0.0, -np.einsum("bi,bj->bij", d, vhat) / self.s_v)
        return {"x_meas": x_meas, "r": r, "h": g["h"], "q": q, "dr_dx": dr_dx, "dr_dv": dr_dv}

    def error(self, xs: Sequence[Array], params: Params) -> tuple[Array, tuple[Array, ...]]:
        """``h`` ``(B, 1)`` and the Jacobian ``(B, 1, 4)`` of the chosen mode."""
        batch = np.shape(xs[0])[0]
        jac = np.zeros((batch, 1, 4))
        if self.jacobian == "paper":
            x = np.asarray(xs[0], dtype=float)
            path, seg = self._indices(params["path"], params["segment"])
            g = self._geometry(x[:, 0], x[:, 1], x[:, 2], x[:, 3], path, seg)
            h = g["h"]
            jac[:, 0, 0], jac[:, 0, 1] = self._paper_row(g)
            return h[:, None], (jac,)
        m = self.measure(xs, params)
        r, h = m["r"], m["h"]
        dist = np.linalg.norm(r, axis=1)
        live = (dist > 0) & (dist <= self.d_a)
        rhat = np.where(live[:, None], r / np.where(live, dist, 1.0)[:, None], 0.0)
        jac[:, 0, :2] = np.einsum("bi,bij->bj", rhat, m["dr_dx"]) / self.d_a
        jac[:, 0, 2:] = np.einsum("bi,bij->bj", rhat, m["dr_dv"]) / self.d_a
        return h[:, None], (jac,)

    @staticmethod
    def _paper_row(g: dict[str, Array]) -> tuple[Array, Array]:
        """Eq. 5's Jacobian (sign toward the path) on position, rows ``(B,)`` ``(∂/∂x,
        ∂/∂y)``: ``r / h``, 0 where ``h = 0`` (velocity entries are 0)."""
        h = g["h"]
        nz = h > 0
        inv = np.where(nz, h, 1.0)
        return np.where(nz, g["rx"] / inv, 0.0), np.where(nz, g["ry"] / inv, 0.0)

    def linearize_batch_last(
        self, xs: Sequence[Array], params: Params, x0: Array
    ) -> tuple[Array, Array, Array]:
        """The engine's fast path: :meth:`linearize`'s potentials, batch last, from
        :meth:`_geometry` and :meth:`_paper_row` (the indices checked as the generic route
        does; no shape checks of the results: the engine checks the potentials it stores).
        ``jacobian="exact"`` takes the generic route."""
        if self.jacobian != "paper" or self.robust is not None:
            return super().linearize_batch_last(xs, params, x0)
        x = x0  # (4, B): vector slots, the chart point is the means themselves
        # the same checks as the generic route: a segment past a path's end would read the
        # table's padding (zero-length segments) instead of failing
        path, seg = self._indices(params["path"], params["segment"])
        g = self._geometry(x[0], x[1], x[2], x[3], path, seg)
        jx, jy = self._paper_row(g)
        return planar_scalar_potentials(jx, jy, g["h"], x, 1.0 / self.sigma**2)

    def information(self, params: Params, batch: int) -> Array:
        """``σ_t⁻²`` ``(B, 1, 1)``."""
        return np.full((batch, 1, 1), 1.0 / self.sigma**2)
