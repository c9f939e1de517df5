"""GBP on GTSAM's own factor library: shipped pose graphs and a vector grid.

For each graph, measured in the same run:

* GTSAM's ``LevenbergMarquardtOptimizer`` (default parameters) and the project's
  ``solve_lm``: wall time, iterations, final error; the smaller final error is the
  reference optimum ``f*``;
* GBP (the built-ins translated into batched kinds at analysis) under three schedules,
  flooding, :class:`~gbp_gtsam.solvers.TreeSweep` and
  :class:`~gbp_gtsam.solvers.ResidualPriority`: iterations and wall time until the
  graph error is within 1 % of ``f*`` (or the best error within ``--max-iterations``),
  wall time per iteration, and µs per factor-iteration (flooding; for the sparse
  schedules per factor *update*), in the loop and, for flooding, steady (median of 10
  iterations with nothing in between);
* the per-factor path the translation replaces (``analyse(translate=False)``: every
  factor through its own ``linearize()``), µs per factor-iteration, a few iterations;
* the prototyping kit's cost on the Pose2 graph: a GBP iteration with the between
  factors as the translated kind (batch-last analytic kernel), as the same kind through
  the generic ``FactorKind.linearize`` path, and as a residual-only kind whose
  Jacobians are central differences.

Graphs (``gtsam.findExampleDataFile``):

* ``pose2``: ``w10000.graph`` (``gtsam.load2D``), 10,000 poses, 64,311 ``BetweenFactorPose2``;
* ``pose3``: ``pose3example.txt`` (``gtsam.readG2o(f, True)``), 5 poses;
* ``sphere``: ``sphere2500.txt`` (``readG2o(f, True)``), 2,500 Pose3, 4,949 between
  factors; the file has no vertices, so the initial values compose the odometry edges
  ``i → i+1`` from the identity;
* ``grid``: a 72 x 72 grid of 4-d vectors, ``BetweenFactorVector`` right and down
  (σ 0.3), one ``PriorFactorVector`` on the corner (σ 0.1): 10,225 factors.

The loaded pose graphs have no prior (their gauge is free), so a ``PriorFactorPose2/3``
with σ = 1e-3 at the initial value of the first pose is added to each.

    PYTHONPATH=. python benchmarks/bench_gtsam_graphs.py
    PYTHONPATH=. python benchmarks/bench_gtsam_graphs.py --graphs pose2 --max-iterations 600
    PYTHONPATH=. python benchmarks/bench_gtsam_graphs.py --quick   # pose3, grid 24 x 24
    PYTHONPATH=. python benchmarks/bench_gtsam_graphs.py --kit     # the kit's cost only
"""

from __future__ import annotations

import argparse
import dataclasses
import time
from pathlib import Path

import gtsam
import numpy as np

from gbp_gtsam import lie
from gbp_gtsam.factors import FactorKind
from gbp_gtsam.factors.builtin import BetweenKind
from gbp_gtsam.solvers import (
    EngineOptions,
    FactorGroup,
    GBPDivergenceError,
    GBPEngine,
    LMConfig,
    ResidualPriority,
    TreeSweep,
    analyse,
    solve_lm,
)
from gbp_gtsam.solvers.gbp import _schedule_masks


def _with_prior(graph, values, key, pose3: bool):
    """Anchor the gauge: a prior (σ = 1e-3) at the initial value of pose ``key``."""
    if pose3:
        noise = gtsam.noiseModel.Isotropic.Sigma(6, 1e-3)
        graph.add(gtsam.PriorFactorPose3(key, values.atPose3(key), noise))
    else:
        noise = gtsam.noiseModel.Isotropic.Sigma(3, 1e-3)
        graph.add(gtsam.PriorFactorPose2(key, values.atPose2(key), noise))
    return graph, values


def load_pose2():
    graph, values = gtsam.load2D(gtsam.findExampleDataFile("w10000.graph"))
    return _with_prior(graph, values, 0, pose3=False)


def load_pose3():
    graph, values = gtsam.readG2o(gtsam.findExampleDataFile("pose3example.txt"), True)
    return _with_prior(graph, values, int(min(values.keys())), pose3=True)


def load_sphere():
    graph, _ = gtsam.readG2o(gtsam.findExampleDataFile("sphere2500.txt"), True)
    step = {}
    for i in range(graph.size()):
        f = graph.at(i)
        k = f.keys()
        if k[1] == k[0] + 1:
            step[int(k[0])] = f.measured()
    values, pose = gtsam.Values(), gtsam.Pose3()
    values.insert(0, pose)
    for i in range(max(step) + 1):
        pose = pose.compose(step[i])
        values.insert(i + 1, pose)
    return _with_prior(graph, values, 0, pose3=True)


def load_grid(n: int = 72, seed: int = 0):
    rng = np.random.default_rng(seed)
    graph, values = gtsam.NonlinearFactorGraph(), gtsam.Values()
    between = gtsam.noiseModel.Isotropic.Sigma(4, 0.3)
    truth = np.zeros((n, n, 4))
    truth[:, :, 0], truth[:, :, 1] = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")
    for r in range(n):
        for c in range(n):
            values.insert(r * n + c, truth[r, c] + rng.normal(size=4))
            for rr, cc in ((r, c + 1), (r + 1, c)):
                if rr < n and cc < n:
                    z = truth[rr, cc] - truth[r, c] + 0.1 * rng.normal(size=4)
                    graph.add(gtsam.BetweenFactorVector(r * n + c, rr * n + cc, z, between))
    graph.add(
        gtsam.PriorFactorVector(0, truth[0, 0], gtsam.noiseModel.Isotropic.Sigma(4, 0.1))
    )
    return graph, values


def run_gtsam_lm(graph, values):
    params = gtsam.LevenbergMarquardtParams()
    t0 = time.perf_counter()
    opt = gtsam.LevenbergMarquardtOptimizer(graph, values, params)
    out = opt.optimize()
    return time.perf_counter() - t0, int(opt.iterations()), graph.error(out)


#: also report when the error first comes within these multiples of f*
MILESTONES = (1000.0, 100.0, 10.0)


def run_gbp(graph, values, schedule, max_iterations: int, fstar: float, damping: float):
    """Engine loop (as ``solve_gbp``): iterate, then the graph error (timed apart)."""
    t0 = time.perf_counter()
    variables, groups = analyse(graph, values)
    t_analyse = time.perf_counter() - t0
    engine = GBPEngine(variables, groups, EngineOptions(damping=damping))
    n_factors = sum(g.size for g in groups)
    t_iter = t_err = 0.0
    updates = 0
    best, best_it, reached = np.inf, 0, None
    marks = {}  # factor -> (iteration, seconds) when the error first came within factor·f*
    diverged = None
    for t in range(1, max_iterations + 1):
        masks = None if schedule is None else _schedule_masks(engine, schedule, t)
        updates += n_factors if masks is None else int(sum(m.sum() for m in masks.values()))
        a = time.perf_counter()
        try:
            engine.iterate(update=masks)
        except GBPDivergenceError:
            diverged = t
            break
        finally:
            t_iter += time.perf_counter() - a
        a = time.perf_counter()
        err = engine.total_error()
        t_err += time.perf_counter() - a
        if not np.isfinite(err):
            break
        if err < best:
            best, best_it = err, t
        for m in MILESTONES:
            if m not in marks and err <= m * fstar:
                marks[m] = (t, t_analyse + t_iter)
        if err <= 1.01 * fstar:
            reached = t
            break
    its = reached or t
    return {
        "analyse": t_analyse,
        "iterations": its,
        "reached": reached,
        "best": best,
        "best_it": best_it,
        "per_it": t_iter / its,
        "err_per_it": t_err / its,
        "us_per_update": 1e6 * t_iter / max(updates, 1),
        "updates": updates / n_factors,
        "wall": t_analyse + t_iter,
        "factors": n_factors,
        "marks": marks,
        "diverged": diverged,
    }


def steady_cost(graph, values, iterations: int = 10) -> tuple[float, float]:
    """Median wall and CPU seconds of a flooding iteration, nothing else run between
    iterations (the convergence loop evaluates the graph error after each, which also
    evicts caches)."""
    variables, groups = analyse(graph, values)
    engine = GBPEngine(variables, groups)
    for _ in range(3):
        engine.iterate()
    times, cpu = [], []
    for _ in range(iterations):
        t0, c0 = time.perf_counter(), time.process_time()
        engine.iterate()
        times.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
    return float(np.median(times)), float(np.median(cpu))


def per_factor_path(graph, values, iterations: int = 2, linear_once: bool = True) -> float:
    """µs per factor-iteration of the pre-translation path (GTSAM ``linearize`` each);
    ``linear_once=False``: linear GTSAM factors relinearised at every iteration too, as
    before the linear rule."""
    variables, groups = analyse(graph, values, translate=False)
    if not linear_once:
        for g in groups:
            g.linear_gtsam = False
    engine = GBPEngine(variables, groups)
    engine.iterate()
    t0 = time.perf_counter()
    for _ in range(iterations):
        engine.iterate()
    return 1e6 * (time.perf_counter() - t0) / iterations / graph.size()


@dataclasses.dataclass(frozen=True)
class NumericBetweenPose2(FactorKind):
    """``BetweenFactorPose2``'s residual alone: Jacobians by central differences."""

    name = "numeric-between-pose2"
    dims = (3, 3)
    spaces = ("Pose2", "Pose2")
    residual_dim = 3
    param_shapes = {"z": (3,), "R": (3, 3)}

    def residual(self, xs, params):
        return lie.Pose2.local(params["z"], lie.Pose2.between(xs[0], xs[1]))

    def information(self, params, batch):
        R = params["R"]
        return np.swapaxes(R, 1, 2) @ R


@dataclasses.dataclass(frozen=True)
class GenericBetweenPose2(BetweenKind):
    """The translated kind without its batch-last kernel (``FactorKind.linearize``)."""

    # the base class's default: the engine then takes the generic path (setting it to
    # None, as this did, made the engine call None)
    linearize_batch_last = FactorKind.linearize_batch_last


def kit_cost(graph, values, iterations: int = 3) -> dict[str, float]:
    """ms per GBP iteration on the Pose2 graph with the between factors as three kinds."""
    variables, groups = analyse(graph, values)
    out = {}
    for label, kind in (
        ("translated kind, batch-last kernel", None),
        ("same kind, generic FactorKind.linearize", GenericBetweenPose2("Pose2", 3)),
        ("residual only, central differences", NumericBetweenPose2()),
    ):
        gs = []
        for g in groups:
            if kind is not None and g.kind is not None and g.kind.name == "BetweenFactorPose2":
                g = FactorGroup(g.label, g.dims, g.var, kind=kind, params=g.params, source=g.source)
            gs.append(g)
        engine = GBPEngine(variables, gs)
        engine.iterate()
        t0 = time.perf_counter()
        for _ in range(iterations):
            engine.iterate()
        out[label] = (time.perf_counter() - t0) / iterations
    return out


LOADERS = {"pose2": load_pose2, "pose3": load_pose3, "sphere": load_sphere, "grid": load_grid}


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--graphs", nargs="+", default=["pose2", "pose3", "sphere", "grid"])
    ap.add_argument("--max-iterations", type=int, default=1500)
    ap.add_argument("--damping", type=float, default=0.0)
    ap.add_argument("--schedules", nargs="+", default=["flooding", "tree", "residual"])
    ap.add_argument("--quick", action="store_true", help="pose3 and a 24 x 24 grid, 300 its")
    ap.add_argument(
        "--kit", action="store_true", help="only the prototyping kit's cost on the Pose2 graph"
    )
    args = ap.parse_args(argv)
    if args.kit:
        graph, values = load_pose2()
        for label, dt in kit_cost(graph, values).items():
            print(f"kit: {label:<42}: {1e3 * dt:8.1f} ms/iteration")
        return
    if args.quick:
        args.graphs, args.max_iterations = ["pose3", "grid24"], 300
    loaders = dict(LOADERS, grid24=lambda: load_grid(24))
    avg = Path("/proc/loadavg")
    load = avg.read_text().split()[0] if avg.exists() else "?"
    when = time.strftime("%Y-%m-%d %H:%M")
    print(f"date {when}, load average {load}, GBP damping {args.damping}")
    for name in args.graphs:
        graph, values = loaders[name]()
        print(f"\n== {name}: {values.size()} variables, {graph.size()} factors")
        t_gt, it_gt, e_gt = run_gtsam_lm(graph, values)
        lm = solve_lm(graph, values, LMConfig(marginals=False))
        e_lm = graph.error(lm.values)
        fstar = min(e_gt, e_lm)
        print(f"GTSAM LM      : {t_gt:8.3f} s, {it_gt:3d} iterations, error {e_gt:.6g}")
        print(
            f"solve_lm      : {lm.wall_time:8.3f} s, {lm.iterations:3d} iterations, "
            f"error {e_lm:.6g}"
        )
        print(f"initial error {graph.error(values):.6g}; target 1.01 f* = {1.01 * fstar:.6g}")
        for sname in args.schedules:
            sched = {"flooding": None, "tree": TreeSweep(), "residual": ResidualPriority()}[sname]
            r = run_gbp(graph, values, sched, args.max_iterations, fstar, args.damping)
            if r["reached"]:
                where = f"within 1 % at iteration {r['reached']} ({r['wall']:.2f} s)"
            else:
                what = "not within 1 %" if r["diverged"] is None else "diverged"
                where = (
                    f"{what} in {r['iterations']} iterations ({r['wall']:.2f} s); "
                    f"best {r['best']:.6g} = {r['best'] / fstar:.3g} f* at {r['best_it']}"
                )
            period = "" if sched is None else f", period {sched.period}"
            for m, (it, sec) in sorted(r["marks"].items(), reverse=True):
                where += f"; {m:g} f* at {it} ({sec:.1f} s)"
            print(
                f"GBP {sname:<9}: {where}; {1e3 * r['per_it']:.2f} ms/iteration "
                f"(+{1e3 * r['err_per_it']:.2f} ms error evaluation), "
                f"{r['us_per_update']:.3f} us per factor-update, "
                f"{r['updates']:.1f} full-graph equivalents of updates, "
                f"analyse {r['analyse']:.2f} s{period}"
            )
        dt, cpu = steady_cost(graph, values)
        print(
            f"GBP flooding, steady: {1e3 * dt:.2f} ms/iteration, "
            f"{1e6 * dt / graph.size():.3f} us per factor-iteration "
            f"(CPU {1e6 * cpu / graph.size():.3f}; median of 10, no error evaluation between)"
        )
        n_it = 1 if graph.size() > 50000 else 3
        us = per_factor_path(graph, values, iterations=n_it, linear_once=False)
        print(f"per-factor path, every factor relinearised: {us:.2f} us per factor-iteration")
        if name.startswith("grid"):
            us = per_factor_path(graph, values, iterations=n_it)
            print(f"per-factor path, linear factors once      : {us:.2f} us per factor-iteration")
        if name == "pose2":
            for label, dt in kit_cost(graph, values).items():
                print(f"kit: {label:<42}: {1e3 * dt:8.1f} ms/iteration")


if __name__ == "__main__":
    main()
