"""A map as an image: extent, square pixels, occupancy at pixel centres, the distance field."""

from __future__ import annotations

import numpy as np
import pytest

import gbp_gtsam.factors
from gbp_gtsam.scenarios.world import Map
from gbp_gtsam.scenarios.world.raster import image_extent, image_shape, pixel_centers


@pytest.mark.parametrize(
    "world",
    [
        Map.complex(),
        Map.junction(),
        Map.open((-10, 10, -5, 5), polygons=[[(-3, -3), (4, -1), (0, 4)]]),
    ],
    ids=["complex", "junction", "open"],
)
def test_occupancy_agrees_with_clearance_sign_at_pixel_centres(world):
    occ, extent = world.occupancy(0.5)
    assert extent == world.bounds
    xs, ys = world.pixel_centers(0.5)
    assert occ.shape == (len(ys), len(xs)) == world.image_shape(0.5)
    gx, gy = np.meshgrid(xs, ys)
    c = world.clearance(np.column_stack([gx.ravel(), gy.ravel()])).reshape(occ.shape)
    np.testing.assert_array_equal(occ, c <= 0)


@pytest.mark.parametrize("world", [Map.complex(), Map.open((-10, 10, -5, 5), walled=True)])
def test_occupancy_has_square_pixels_at_any_resolution(world):
    occ, (x0, x1, y0, y1) = world.occupancy(0.3)
    h, w = occ.shape
    assert (x1 - x0) / w == pytest.approx(0.3) and (y1 - y0) / h == pytest.approx(0.3)
    bx0, bx1, by0, by1 = world.bounds
    assert x0 <= bx0 and x1 >= bx1 and y0 <= by0 and y1 >= by1
    assert (x1 - x0) - (bx1 - bx0) < 0.3 and (y1 - y0) - (by1 - by0) < 0.3
    xs, ys = world.pixel_centers(0.3)
    gx, gy = np.meshgrid(xs, ys)
    c = world.clearance(np.column_stack([gx.ravel(), gy.ravel()])).reshape(occ.shape)
    np.testing.assert_array_equal(occ, c <= 0)
    assert world.image_extent(0.3) == (x0, x1, y0, y1)


def test_occupancy_row_zero_is_north():
    world = Map.open((0, 10, 0, 10), boxes=[(0, 10, 8, 10)])  # a wall along the top
    occ, _ = world.occupancy(1.0)
    assert occ[:2].all() and not occ[2:].any()


def test_image_of_bounds_closed_forms():
    bounds = (-1.0, 2.0, 0.0, 1.0)  # 3 m x 1 m
    assert image_shape(bounds, 0.5) == (2, 6)
    assert image_shape(bounds, 0.4) == (3, 8)  # rounded up
    assert image_shape(bounds, 10.0) == (1, 1)
    assert image_extent(bounds, 0.5) == bounds
    np.testing.assert_allclose(image_extent(bounds, 0.4), (-1.1, 2.1, -0.1, 1.1))
    x, y = pixel_centers(bounds, 0.5)
    np.testing.assert_allclose(x, [-0.75, -0.25, 0.25, 0.75, 1.25, 1.75])
    np.testing.assert_allclose(y, [0.75, 0.25])
    for bad in (0.0, -1.0, float("nan")):
        with pytest.raises(ValueError, match="resolution must be positive"):
            image_shape(bounds, bad)
    assert Map.open(bounds).image_shape(0.4) == (3, 8)


def test_distance_field_uses_the_occupancy():
    if not hasattr(gbp_gtsam.factors, "DistanceField"):
        pytest.skip("gbp_gtsam.factors.DistanceField not available in this branch")
    world = Map.junction()
    field = world.distance_field(0.5)
    p = np.array([[-30.0, 0.0], [-30.0, 4.0], [30.0, 30.0]])
    d = field.distance(p)
    np.testing.assert_allclose(d[:2], world.clearance(p[:2]), atol=1.0)
    assert d[2] < 0
    g = field.gradient(p[1:2])
    assert g.shape == (1, 2) and g[0, 1] < 0  # away from the wall at y = 8
