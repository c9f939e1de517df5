"""The old module paths ``gbp_gtsam.scenarios.maps`` and ``gbp_gtsam.scenarios.world.maps``
still give every public name the old ``maps.py`` had (the same objects as the world stage's),
with a DeprecationWarning."""

from __future__ import annotations

import importlib
import pickle

import pytest

import gbp_gtsam.scenarios.world as world

#: the public names of the old gbp_gtsam/scenarios/maps.py
OLD_NAMES = (
    "Array",
    "Centerlines",
    "Map",
    "SIDE_VECTORS",
    "TILE_OPENINGS",
    "ThinWallError",
    "Tiles",
    "box_depth",
    "box_distance",
    "point_segment_distance",
    "points_in_polygon",
    "polygon_distance",
    "segment_box_distance",
    "segment_segment_distance",
)


@pytest.mark.parametrize("path", ["gbp_gtsam.scenarios.maps", "gbp_gtsam.scenarios.world.maps"])
@pytest.mark.parametrize("name", OLD_NAMES)
def test_old_maps_paths_give_the_world_stages_objects(path, name):
    old = importlib.import_module(path)
    with pytest.warns(DeprecationWarning, match=f"{path} moved to gbp_gtsam.scenarios.world"):
        obj = getattr(old, name)
    assert obj is getattr(world, name)


def test_maps_from_the_old_path_are_the_same_class():
    with pytest.warns(DeprecationWarning):
        from gbp_gtsam.scenarios.maps import Map
    assert isinstance(pickle.loads(pickle.dumps(Map.junction())), world.Map)


def test_the_stage_surface_lists_its_names():
    assert set(OLD_NAMES) - {"Array"} <= set(world.__all__)
    for name in world.__all__:
        assert getattr(world, name) is not None
