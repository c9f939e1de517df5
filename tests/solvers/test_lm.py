"""Tests of the centralised LM reference solve against independent answers."""

from __future__ import annotations

import dataclasses

import gtsam
import numpy as np
import pytest
from scipy.optimize import least_squares

from gbp_gtsam.solvers import LMConfig, SolveResult, solve_lm

METHODS = ["python", "gtsam"]


def X(i: int) -> int:
    return gtsam.symbol("x", i)


def _max_tangent_diff(a: gtsam.Values, b: gtsam.Values) -> float:
    return float(np.max(np.abs(a.localCoordinates(b).vector())))


def _vector_stack(values: gtsam.Values, keys: list[int]) -> np.ndarray:
    return np.concatenate([values.atVector(k) for k in keys])


# -- the two methods agree, and match independent optima -----------------------------------


@pytest.mark.parametrize("name", ["range", "pose2-loop", "linear-chain", "drift-chain"])
def test_python_and_gtsam_methods_reach_the_same_optimum(lm_builders, name: str) -> None:
    problem = {
        "range": lm_builders.range_problem,
        "pose2-loop": lm_builders.pose2_loop,
        "linear-chain": lambda: lm_builders.linear_chain(anchor_sigma=0.3),
        "drift-chain": lm_builders.drift_chain,
    }[name]()
    py = solve_lm(problem.graph, problem.initial)
    gt = solve_lm(problem.graph, problem.initial, LMConfig(method="gtsam"))
    assert py.solver == "lm" and gt.solver == "gtsam-lm"
    assert py.converged and gt.converged
    assert _max_tangent_diff(py.values, gt.values) < 1e-8
    assert py.final_error == pytest.approx(gt.final_error, rel=1e-9, abs=1e-12)
    # independent of both: the undamped Gauss-Newton step from the optimum vanishes
    newton = problem.graph.linearize(py.values).optimize().vector()
    assert np.max(np.abs(newton)) < 1e-8


def test_range_optimum_matches_scipy_least_squares(lm_builders) -> None:
    problem = lm_builders.range_problem()
    keys = sorted(problem.initial.keys())
    graph = problem.graph

    def residuals(x: np.ndarray) -> np.ndarray:
        values = gtsam.Values()
        for i, k in enumerate(keys):
            values.insert(k, x[2 * i : 2 * i + 2])
        return np.concatenate([graph.at(i).whitenedError(values) for i in range(graph.size())])

    ref = least_squares(residuals, _vector_stack(problem.initial, keys), xtol=1e-15, ftol=1e-15)
    result = solve_lm(graph, problem.initial)
    np.testing.assert_allclose(_vector_stack(result.values, keys), ref.x, atol=1e-7)
    assert result.final_error == pytest.approx(0.5 * float(ref.fun @ ref.fun), rel=1e-9)


@pytest.mark.parametrize("method", METHODS)
def test_linear_chain_matches_normal_equations(lm_builders, method: str) -> None:
    chain = lm_builders.linear_chain(n=7, dim=2, anchor_sigma=0.4)
    result = solve_lm(chain.graph, chain.initial, LMConfig(method=method))
    keys = [X(i) for i in range(7)]
    expected = np.linalg.solve(chain.information, chain.eta)
    np.testing.assert_allclose(_vector_stack(result.values, keys), expected, atol=1e-9)
    covariance = np.linalg.inv(chain.information)
    for i, k in enumerate(keys):
        block = covariance[2 * i : 2 * i + 2, 2 * i : 2 * i + 2]
        np.testing.assert_allclose(result.marginal_covariance(k), block, rtol=1e-8, atol=1e-14)


def test_history_records_accepted_steps(lm_builders) -> None:
    chain = lm_builders.linear_chain(n=6, dim=2, anchor_sigma=0.4)
    result = solve_lm(chain.graph, chain.initial)
    errors = [h.error for h in result.history]
    assert [h.iteration for h in result.history] == list(range(1, len(errors) + 1))
    assert all(b <= a for a, b in zip(errors, errors[1:], strict=False))
    assert result.final_error == pytest.approx(chain.graph.error(result.values))
    # On a linear problem the first, barely damped, step is the Gauss-Newton jump.
    keys = [X(i) for i in range(6)]
    jump = np.linalg.solve(chain.information, chain.eta) - _vector_stack(chain.initial, keys)
    assert result.history[0].max_change == pytest.approx(np.max(np.abs(jump)), rel=1e-3)
    assert result.wall_time > 0 and result.iterations >= len(result.history)


def test_max_iterations_stops_early_unconverged(lm_builders) -> None:
    problem = lm_builders.range_problem()
    result = solve_lm(problem.graph, problem.initial, LMConfig(max_iterations=1))
    assert result.iterations == 1 and not result.converged
    assert len(result.history) == 1
    assert result.final_error < problem.graph.error(problem.initial)


@pytest.mark.parametrize("method", METHODS)
def test_diagonal_damping_reaches_the_same_optimum(lm_builders, method: str) -> None:
    problem = lm_builders.range_problem()
    plain = solve_lm(problem.graph, problem.initial)
    scaled = solve_lm(
        problem.graph, problem.initial, LMConfig(method=method, diagonal_damping=True)
    )
    assert scaled.converged
    assert _max_tangent_diff(plain.values, scaled.values) < 1e-8


def test_explicit_ordering_gives_the_same_optimum(lm_builders) -> None:
    problem = lm_builders.pose2_loop()
    ordering = gtsam.Ordering()
    for k in sorted(problem.initial.keys(), reverse=True):
        ordering.push_back(k)
    default = solve_lm(problem.graph, problem.initial)
    for method in METHODS:
        ordered = solve_lm(
            problem.graph, problem.initial, LMConfig(method=method, ordering=ordering)
        )
        assert _max_tangent_diff(default.values, ordered.values) < 1e-8


@pytest.mark.parametrize("method", METHODS)
def test_noise_free_mixed_manifold_graph_recovers_truth(method: str) -> None:
    """Pose3 chain, Rot3, Rot2, Point2, Point3 variables: consistent data → the truth."""
    rng = np.random.default_rng(5)
    graph, truth, initial = gtsam.NonlinearFactorGraph(), gtsam.Values(), gtsam.Values()
    poses = [gtsam.Pose3.Expmap(rng.normal(size=6)) for _ in range(4)]
    m6 = gtsam.noiseModel.Isotropic.Sigma(6, 0.1)
    graph.add(gtsam.PriorFactorPose3(X(0), poses[0], m6))
    for i, p in enumerate(poses):
        truth.insert(X(i), p)
        initial.insert(X(i), p.retract(rng.normal(scale=0.2, size=6)))
        if i:
            graph.add(gtsam.BetweenFactorPose3(X(i - 1), X(i), poses[i - 1].between(p), m6))
    r3, r2 = gtsam.Rot3.Expmap(rng.normal(size=3)), gtsam.Rot2(0.7)
    pt2, pt3 = rng.normal(size=2), rng.normal(size=3)
    others = [
        (gtsam.PriorFactorRot3, 10, r3, r3.retract(rng.normal(scale=0.3, size=3)), 3),
        (gtsam.PriorFactorRot2, 11, r2, gtsam.Rot2(0.2), 1),
        (gtsam.PriorFactorPoint2, 12, pt2, pt2 + 1.0, 2),
        (gtsam.PriorFactorPoint3, 13, pt3, pt3 - 1.0, 3),
    ]
    for factor, key, value, start, dim in others:
        graph.add(factor(key, value, gtsam.noiseModel.Isotropic.Sigma(dim, 0.1)))
        truth.insert(key, value)
        initial.insert(key, start)
    result = solve_lm(graph, initial, LMConfig(method=method))
    assert _max_tangent_diff(truth, result.values) < 1e-8
    assert result.final_error < 1e-15
    assert result.marginal_covariance(X(0)).shape == (6, 6)
    np.testing.assert_allclose(result.marginal_covariance(11), [[0.01]], rtol=1e-9)


# -- near-singular anchors ------------------------------------------------------------------


@pytest.mark.parametrize("method", METHODS)
def test_tiny_sigma_anchors_work_without_nan(method: str) -> None:
    """σ = 1e-15 anchors at both ends of a 4-d chain: interior = hand-solved Dirichlet problem."""
    n, dim = 8, 4
    rng = np.random.default_rng(2)
    a0, an = rng.normal(size=dim), rng.normal(size=dim)
    zs = rng.normal(size=(n - 1, dim))
    sigmas = rng.uniform(0.1, 0.5, size=n - 1)
    graph = gtsam.NonlinearFactorGraph()
    anchor = gtsam.noiseModel.Isotropic.Sigma(dim, 1e-15)
    graph.add(gtsam.PriorFactorVector(X(0), a0, anchor))
    graph.add(gtsam.PriorFactorVector(X(n - 1), an, anchor))
    for i in range(n - 1):
        model = gtsam.noiseModel.Isotropic.Sigma(dim, float(sigmas[i]))
        graph.add(gtsam.BetweenFactorVector(X(i), X(i + 1), zs[i], model))
    initial = gtsam.Values()
    for i in range(n):
        initial.insert(X(i), rng.normal(size=dim))
    result = solve_lm(graph, initial, LMConfig(method=method))

    # Interior unknowns x_1..x_{n-2} with x_0 = a0, x_{n-1} = an held fixed: a tridiagonal
    # weighted Laplacian, per dimension.
    w = 1.0 / sigmas**2
    m = n - 2
    lap = np.zeros((m, m))
    rhs = np.zeros((m, dim))
    for i in range(n - 1):  # factor i links x_i and x_{i+1}: x_{i+1} - x_i = z_i
        for node, sign in ((i, -1.0), (i + 1, 1.0)):
            if 1 <= node <= n - 2:
                rhs[node - 1] += sign * w[i] * zs[i]
        a, b = i - 1, i  # interior indices of x_i, x_{i+1}
        if 0 <= a < m:
            lap[a, a] += w[i]
        if 0 <= b < m:
            lap[b, b] += w[i]
        if 0 <= a < m and 0 <= b < m:
            lap[a, b] -= w[i]
            lap[b, a] -= w[i]
        if a == -1 and 0 <= b < m:
            rhs[b] += w[i] * a0
        if b == m and 0 <= a < m:
            rhs[a] += w[i] * an
    interior = np.linalg.solve(lap, rhs)

    assert result.converged
    means = np.array([result.values.atVector(X(i)) for i in range(n)])
    assert np.all(np.isfinite(means))
    np.testing.assert_allclose(means[0], a0, atol=1e-12)
    np.testing.assert_allclose(means[-1], an, atol=1e-12)
    np.testing.assert_allclose(means[1:-1], interior, atol=1e-8)
    anchor_cov = result.marginal_covariance(X(0))
    assert np.all(np.isfinite(anchor_cov)) and np.max(np.abs(anchor_cov)) < 1e-28
    inner_cov = result.marginal_covariance(X(n // 2))
    assert np.all(np.linalg.eigvalsh(inner_cov) > 1e-4)


# -- bad input ------------------------------------------------------------------------------


def test_missing_initial_key_is_named(lm_builders) -> None:
    problem = lm_builders.range_problem(n_points=3)
    initial = gtsam.Values(problem.initial)
    initial.erase(X(1))
    with pytest.raises(ValueError, match=r"missing graph key\(s\) x1"):
        solve_lm(problem.graph, initial)


def test_non_finite_initial_value_is_named(lm_builders) -> None:
    problem = lm_builders.pose2_loop()
    initial = gtsam.Values(problem.initial)
    initial.update(X(3), gtsam.Pose2(np.nan, 0.0, 0.0))
    with pytest.raises(ValueError, match=r"key\(s\) x3 is not finite"):
        solve_lm(problem.graph, initial)


def test_key_without_any_factor_is_rejected(lm_builders) -> None:
    problem = lm_builders.pose2_loop()
    initial = gtsam.Values(problem.initial)
    initial.insert(gtsam.symbol("l", 4), np.zeros(2))
    with pytest.raises(ValueError, match=r"l4 .*no factor"):
        solve_lm(problem.graph, initial)
    relaxed = solve_lm(problem.graph, initial, LMConfig(check_information=False))
    np.testing.assert_array_equal(relaxed.values.atVector(gtsam.symbol("l", 4)), np.zeros(2))


def _first_component(this: gtsam.CustomFactor, values: gtsam.Values, H) -> np.ndarray:
    """``e = x[0] - 1`` on a 2-d vector: the second component gets no information."""
    x = values.atVector(this.keys()[0])
    if H is not None:
        H[0] = np.asfortranarray([[1.0, 0.0]])
    return np.array([x[0] - 1.0])


def _graph_with_blind_direction() -> tuple[gtsam.NonlinearFactorGraph, gtsam.Values]:
    graph = gtsam.NonlinearFactorGraph()
    model2 = gtsam.noiseModel.Isotropic.Sigma(2, 1.0)
    graph.add(gtsam.PriorFactorVector(X(0), np.zeros(2), model2))
    graph.add(gtsam.BetweenFactorVector(X(0), X(1), np.ones(2), model2))
    graph.add(
        gtsam.CustomFactor(gtsam.noiseModel.Isotropic.Sigma(1, 1.0), [X(2)], _first_component)
    )
    initial = gtsam.Values()
    for i in range(3):
        initial.insert(X(i), np.full(2, 0.5))
    return graph, initial


@pytest.mark.parametrize("method", METHODS)
def test_zero_information_direction_is_named(method: str) -> None:
    graph, initial = _graph_with_blind_direction()
    with pytest.raises(ValueError, match=r"no information.*x2 \(tangent dims \[1\]\)"):
        solve_lm(graph, initial, LMConfig(method=method))


@pytest.mark.parametrize("method", METHODS)
def test_gauge_freedom_is_detected_and_named(lm_builders, method: str) -> None:
    """A Pose2 loop without a prior: every key has information, the system is still singular."""
    problem = lm_builders.pose2_loop()
    graph = gtsam.NonlinearFactorGraph()
    for i in range(1, problem.graph.size()):  # factor 0 is the prior
        graph.add(problem.graph.at(i))
    with pytest.raises(ValueError, match=r"singular near variable x\d"):
        solve_lm(graph, problem.initial, LMConfig(method=method))


def test_marginals_failure_names_the_key() -> None:
    graph, initial = _graph_with_blind_direction()
    result = solve_lm(graph, initial, LMConfig(check_information=False))
    np.testing.assert_allclose(result.values.atVector(X(1)), np.ones(2), atol=1e-8)
    with pytest.raises(ValueError, match=r"marginals failed near variable x2"):
        result.marginal_covariance(X(0))


def _blows_up(this: gtsam.CustomFactor, values: gtsam.Values, H) -> np.ndarray:
    """``e = x - 5`` whose Jacobian turns NaN once ``x > 1`` (after the first step)."""
    x = values.atVector(this.keys()[0])
    if H is not None:
        H[0] = np.asfortranarray([[1.0 if x[0] < 1.0 else np.nan]])
    return np.array([x[0] - 5.0])


def test_non_finite_step_names_key_and_iteration() -> None:
    graph = gtsam.NonlinearFactorGraph()
    graph.add(gtsam.CustomFactor(gtsam.noiseModel.Isotropic.Sigma(1, 1.0), [X(7)], _blows_up))
    initial = gtsam.Values()
    initial.insert(X(7), np.zeros(1))
    with pytest.raises(ValueError, match=r"non-finite at iteration 2 for key\(s\) x7"):
        solve_lm(graph, initial)


def test_non_finite_initial_error_names_the_factor() -> None:
    graph = gtsam.NonlinearFactorGraph()
    graph.add(gtsam.PriorFactorVector(X(0), np.zeros(1), gtsam.noiseModel.Isotropic.Sigma(1, 0.0)))
    initial = gtsam.Values()
    initial.insert(X(0), np.ones(1))
    with pytest.raises(ValueError, match=r"non-finite factor\(s\): #0 on x0"):
        solve_lm(graph, initial)


def test_config_is_frozen_and_validated() -> None:
    config = LMConfig()
    with pytest.raises(dataclasses.FrozenInstanceError):
        config.max_iterations = 3  # type: ignore[misc]
    with pytest.raises(ValueError, match="method"):
        LMConfig(method="ceres")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="lambda_factor"):
        LMConfig(lambda_factor=1.0)
    with pytest.raises(TypeError, match="NonlinearFactorGraph"):
        solve_lm("graph", gtsam.Values())  # type: ignore[arg-type]


def test_marginals_off_and_verbose(lm_builders, capsys: pytest.CaptureFixture[str]) -> None:
    problem = lm_builders.pose2_loop()
    result: SolveResult = solve_lm(
        problem.graph, problem.initial, LMConfig(marginals=False, verbose=True)
    )
    assert result.covariance_fn is None
    with pytest.raises(KeyError, match="x0"):
        result.marginal_covariance(X(0))
    lines = [ln for ln in capsys.readouterr().out.splitlines() if ln.startswith("[lm]")]
    assert len(lines) == result.iterations
