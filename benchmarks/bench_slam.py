"""GBP on GTSAM's shipped graphs and examples, from their own initial values, against LM.

Per graph, in one run: GTSAM's ``LevenbergMarquardtOptimizer`` (default parameters) and
``solve_lm`` (GTSAM's default tolerances, ``LMConfig(stop="gtsam")``, and the tight
reference ones): wall time, iterations, final error; ``f*`` is the smallest final error
of the three. Then ``solve_gbp_lm`` (GBP as the linear solver of a damped Gauss–Newton
loop, :mod:`gbp_gtsam.solvers.outer`) with its defaults, a wall-time budget and
``--max-iterations`` GBP iterations (100,000 by default: the budget binds): its
final error as a multiple of ``f*``, GBP iterations, wall time, when (GBP iteration,
seconds) it first came within 1 % of ``f*`` (graphs whose ``f*`` is below 1e-9 of their
initial error, the noise-free SFM examples, count ``f* + 1e-9·f0``), that time's ratio
to GTSAM LM's, the largest tangent-space distance of its estimate from the tight ``solve_lm``'s, and
how the solve ended. Two GBP variants (``--modes``): ``local``, ``multigrid="jacobi"``
(coarse levels smoothed by block Jacobi, every step local but the exact solve of a
coarsest level of at most 8 variables) and ``twogrid``, ``multigrid="exact"`` (one
coarse level of about a sixth of the variables factorised and solved exactly: a central
step, GBP's locality is not intact). A markdown table of both ends the run.
``--plain`` also runs ``solve_gbp`` (plain GBP, defaults, 1,000 iterations at most);
``--at-optimum`` starts the GBP solves at the tight ``solve_lm``'s estimate (a solver
started at the optimum must return it).

Graphs (built here from GTSAM's data files and its Python examples' logic):

* ``w100``, ``w10000``: ``gtsam.load2D`` of ``w100.graph``, ``w10000.graph`` with a prior
  (σ = 1e-3) on pose 0 at its initial value; ``example``: ``load2D("example.graph")``
  (Pose2 odometry, 422 ``BearingRangeFactor2D`` to ``Point2`` landmarks), same prior;
* ``pose3``, ``pose3grid``: ``readG2o(pose3example.txt / pose3example-grid.txt, True)``
  with a ``PriorFactorPose3`` (σ = 1e-3) on the first pose; ``sphere``: ``sphere2500.txt``
  (no vertices: odometry composed from the identity), same prior;
* ``sfm``: GTSAM's ``SFMExample`` (8 poses of ``SFMdata.createPoses()``, 8 points,
  ``GenericProjectionFactorCal3_S2``, σ = 1 px, priors on x0 and l0; initial values the
  truth perturbed by 0.1 with a seeded generator); ``visual_isam2``: the batch graph
  ``VisualISAM2Example`` feeds to iSAM2 (every frame's factors and initial guesses);
  ``spherical``: ``SFMExample_SphericalCamera`` (``GeneralSFMFactorSphericalCamera``,
  Unit3 bearings, σ = 0.01);
* ``imu``: ``ImuFactorExample`` (sick_twist, 12 s, an ``ImuFactor`` per second, pose and
  velocity priors at 0 and 11, noisy initial states from a seeded generator): 27
  variables;
* ``grid``: a 72 x 72 grid of 4-d vectors (``BetweenFactorVector``, one prior).

    PYTHONPATH=. python benchmarks/bench_slam.py
    PYTHONPATH=. python benchmarks/bench_slam.py --graphs w100 pose3 sfm --budget 30
    PYTHONPATH=. python benchmarks/bench_slam.py --lm 5   # GTSAM's LM against solve_lm only
    PYTHONPATH=. python benchmarks/bench_slam.py --fixed-cost 7 --graphs pose3 w100
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable
from pathlib import Path

import gtsam
import numpy as np
from bench_gtsam_graphs import (  # the same graphs and gauge prior as that benchmark
    _with_prior,
    load_grid,
    load_sphere,
)
from gtsam.symbol_shorthand import B, L, V, X

from gbp_gtsam.solvers import GBPConfig, LMConfig, solve_gbp, solve_lm
from gbp_gtsam.solvers.outer import GBPLMConfig, solve_gbp_lm

Graph = tuple[gtsam.NonlinearFactorGraph, gtsam.Values]


def _prior(graph: gtsam.NonlinearFactorGraph, values: gtsam.Values, key: int) -> Graph:
    """Anchor the gauge: bench_gtsam_graphs' prior (σ = 1e-3) at the initial value of pose
    ``key``, a Pose3 or a Pose2 one as the values hold."""
    return _with_prior(graph, values, key, _is_pose3(values, key))


def _is_pose3(values: gtsam.Values, key: int) -> bool:
    try:
        values.atPose3(key)
        return True
    except RuntimeError:
        return False


def load_2d(name: str) -> Graph:
    graph, values = gtsam.load2D(gtsam.findExampleDataFile(name))
    return _prior(graph, values, 0)


def load_3d(name: str) -> Graph:
    graph, values = gtsam.readG2o(gtsam.findExampleDataFile(name), True)
    return _prior(graph, values, int(min(values.keys())))


def _sfm_truth() -> tuple[list[np.ndarray], list[gtsam.Pose3]]:
    from gtsam.examples import SFMdata

    return SFMdata.createPoints(), SFMdata.createPoses()


def load_sfm(seed: int = 0) -> Graph:
    """GTSAM's SFMExample: projections of 8 points into 8 cameras on a circle."""
    K = gtsam.Cal3_S2(50.0, 50.0, 0.0, 50.0, 50.0)
    points, poses = _sfm_truth()
    graph = gtsam.NonlinearFactorGraph()
    pose_noise = gtsam.noiseModel.Diagonal.Sigmas(np.array([0.3, 0.3, 0.3, 0.1, 0.1, 0.1]))
    graph.add(gtsam.PriorFactorPose3(X(0), poses[0], pose_noise))
    pixel = gtsam.noiseModel.Isotropic.Sigma(2, 1.0)
    for i, pose in enumerate(poses):
        camera = gtsam.PinholeCameraCal3_S2(pose, K)
        for j, point in enumerate(points):
            z = camera.project(point)
            graph.add(gtsam.GenericProjectionFactorCal3_S2(z, pixel, X(i), L(j), K))
    graph.add(gtsam.PriorFactorPoint3(L(0), points[0], gtsam.noiseModel.Isotropic.Sigma(3, 0.1)))
    rng = np.random.default_rng(seed)
    values = gtsam.Values()
    for i, pose in enumerate(poses):
        values.insert(X(i), pose.retract(0.1 * rng.standard_normal(6)))
    for j, point in enumerate(points):
        values.insert(L(j), point + 0.1 * rng.standard_normal(3))
    return graph, values


def load_visual_isam2() -> Graph:
    """The whole graph VisualISAM2Example hands to iSAM2 frame by frame."""
    K = gtsam.Cal3_S2(50.0, 50.0, 0.0, 50.0, 50.0)
    points, poses = _sfm_truth()
    pixel = gtsam.noiseModel.Isotropic.Sigma(2, 1.0)
    graph, values = gtsam.NonlinearFactorGraph(), gtsam.Values()
    offset = gtsam.Pose3(gtsam.Rot3.Rodrigues(-0.1, 0.2, 0.25), np.array([0.05, -0.10, 0.20]))
    for i, pose in enumerate(poses):
        camera = gtsam.PinholeCameraCal3_S2(pose, K)
        for j, point in enumerate(points):
            z = camera.project(point)
            graph.add(gtsam.GenericProjectionFactorCal3_S2(z, pixel, X(i), L(j), K))
        values.insert(X(i), pose.compose(offset))
    sig = gtsam.noiseModel.Diagonal.Sigmas(np.array([0.1, 0.1, 0.1, 0.3, 0.3, 0.3]))
    graph.add(gtsam.PriorFactorPose3(X(0), poses[0], sig))
    graph.add(gtsam.PriorFactorPoint3(L(0), points[0], gtsam.noiseModel.Isotropic.Sigma(3, 0.1)))
    for j, point in enumerate(points):
        values.insert(L(j), point + np.array([-0.25, 0.20, 0.15]))
    return graph, values


def load_spherical(seed: int = 42) -> Graph:
    """GTSAM's SFMExample_SphericalCamera: Unit3 bearings of 8 points from 8 cameras."""
    points, poses = _sfm_truth()
    graph, values = gtsam.NonlinearFactorGraph(), gtsam.Values()
    cam_noise = gtsam.noiseModel.Diagonal.Sigmas(np.full(6, 0.1))
    graph.add(gtsam.PriorFactorSphericalCamera(X(0), gtsam.SphericalCamera(poses[0]), cam_noise))
    bearing = gtsam.noiseModel.Isotropic.Sigma(2, 0.01)
    for i, pose in enumerate(poses):
        camera = gtsam.SphericalCamera(pose)
        for j, point in enumerate(points):
            z = camera.project2(point)
            graph.add(gtsam.GeneralSFMFactorSphericalCamera(z, bearing, X(i), L(j)))
    graph.add(gtsam.PriorFactorPoint3(L(0), points[0], gtsam.noiseModel.Isotropic.Sigma(3, 0.1)))
    rng = np.random.default_rng(seed)
    for i, pose in enumerate(poses):
        values.insert(X(i), gtsam.SphericalCamera(pose.retract(0.1 * rng.standard_normal(6))))
    for j, point in enumerate(points):
        values.insert(L(j), point + 0.1 * rng.standard_normal(3))
    return graph, values


def load_imu(seconds: int = 12, seed: int = 0) -> Graph:
    """GTSAM's ImuFactorExample ("sick_twist"): one ImuFactor per second, priors at the
    first and the last-but-one state, noisy initial states."""
    dt = 1e-2
    twist = (np.array([np.radians(30), -np.radians(30), 0.0]), np.array([2.0, 0.0, 0.0]))
    scenario = gtsam.ConstantTwistScenario(*twist)
    bias = gtsam.imuBias.ConstantBias(np.array([-0.3, 0.1, 0.2]), np.array([0.1, 0.3, -0.1]))
    params = gtsam.PreintegrationParams.MakeSharedU(9.81)
    params.setGyroscopeCovariance(1e-3**2 * np.eye(3))
    params.setAccelerometerCovariance(1e-3**2 * np.eye(3))
    params.setIntegrationCovariance(1e-7**2 * np.eye(3))
    runner = gtsam.ScenarioRunner(scenario, params, dt, bias)
    pose_noise = gtsam.noiseModel.Isotropic.Sigma(6, 0.1)
    vel_noise = gtsam.noiseModel.Isotropic.Sigma(3, 0.1)
    graph, values = gtsam.NonlinearFactorGraph(), gtsam.Values()
    rng = np.random.default_rng(seed)

    def prior(i: int, t: float) -> None:
        state = scenario.navState(t)
        graph.add(gtsam.PriorFactorPose3(X(i), state.pose(), pose_noise))
        graph.add(gtsam.PriorFactorVector(V(i), state.velocity(), vel_noise))

    values.insert(B(0), bias)
    start = scenario.navState(0.0)
    values.insert(X(0), start.pose())
    values.insert(V(0), start.velocity())
    prior(0, 0.0)
    pim = gtsam.PreintegratedImuMeasurements(params, bias)
    i = 0
    for k, t in enumerate(np.arange(0.0, seconds, dt)):
        pim.integrateMeasurement(
            runner.measuredSpecificForce(t), runner.measuredAngularVelocity(t), dt
        )
        if (k + 1) % int(round(1 / dt)) == 0:
            graph.add(gtsam.ImuFactor(X(i), V(i), X(i + 1), V(i + 1), B(0), pim))
            pim.resetIntegration()
            noise = gtsam.Pose3(
                gtsam.Rot3.Expmap(0.1 * rng.standard_normal(3)), rng.standard_normal(3)
            )
            state = scenario.navState(t + dt)
            values.insert(X(i + 1), state.pose().compose(noise))
            values.insert(V(i + 1), state.velocity() + 0.1 * rng.standard_normal(3))
            i += 1
    prior(seconds - 1, float(seconds - 1))
    return graph, values


LOADERS: dict[str, Callable[[], Graph]] = {
    "w100": lambda: load_2d("w100.graph"),
    "w10000": lambda: load_2d("w10000.graph"),
    "example": lambda: load_2d("example.graph"),
    "pose3": lambda: load_3d("pose3example.txt"),
    "pose3grid": lambda: load_3d("pose3example-grid.txt"),
    "sphere": load_sphere,
    "sfm": load_sfm,
    "visual_isam2": load_visual_isam2,
    "spherical": load_spherical,
    "imu": load_imu,
    "grid": load_grid,
}


def _chain(hinges: bool) -> Graph:
    """bench_lm.py's 1,000-variable chain of kinds (4-d dynamics-like drift factors, a weak
    measurement on every 20th variable; ``hinges``: a one-sided factor on every 10th)."""
    from bench_lm import build_chain

    graph, values = build_chain(1000, factor="kind", hinges=hinges)
    return graph, values


#: ``--lm`` only: graphs of CustomFactors (kinds), where GTSAM's optimiser calls Python
CHAINS: dict[str, Callable[[], Graph]] = {
    "chain": lambda: _chain(False),
    "hinge_chain": lambda: _chain(True),
}


def gtsam_lm(
    graph: gtsam.NonlinearFactorGraph, values: gtsam.Values
) -> tuple[float, int, gtsam.Values]:
    t0 = time.perf_counter()
    opt = gtsam.LevenbergMarquardtOptimizer(graph, values, gtsam.LevenbergMarquardtParams())
    out = gtsam.Values(opt.optimize())
    return time.perf_counter() - t0, int(opt.iterations()), out


def distance(a: gtsam.Values, b: gtsam.Values) -> float:
    """Largest tangent-space component of ``a``'s difference from ``b``."""
    return float(np.abs(b.localCoordinates(a).vector()).max(initial=0.0))


def target(fstar: float, f0: float) -> float:
    """The error to reach: 1 % above ``f*``, or ``f* + 1e-9 f0`` when ``f*`` is ~0."""
    return 1.01 * fstar if fstar > 1e-9 * f0 else fstar + 1e-9 * f0


#: the GBP variants run per graph: (label, ``GBPLMConfig.multigrid``)
MODES = {
    "local": "jacobi",  # V-cycle: block-Jacobi smoothed coarse levels, <= 8 solved exactly
    "twogrid": "exact",  # one coarse level solved exactly: a central step, not local
}


def run_graph(
    name: str,
    budget: float,
    plain: bool,
    options: dict[str, object],
    modes: list[str],
    at_optimum: bool = False,
    max_iterations: int = 100_000,
) -> list[str]:
    """Run one graph; print its lines and return its summary rows (one per GBP mode)."""
    graph, values = LOADERS[name]()
    f0 = graph.error(values)
    print(f"\n== {name}: {values.size()} variables, {graph.size()} factors, initial error {f0:.6g}")
    t_gt, it_gt, v_gt = gtsam_lm(graph, values)
    e_gt = graph.error(v_gt)
    print(f"GTSAM LM          : {t_gt:8.3f} s, {it_gt:3d} iterations, error {e_gt:.6g}")
    errors, best = [e_gt], v_gt
    lm_times = []
    for label, cfg in (
        ("solve_lm (gtsam) ", LMConfig(marginals=False, stop="gtsam")),
        ("solve_lm (tight) ", LMConfig(marginals=False)),
    ):
        lm = solve_lm(graph, values, cfg)
        e = graph.error(lm.values)
        errors.append(e)
        lm_times.append(lm.wall_time)
        best = lm.values  # (the tight reference solve comes last)
        print(
            f"{label} : {lm.wall_time:8.3f} s, {lm.iterations:3d} iterations, error {e:.6g} "
            f"({lm.wall_time / t_gt:.2f}x GTSAM)"
        )
    fstar = min(errors)
    goal = target(fstar, f0)
    start = best if at_optimum else values  # (--at-optimum: GBP starts at the tight LM's)
    rows = []
    for mode in modes:
        settings = {"multigrid": MODES[mode], "max_iterations": max_iterations, **options}
        cfg = GBPLMConfig(max_seconds=budget, **settings)  # type: ignore[arg-type]
        res = solve_gbp_lm(graph, start, cfg)
        e = graph.error(res.values)
        hit = next((h for h in res.history if h.error <= goal), None)
        reached = (
            f"within 1 % at GBP iteration {hit.iteration} ({hit.seconds:.2f} s, "
            f"{hit.seconds / t_gt:.1f}x GTSAM LM)"
            if hit is not None
            else "never within 1 %"
        )
        ratio = e / fstar if fstar > 0 else float("inf")
        # (f* ~ 0, the noise-free SFM examples: the error itself, the target f* + 1e-9 f0)
        multiple = f"{ratio:.4g}" if fstar > 1e-9 * f0 else f"error {e:.2g}, f* ≈ 0"
        print(
            f"solve_gbp_lm {mode:8s}: {res.wall_time:8.3f} s, {res.iterations} GBP iterations, "
            f"error {e:.6g} = {ratio:.6g} f*; {reached}; max |x - x*| "
            f"{distance(res.values, best):.2e}; converged {res.converged}: {res.reason}"
        )
        rows.append(
            f"| {name} | {e_gt:.6g} | {t_gt:.3f} | {lm_times[0]:.3f} | {mode} | "
            f"{multiple} | {res.iterations} | "
            f"{res.wall_time:.2f} | {'yes' if hit else 'no'} | "
            f"{f'{hit.seconds / t_gt:.1f}' if hit else '-'} |"
        )
    if plain:
        r = solve_gbp(graph, start, GBPConfig(max_iterations=1000))
        e = graph.error(r.values)
        print(
            f"solve_gbp (plain) : {r.wall_time:8.3f} s, {r.iterations} iterations, error "
            f"{e:.6g} = {e / fstar if fstar > 0 else float('inf'):.4g} f*; {r.reason}"
        )
    return rows


def _best_of(run: Callable[[], tuple[float, int, float]], repeats: int) -> tuple[float, int, float]:
    """The fastest of ``repeats`` runs of ``run() -> (seconds, iterations, error)``."""
    return min((run() for _ in range(repeats)), key=lambda r: r[0])


def lm_timing(names: list[str], repeats: int) -> None:
    """GTSAM's ``LevenbergMarquardtOptimizer`` against ``solve_lm`` on each graph, each
    timed as the fastest of ``repeats`` runs in this process: ``stop="gtsam"`` with
    GTSAM's iterations (the default on graphs of GTSAM's own factors) and with the
    Python loop (``native_iterations=False``, the baseline measured in the same run),
    and the tight rule; ``chain``/``hinge_chain`` are bench_lm.py's chains of kinds
    (``CustomFactor``s: the Python loop, kinds in batches). ``wall`` is
    ``SolveResult.wall_time`` (the optimisation), ``total`` the call with its input and
    information checks."""

    def gtsam_run(graph: gtsam.NonlinearFactorGraph, values: gtsam.Values):
        def run() -> tuple[float, int, float]:
            t, it, out = gtsam_lm(graph, values)
            return t, it, graph.error(out)

        return run

    def ours(graph: gtsam.NonlinearFactorGraph, values: gtsam.Values, cfg: LMConfig, total: bool):
        def run() -> tuple[float, int, float]:
            t0 = time.perf_counter()
            r = solve_lm(graph, values, cfg)
            t = time.perf_counter() - t0 if total else r.wall_time
            return t, r.iterations, graph.error(r.values)

        return run

    print(
        "\n| graph | GTSAM LM s | its | error | solve_lm gtsam stop s (x GTSAM) | total s | its "
        "| error | Python loop s (x GTSAM) | tight s (x GTSAM) | its | error |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|---|---|")
    for name in names:
        graph, values = {**LOADERS, **CHAINS}[name]()
        t_gt, it_gt, e_gt = _best_of(gtsam_run(graph, values), repeats)
        native = LMConfig(marginals=False, stop="gtsam")
        t_n, it_n, e_n = _best_of(ours(graph, values, native, False), repeats)
        t_tot = _best_of(ours(graph, values, native, True), repeats)[0]
        loop = LMConfig(marginals=False, stop="gtsam", native_iterations=False)
        t_p = _best_of(ours(graph, values, loop, False), repeats)[0]
        tight = LMConfig(marginals=False)
        t_t, it_t, e_t = _best_of(ours(graph, values, tight, False), repeats)
        print(
            f"| {name} | {t_gt:.4f} | {it_gt} | {e_gt:.6g} | {t_n:.4f} ({t_n / t_gt:.2f}) | "
            f"{t_tot:.4f} | {it_n} | {e_n:.6g} | {t_p:.4f} ({t_p / t_gt:.2f}) | "
            f"{t_t:.4f} ({t_t / t_gt:.2f}) | {it_t} | {e_t:.6g} |",
            flush=True,
        )


def _phases(graph: gtsam.NonlinearFactorGraph, values: gtsam.Values, repeats: int) -> dict:
    """CPU ms of each phase of a plain ``solve_gbp`` (median of ``repeats``)."""
    from gbp_gtsam.solvers import analyse
    from gbp_gtsam.solvers.gbp import _engine
    from gbp_gtsam.solvers.identifiability import check_identifiable
    from gbp_gtsam.solvers.jacobian_check import check_jacobians

    rows: dict[str, list[float]] = {}
    clock = time.process_time

    def mark(label: str, since: float, per: int = 1) -> float:
        now = clock()
        rows.setdefault(label, []).append(1e3 * (now - since) / per)
        return clock()

    for _ in range(repeats):
        t = clock()
        variables, groups = analyse(graph, values)
        t = mark("analyse", t)
        check_identifiable(graph, values, variables, groups)
        t = mark("identifiable", t)
        check_jacobians(graph, values)
        t = mark("jacobians", t)
        engine = _engine(variables, groups, GBPConfig())
        t = mark("engine", t)
        engine.iterate()
        t = mark("iteration 1", t)
        for _ in range(10):
            engine.iterate()
        t = mark("iterations 2-11", t, per=10)
        engine.total_error()
        t = mark("error", t)
        engine.covariances()
        mark("covariances", t)
    return {k: float(np.median(v)) for k, v in rows.items()}


def fixed_cost(names: list[str], repeats: int) -> None:
    """The fixed and per-iteration cost of a plain GBP solve on each graph, CPU ms per
    phase (median of ``repeats``), with the small-batch paths (one einsum for the
    built-ins' potentials and the re-centring shift, up to 256 factors / columns) and,
    as the same run's baseline, with the row loops they replace on small batches."""
    from gbp_gtsam.factors import builtin
    from gbp_gtsam.solvers.engine import recentre

    small = (builtin._SMALL_BATCH, recentre._SMALL)
    for name in names:
        graph, values = LOADERS[name]()
        builtin._SMALL_BATCH, recentre._SMALL = 0, 0
        try:
            loops = _phases(graph, values, repeats)
        finally:
            builtin._SMALL_BATCH, recentre._SMALL = small
        fast = _phases(graph, values, repeats)
        print(f"{name} ({values.size()} variables, {graph.size()} factors), CPU ms:")
        for k, v in fast.items():
            print(f"  {k:<16} {v:8.3f}  (row loops {loops[k]:8.3f}, {loops[k] / v:.2f}x)")


def chol_timing(repeats: int = 50) -> None:
    """``chol_solve`` on the Schur complements of the 12-second IMU graph's ImuFactors
    (11 factors, 24 dimensions: 18 or 21 marginalised, 6 or 3 kept plus the vector):
    the path used from ``WIDE`` dimensions on against the row loop it replaced there,
    both timed in this run on the same random positive definite matrices."""
    from gbp_gtsam.gaussian import WIDE, _chol_rows_solve, chol_solve

    rng = np.random.default_rng(0)
    for n, k in ((18, 7), (21, 4)):
        B = 11
        G = rng.normal(size=(n + 2, n, B))
        A = np.einsum("kib,kjb->ijb", G, G)
        Y = rng.normal(size=(n, k, B))
        t = time.perf_counter()
        for _ in range(repeats):
            chol_solve(A, Y)
        wide = (time.perf_counter() - t) / repeats
        t = time.perf_counter()
        for _ in range(repeats):
            _chol_rows_solve(A, n, B, [Y[i] for i in range(n)], 1e-12, "marginalise")
        rows = (time.perf_counter() - t) / repeats
        print(
            f"chol_solve n={n} k={k} B={B} (WIDE={WIDE}): {wide * 1e3:.3f} ms, row loop "
            f"{rows * 1e3:.3f} ms ({rows / wide:.1f}x)"
        )


def imu_conditioning(seconds: int = 4) -> None:
    """The IMU graph's Gauss–Newton system at its initial values, scaled by its diagonal
    (``D^-1/2 H D^-1/2``, what a local iteration such as GBP sees): its condition number
    and the variables that carry the weakest eigenvectors."""
    graph, values = load_imu(seconds)
    keys = list(values.keys())
    ordering = gtsam.Ordering()
    for k in keys:
        ordering.push_back(k)
    H, _ = graph.linearize(values).hessian(ordering)
    d = np.sqrt(np.diag(H))
    w, U = np.linalg.eigh(H / np.outer(d, d))
    cols: list[str] = []
    for k in keys:
        sym = gtsam.Symbol(k)
        cols += [sym.string()] * {ord("x"): 6, ord("v"): 3, ord("b"): 6}[sym.chr()]
    print(
        f"imu ({seconds} s): {H.shape[0]} dimensions, scaled eigenvalues {w[0]:.3g} .. "
        f"{w[-1]:.3g}, condition number {w[-1] / w[0]:.3g}"
    )
    for j in range(2):
        mass: dict[str, float] = {}
        for c, x in zip(cols, U[:, j], strict=True):
            mass[c] = mass.get(c, 0.0) + float(x * x)
        share = ", ".join(f"{c} {m:.2f}" for c, m in mass.items() if m >= 0.05)
        print(f"  eigenvector {j} (eigenvalue {w[j]:.3g}): {share}")


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument(
        "--graphs",
        nargs="+",
        default=list(LOADERS),
        choices=[*LOADERS, *CHAINS],
        help=f"graphs to run; {', '.join(CHAINS)} (bench_lm.py's chains of kinds) with --lm only",
    )
    ap.add_argument("--budget", type=float, default=60.0, help="seconds per GBP solve")
    ap.add_argument("--plain", action="store_true", help="also run plain solve_gbp")
    ap.add_argument(
        "--max-iterations",
        type=int,
        default=100_000,
        help="GBP iterations per solve at most (the default lets the wall-time budget bind)",
    )
    ap.add_argument("--modes", nargs="+", default=list(MODES), choices=list(MODES))
    ap.add_argument(
        "--at-optimum",
        action="store_true",
        help="start the GBP solves at the tight solve_lm's estimate instead",
    )
    ap.add_argument(
        "--set",
        nargs="*",
        default=[],
        metavar="NAME=VALUE",
        help="GBPLMConfig options, e.g. initialise=False multigrid=None",
    )
    ap.add_argument(
        "--chol",
        action="store_true",
        help="only time chol_solve on the IMU graph's Schur complements against the row loop",
    )
    ap.add_argument(
        "--imu-conditioning",
        action="store_true",
        help="only print the 4-second IMU graph's scaled Gauss-Newton condition number",
    )
    ap.add_argument(
        "--lm",
        type=int,
        metavar="REPEATS",
        help="only time GTSAM's LM against solve_lm on --graphs, fastest of REPEATS runs each",
    )
    ap.add_argument(
        "--fixed-cost",
        type=int,
        metavar="REPEATS",
        help="only the CPU ms of each phase of a plain GBP solve on --graphs (median of REPEATS)",
    )
    args = ap.parse_args(argv)
    if args.lm is None and any(g in CHAINS for g in args.graphs):
        ap.error(f"--graphs {' '.join(CHAINS)}: with --lm only (no GBP run on them here)")
    if args.fixed_cost is not None:
        fixed_cost(args.graphs, args.fixed_cost)
        return
    if args.lm is not None:
        avg = Path("/proc/loadavg")
        load = avg.read_text().split()[0] if avg.exists() else "?"
        print(f"date {time.strftime('%Y-%m-%d %H:%M')}, load average {load}")
        lm_timing(args.graphs, args.lm)
        return
    if args.imu_conditioning:
        imu_conditioning()
        return
    if args.chol:
        chol_timing()
        return
    options = {k: eval(v) for k, v in (kv.split("=", 1) for kv in args.set)}  # noqa: S307
    avg = Path("/proc/loadavg")
    load = avg.read_text().split()[0] if avg.exists() else "?"
    print(
        f"date {time.strftime('%Y-%m-%d %H:%M')}, load average {load}, budget {args.budget:g} s"
        f" and {args.max_iterations} GBP iterations, options {options or 'default'}"
    )
    rows = []
    for name in args.graphs:
        rows += run_graph(
            name,
            args.budget,
            args.plain,
            options,
            args.modes,
            args.at_optimum,
            args.max_iterations,
        )
    print(
        "\n| graph | GTSAM LM error | GTSAM LM s | solve_lm (gtsam stop) s | GBP variant "
        "| GBP error / f* | GBP iterations | GBP s | within 1 % | s to 1 % / GTSAM LM s |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|")
    print("\n".join(rows))


if __name__ == "__main__":
    main()
