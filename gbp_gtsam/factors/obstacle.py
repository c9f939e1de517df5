"""Obstacle factor: a unary scalar that grows toward obstacles.

``mode="sdf"`` (default, the paper's definition on a true signed distance field), with
``c = sdf(p) − offset`` the clearance of a disc of radius ``offset`` at ``p`` (``offset`` =
the robot's radius in the planner, so that ``d_o`` is measured from the robot's edge)::

    h = max(0, 1 - c / d_o)          (h = 1 where the disc touches an obstacle)
    dh/dp = -∇sdf(p) / d_o  where c < d_o, else 0;  dh/dv = 0;  z = 0

and the factor is skipped (sends no message) where ``c >= d_o``. At ``c = d_o`` exactly
(the kink) the Jacobian is 0, matching the skip. ``offset = 0`` measures from the centre.

``mode="gbpplanner"`` reproduces gbpplanner / magics: ``h = 1 - image(p)`` with the
field's grey image in ``[0, 1]`` (1 = free) sampled at the pixel holding ``p``
(:meth:`DistanceField.pixel_of`, nearest-pixel, no interpolation), ``h = 0`` outside the
image, and a forward-difference Jacobian with a step of one pixel in ``x`` and in ``y``.
Departures of this mode from the paper's: the image is a blurred occupancy image, not a
distance, so ``h`` saturates inside obstacles and its scale depends on the blur; the
Jacobian is a one-pixel finite difference of a piecewise-constant function (it is zero
inside a flat region and jumps at pixel edges); it never skips.

A :class:`~gbp_gtsam.factors.BlurredField` in place of the distance field (mode ``"sdf"``,
the smooth version of magics' potential; ``d_o`` and ``offset`` do not apply): ``h =
b(p)``, the blurred obstacle fraction in ``[0, 1]`` at the robot's centre (bilinear
between pixel centres, 0 outside the image), ``dh/dp = ∇b(p)`` (the interpolant's exact
gradient), ``dh/dv = 0``, and the factor is skipped where ``h = 0`` (there the gradient is
0 too, see the field's docstring). The same ``σ_o``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from gbp_gtsam.factors.blurred_field import BlurredField
from gbp_gtsam.factors.distance_field import DistanceField
from gbp_gtsam.factors.kind import Array, FactorKind, Params, planar_scalar_potentials

_MODES = ("sdf", "gbpplanner")


@dataclass(frozen=True)
class ObstacleFactor(FactorKind):
    """Unary obstacle-avoidance factor on an ``[x, y, vx, vy]`` variable.

    Args:
        field: the map's :class:`DistanceField`, or a :class:`BlurredField` (mode
            ``"sdf"`` only; ``d_o`` and ``offset`` then unused).
        d_o: activation distance in metres (mode ``"sdf"``): active where
            ``sdf(p) - offset < d_o``. Default 2.0.
        offset: metres subtracted from the distance before the test and ``h`` (the
            robot's radius: ``d_o`` then counts from its edge). Default 0 (the centre).
        sigma: ``σ_o`` of the scalar residual, default 0.005.
        mode: ``"sdf"`` (paper) or ``"gbpplanner"`` (their image lookup).

    No per-instance params.
    """

    field: DistanceField | BlurredField
    d_o: float = 2.0
    sigma: float = 0.005
    mode: str = "sdf"
    offset: float = 0.0

    name: ClassVar[str] = "obstacle"
    param_shapes: ClassVar[dict[str, tuple[int, ...]]] = {}

    def __post_init__(self) -> None:
        if self.mode not in _MODES:
            raise ValueError(f"obstacle factor: mode must be one of {_MODES}, got {self.mode!r}")
        if self.mode != "sdf" and isinstance(self.field, BlurredField):
            raise ValueError(
                "obstacle factor: a BlurredField is read in mode 'sdf' only (mode "
                f"{self.mode!r} reads a DistanceField's grey image)"
            )
        if not (np.isfinite(self.d_o) and self.d_o > 0):
            raise ValueError(f"obstacle factor: d_o must be positive, got {self.d_o}")
        if not (np.isfinite(self.offset) and self.offset >= 0):
            raise ValueError(f"obstacle factor: offset must be >= 0, got {self.offset}")
        if not (np.isfinite(self.sigma) and self.sigma > 0):
            raise ValueError(f"obstacle factor: sigma must be positive, got {self.sigma}")

    @property
    def dims(self) -> tuple[int, ...]:
        return (4,)

    @property
    def residual_dim(self) -> int:
        return 1

    def _image_h(self, p: Array) -> Array:
        """gbpplanner measurement ``1 - image(p)``, 0 outside the image, ``(n,)``."""
        field = self.field
        assert isinstance(field, DistanceField)  # (__post_init__: mode gbpplanner)
        row, col, inside = field.pixel_of(p)
        return np.where(inside, 1.0 - field.image[row, col], 0.0)

    def _sdf_rows(self, p: Array) -> tuple[Array, Array, Array]:
        """Mode ``"sdf"`` at positions ``p`` ``(B, 2)``: ``h`` and its Jacobian on
        position, rows ``(B,)`` ``(∂/∂x, ∂/∂y)`` (the one implementation: :meth:`error`
        and the engine's fast path both read it). On a :class:`BlurredField`: ``h = b(p)``
        and ``∇b(p)``."""
        if isinstance(self.field, BlurredField):
            b, db = self.field._lookup(p)
            return b, db[:, 0], db[:, 1]
        sdf, grad = self.field._lookup(p)
        c = sdf - self.offset
        active = c < self.d_o
        h = np.where(active, 1.0 - c / self.d_o, 0.0)
        jac = np.where(active[:, None], -grad / self.d_o, 0.0)
        return h, jac[:, 0], jac[:, 1]

    def error(self, xs: Sequence[Array], params: Params) -> tuple[Array, tuple[Array, ...]]:
        """``h`` ``(B, 1)`` and its Jacobian ``(B, 1, 4)``."""
        x = np.asarray(xs[0], dtype=float)
        p = x[:, :2]
        jac = np.zeros((x.shape[0], 1, 4))
        if self.mode == "sdf":
            h, jac[:, 0, 0], jac[:, 0, 1] = self._sdf_rows(p)
        else:
            delta = self.field.resolution  # (a DistanceField: __post_init__)
            h = self._image_h(p)
            for k in range(2):
                step = np.zeros(2)
                step[k] = delta
                jac[:, 0, k] = (self._image_h(p + step) - h) / delta
        return h[:, None], (jac,)

    def linearize_batch_last(
        self, xs: Sequence[Array], params: Params, x0: Array
    ) -> tuple[Array, Array, Array]:
        """The engine's fast path (mode ``"sdf"``): :meth:`linearize`'s potentials, batch
        last, from :meth:`_sdf_rows` without the per-call checks (the engine checks the
        potentials it stores); mode ``"gbpplanner"`` takes the generic route."""
        if self.mode != "sdf" or self.robust is not None:
            return super().linearize_batch_last(xs, params, x0)
        h, jx, jy = self._sdf_rows(np.asarray(xs[0], dtype=float)[:, :2])
        return planar_scalar_potentials(jx, jy, h, x0, 1.0 / self.sigma**2)

    def information(self, params: Params, batch: int) -> Array:
        """``σ_o⁻²`` ``(B, 1, 1)``."""
        return np.full((batch, 1, 1), 1.0 / self.sigma**2)

    def skip(self, xs: Sequence[Array], params: Params) -> Array | None:
        """Mode ``"sdf"``: True where ``sdf(p) - offset >= d_o`` (on a
        :class:`BlurredField`: where ``h = 0``); ``"gbpplanner"``: never."""
        if self.mode != "sdf":
            return None
        x = np.asarray(xs[0], dtype=float)
        if isinstance(self.field, BlurredField):
            zero: Array = self.field.value(x[:, :2]) <= 0.0
            return zero
        far: Array = self.field.distance(x[:, :2]) - self.offset >= self.d_o
        return far
