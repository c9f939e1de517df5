"""Robot streams (``[[robots.streams]]``): parsing, the spawn times, the polyline as the
global path, and a run with two streams. Bad files: ``tests/data/bad_scenarios/streams_*``
(run through the CLI by ``test_params.py``'s corpus test)."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from gbp_gtsam.scenarios.config.scenario import (
    Scenario,
    ScenarioError,
    ScenarioWarning,
    load_scenario,
)
from gbp_gtsam.scenarios.config.streams import Stream
from gbp_gtsam.scenarios.runs import ScenarioRunner
from gbp_gtsam.scenarios.runs.spawning import spawn_schedule

OPEN = {"name": "open", "bounds": [-50.0, 50.0, -50.0, 50.0]}


def _two_streams(**robots):
    # A: east along y = -10 then north up x = 0; B: straight east along y = 10
    return {
        "duration": 30.0,
        "mode": "wt",
        "map": OPEN,
        "robots": {
            "layout": "streams",
            "count": 5,
            "radius": 1.0,
            "v_target": 5.0,
            "streams": [
                {"start": [-40.0, -10.0], "waypoints": [[0.0, -10.0], [0.0, 30.0]],
                 "period": 8.0, "count": 3, "delay": 2.5},
                {"start": [-40.0, 10.0], "waypoints": [[40.0, 10.0]], "period": 10.0,
                 "count": 2},
            ],
            **robots,
        },
    }


def test_spawn_times_are_delay_plus_k_periods_in_due_order():
    sc = Scenario.from_dict(_two_streams(), "two.toml")
    pend = spawn_schedule(sc, np.random.default_rng(0))
    # by hand: A at 2.5, 10.5, 18.5; B at 0, 10 -> merged in time order
    assert [p.due for p in pend] == [0.0, 2.5, 10.0, 10.5, 18.5]
    starts = [tuple(p.start) for p in pend]
    assert starts == [(-40.0, 10.0), (-40.0, -10.0), (-40.0, 10.0), (-40.0, -10.0),
                      (-40.0, -10.0)]
    assert [tuple(p.goal) for p in pend][:2] == [(40.0, 10.0), (0.0, 30.0)]
    np.testing.assert_array_equal(pend[1].path, [[-40, -10], [0, -10], [0, 30]])


def test_normalised_points_map_onto_the_bounds():
    sc = load_scenario("complex_streams")
    assert len(sc.robots.streams) == 19 and sc.robots.count == 190
    assert sc.map.bounds == (-125.0, 125.0, -87.5, 87.5)
    # magics' first stream: (0.07, 0.515) -> (0.54, 0.515) -> (0.54, 0.915), by hand:
    # x = -125 + 250 u, y = -87.5 + 175 v
    np.testing.assert_allclose(
        sc.stream_paths()[0], [[-107.5, 2.625], [10.0, 2.625], [10.0, 72.625]], atol=1e-12
    )
    last = max(t for s in sc.robots.streams for t in s.due_times())
    assert last == pytest.approx(110.0)  # blue: delay 2 + 9 * 12
    assert sc.planning.sigma_inter_robot == 0.005 == sc.planning.sigma_obstacle


def test_the_shipped_streams_do_not_fit_our_complex_grid():
    """The streams are written for magics' grid; on the `complex` scenario's grid their
    points fall in walls: the check refuses them."""
    ours = load_scenario("complex").map
    d = load_scenario("complex_streams")
    with pytest.raises(ScenarioError, match=r"robots\.streams\[0\]"):
        Scenario(map=ours, robots=d.robots, planning=d.planning, source="x").check()


def test_a_run_spawns_on_time_and_follows_the_polylines():
    sc = Scenario.from_dict(_two_streams(), "two.toml")
    run = ScenarioRunner(sc)
    run.run()
    spawned = list(run.spawns.spawned.values())
    assert len(spawned) == 5
    for s in spawned:  # the first timestep (dt 0.1 s) at or after it is due: free starts
        assert s.spawned_at == pytest.approx(s.due, abs=1e-9)
    a = [s for s in spawned if s.start[1] < 0]
    np.testing.assert_array_equal(a[0].path, [[-40, -10], [0, -10], [0, 30]])
    # robot 1 (stream A, due 2.5 s) follows its corner: its track stays within 5 m of the
    # polyline (WT cuts the corner by 2.9 m), where the straight line to its goal passes
    # 28 m from the corner
    rid = next(r for r, s in run.spawns.spawned.items() if s.due == 2.5)
    xy = np.array([row[2:4] for row in run.sim.trajectory if row[1] == rid])
    assert len(xy) > 100

    def to_polyline(p):
        d1 = abs(p[1] + 10.0) if p[0] <= 0 else np.hypot(p[0], p[1] + 10)
        d2 = abs(p[0]) if -10 <= p[1] <= 30 else np.inf
        return min(d1, d2)

    assert max(to_polyline(p) for p in xy) < 5.0
    assert xy[:, 0].max() < 3.0 and xy[:, 1].max() > 15.0  # turned north, did not go east


def test_streams_from_python_follow_the_file_rules():
    with pytest.raises(ScenarioError, match=r"period = 0"):
        Stream(start=(0.0, 0.0), waypoints=((1.0, 1.0),), period=0.0)
    s = Stream(start=(0.0, 0.0), waypoints=((1.0, 1.0),), period=2.0, count=3, delay=1.0)
    assert s.due_times() == [1.0, 3.0, 5.0]
    assert Stream.coerce(s.to_dict(), "x") == s


def test_to_dict_writes_the_streams_back():
    sc = Scenario.from_dict(_two_streams(), "two.toml")
    d = sc.to_dict()["robots"]
    assert d["streams"][0] == {"start": [-40.0, -10.0], "waypoints": [[0.0, -10.0],
                               [0.0, 30.0]], "period": 8.0, "count": 3, "delay": 2.5}
    assert d["streams_unit"] == "m"
    again = Scenario.from_dict({**_two_streams(), "robots": d}, "again.toml")
    assert again.robots.streams == sc.robots.streams
    # a scenario without streams writes neither key (the records of other runs unchanged)
    assert "streams" not in load_scenario("complex").to_dict()["robots"]


def test_robots_due_after_the_duration_warn():
    d = _two_streams()
    d["duration"] = 10.0  # due at 10, 10.5, 18.5: three never spawn
    with warnings.catch_warnings(record=True) as w:
        warnings.simplefilter("always")
        Scenario.from_dict(d, "late.toml")
    assert any(issubclass(x.category, ScenarioWarning) and "3 robot(s)" in str(x.message)
               for x in w)
