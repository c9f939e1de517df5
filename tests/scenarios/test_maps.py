"""Maps: exact colliders against closed forms and dense sampling, images, parsing."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import ndimage

import gbp_gtsam.factors
from gbp_gtsam.scenarios.world import Map


def _box_sdf(p: np.ndarray, box: tuple[float, float, float, float]) -> np.ndarray:
    """Closed-form signed distance to one box (positive outside)."""
    x0, x1, y0, y1 = box
    cx, cy, hx, hy = (x0 + x1) / 2, (y0 + y1) / 2, (x1 - x0) / 2, (y1 - y0) / 2
    qx, qy = np.abs(p[:, 0] - cx) - hx, np.abs(p[:, 1] - cy) - hy
    outside = np.hypot(np.maximum(qx, 0), np.maximum(qy, 0))
    return outside + np.minimum(np.maximum(qx, qy), 0)


@pytest.fixture(scope="module")
def rng() -> np.random.Generator:
    return np.random.default_rng(7)


def test_clearance_near_a_box_matches_closed_form(rng):
    box = (0.0, 2.0, -1.0, 0.5)
    world = Map.open((-10, 10, -10, 10), boxes=[box])
    p = rng.uniform(-4, 6, size=(2000, 2))
    np.testing.assert_allclose(world.clearance(p), _box_sdf(p, box), atol=1e-12)


def test_polygon_square_equals_box_and_triangle_matches_sampled_boundary(rng):
    box = (-1.0, 3.0, 0.0, 2.0)
    square = [(-1, 0), (3, 0), (3, 2), (-1, 2)]
    world = Map.open((-10, 10, -10, 10), polygons=[square[::-1]])  # clockwise on purpose
    p = rng.uniform(-5, 7, size=(1500, 2))
    np.testing.assert_allclose(world.clearance(p), _box_sdf(p, box), atol=1e-12)

    tri = np.array([(0.0, 0.0), (4.0, 1.0), (1.0, 3.0)])
    world = Map.open((-10, 10, -10, 10), polygons=[tri])
    t = np.linspace(0, 1, 4001)[:, None]
    edges = zip(tri, np.roll(tri, -1, 0), strict=True)
    boundary = np.concatenate([a + t * (b - a) for a, b in edges])
    q = rng.uniform(-3, 6, size=(500, 2))
    brute = np.min(np.linalg.norm(q[:, None] - boundary[None], axis=2), axis=1)
    c = world.clearance(q)
    np.testing.assert_allclose(np.abs(c), brute, atol=2e-3)
    # inside <=> negative: the centroid is inside, a far point outside
    assert world.clearance(tri.mean(axis=0))[0] < 0
    assert world.clearance([10.0, 10.0])[0] > 0


def test_junction_clearance_matches_closed_form(rng):
    half, w = 50.0, 8.0  # 100 m tile, corridor 16 m
    world = Map.junction()
    p = rng.uniform(-60, 60, size=(4000, 2))
    corners = [
        (w, half, w, half),
        (-half, -w, w, half),
        (w, half, -half, -w),
        (-half, -w, -half, -w),
    ]
    free_cross = [(-half, half, -w, w), (-w, w, -half, half)]
    in_bounds = (np.abs(p) < half).all(axis=1)
    in_free = in_bounds & ((np.abs(p[:, 0]) < w) | (np.abs(p[:, 1]) < w))
    to_obstacle = np.min([np.maximum(_box_sdf(p, b), 0) for b in corners], axis=0)
    to_wall = half - np.abs(p).max(axis=1)
    to_free = np.min([np.maximum(_box_sdf(p, b), 0) for b in free_cross], axis=0)
    expected = np.where(in_free, np.minimum(to_obstacle, to_wall), -to_free)
    np.testing.assert_allclose(world.clearance(p), expected, atol=1e-9)
    assert world.clearance([0.0, 0.0])[0] == pytest.approx(np.hypot(w, w))
    assert world.clearance([0.0, 55.0])[0] == pytest.approx(-5.0)  # out of bounds is obstacle


def test_corridor_width_is_a_parameter():
    narrow, wide = Map.junction(corridor_width=0.16), Map.junction(corridor_width=0.3)
    assert narrow.clearance([[-30.0, 0.0]])[0] == pytest.approx(8.0)
    assert wide.clearance([[-30.0, 0.0]])[0] == pytest.approx(15.0)
    assert Map.junction(tile_size=40.0).bounds == (-20.0, 20.0, -20.0, 20.0)


def test_collides_circle():
    world = Map.junction()
    p = np.array([[-30.0, 0.0], [-30.0, 7.5], [-30.0, 9.0]])
    np.testing.assert_array_equal(world.collides_circle(p, 1.0), [False, True, True])
    np.testing.assert_array_equal(world.collides_circle(p, np.array([1, 0.4, 1])), [0, 0, 1])


@pytest.mark.parametrize(
    "world",
    [
        Map.complex(),
        Map.open(
            (-20, 20, -20, 20),
            polygons=[[(0, 0), (6, 1), (2, 5)], [(-10, -10), (-4, -9), (-6, -3), (-9, -6)]],
            boxes=[(5, 9, -12, -6)],
            walled=True,
        ),
    ],
    ids=["complex", "open"],
)
def test_segment_clear_matches_dense_sampling(world, rng):
    xmin, xmax, ymin, ymax = world.bounds
    lo, hi = np.array([xmin, ymin]), np.array([xmax, ymax])
    a = lo + rng.random((300, 2)) * (hi - lo)
    b = a + rng.normal(scale=0.15 * (xmax - xmin), size=a.shape)
    n = 2000
    t = np.linspace(0, 1, n)[None, :, None]
    samples = a[:, None] + t * (b - a)[:, None]
    sampled = world.clearance(samples.reshape(-1, 2)).reshape(len(a), n).min(axis=1)
    exact = world.segment_distance(a, b)
    spacing = np.linalg.norm(b - a, axis=1) / (n - 1)
    hits = sampled <= 0
    assert hits.any() and (~hits).any()
    np.testing.assert_array_equal(exact[hits], 0.0)
    assert np.all(exact[~hits] <= sampled[~hits] + 1e-9)
    assert np.all(exact[~hits] >= sampled[~hits] - spacing[~hits] / 2 - 1e-9)
    for c in (0.5, 2.0):
        clear = world.segment_clear(a, b, c)
        decided = np.abs(sampled - c) > spacing  # away from the threshold
        np.testing.assert_array_equal(clear[decided], sampled[decided] >= c)


def test_segment_clear_handles_axis_parallel_and_degenerate_segments():
    world = Map.open((-10, 10, -10, 10), boxes=[(0, 1, 0, 1)])
    a = np.array([[-1.0, 0.5], [0.5, -1.0], [-1.0, 2.0], [0.5, 0.5], [-1.0, -1.0]])
    b = np.array([[2.0, 0.5], [0.5, 3.0], [3.0, 2.0], [0.5, 0.5], [-1.0, -1.0]])
    np.testing.assert_allclose(world.segment_distance(a, b), [0, 0, 1, 0, np.sqrt(2)])
    np.testing.assert_array_equal(world.segment_clear(a, b, 0.9), [0, 0, 1, 0, 1])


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
    assert occ.shape == (len(ys), len(xs))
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


def test_occupancy_row_zero_is_north():
    world = Map.open((0, 10, 0, 10), boxes=[(0, 10, 8, 10)])  # a wall along the top
    occ, _ = world.occupancy(1.0)
    assert occ[:2].all() and not occ[2:].any()


def test_complex_is_a_connected_building_with_dead_ends():
    world = Map.complex()
    assert world.tiles is not None and world.tiles.shape == (7, 10)
    assert world.bounds == (-125.0, 125.0, -87.5, 87.5)
    ends = world.dead_ends()
    assert len(ends) == 9
    assert np.all(world.clearance(ends) >= 6.25 - 1e-9)  # half the 12.5 m corridor
    occ, _ = world.occupancy(0.5)
    labels, n = ndimage.label(~occ)
    assert n == 1  # one free region: every dead end reaches every other
    kinds = {world.tiles.grid[r][c] for r in range(7) for c in range(10)}
    assert {"┼", "├", "┤", "┬", "┴", "┌", "┐", "└", "┘", "─", "│"} <= kinds


def test_junction_dead_ends_are_the_four_entries():
    ends = Map.junction().dead_ends()
    expected = {(0.0, 42.0), (42.0, 0.0), (0.0, -42.0), (-42.0, 0.0)}
    assert {tuple(np.round(e, 9)) for e in ends} == expected
    assert len(Map.open((0, 1, 0, 1)).dead_ends()) == 0


def test_maps_are_hashable_values():
    assert Map.complex() == Map.complex() and hash(Map.complex()) == hash(Map.complex())
    assert Map.junction() != Map.junction(corridor_width=0.2)


def test_from_dict_roundtrip():
    d = {
        "name": "test",
        "tiles": {"grid": ["╶┐", " ╵"], "tile_size": 10, "corridor_width": 0.4},
        "polygons": [[[0, 0], [1, 0], [0, 1]]],
    }
    world = Map.from_dict(d, source="t.toml")
    assert world.walled and world.bounds == (-10.0, 10.0, -10.0, 10.0)
    assert len(world.dead_ends()) == 2


def _tiles(grid=("┼",), size=5, width=0.2, **extra):
    t = {"grid": list(grid), "tile_size": size, "corridor_width": width, **extra}
    return {"tiles": {k: v for k, v in t.items() if v is not None}}


UNIT = [0, 1, 0, 1]


@pytest.mark.parametrize(
    ("d", "fragments"),
    [
        ({"bounds": UNIT, "colour": "red"}, ["'colour'", "expected one of"]),
        (_tiles(size=-1), ["tiles.tile_size", "-1"]),
        (_tiles(width=1.5), ["tiles.corridor_width", "1.5", "(0, 1)"]),
        (_tiles(grid=["┼x"]), ["tiles.grid[0][1]", "'x'"]),
        (_tiles(grid=["┼", "┼┼"]), ["tiles.grid", "equal"]),
        (_tiles(grid=["─ "]), ["tiles.grid", "opens E", "row 0, column 1"]),
        (_tiles(width=None), ["tiles.corridor_width", "missing"]),
        (_tiles(size_m=3), ["tiles.size_m"]),
        ({**_tiles(), "bounds": UNIT}, ["'bounds'", "not allowed"]),
        ({"polygons": []}, ["missing key 'bounds'"]),
        ({"bounds": [0, 1, 2]}, ["'bounds'", "[xmin, xmax, ymin, ymax]"]),
        ({"bounds": [1, 0, 0, 1]}, ["'bounds'", "xmin < xmax"]),
        ({"bounds": UNIT, "polygons": [[[0, 0], [1, 1]]]}, ["polygons[0]", "at least 3"]),
        ({"bounds": UNIT, "polygons": [[[0, 0], [1, 1], [0, "a"]]]}, ["polygons[0]", "'a'"]),
        ({"bounds": UNIT, "boxes": [[0, 1, 0, True]]}, ["boxes[0]", "True"]),
        ({"bounds": UNIT, "walled": "yes"}, ["'walled'", "'yes'"]),
    ],
)
def test_malformed_dicts_get_clear_errors(d, fragments):
    with pytest.raises(ValueError) as e:
        Map.from_dict(d, source="bad.toml")
    msg = str(e.value)
    assert msg.startswith("bad.toml:")
    for f in fragments:
        assert f in msg, msg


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
