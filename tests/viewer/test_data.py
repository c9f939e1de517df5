"""The viewer's data: what a run stores, decoded back, against the run's own record."""

import json
import re

import numpy as np
import pytest

from gbp_gtsam.cli import main
from gbp_gtsam.scenarios.config.scenario import load_scenario
from gbp_gtsam.scenarios.runs import RunRecord, ScenarioRunner
from gbp_gtsam.scenarios.world import Map
from gbp_gtsam.viewer import (
    ViewOptions,
    build_view_data,
    decode_view_data,
    load_view_data,
    render_html,
    write_view,
)
from gbp_gtsam.viewer.data import collision_intervals, frame_stride, spans


@pytest.fixture(scope="module")
def junction_run():
    s = load_scenario("junction").replace(robots__count=6, planning__comms_failure=0.3)
    runner = ScenarioRunner(s)
    rec = runner.run(steps=80)
    return s, rec


def test_round_trip_matches_the_record(junction_run):
    s, rec = junction_run
    data = build_view_data(rec, s.map, {}, planner="sp")
    v = decode_view_data(json.loads(json.dumps(data)))
    np.testing.assert_array_equal(np.isnan(v.positions), np.isnan(rec.positions))
    assert np.nanmax(np.abs(v.positions - rec.positions)) <= 0.005 + 1e-9  # 1 cm quantum
    assert np.nanmax(np.abs(v.velocities - rec.velocities)) <= 0.005 + 1e-9
    assert v.stride == 1 and len(v.horizons) == len(rec.horizons)
    for (ids, means), (t, rids, hz), f in zip(v.horizons, rec.horizons, v.frame_index, strict=True):
        np.testing.assert_array_equal(ids, rids)
        assert np.abs(means - hz).max() <= 0.025 + 1e-9  # 5 cm quantum
        assert v.times[f] == pytest.approx(t)
    assert v.links is not None and len(v.links) == len(rec.links)
    saw_off = saw_down = False
    for (pairs, up, off), (_, snap) in zip(v.links, rec.links, strict=True):
        np.testing.assert_array_equal(pairs, snap.pairs)
        np.testing.assert_array_equal(up, snap.up)
        np.testing.assert_array_equal(off, snap.radio_off)
        saw_off |= len(off) > 0
        saw_down |= bool((~up).any())
    assert saw_off and saw_down  # comms_failure 0.3 exercised both
    assert [p.tolist() for p in v.paths] == [np.round(p, 2).tolist() for p in rec.paths]
    assert len(data["map"]["lanes"]) > 0 and len(data["map"]["boxes"]) == 4


def test_stride_keeps_the_horizon_budget(junction_run):
    s, rec = junction_run
    K = rec.horizons[0][2].shape[1]
    counts = (~np.isnan(rec.positions[:, :, 0])).sum(axis=1)
    budget = int(counts.sum() * K / 7)
    data = build_view_data(rec, s.map, {}, options=ViewOptions(max_horizon_points=budget))
    v = decode_view_data(data)
    # independently: the smallest stride whose every-stride-th timesteps fit
    best = next(k for k in range(1, 100) if counts[::k].sum() * K <= budget)
    assert v.stride == best and best > 1
    assert set(v.frame_index.tolist()) == {i for i in range(0, len(counts), best) if counts[i]}
    assert sum(len(ids) for ids, _ in v.horizons) * K <= budget
    assert frame_stride(counts, K, 10**9) == 1


def test_spans_split_at_gaps():
    present = np.array([[1, 0], [1, 1], [0, 1], [1, 1]], bool)
    assert spans(present).tolist() == [[0, 0, 2], [0, 3, 1], [1, 1, 3]]


def _two_robot_record(xs):
    pos = np.array([[[0.0, 0.0], [x, 0.0]] for x in xs])
    T = len(xs)
    return RunRecord(
        times=np.arange(T) * 0.5,
        positions=pos,
        velocities=np.zeros_like(pos),
        radii=np.array([1.0, 1.0]),
        paths=[np.array([[0.0, 0.0], [1.0, 0.0]])] * 2,
        starts=pos[0],
        goals=pos[-1],
        spawn_times=np.zeros(2),
    )


def test_collision_intervals_from_contacts():
    # overlap (distance < 2 m) at samples 1-2 and again at 4; computed when metrics lack events
    rec = _two_robot_record([5.0, 1.5, 1.0, 3.0, 1.0])
    got = collision_intervals(rec.positions, rec.radii, rec.times, {}, None)
    assert got["inter_robot"] == [[0.5, 1.0, 0, 1], [2.0, 2.0, 0, 1]]
    # environment: robot 0 sits 0.5 m from a box wall the whole time (radius 1 m)
    world = Map.open([-10, 10, -10, 10], boxes=[[0.5, 2.0, -1.0, 1.0]])
    rec.positions[:, 1] = [[9.0, 9.0]] * 5
    rec.positions[3:, 0] = [[-5.0, -5.0]] * 2
    got = collision_intervals(rec.positions, rec.radii, rec.times, {}, world)
    assert got["environment"] == [[0.0, 1.0, 0]]


def test_status_flags_pass_through():
    rec = _two_robot_record([5.0, 4.0])
    status = [
        {"robot": 0, "arrived": True, "arrival_time": 0.5, "max_speed": 2.0, "flags": []},
        {"robot": 1, "arrived": False, "arrival_time": None, "max_speed": 9.0, "flags": ["stuck"]},
    ]
    data = build_view_data(rec, None, {"robot_status": status})
    assert data["robots"]["status"] == status
    assert build_view_data(rec, None, {})["robots"]["status"] == []
    assert data["frames"] is None and data["map"] is None


def test_horizon_ids_beyond_the_robots_are_refused():
    rec = _two_robot_record([5.0, 4.0])
    rec.horizons = [(0.0, np.array([0, 5]), np.zeros((2, 3, 2)))]
    with pytest.raises(ValueError, match="outside 0..1"):
        build_view_data(rec, None, {})


def test_page_inlines_everything_and_escapes_the_data(tmp_path):
    rec = _two_robot_record([5.0, 4.0])
    data = build_view_data(rec, None, {}, meta={"scenario": "a</script><b>"})
    html = render_html(data)
    assert html.count("</script>") == 2  # the data's and the viewer's own, no more
    assert "a<\\/script><b>" in html
    # no network: nothing is loaded from elsewhere
    assert not re.search(r"""(src|href)\s*=\s*["']?(https?:)?//""", html)
    assert "http://" not in html and "https://" not in html
    hp, jp = write_view(tmp_path, data)
    assert json.loads(jp.read_text()) == json.loads(json.dumps(data))
    assert load_view_data(tmp_path).positions.shape == (2, 2, 2)


def test_cli_run_writes_the_view_and_view_rebuilds_it(tmp_path, capsys):
    out = tmp_path / "run"
    args = ["run", "circle", "--robots", "3", "--steps", "5", "--out", str(out), "--no-progress"]
    assert main(args + ["--no-gif"]) == 3  # EXIT_NOT_ARRIVED: 5 steps
    v = load_view_data(out)
    rows = np.loadtxt(out / "trajectories.csv", delimiter=",", skiprows=1)
    assert v.positions.shape == (6, 3, 2) and len(rows) == 18
    for t, j, x, y, *_ in rows:
        i = int(np.searchsorted(v.times, t - 1e-9))
        assert v.positions[i, int(j)] == pytest.approx([x, y], abs=0.005 + 1e-6)
    assert v.meta["scenario"] == "circle" and v.meta["summary"]["robots"] == 3
    before = (out / "view.html").stat().st_mtime_ns
    assert main(["view", str(out), "--no-open"]) == 0
    assert (out / "view.html").stat().st_mtime_ns >= before
    # a folder from before the viewer: rebuilt from trajectories.csv, map re-loaded
    (out / "view_data.json").unlink()
    (out / "view.html").unlink()
    assert main(["view", str(out), "--no-open"]) == 0
    assert "rebuilt from trajectories.csv" in capsys.readouterr().err
    w = load_view_data(out)
    assert w.links is None and w.horizons == []
    np.testing.assert_allclose(w.positions, v.positions, atol=0.011, equal_nan=True)
    assert w.map is not None and w.map["name"] == "open-100m"


def test_cli_view_bad_folder(tmp_path, capsys):
    assert main(["view", str(tmp_path / "nope"), "--no-open"]) == 2
    assert "no such results folder" in capsys.readouterr().err
    assert main(["view", str(tmp_path), "--no-open"]) == 2
    assert "trajectories.csv: missing" in capsys.readouterr().err
    (tmp_path / "view_data.json").write_text('{"format": "other"}')
    assert main(["view", str(tmp_path), "--no-open"]) == 2
    assert "not gbp_gtsam view data" in capsys.readouterr().err


def test_view_data_of_a_report_is_that_of_its_metrics_json():
    from gbp_gtsam.scenarios.runs import run_scenario
    from gbp_gtsam.scenarios.runs.report import jsonable

    sc = load_scenario("circle").replace(robots__count=3)
    runner = ScenarioRunner(sc)
    rec = runner.run(steps=5)
    report = run_scenario(sc, None, steps=5, progress=False)
    a = build_view_data(rec, sc.map, report, planner=sc.planner)
    b = build_view_data(rec, sc.map, jsonable(report.to_dict()), planner=sc.planner)
    assert json.dumps(a) == json.dumps(b)
    assert a["meta"]["summary"]["robots"] == 3
