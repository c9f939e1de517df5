"""Tiles and their centre lines: closed forms on the junction and small grids."""

from __future__ import annotations

import numpy as np
import pytest

from gbp_gtsam.scenarios.world import SIDE_VECTORS, TILE_OPENINGS, Centerlines, Map, Tiles
from gbp_gtsam.scenarios.world.tiles import OPPOSITE_SIDE, SIDE_STEPS

#: the 100 m junction with a 16 m corridor
JUNCTION = Tiles(("┼",), 100.0, 0.16)


def test_side_tables_agree():
    assert set(SIDE_VECTORS) == set(SIDE_STEPS) == set(OPPOSITE_SIDE) == set("NESW")
    for side, (ux, uy) in SIDE_VECTORS.items():
        dr, dc = SIDE_STEPS[side]
        assert (dc, -dr) == (ux, uy)  # row 0 is north
        assert SIDE_VECTORS[OPPOSITE_SIDE[side]] == (-ux, -uy)
    assert all(set(sides) <= set("NESW") for sides in TILE_OPENINGS.values())
    assert TILE_OPENINGS[" "] == "" and TILE_OPENINGS["┼"] == "NESW"


def test_tile_grid_geometry():
    tiles = Tiles(("┌─┐", "└─┘"), 10.0, 0.4, center=(5.0, -2.0))
    assert tiles.shape == (2, 3)
    assert tiles.width_m == pytest.approx(4.0)
    assert tiles.bounds == (-10.0, 20.0, -12.0, 8.0)
    assert tiles.openings(0, 0) == "ES" and tiles.openings(1, 2) == "NW"
    assert tiles.tile_center(0, 0) == (-5.0, 3.0)
    assert tiles.tile_center(1, 2) == (15.0, -7.0)


def test_cells_of_a_crossing():
    solid, xs, ys = JUNCTION.cells()
    np.testing.assert_array_equal(solid, [[1, 0, 1], [0, 0, 0], [1, 0, 1]])
    np.testing.assert_allclose(xs, [-50, -8, 8, 50])
    np.testing.assert_allclose(ys, [50, 8, -8, -50])
    solid, xs, ys = Tiles(("╶┐", " ╵"), 10.0, 0.4).cells()
    assert solid.shape == (6, 6) and len(xs) == len(ys) == 7
    assert solid[3:, :3].all()  # the blank tile
    np.testing.assert_array_equal(solid[:3, :3], [[1, 1, 1], [1, 0, 0], [1, 1, 1]])  # ╶
    assert np.all(np.diff(xs) > 0) and np.all(np.diff(ys) < 0)


def test_junction_centre_lines_are_the_centre_and_four_entries():
    c = Centerlines.from_tiles(JUNCTION)
    # the tile centre, then the entries N, E, S, W half a corridor width inside the border
    np.testing.assert_allclose(c.nodes, [[0, 0], [0, 42], [42, 0], [0, -42], [-42, 0]])
    np.testing.assert_array_equal(c.edges, [[0, 1], [0, 2], [0, 3], [0, 4]])
    np.testing.assert_array_equal(c.terminals, [1, 2, 3, 4])
    np.testing.assert_array_equal(c.entries, [1, 2, 3, 4])


def test_centre_lines_of_a_bend_with_dead_ends():
    # ╶┐ / │ / ╵: a dead end (west), a bend, a straight, a dead end (south); no border entries
    c = Centerlines.from_tiles(Map.from_tiles(["╶┐", " │", " ╵"], 10.0, 0.4).tiles)
    np.testing.assert_allclose(c.nodes, [[-5, 10], [5, 10], [5, 0], [5, -10]])
    np.testing.assert_array_equal(c.edges, [[0, 1], [1, 2], [2, 3]])
    np.testing.assert_array_equal(c.terminals, [0, 3])
    assert c.entries.shape == (0,)


def test_complex_centre_lines():
    world = Map.complex()
    c = Centerlines.from_tiles(world.tiles)
    assert len(c.terminals) == 9 and len(c.entries) == 0
    lengths = np.linalg.norm(c.nodes[c.edges[:, 0]] - c.nodes[c.edges[:, 1]], axis=1)
    np.testing.assert_allclose(lengths, 25.0)  # neighbouring tile centres
    assert np.all(world.clearance(c.nodes) >= world.tiles.width_m / 2 - 1e-9)
    mid = c.nodes[c.edges].mean(axis=1)
    assert np.all(world.clearance(mid) >= world.tiles.width_m / 2 - 1e-9)


def test_empty_centre_lines():
    c = Centerlines.empty()
    assert c.nodes.shape == (0, 2) and c.edges.shape == (0, 2)
    assert c.terminals.shape == c.entries.shape == (0,)
    assert c.outward(c.terminals).shape == (0, 2)
    inward, outward = c.abreast(c.terminals, 1.0)
    assert inward.shape == outward.shape == (0, 2)


def test_outward_and_abreast_on_the_junction():
    c = Centerlines.from_tiles(JUNCTION)
    np.testing.assert_allclose(c.outward(c.entries), [[0, 1], [1, 0], [0, -1], [-1, 0]])
    inward, outward = c.abreast(c.entries, 4.0)
    # right-hand traffic: heading into the map from the north entry is heading south, whose
    # right is the west
    np.testing.assert_allclose(inward, [[-4, 42], [42, 4], [4, -42], [-42, -4]], atol=1e-12)
    np.testing.assert_allclose(outward, [[4, 42], [42, -4], [-4, -42], [-42, 4]], atol=1e-12)
    np.testing.assert_allclose(inward + outward, 2 * c.nodes[c.entries], atol=1e-12)
