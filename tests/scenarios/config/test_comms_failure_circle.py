"""The comms_failure_circle scenario against magics' "Communications Failure Experiment".

The obstacles are checked against magics' own description (environment.yaml's shapes, in
map-normalised coordinates with y down the image) through its inside tests, transcribed here
as point tests, independently of the polygon vertices the scenario file holds: on a grid of
points, a point is in one of our polygons exactly when magics' signed-distance image would
draw it black (expansion 0), away from a 1 cm band around the edges (the file rounds vertices
to 1 mm).
"""

from __future__ import annotations

import numpy as np
import pytest
from matplotlib.path import Path

from gbp_gtsam.scenarios.config.scenario import load_scenario, shipped_scenarios
from gbp_gtsam.scenarios.planning.config import PlannerConfig

TILE = 200.0  # m, magics' tile-size

#: environment.yaml's obstacles: (shape, parameters, translation (x, y), rotation (rad))
MAGICS = [
    ("polygon", {"sides": 4, "radius": 0.0525}, (0.625, 0.60125), 0.0),
    ("polygon", {"sides": 4, "radius": 0.035}, (0.44125, 0.57125), 0.0),
    ("polygon", {"sides": 4, "radius": 0.0225}, (0.4835, 0.428), 0.0),
    ("rectangle", {"width": 0.035, "height": 0.0875}, (0.589, 0.3965), 0.0),
    ("triangle", {"A": 1.22, "B": 1.22, "radius": 0.025}, (0.5575, 0.5145), 0.0),
    ("triangle", {"A": 0.6981317007977318, "B": 1.9198621771937625, "radius": 0.01},
     (0.38, 0.432), 5.2),
]


def _crossing_inside(x: np.ndarray, y: np.ndarray, vx: np.ndarray, vy: np.ndarray) -> np.ndarray:
    """Even-odd ray test of points against one polygon's vertices (magics' regular-polygon
    rule: an edge counts when one end is strictly below the point and the other not)."""
    inside = np.zeros(x.shape, bool)
    j = len(vx) - 1
    for i in range(len(vx)):
        straddle = ((vy[i] < y) & (vy[j] >= y)) | ((vy[j] < y) & (vy[i] >= y))
        with np.errstate(divide="ignore", invalid="ignore"):
            xc = vx[i] + (y - vy[i]) / (vy[j] - vy[i]) * (vx[j] - vx[i])
        inside ^= straddle & (xc < x)
        j = i
    return inside


def _magics_inside(shape: str, prm: dict[str, float], qx: np.ndarray, qy: np.ndarray
                   ) -> np.ndarray:
    """magics' ``inside`` of each shape at points already moved into the shape's frame."""
    if shape == "polygon":  # points doubled against vertices at radius on angles 2πi/n + π/4
        n = int(prm["sides"])
        ang = 2 * np.pi * np.arange(n) / n + np.pi / 4
        return _crossing_inside(2 * qx, 2 * qy, prm["radius"] * np.cos(ang),
                                prm["radius"] * np.sin(ang))
    if shape == "rectangle":  # x against height / 4, y against width / 4
        return (np.abs(qx) <= prm["height"] / 4) & (np.abs(qy) <= prm["width"] / 4)
    a, b = prm["A"], prm["B"]  # triangle: vertices radius / sin(angle) along three directions
    c = np.pi - a - b
    pts = [(np.pi + a / 2, a), (-b / 2, b), (np.pi - b - c / 2, c)]
    v = [np.array([np.cos(d), np.sin(d)]) * prm["radius"] / np.sin(k) for d, k in pts]

    def sign(p1x, p1y, p2, p3):
        return (p1x - p3[0]) * (p2[1] - p3[1]) - (p2[0] - p3[0]) * (p1y - p3[1])

    d1, d2, d3 = sign(qx, qy, v[0], v[1]), sign(qx, qy, v[1], v[2]), sign(qx, qy, v[2], v[0])
    neg = (d1 < 0) | (d2 < 0) | (d3 < 0)
    pos = (d1 > 0) | (d2 > 0) | (d3 > 0)
    return ~(neg & pos)


def magics_black(points: np.ndarray, obstacles: list | None = None) -> np.ndarray:
    """Whether magics' image is black at world points ``(n, 2)`` (ours: metres, y north),
    drawing ``obstacles`` (default: all of environment.yaml's)."""
    u = points[:, 0] / TILE + 0.5  # map-normalised, y down the image
    v = 0.5 - points[:, 1] / TILE
    out = np.zeros(len(points), bool)
    for shape, prm, (tx, ty), rot in MAGICS if obstacles is None else obstacles:
        extra = np.pi if shape == "polygon" else np.pi / 2  # magics' per-shape turn
        if shape == "polygon" and int(prm["sides"]) % 2:
            extra += np.pi / prm["sides"]
        th = rot + extra
        dx, dy = u - tx, v - ty
        qx, qy = np.cos(th) * dx - np.sin(th) * dy, np.sin(th) * dx + np.cos(th) * dy
        out |= _magics_inside(shape, prm, qx, qy)
    return out


@pytest.fixture(scope="module")
def scenario():
    return load_scenario("comms_failure_circle")


def test_it_is_shipped_and_loads(scenario):
    assert "comms_failure_circle" in shipped_scenarios()
    assert scenario.name == "comms_failure_circle"
    assert len(scenario.map.polygons) == len(MAGICS)


def test_its_obstacles_are_where_magics_draws_them(scenario):
    xs = np.arange(-45.0, 45.0, 0.1) + 0.05  # (10 cm: 810,000 points)
    gx, gy = np.meshgrid(xs, xs)
    pts = np.stack([gx.ravel(), gy.ravel()], axis=1)
    ours = scenario.map.obstacle_distance(pts) == 0.0
    theirs = magics_black(pts)
    assert theirs.sum() > 1000  # the test's own transcription draws the obstacles
    edge = np.abs(scenario.map.clearance(pts)) < 0.01
    assert not np.any((ours != theirs) & ~edge)
    # and the test can tell: magics' image read with its rows the other way up does not match
    # (34,681 of these points, 2026-12-25)
    assert np.count_nonzero(ours != magics_black(pts * np.array([1.0, -1.0]))) > 10_000
    # each of magics' six shapes lies in the polygon of the same place in the file
    for k, obstacle in enumerate(MAGICS):
        mine = magics_black(pts, [obstacle]) & ~edge
        assert mine.sum() > 100
        assert Path(scenario.map.polygons[k]).contains_points(pts[mine]).all()


def test_its_squares_have_magics_size(scenario):
    """Closed form: magics' square of radius ρ has circumradius ρ / 2 of the tile, so its
    area is (ρ T)² / 2; the rectangle is (w T / 2) × (h T / 2)."""
    def area(p):
        p = np.asarray(p)
        x, y = p[:, 0], p[:, 1]
        return 0.5 * abs(np.dot(x, np.roll(y, 1)) - np.dot(y, np.roll(x, 1)))

    for k in range(3):
        rho = MAGICS[k][1]["radius"]
        assert area(scenario.map.polygons[k]) == pytest.approx((rho * TILE) ** 2 / 2, rel=1e-3)
    w, h = MAGICS[3][1]["width"], MAGICS[3][1]["height"]
    assert area(scenario.map.polygons[3]) == pytest.approx(w * TILE / 2 * h * TILE / 2, rel=1e-3)


def test_its_robots_and_planner_are_magics(scenario):
    r, p = scenario.robots, scenario.planning
    assert (r.layout, r.count, r.circle_radius, r.v_target, r.despawn) == (
        "circle", 21, 50.0, 15.0, True)
    assert 2.0 <= r.radius <= 3.0  # magics draws each radius from [2, 3] m
    starts, goals = scenario.spawn_candidates()
    ang = 2 * np.pi * np.arange(21) / 21  # magics' "equal" placement, "cross" projection
    np.testing.assert_allclose(starts, 50.0 * np.stack([np.cos(ang), np.sin(ang)], 1),
                               atol=1e-9)
    np.testing.assert_allclose(goals, -starts, atol=1e-9)
    assert (p.r_comms, p.comms_failure, p.internal_iterations, p.external_iterations) == (
        50.0, 0.7, 50, 10)
    assert (p.sigma_dynamics, p.sigma_inter_robot, p.sigma_obstacle) == (1.0, 0.005, 0.005)
    assert (scenario.run.mode, p.dt) == ("local", 0.1)
    # magics' horizon: floor(v · 13.33) = 199 time units of r / (2 v)
    t0, steps = PlannerConfig.from_scenario(scenario).timesteps()
    assert t0 == pytest.approx(r.radius / (2 * r.v_target))
    assert int(steps[-1]) == int(15.0 * 13.329999923706055) == 199
