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
* ``h`` at pixel centres is the blurred value, in ``[0, 1]`` (1 = deep in an obstacle);
  between centres ``h`` is bilinear (continuous) and :meth:`BlurredField.gradient` is the
  exact gradient of that interpolant (one-sided, from the cell of larger index, on cell
  edges); between the outermost centres and the image's edge the border values are held;
* outside the image ``h = 0`` with a zero gradient (magics).

With a truncated kernel ``h`` is exactly 0 farther than ``support · blur`` (plus a pixel)
from every obstacle, and there, where all four corners of a cell are 0, the gradient is 0
too: the obstacle factor's skip where ``h = 0`` is exact.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gbp_gtsam.factors.distance_field import DistanceField, _transform
from gbp_gtsam.factors.kind import Array


def gaussian_taps(blur: float, support: float, pixel: float) -> Array:
    """The blur's normalised 1-d kernel ``(2n + 1,)`` at integer pixel offsets ``-n..n``,
    ``n = ⌊support · blur / pixel⌋`` (``blur``, ``pixel`` in metres)."""
    n = int(np.floor(support * blur / pixel + 1e-9))
    k = np.arange(-n, n + 1, dtype=float) * pixel
    w = np.exp(-0.5 * (k / blur) ** 2)
    out: Array = w / w.sum()
    return out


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
        """``h`` ``(n,)`` and its gradient ``(n, 2)`` (1/m) at ``points`` ``(n, 2)`` (m):
        the one implementation every reader of the field calls."""
        pts = np.asarray(points, dtype=float)
        if pts.ndim != 2 or pts.shape[1] != 2:
            raise ValueError(f"points must have shape (n, 2), got {pts.shape}")
        xmin, xmax, ymin, ymax = self.extent
        px, py = pts[:, 0], pts[:, 1]
        inside = (px >= xmin) & (px <= xmax) & (py >= ymin) & (py <= ymax)
        s = self.resolution
        g = self.image
        hh, ww = g.shape
        u_raw = (np.where(inside, px, xmin) - xmin) / s - 0.5  # column coordinate
        v_raw = (ymax - np.where(inside, py, ymax)) / s - 0.5  # row coordinate
        u, v = np.clip(u_raw, 0.0, ww - 1.0), np.clip(v_raw, 0.0, hh - 1.0)
        j = np.clip(np.floor(u).astype(np.intp), 0, max(ww - 2, 0))
        i = np.clip(np.floor(v).astype(np.intp), 0, max(hh - 2, 0))
        j1, i1 = np.minimum(j + 1, ww - 1), np.minimum(i + 1, hh - 1)
        tx, ty = u - j, v - i
        f00, f01, f10, f11 = g[i, j], g[i, j1], g[i1, j], g[i1, j1]
        val = (1 - ty) * ((1 - tx) * f00 + tx * f01) + ty * ((1 - tx) * f10 + tx * f11)
        d_du = (1 - ty) * (f01 - f00) + ty * (f11 - f10)
        d_dv = (1 - tx) * (f10 - f00) + tx * (f11 - f01)
        # the border values held between the outermost centres and the edge: no slope
        d_du = np.where((u_raw < 0.0) | (u_raw > ww - 1.0), 0.0, d_du)
        d_dv = np.where((v_raw < 0.0) | (v_raw > hh - 1.0), 0.0, d_dv)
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
