"""A blurred occupancy image read as an obstacle potential ``h(p)`` in ``[0, 1]``.

magics' obstacle factor reads a rasterised map whose obstacles were dilated and then
blurred by a Gaussian (its "SDF" image): the factor's scalar is the blurred obstacle
fraction at the robot's centre, 0 outside the image. :class:`BlurredField` is that
potential written as a smooth field the :class:`~gbp_gtsam.factors.ObstacleFactor` reads in
place of the signed distance:

* occupancy: the map's pixels (row 0 at the top, ``True`` = obstacle), dilated by
  ``expansion`` metres (a free pixel becomes an obstacle where its centre is less than
  ``expansion`` from the nearest obstacle pixel's edge, the distance field's half-pixel
  convention; the image's border is not a wall, as in magics' image);
* blur: a separable Gaussian of standard deviation ``blur`` metres, truncated at
  ``support`` standard deviations (taps at integer pixel offsets ``|k| ≤ ⌊support · blur /
  s⌋`` for pixel size ``s``, weights ``exp(−k²s²/2 blur²)``); at the image's border the taps
  beyond it are left out and the remaining weights renormalised (the image is all there is);
* ``h(p)``: the uniform cubic B-spline whose control points are the blurred pixel values
  (1 = deep in an obstacle) at the pixel centres, the edge values repeated beyond the image:
  ``h = Σ_ab B(v − i_a) B(u − j_b) b[i_a, j_b]`` over the 4 × 4 nearest centres, ``u, v``
  the point's column and row coordinates. It is twice continuously differentiable (a
  bilinear interpolant's gradient jumps at every cell edge, and GBP at a frozen junction
  state then cycled 2.6 mm from the joint optimum), stays in ``[0, 1]`` (a convex
  combination), and smooths further by a variance of ``s²/3`` per axis (it approximates the
  pixel values rather than passing through them: for ``blur = 4 s``, 2 % more spread);
  :meth:`BlurredField.gradient` is its exact gradient;
* outside the image ``h = 0`` with a zero gradient (magics).

With a truncated kernel ``h`` is exactly 0 farther than ``support · blur`` (plus two pixels)
from every obstacle, and there, where the 16 control points are 0, the gradient is 0 too:
the obstacle factor's skip where ``h = 0`` is exact.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from gbp_gtsam.factors.distance_field import DistanceField, _transform, points_in_extent
from gbp_gtsam.factors.kind import Array


def gaussian_taps(blur: float, support: float, pixel: float) -> Array:
    """The blur's normalised 1-d kernel ``(2n + 1,)`` at integer pixel offsets ``-n..n``,
    ``n = ⌊support · blur / pixel⌋`` (``blur``, ``pixel`` in metres)."""
    n = int(np.floor(support * blur / pixel + 1e-9))
    k = np.arange(-n, n + 1, dtype=float) * pixel
    w = np.exp(-0.5 * (k / blur) ** 2)
    out: Array = w / w.sum()
    return out


_PAD = 2  # control points beyond the image's outermost centres (the edge values repeated)


def _bspline_weights(t: Array) -> tuple[Array, Array]:
    """The uniform cubic B-spline's four weights ``(n, 4)`` at offset ``t`` ``(n,)`` in
    ``[0, 1)`` past the second control point, and their derivatives in ``t``."""
    t2, t3, r = t * t, t * t * t, 1.0 - t
    w = np.stack([r**3, 3 * t3 - 6 * t2 + 4, -3 * t3 + 3 * t2 + 3 * t + 1, t3], axis=1) / 6
    dw = np.stack([-0.5 * r**2, 1.5 * t2 - 2 * t, -1.5 * t2 + t + 0.5, 0.5 * t2], axis=1)
    return w, dw


def _blur_axis(img: Array, taps: Array, axis: int) -> Array:
    """Convolve ``img`` with ``taps`` along ``axis``, taps beyond the image left out and
    the remaining weights renormalised."""
    n = (taps.size - 1) // 2
    a = np.moveaxis(img, axis, 0)
    m = a.shape[0]
    num = np.zeros_like(a)
    den = np.zeros(m)
    for j, w in enumerate(taps):
        k = j - n
        lo, hi = max(0, -k), min(m, m - k)  # output rows i with 0 <= i + k < m
        if lo >= hi:
            continue
        num[lo:hi] += w * a[lo + k : hi + k]
        den[lo:hi] += w
    out: Array = np.moveaxis(num / den.reshape((-1,) + (1,) * (a.ndim - 1)), 0, axis)
    return out


def blur_occupancy(occupied: Array, blur: float, support: float, pixel: float) -> Array:
    """The blurred obstacle fraction ``(h, w)`` in ``[0, 1]`` of a boolean image."""
    taps = gaussian_taps(blur, support, pixel)
    img = _blur_axis(np.asarray(occupied, dtype=float), taps, 0)
    out: Array = np.clip(_blur_axis(img, taps, 1), 0.0, 1.0)
    return out


@dataclass(frozen=True, eq=False)
class BlurredField:
    """Blurred occupancy image as an obstacle potential (see the module docstring).

    Attributes:
        image: ``(h, w)`` blurred obstacle fraction in ``[0, 1]`` at pixel centres (1 =
            obstacle), row 0 at the top; read-only.
        extent: ``(xmin, xmax, ymin, ymax)`` in metres (square pixels).
        blur: Gaussian standard deviation (m); support: its truncation (standard
            deviations); expansion: dilation of the obstacles before the blur (m).
    """

    image: Array
    extent: tuple[float, float, float, float]
    blur: float
    support: float
    expansion: float

    @cached_property
    def _control(self) -> Array:
        """The spline's control points: :attr:`image` padded by its edge values."""
        out: Array = np.pad(self.image, _PAD, mode="edge")
        return out

    @classmethod
    def from_distance_field(
        cls, field: DistanceField, *, blur: float, support: float = 2.0, expansion: float = 0.0
    ) -> BlurredField:
        """The blurred image of ``field``'s occupancy (its pixels, its extent).

        Raises:
            ValueError: ``blur`` not positive and finite, ``support`` not positive and
                finite, or ``expansion`` negative or not finite.
        """
        if not (np.isfinite(blur) and blur > 0):
            raise ValueError(f"blurred field: blur must be a positive length (m), got {blur}")
        if not (np.isfinite(support) and support > 0):
            raise ValueError(
                f"blurred field: support must be a positive number of standard deviations, "
                f"got {support}"
            )
        if not (np.isfinite(expansion) and expansion >= 0):
            raise ValueError(f"blurred field: expansion must be >= 0 (m), got {expansion}")
        occupied = field.grid[1:-1, 1:-1] < 0.0  # the image's own obstacle pixels
        if expansion > 0 and occupied.any():
            # distance of a free pixel's centre to the nearest obstacle edge (the distance
            # field's convention, without its ring beyond the image: the border is no wall)
            d = _transform(~occupied).astype(float) - 0.5
            occupied = occupied | (d * field.resolution < expansion)
        img = blur_occupancy(occupied, blur, support, field.resolution)
        img.setflags(write=False)
        return cls(
            image=img, extent=field.extent, blur=float(blur), support=float(support),
            expansion=float(expansion),
        )

    @classmethod
    def from_occupancy(
        cls,
        occupied: Array,
        extent: tuple[float, float, float, float],
        *,
        blur: float,
        support: float = 2.0,
        expansion: float = 0.0,
    ) -> BlurredField:
        """The blurred image of a boolean occupancy image (conventions of
        :meth:`DistanceField.from_occupancy`, which checks the image and extent)."""
        field = DistanceField.from_occupancy(occupied, extent)
        return cls.from_distance_field(field, blur=blur, support=support, expansion=expansion)

    @property
    def resolution(self) -> float:
        """Pixel size in metres."""
        return float((self.extent[1] - self.extent[0]) / self.image.shape[1])

    def _lookup(self, points: Array) -> tuple[Array, Array]:
        """``h`` ``(n,)`` and its gradient ``(n, 2)`` (1/m) at ``points`` ``(n, 2)`` (m),
        the B-spline of the module docstring: the one implementation every reader of the
        field calls."""
        px, py, inside = points_in_extent(points, self.extent)
        xmin, xmax, ymin, ymax = self.extent
        s = self.resolution
        u = (np.where(inside, px, xmin) - xmin) / s - 0.5  # column coordinate, centres at ints
        v = (ymax - np.where(inside, py, ymax)) / s - 0.5  # row coordinate
        j, i = np.floor(u), np.floor(v)
        wx, dwx = _bspline_weights(u - j)
        wy, dwy = _bspline_weights(v - i)
        # control points j-1 .. j+2 (rows i-1 .. i+2), in the array padded by _PAD
        off = np.arange(-1, 3)
        cols = j.astype(np.intp)[:, None] + off + _PAD
        rows = i.astype(np.intp)[:, None] + off + _PAD
        c = self._control[rows[:, :, None], cols[:, None, :]]  # (n, 4, 4)
        val = np.einsum("na,nab,nb->n", wy, c, wx)
        d_du = np.einsum("na,nab,nb->n", wy, c, dwx)
        d_dv = np.einsum("na,nab,nb->n", dwy, c, wx)
        grad = np.stack([d_du / s, -d_dv / s], axis=1)  # v grows as y decreases
        val = np.where(inside, val, 0.0)
        grad = np.where(inside[:, None], grad, 0.0)
        return val, grad

    def value(self, points: Array) -> Array:
        """``h`` ``(n,)`` in ``[0, 1]`` at ``points`` ``(n, 2)`` (m)."""
        return self._lookup(points)[0]

    def gradient(self, points: Array) -> Array:
        """Gradient of :meth:`value` ``(n, 2)`` (1/m) at ``points`` ``(n, 2)``."""
        return self._lookup(points)[1]
