"""Signed distance field of a 2-d occupancy map, with bilinear lookup and gradient.

Conventions
-----------
* An occupancy image has row 0 at the *top* (largest ``y``), column 0 at the left
  (smallest ``x``); ``True`` = obstacle. ``extent = (xmin, xmax, ymin, ymax)`` in metres
  is the area the image covers; pixels must be square (``(xmax-xmin)/w == (ymax-ymin)/h``
  to 1e-6 relative), otherwise :class:`ValueError` (OpenCV's transform assumes square
  pixels, and resampling is the caller's choice to make).
* Signed distance in metres: positive in free space, negative inside obstacles. It is
  the difference of two exact Euclidean transforms (``cv2.distanceTransform``,
  ``DIST_L2`` / ``DIST_MASK_PRECISE``, pixel-centre to nearest pixel-centre of the other
  class), each reduced by half a pixel: the obstacle boundary is the edge between an
  obstacle pixel and a free pixel, so a free pixel next to an obstacle is at +½ pixel,
  the obstacle pixel at −½ pixel and the bilinear interpolant crosses 0 on the edge.
  Along a row or column this is exact; toward a corner of a pixel it overestimates by
  at most (√2 − 1)/2 ≈ 0.21 pixel.
* Values live at pixel centres; between them the field is bilinear (continuous), and
  :meth:`DistanceField.gradient` is the exact gradient of that interpolant (one-sided,
  from the cell of larger index, on cell edges).
* Out of bounds (``outside``): ``"obstacle"`` (default) treats everything beyond the
  extent as obstacle: the transform sees an obstacle ring around the image (so the
  border repels) and a point outside gets minus its Euclidean distance to the extent,
  with the gradient pointing back in (continuous across the border). ``"clamp"``: the
  border is not an obstacle; a point outside takes the value at the nearest point of
  the extent and a zero gradient component along each clamped axis.
* A map with no obstacle (or no free space) has no finite distance: the field is then
  ± the image diagonal (plus one pixel) everywhere, with a zero gradient.

The field also keeps a grey image in ``[0, 1]`` (1 = free, far from obstacles) for the
gbpplanner-compatible obstacle factor (:class:`~gbp_gtsam.factors.ObstacleFactor`,
``mode="gbpplanner"``).
"""

from __future__ import annotations

from dataclasses import dataclass
from os import PathLike
from pathlib import Path

import cv2
import numpy as np

from gbp_gtsam.factors.kind import Array

_OUTSIDE = ("obstacle", "clamp")
_HUGE = 1e18  # cv2.distanceTransform returns ~1.8e19 where the other class is absent


def _transform(mask: Array) -> Array:
    """Exact Euclidean distance (pixels) of every nonzero pixel to the nearest zero pixel."""
    return cv2.distanceTransform(mask.astype(np.uint8), cv2.DIST_L2, cv2.DIST_MASK_PRECISE)


def _signed_pixels(occupied: Array) -> Array:
    """Signed distance in pixels at pixel centres, half-pixel boundary convention."""
    cap = float(np.hypot(*occupied.shape)) + 1.0
    d_out = _transform(~occupied).astype(float)  # free pixels: distance to an obstacle
    d_in = _transform(occupied).astype(float)  # obstacle pixels: distance to free space
    d_out[d_out > _HUGE] = cap + 0.5
    d_in[d_in > _HUGE] = cap + 0.5
    sdf: Array = np.where(occupied, -(d_in - 0.5), d_out - 0.5)
    return sdf



def points_in_extent(
    points: Array, extent: tuple[float, float, float, float]
) -> tuple[Array, Array, Array]:
    """``points`` ``(n, 2)`` (m) checked for shape, as ``x`` ``(n,)``, ``y`` ``(n,)`` and
    whether each lies in ``extent`` = (xmin, xmax, ymin, ymax) (m), edges included."""
    pts = np.asarray(points, dtype=float)
    if pts.ndim != 2 or pts.shape[1] != 2:
        raise ValueError(f"points must have shape (n, 2), got {pts.shape}")
    xmin, xmax, ymin, ymax = extent
    px, py = pts[:, 0], pts[:, 1]
    return px, py, (px >= xmin) & (px <= xmax) & (py >= ymin) & (py <= ymax)

@dataclass(frozen=True, eq=False)
class DistanceField:
    """Signed distance field on a square-pixel grid (build with :meth:`from_occupancy`).

    Attributes:
        grid: ``(h + 2, w + 2)`` signed distance in metres at pixel centres, with a
            one-pixel ring around the image (obstacle ring or replicated edge,
            according to ``outside``); read-only.
        image: ``(h, w)`` grey image in ``[0, 1]``, 1 = free (gbpplanner convention).
        extent: ``(xmin, xmax, ymin, ymax)`` in metres.
        outside: out-of-bounds policy, ``"obstacle"`` or ``"clamp"``.
    """

    grid: Array
    image: Array
    extent: tuple[float, float, float, float]
    outside: str = "obstacle"

    # -- construction --------------------------------------------------------------------
    @classmethod
    def from_occupancy(
        cls,
        occupied: Array,
        extent: tuple[float, float, float, float],
        *,
        outside: str = "obstacle",
        image: Array | None = None,
        blur: float = 1.0,
    ) -> DistanceField:
        """Field of a boolean occupancy image.

        Args:
            occupied: ``(h, w)`` bool (or 0/1), True = obstacle, row 0 at the top.
            extent: ``(xmin, xmax, ymin, ymax)`` metres; pixels must come out square.
            outside: ``"obstacle"`` (default) or ``"clamp"``, see the module docstring.
            image: optional ``(h, w)`` grey image in ``[0, 1]`` (1 = free) for the
                gbpplanner mode; default: the free mask blurred by a Gaussian of
                standard deviation ``blur`` metres.
            blur: see ``image``.
        """
        occ = np.asarray(occupied)
        if occ.ndim != 2 or occ.shape[0] < 1 or occ.shape[1] < 1:
            raise ValueError(f"occupancy must be a non-empty 2-d image, got shape {occ.shape}")
        if occ.dtype != bool:
            if not np.all((occ == 0) | (occ == 1)):
                raise ValueError("occupancy must be boolean (or 0/1), True = obstacle")
            occ = occ.astype(bool)
        if outside not in _OUTSIDE:
            raise ValueError(f"outside must be one of {_OUTSIDE}, got {outside!r}")
        ext = tuple(float(v) for v in extent)
        if len(ext) != 4 or not all(np.isfinite(ext)):
            raise ValueError(f"extent must be 4 finite numbers (xmin, xmax, ymin, ymax): {extent}")
        xmin, xmax, ymin, ymax = ext
        if not (xmax > xmin and ymax > ymin):
            raise ValueError(f"extent must have xmax > xmin and ymax > ymin, got {extent}")
        h, w = occ.shape
        sx, sy = (xmax - xmin) / w, (ymax - ymin) / h
        if abs(sx - sy) > 1e-6 * max(sx, sy):
            raise ValueError(
                f"non-square pixels: image {w}x{h} over extent {extent} gives pixel size "
                f"{sx:g} m (x) by {sy:g} m (y); resample the image or fix the extent"
            )
        if outside == "obstacle":
            grid_px = _signed_pixels(np.pad(occ, 1, constant_values=True))
        else:
            grid_px = np.pad(_signed_pixels(occ), 1, mode="edge")
        grid = grid_px * sx
        if image is None:
            free = (~occ).astype(np.float64)
            border = cv2.BORDER_CONSTANT if outside == "obstacle" else cv2.BORDER_REPLICATE
            sig = max(blur / sx, 1e-6)
            img = cv2.GaussianBlur(free, (0, 0), sigmaX=sig, sigmaY=sig, borderType=border)
        else:
            img = np.asarray(image, dtype=float)
            if img.shape != occ.shape:
                raise ValueError(f"image shape {img.shape} differs from occupancy {occ.shape}")
        img = np.clip(img, 0.0, 1.0)
        grid.setflags(write=False)
        img.setflags(write=False)
        return cls(grid=grid, image=img, extent=ext, outside=outside)

    @classmethod
    def from_image(
        cls,
        path: str | PathLike[str],
        extent: tuple[float, float, float, float],
        threshold: float = 0.5,
        *,
        outside: str = "obstacle",
    ) -> DistanceField:
        """Field of a grey image file (dark = obstacle), e.g. gbpplanner's map PNGs.

        The grey level ``g/255`` is kept as :attr:`image`; pixels with ``g/255 <
        threshold`` are obstacles.

        Raises:
            FileNotFoundError / ValueError: naming the file if missing or unreadable.
        """
        p = Path(path)
        if not p.is_file():
            raise FileNotFoundError(f"distance field image {str(p)!r} does not exist")
        grey = cv2.imread(str(p), cv2.IMREAD_GRAYSCALE)
        if grey is None:
            raise ValueError(f"cannot read distance field image {str(p)!r} (not an image?)")
        img = grey.astype(float) / 255.0
        return cls.from_occupancy(img < threshold, extent, outside=outside, image=img)

    # -- geometry ------------------------------------------------------------------------
    @property
    def shape(self) -> tuple[int, int]:
        """``(h, w)`` of the occupancy image."""
        return self.image.shape

    @property
    def resolution(self) -> float:
        """Pixel size in metres."""
        return (self.extent[1] - self.extent[0]) / self.shape[1]

    def _lookup(self, points: Array) -> tuple[Array, Array]:
        val, grad = self._bilinear(points, True)
        assert grad is not None
        return val, grad

    def _bilinear(self, points: Array, gradient: bool) -> tuple[Array, Array | None]:
        """The field's bilinear interpolation at ``points`` ``(n, 2)``: the distance
        ``(n,)`` and, with ``gradient``, its gradient ``(n, 2)`` (else None)."""
        pts = np.asarray(points, dtype=float)
        px, py, inside = points_in_extent(pts, self.extent)
        xmin, xmax, ymin, ymax = self.extent
        qx, qy = np.clip(px, xmin, xmax), np.clip(py, ymin, ymax)
        s = self.resolution
        g = self.grid
        u = (qx - xmin) / s + 0.5  # padded column coordinate of the point
        v = (ymax - qy) / s + 0.5  # padded row coordinate
        j = np.clip(np.floor(u).astype(np.intp), 0, g.shape[1] - 2)
        i = np.clip(np.floor(v).astype(np.intp), 0, g.shape[0] - 2)
        tx, ty = u - j, v - i
        f00, f01 = g[i, j], g[i, j + 1]
        f10, f11 = g[i + 1, j], g[i + 1, j + 1]
        val = (1 - ty) * ((1 - tx) * f00 + tx * f01) + ty * ((1 - tx) * f10 + tx * f11)
        grad = None
        if gradient:
            d_du = (1 - ty) * (f01 - f00) + ty * (f11 - f10)
            d_dv = (1 - tx) * (f10 - f00) + tx * (f11 - f01)
            grad = np.stack([d_du / s, -d_dv / s], axis=1)  # v grows as y decreases
        out = ~inside
        if np.any(out):
            off = pts - np.stack([qx, qy], axis=1)
            if self.outside == "obstacle":
                dist = np.linalg.norm(off, axis=1)
                val = np.where(out, -dist, val)
                if grad is not None:
                    unit = -off / np.maximum(dist, 1e-300)[:, None]
                    grad = np.where(out[:, None], unit, grad)
            elif grad is not None:
                grad = np.where(off != 0.0, 0.0, grad)
        return val, grad

    def distance(self, points: Array) -> Array:
        """Signed distance (m) ``(n,)`` at ``points`` ``(n, 2)`` (m)."""
        return self._bilinear(points, False)[0]

    def gradient(self, points: Array) -> Array:
        """Gradient of :meth:`distance` ``(n, 2)`` (dimensionless) at ``points`` ``(n, 2)``."""
        return self._lookup(points)[1]

    def pixel_of(self, points: Array) -> tuple[Array, Array, Array]:
        """Pixel ``(row, col)`` holding each point and whether it is in the image.

        gbpplanner's mapping with the field's extent: ``col = floor((x - xmin)·w/W)``,
        ``row = floor((ymax - y)·h/H)`` (for a centred world: ``(x + W/2)·w/W`` and
        ``(−y + H/2)·h/H``). Returns ``(row, col, inside)``, each ``(n,)``; rows/cols are
        clipped into the image where ``inside`` is False.
        """
        pts = np.asarray(points, dtype=float)
        xmin, xmax, ymin, ymax = self.extent
        h, w = self.shape
        col = np.floor((pts[:, 0] - xmin) * w / (xmax - xmin))
        row = np.floor((ymax - pts[:, 1]) * h / (ymax - ymin))
        inside = (col >= 0) & (col < w) & (row >= 0) & (row < h)
        return (
            np.clip(row, 0, h - 1).astype(np.intp),
            np.clip(col, 0, w - 1).astype(np.intp),
            inside,
        )
