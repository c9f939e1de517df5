"""Map: exact colliders against closed forms and dense sampling, the corridor structure."""

from __future__ import annotations

import pickle

import numpy as np
import pytest
from scipy import ndimage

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
    # the obstacle distance is the clearance's positive part
    np.testing.assert_allclose(world.obstacle_distance(p), np.maximum(expected, 0), atol=1e-9)


def test_clearance_is_chunked_transparently(rng):
    world = Map.complex()
    p = rng.uniform(-130, 130, size=(10_000, 2))  # more than one chunk
    whole = world.clearance(p)
    np.testing.assert_array_equal(whole[:3000], world.clearance(p[:3000]))
    np.testing.assert_array_equal(whole[-3000:], world.clearance(p[-3000:]))
    with pytest.raises(ValueError, match="shape \\(n, 2\\)"):
        world.clearance(np.zeros((3, 3)))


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


def test_obstacle_and_free_boxes_of_the_junction():
    world = Map.junction()
    # the four corner blocks, merged from the tiles' cells (sorted), then no extra boxes
    np.testing.assert_allclose(
        world.obstacle_boxes,
        [[-50, -8, -50, -8], [-50, -8, 8, 50], [8, 50, -50, -8], [8, 50, 8, 50]],
    )
    # the corridors: the east-west band and the south and north arms
    assert world.free_boxes is not None
    np.testing.assert_allclose(
        world.free_boxes, [[-50, 50, -8, 8], [-8, 8, -50, -8], [-8, 8, 8, 50]]
    )
    extra = Map.from_tiles(["┼"], 100.0, 0.16, boxes=[(20, 30, -8, 8)])
    np.testing.assert_array_equal(extra.obstacle_boxes[-1], [20, 30, -8, 8])
    assert len(extra.free_boxes) == 3  # extra boxes are not carved out of the corridors
    assert Map.open((0, 1, 0, 1)).free_boxes is None
    tri = Map.open((0, 1, 0, 1), polygons=[[(0, 0), (1, 0), (0, 1)]])
    np.testing.assert_array_equal(tri.polygon_arrays[0], [[0, 0], [1, 0], [0, 1]])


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
    assert world.tiles.grid == Map.COMPLEX_GRID


def test_junction_dead_ends_are_the_four_entries():
    ends = Map.junction().dead_ends()
    expected = {(0.0, 42.0), (42.0, 0.0), (0.0, -42.0), (-42.0, 0.0)}
    assert {tuple(np.round(e, 9)) for e in ends} == expected
    assert len(Map.open((0, 1, 0, 1)).dead_ends()) == 0
    c = Map.open((0, 1, 0, 1)).centerlines()
    assert c.nodes.shape == (0, 2) and c.terminals.shape == (0,)


def test_maps_are_hashable_picklable_values():
    assert Map.complex() == Map.complex() and hash(Map.complex()) == hash(Map.complex())
    assert Map.junction() != Map.junction(corridor_width=0.2)
    world = Map.complex()
    world.clearance([[0.0, 0.0]])  # fill the caches: they travel with the pickle
    world.dead_ends()
    back = pickle.loads(pickle.dumps(world))
    assert back == world and hash(back) == hash(world)
    p = np.random.default_rng(0).uniform(-125, 125, size=(500, 2))
    np.testing.assert_array_equal(back.clearance(p), world.clearance(p))
    np.testing.assert_array_equal(back.dead_ends(), world.dead_ends())


def test_entries_are_the_lanes_abreast_of_the_border_entries():
    """The 100 m junction with a 16 m corridor has its border entries on the centre lines
    42 m from the centre (half a corridor width inside the border) and its lanes a quarter
    of the corridor width (4 m) off the centre lines, on the right of the direction of
    travel."""
    inbound, outbound = Map.junction().entries()
    # N, E, S, W (the order of the border entries); right-hand traffic
    np.testing.assert_allclose(inbound, [[-4, 42], [42, 4], [4, -42], [-42, -4]], atol=1e-12)
    np.testing.assert_allclose(outbound, [[4, 42], [42, -4], [-4, -42], [-42, 4]], atol=1e-12)
    ends = Map.junction().dead_ends()
    np.testing.assert_allclose(np.linalg.norm(inbound - ends, axis=1), 4.0)
    np.testing.assert_allclose(np.linalg.norm(outbound - inbound, axis=1), 8.0)
    # dead-end tiles (the complex map has no corridor into its border) are not entries
    assert Map.complex().entries()[0].shape == (0, 2)
    assert Map.open((0, 1, 0, 1)).entries()[1].shape == (0, 2)


def test_entry_directions_point_out_of_the_map():
    world = Map.junction()
    d = world.entry_directions()
    np.testing.assert_allclose(d, world.dead_ends() / 42.0, atol=1e-12)  # N, E, S, W
    assert Map.complex().entry_directions().shape == (0, 2)
    assert Map.open((0, 1, 0, 1)).entry_directions().shape == (0, 2)


def test_two_way_ends_put_leaving_and_arriving_robots_on_opposite_halves():
    """Each dead end of the complex map: the leaving point on the right of a robot heading
    out of it, the arriving point on the right of one heading in, a quarter of the corridor
    width (25 m tiles, corridors half a tile: 3.125 m) off the centre line."""
    world = Map.complex()
    leaving, arriving = world.two_way_ends()
    ends = world.dead_ends()
    assert leaving.shape == arriving.shape == ends.shape
    q = world.tiles.width_m / 4
    assert q == pytest.approx(3.125)
    np.testing.assert_allclose(np.linalg.norm(leaving - ends, axis=1), q)
    np.testing.assert_allclose(np.linalg.norm(arriving - ends, axis=1), q)
    np.testing.assert_allclose(leaving + arriving, 2 * ends, atol=1e-12)  # opposite halves
    for i, end in enumerate(ends):
        # the corridor runs from the dead end toward its one free neighbour direction
        into = None
        for d in ([0, 1], [1, 0], [0, -1], [-1, 0]):
            d = np.asarray(d, float)
            if world.segment_clear(end[None], (end + 12.5 * d)[None], 0.5)[0]:
                into = -d  # heading into the dead end comes from there
        assert into is not None
        right_in = np.array([into[1], -into[0]])
        np.testing.assert_allclose(arriving[i] - end, q * right_in, atol=1e-12)
        np.testing.assert_allclose(leaving[i] - end, -q * right_in, atol=1e-12)
    assert not world.collides_circle(np.vstack([leaving, arriving]), 2.0).any()
    # for border entries they are the entries
    j = Map.junction()
    for a, b in zip(j.two_way_ends(), j.entries(), strict=True):
        np.testing.assert_array_equal(a, b)
    for part in Map.open((0, 1, 0, 1)).two_way_ends(1.0):
        assert part.shape == (0, 2)


def test_two_way_ends_keep_a_clearance_from_the_walls():
    """Complex map corridors are 12.5 m wide: a quarter width (3.125 m) off the centre line
    unless the wall clearance says less (half-width 6.25 m minus the clearance); on the
    centre line when the corridor is too narrow for two halves."""
    world = Map.complex()
    ends = world.dead_ends()
    for clearance, offset in ((0.0, 3.125), (3.0, 3.125), (4.0, 2.25), (6.25, 0.0), (9.0, 0.0)):
        leaving, arriving = world.two_way_ends(clearance)
        np.testing.assert_allclose(np.linalg.norm(leaving - ends, axis=1), offset)
        np.testing.assert_allclose(np.linalg.norm(arriving - ends, axis=1), offset)
