import gtsam
import numpy as np
import pytest

from gbp_gtsam.factors import PoseFactor, TrackingFactor, kind_of
from gbp_gtsam.testing import (
    assert_fast_path_matches,
    assert_jacobians_match,
    assert_kernel_matches_custom_factor,
    assert_kernel_shapes,
    numerical_jacobians,
)

BATCHES = (1, 7, 1000)  # one instance, a few, a planner-sized batch

PATHS = [
    np.array([[0.0, 0.0], [10.0, 0.0], [10.0, 10.0], [0.0, 12.0]]),
    np.array([[-5.0, -5.0], [5.0, 5.0]]),  # exactly two points
    np.array([[0.0, 0.0], [8.0, 0.0], [0.0, 1.0], [3.0, -6.0], [4.0, 4.0]]),  # doubles back
]


def _instances(rng, n, kind):
    path = rng.integers(0, len(PATHS), n)
    seg = np.array([rng.integers(0, kind.lengths[p] - 1) for p in path])
    a = kind.table[path, seg]
    b = kind.table[path, seg + 1]
    t = rng.uniform(-0.2, 1.2, n)[:, None]
    pos = a + t * (b - a) + rng.normal(scale=1.5, size=(n, 2))
    x = np.concatenate([pos, rng.normal(scale=3.0, size=(n, 2))], axis=1)
    return x, {"path": path, "segment": seg}


@pytest.mark.parametrize("jacobian", ["paper", "exact"])
@pytest.mark.parametrize("batch", BATCHES)
def test_shapes(batch, jacobian):
    rng = np.random.default_rng(batch)
    kind = TrackingFactor(PATHS, jacobian=jacobian)
    x, params = _instances(rng, batch, kind)
    assert_kernel_shapes(kind, (x,), params)


def test_batched_over_paths_equals_single_path_kinds():
    rng = np.random.default_rng(0)
    kind = TrackingFactor(PATHS, jacobian="exact")
    x, params = _instances(rng, 300, kind)
    e, (j,) = kind.error((x,), params)
    for p, pts in enumerate(PATHS):
        sel = params["path"] == p
        single = TrackingFactor([pts], jacobian="exact")
        es, (js,) = single.error(
            (x[sel],), {"path": np.zeros(sel.sum(), int), "segment": params["segment"][sel]}
        )
        np.testing.assert_array_equal(e[sel], es)
        np.testing.assert_array_equal(j[sel], js)


def test_straight_segment_closed_form():
    kind = TrackingFactor([PATHS[0]], jacobian="exact")
    x = np.array([[3.0, 0.8, 1.0, 2.0]])
    params = {"path": np.array([0]), "segment": np.array([0])}
    m = kind.measure((x,), params)
    fwd = np.sqrt(5.0) / 5.0
    np.testing.assert_allclose(m["x_meas"], [[3.0 + fwd, 0.0]])
    assert not m["q"][0]
    np.testing.assert_allclose(kind.error((x,), params)[0], [[np.hypot(fwd, 0.8) / 2.0]])


@pytest.mark.parametrize(
    ("corner", "expected"),
    [("printed", [-0.15, 0.3]), ("toward_corner", [-0.15, 0.1]), ("magics", [0.0, 0.0])],
)
def test_corner_condition_closed_form(corner, expected):
    path = np.array([[-10.0, 0.0], [0.0, 0.0], [0.0, 10.0]])
    kind = TrackingFactor([path], corner=corner)
    x = np.array([[-0.3, 0.2, 1.0, 0.0], [-0.3, 1.2, 1.0, 0.0], [-0.3, 0.2, 1.0, 0.0]])
    params = {"path": np.zeros(3, int), "segment": np.array([1, 1, 0])}
    m = kind.measure((x,), params)
    np.testing.assert_array_equal(m["q"], [True, False, False])  # |P_i - p_i| = 1.2 > 1
    np.testing.assert_allclose(m["x_meas"][0], expected, atol=1e-12)
    np.testing.assert_allclose(m["h"][0], np.linalg.norm(np.array(expected) - x[0, :2]) / 2.0)


@pytest.mark.parametrize("corner", ["printed", "toward_corner", "magics"])
def test_exact_jacobian_against_finite_differences(corner):
    rng = np.random.default_rng(1)
    kind = TrackingFactor(PATHS, jacobian="exact", corner=corner, d_a=3.0)
    x, params = _instances(rng, 2000, kind)
    eps = 1e-6
    m = kind.measure((x,), params)
    dist = np.linalg.norm(m["r"], axis=1)
    keep = (np.abs(dist - 3.0) > 1e-3) & (dist > 1e-3) & (np.linalg.norm(x[:, 2:], axis=1) > 1e-3)
    for k in range(4):  # the corner branch must not flip under the helper's steps
        for s in (-eps, eps):
            xp = x.copy()
            xp[:, k] += s * np.maximum(1.0, np.abs(x[:, k]))  # numerical_jacobians' step
            keep &= kind.measure((xp,), params)["q"] == m["q"]
    x = x[keep]
    params = {k: v[keep] for k, v in params.items()}
    assert m["q"][keep].sum() > 20 and (~m["q"][keep]).sum() > 200
    (j,) = kind.error((x,), params)[1]
    assert_jacobians_match(kind, (x,), params, eps=eps, rtol=1e-7, atol=1e-6)


def test_exact_jacobian_at_non_smooth_points():
    kind = TrackingFactor([PATHS[0]], jacobian="exact")
    params = {"path": np.zeros(3, int), "segment": np.zeros(3, int)}
    x = np.array(
        [
            [4.0, 0.0, 0.0, 0.0],  # on the path, at rest: |x - x_meas| = 0
            [4.0, 5.0, 1.0, 0.0],  # far: clamp active
            [4.0, 0.5, 0.0, 0.0],  # v = 0: kink of |v|
        ]
    )
    e, (j,) = kind.error((x,), params)
    np.testing.assert_allclose(e[:, 0], [0.0, 1.0, 0.25])
    np.testing.assert_array_equal(j[0], 0.0)
    np.testing.assert_array_equal(j[1], 0.0)
    np.testing.assert_allclose(j[2, 0], [0.0, 0.5, 0.0, 0.0])


def test_paper_jacobian_pulls_toward_measurement_point():
    rng = np.random.default_rng(2)
    kind = TrackingFactor(PATHS, jacobian="paper")
    x, params = _instances(rng, 200, kind)
    m = kind.measure((x,), params)
    e, (j,) = kind.error((x,), params)
    np.testing.assert_allclose(j[:, 0, :2], m["r"] / m["h"][:, None])
    assert np.all(j[:, 0, 2:] == 0)
    # a Gauss-Newton step on h with this Jacobian moves toward x_meas ...
    step = -j[:, 0, :2] * (e[:, 0] / np.einsum("bi,bi->b", j[:, 0, :2], j[:, 0, :2]))[:, None]
    to_meas = m["x_meas"] - x[:, :2]
    assert np.all(np.einsum("bi,bi->b", step, to_meas) > 0)
    # ... and with eq. 5's printed sign it would move away
    assert np.all(np.einsum("bi,bi->b", -step, to_meas) < 0)
    # unlike the exact one, it keeps pulling under the clamp
    far = m["h"] == 1.0
    assert far.any() and np.all(np.linalg.norm(j[far, 0, :2], axis=1) > 2.0)


def test_custom_factor_matches_kernel():
    rng = np.random.default_rng(3)
    for jacobian in ("paper", "exact"):
        kind = TrackingFactor(PATHS, jacobian=jacobian)
        x, params = _instances(rng, 25, kind)
        assert_kernel_matches_custom_factor(kind, (x,), params)


def test_advance_one_segment_per_call_and_stops_at_last():
    kind = TrackingFactor([PATHS[0]])
    near_p1 = np.array([[9.5, 0.3, 1.0, 0.0]])
    params = {"path": np.array([0]), "segment": np.array([0])}
    out = kind.advance((near_p1,), params)
    assert out["segment"].tolist() == [1] and out["path"].tolist() == [0]
    # not near p_2 = (10, 10): stays on segment 1
    assert kind.advance((near_p1,), out)["segment"].tolist() == [1]
    # near every waypoint at once is impossible here; use a path with short segments
    short = TrackingFactor([np.array([[0.0, 0.0], [0.5, 0.0], [1.0, 0.0], [1.5, 0.0]])])
    p = {"path": np.array([0]), "segment": np.array([0])}
    x = np.array([[1.4, 0.0, 0.0, 0.0]])
    seen = []
    for _ in range(4):
        p = short.advance((x,), p)
        seen.append(int(p["segment"][0]))
    assert seen == [1, 2, 2, 2]  # one step per call, never beyond the last segment


def test_advance_two_point_path_never_moves():
    kind = TrackingFactor([PATHS[1]])
    x = np.array([[5.0, 5.0, 0.0, 0.0], [-5.0, -5.0, 0.0, 0.0]])
    params = kind.reset(np.zeros(2, int))
    assert kind.advance((x,), params)["segment"].tolist() == [0, 0]
    assert not kind.measure((x,), params)["q"].any()


def test_advance_path_that_doubles_back():
    kind = TrackingFactor([PATHS[2]])
    params = kind.reset(0)
    # near the start of the return leg's end (0, 1) but on segment 0: must stay on 0
    x = np.array([[0.3, 0.6, 1.0, 0.0]])
    assert kind.advance((x,), params)["segment"].tolist() == [0]
    # moving along: reach (8, 0), then (0, 1), then (3, -6)
    route = [[8.2, 0.1], [2.0, 0.8], [0.4, 0.9], [3.0, -5.5], [3.0, -5.5]]
    segs = []
    for p in route:
        params = kind.advance((np.array([[*p, 0.0, 0.0]]),), params)
        segs.append(int(params["segment"][0]))
    assert segs == [1, 1, 2, 3, 3]
    # on the return leg (segment 1) with a velocity along it the pull is backwards (-x)
    x = np.array([[4.0, 0.5, -1.0, 0.0]])
    m = kind.measure((x,), {"path": np.array([0]), "segment": np.array([1])})
    d = np.array([-8.0, 1.0]) / np.hypot(8.0, 1.0)
    P = np.array([0.0, 1.0]) + np.dot(x[0, :2] - [0.0, 1.0], d) * d
    np.testing.assert_allclose(m["x_meas"][0], P + d / 5.0)


def test_reset_and_index_validation():
    kind = TrackingFactor(PATHS)
    params = kind.reset(np.array([0, 2, 1]))
    assert params["segment"].tolist() == [0, 0, 0]
    x = np.zeros((1, 4))
    with pytest.raises(ValueError, match="segment"):
        kind.error((x,), {"path": np.array([1]), "segment": np.array([1])})
    with pytest.raises(ValueError, match="path"):
        kind.error((x,), {"path": np.array([3]), "segment": np.array([0])})
    # integral floats (as a solver may store them) are accepted
    e_f = kind.error((x,), {"path": np.array([0.0]), "segment": np.array([2.0])})[0]
    e_i = kind.error((x,), {"path": np.array([0]), "segment": np.array([2])})[0]
    np.testing.assert_array_equal(e_f, e_i)


@pytest.mark.parametrize(
    ("path", "match"),
    [
        (np.array([[0.0, 0.0]]), "at least two"),
        (np.array([[0.0, 0.0], [1.0, 1.0], [1.0, 1.0], [2.0, 0.0]]), "repeats consecutive"),
        (np.array([[0.0, 0.0], [np.nan, 1.0]]), "non-finite"),
        (np.array([[0.0, 0.0], [np.inf, 1.0]]), "non-finite"),
        (np.zeros((3, 3)), r"\(n, 2\)"),
    ],
)
def test_bad_paths_rejected(path, match):
    with pytest.raises(ValueError, match=match):
        TrackingFactor([PATHS[0], path])


def test_lm_uses_the_given_segment_and_does_not_advance():
    kind = TrackingFactor([PATHS[0]], jacobian="exact")
    key = gtsam.symbol("x", 1)
    start = np.array([9.6, 0.6, 2.0, 0.0])  # within r_switch of p_1, still on segment 0
    graph = gtsam.NonlinearFactorGraph()
    tf = kind.custom_factor([key], path=0, segment=0)
    graph.add(tf)
    graph.add(PoseFactor(sigma=1.0).custom_factor([key], target=start))
    init = gtsam.Values()
    init.insert(key, start)
    result = gtsam.LevenbergMarquardtOptimizer(
        graph, init, gtsam.LevenbergMarquardtParams()
    ).optimize()
    x = result.atVector(key)
    assert np.all(np.isfinite(x))
    assert kind_of(tf)[1]["segment"] == 0
    # pulled toward segment 0's line y = 0 (segment 1 would pull toward x = 10 instead)
    assert abs(x[1]) < 0.6 and x[0] < 10.0
    assert graph.error(result) < graph.error(init)


def test_exact_jacobian_at_the_clamp_boundary_uses_the_unclamped_side():
    kind = TrackingFactor([PATHS[0]], jacobian="exact")
    params = {"path": np.array([0]), "segment": np.array([1])}
    x = np.array([[12.0, 5.0, 0.0, 0.0]])  # 2 m = d_a from segment 1's line x = 10
    e, (j,) = kind.error((x,), params)
    assert e[0, 0] == 1.0
    np.testing.assert_allclose(j[0, 0], [0.5, 0.0, 0.0, 0.0])
    # left-sided difference agrees, right-sided is 0 (clamped)
    xl = x - [[1e-6, 0, 0, 0]]
    xr = x + [[1e-6, 0, 0, 0]]
    assert (e[0, 0] - kind.error((xl,), params)[0][0, 0]) / 1e-6 == pytest.approx(0.5, rel=1e-4)
    assert kind.error((xr,), params)[0][0, 0] == 1.0


def test_switch_radius_or_passed_moves_on_past_the_segment_end():
    """A variable that cut the corner by more than r_switch: the paper's rule holds it."""
    path = np.array([[0.0, 0.0], [10.0, 0.0], [10.0, 10.0]])
    # past the end of segment 0 (x > 10) but 3 m from the waypoint (10, 0)
    x = np.array([[11.0, 3.0, 0.0, 2.0], [9.5, 0.3, 2.0, 0.0], [5.0, 4.0, 1.0, 0.0]])
    params = {"path": np.zeros(3, int), "segment": np.zeros(3, int)}
    paper = TrackingFactor([path], switch="radius").advance((x,), params)["segment"]
    passed = TrackingFactor([path], switch="radius_or_passed").advance((x,), params)["segment"]
    assert paper.tolist() == [0, 1, 0]  # only the one within r_switch = 1 m of (10, 0)
    assert passed.tolist() == [1, 1, 0]  # ... plus the one past the end; not the one before it
    # the last segment is never left
    last = {"path": np.zeros(1, int), "segment": np.ones(1, int)}
    beyond = np.array([[10.0, 20.0, 0.0, 0.0]])
    rule = TrackingFactor([path], switch="radius_or_passed")
    assert rule.advance((beyond,), last)["segment"].tolist() == [1]


def test_switch_on_the_projection_as_magics():
    """magics switches when the *projection* on the segment's line is within r_switch of
    its end: (10.5, 3) projects to (10.5, 0), 0.5 m from (10, 0), though it is 3 m away."""
    path = np.array([[0.0, 0.0], [10.0, 0.0], [10.0, 10.0]])
    x = np.array([[10.5, 3.0, 0.0, 2.0], [8.5, 0.3, 2.0, 0.0], [9.5, -2.0, 1.0, 0.0]])
    params = {"path": np.zeros(3, int), "segment": np.zeros(3, int)}
    proj = TrackingFactor([path], switch="projection").advance((x,), params)["segment"]
    paper = TrackingFactor([path], switch="radius").advance((x,), params)["segment"]
    assert proj.tolist() == [1, 0, 1]
    assert paper.tolist() == [0, 0, 0]


def test_magics_corner_needs_the_projection_off_the_waypoint():
    """magics' q also asks |P_i - p_i| > 0.01 r_switch: on the new segment's start it is off."""
    path = np.array([[-10.0, 0.0], [0.0, 0.0], [0.0, 10.0]])
    x = np.array([[-0.3, 0.0, 1.0, 0.0]])  # projects onto the waypoint (0, 0) itself
    params = {"path": np.zeros(1, int), "segment": np.ones(1, int)}
    assert not TrackingFactor([path], corner="magics").measure((x,), params)["q"][0]
    assert TrackingFactor([path], corner="printed").measure((x,), params)["q"][0]


def test_switch_rule_is_validated():
    with pytest.raises(ValueError, match="switch must be one of"):
        TrackingFactor([PATHS[0]], switch="sometimes")


@pytest.mark.parametrize("corner", ["printed", "toward_corner", "magics"])
@pytest.mark.parametrize("jacobian", ["paper", "exact"])
def test_fast_path_equals_generic_linearize(corner, jacobian):
    """The engine's batch-last fast path gives linearize()'s potentials bit for bit."""
    rng = np.random.default_rng(7)
    kind = TrackingFactor(PATHS, jacobian=jacobian, corner=corner, r_switch=2.0)
    assert kind.has_linearize_batch_last
    x, params = _instances(rng, 3000, kind)
    x[:20, 2:] = 0.0  # at rest: |v| = 0
    assert_fast_path_matches(kind, (x,), params)


def test_fast_path_refuses_a_segment_past_the_path_as_the_generic_route_does():
    kind = TrackingFactor(PATHS, jacobian="paper")
    x = np.zeros((1, 4))
    last = int(kind.lengths[0]) - 2
    bad = {"path": np.zeros(1, int), "segment": np.array([last + 1])}
    with pytest.raises(ValueError, match="segment out of range"):
        kind.linearize((x,), bad)
    with pytest.raises(ValueError, match="segment out of range"):
        kind.linearize_batch_last((x,), bad, x.T.copy())
    with pytest.raises(ValueError, match="path ids must be in"):
        kind.linearize_batch_last((x,), {"path": np.array([9]), "segment": np.zeros(1, int)},
                                  x.T.copy())


def test_fast_path_against_finite_differences():
    """The fast path's potentials are λ J Jᵀ and λ J (J x - h) with J the finite
    differences of the residual (the exact Jacobian; the paper's eq. 5 is not a
    derivative, its fast path is checked against linearize() above) and its error
    0.5 λ h² of the residual."""
    rng = np.random.default_rng(8)
    for jacobian in ("paper", "exact"):
        kind = TrackingFactor(PATHS, jacobian=jacobian, d_a=3.0)
        x, params = _instances(rng, 2000, kind)
        m = kind.measure((x,), params)
        dist = np.linalg.norm(m["r"], axis=1)
        speed = np.linalg.norm(x[:, 2:], axis=1)
        keep = (np.abs(dist - 3.0) > 1e-2) & (dist > 1e-2) & (speed > 1e-2)
        for k in range(4):  # the corner branch must not flip under the steps
            for s in (-1e-6, 1e-6):
                xp = x.copy()
                xp[:, k] += s * np.maximum(1.0, np.abs(x[:, k]))
                keep &= kind.measure((xp,), params)["q"] == m["q"]
        x, params = x[keep], {k: v[keep] for k, v in params.items()}
        lam_t = 1.0 / kind.sigma**2
        h = kind.residual((x,), params)[:, 0]
        eta, lam, err = kind.linearize_batch_last((x,), params, np.ascontiguousarray(x.T))
        np.testing.assert_allclose(err, 0.5 * lam_t * h**2, rtol=1e-12)
        if jacobian == "exact":
            (J,) = numerical_jacobians(kind, (x,), params)
            J = J[:, 0, :]  # (B, 4)
            np.testing.assert_allclose(
                lam, lam_t * np.einsum("bi,bj->ijb", J, J), atol=1e-5 * lam_t
            )
            rhs = np.einsum("bi,bi->b", J, x) - h
            np.testing.assert_allclose(eta, lam_t * (J * rhs[:, None]).T, atol=1e-4 * lam_t)


def test_switch_projection_or_passed_has_no_blind_spot():
    """Within r_switch of the end along the segment, or past it, however far from the line:
    magics' projection rule plus the points it never switches (projected beyond the end
    by more than r_switch)."""
    path = np.array([[0.0, 0.0], [10.0, 0.0], [10.0, 10.0]])
    x = np.array(
        [
            [9.5, -2.0, 1.0, 0.0],  # 0.5 m before the end along, 2 m off: both switch
            [8.5, 0.3, 2.0, 0.0],  # 1.5 m before the end: neither
            [15.0, 5.0, 0.0, 2.0],  # 5 m past the end: only the new rule
            [9.01, 4.0, 0.0, 0.0],  # 0.99 m before the end, 4 m off the line
            [8.99, 0.0, 0.0, 0.0],  # 1.01 m before the end, on the line
        ]
    )
    params = {"path": np.zeros(5, int), "segment": np.zeros(5, int)}
    new = TrackingFactor([path], switch="projection_or_passed").advance((x,), params)
    proj = TrackingFactor([path], switch="projection").advance((x,), params)
    assert new["segment"].tolist() == [1, 0, 1, 1, 0]
    assert proj["segment"].tolist() == [1, 0, 0, 1, 0]
    last = {"path": np.zeros(1, int), "segment": np.ones(1, int)}
    beyond = np.array([[10.0, 20.0, 0.0, 0.0]])
    rule = TrackingFactor([path], switch="projection_or_passed")
    assert rule.advance((beyond,), last)["segment"].tolist() == [1]
