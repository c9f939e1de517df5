"""Tree sweeps and residual priority: bounded rounds, the same fixed point as flooding."""

from __future__ import annotations

import numpy as np
import pytest
from gbp_graphs import loopy_grid, max_gap, pose2_loop, range_graph, vector_chain

from gbp_gtsam.solvers import (
    GBPConfig,
    GBPEngine,
    ResidualPriority,
    TreeSweep,
    analyse,
    solve_gbp,
    solve_lm,
)


def _engine(build):
    g, v = build()
    variables, groups = analyse(g, v)
    return g, v, GBPEngine(variables, groups)


def _run(engine, schedule, n):
    """Iterate ``n`` times; per group, the iterations at which each factor updated."""
    seen = {gi: [] for gi in range(len(engine.groups))}
    for t in range(1, n + 1):
        masks = schedule.masks(engine, t)
        for gi, m in masks.items():
            seen[gi].append(np.asarray(m, dtype=bool))
        engine.iterate(update=masks)
    return {gi: np.array(v) for gi, v in seen.items() if v}


@pytest.mark.parametrize(
    "schedule", [TreeSweep(), ResidualPriority(0.2, 5)], ids=["tree", "residual"]
)
@pytest.mark.parametrize("build", [lambda: loopy_grid(5, 6), pose2_loop, range_graph])
def test_every_factor_updates_in_every_window_of_one_period(schedule, build):
    g, v, engine = _engine(build)
    masks = _run(engine, schedule, 3 * max(schedule.period, 1) + 2)
    P = schedule.period
    for gi, m in masks.items():  # (iterations, B)
        for start in range(m.shape[0] - P + 1):
            assert m[start : start + P].any(axis=0).all(), (gi, start)


def test_tree_sweep_on_a_chain_is_exact_after_the_down_pass():
    """A linear chain anchored at one end: the level-by-level down pass delivers the
    anchor's information everywhere in L + 1 iterations, as L flooding iterations do."""
    g, v = vector_chain(30)
    ref = solve_lm(g, v)
    sweep = TreeSweep()
    res = solve_gbp(g, v, GBPConfig(max_iterations=30, tolerance=0.0, schedule=sweep))
    assert sweep.levels == 29 and sweep.period == 59
    assert max_gap(ref.values, res.values) < 1e-9
    early = solve_gbp(g, v, GBPConfig(max_iterations=29, tolerance=0.0, schedule=TreeSweep()))
    assert max_gap(ref.values, early.values) > 1e-3  # one level short


@pytest.mark.parametrize("make", [TreeSweep, ResidualPriority], ids=["tree", "residual"])
@pytest.mark.parametrize(
    "build,iterations",
    [(lambda: loopy_grid(6, 6), 1500), (pose2_loop, 300), (range_graph, 300)],
    ids=["grid", "pose2", "range"],
)
def test_schedules_reach_the_flooding_fixed_point(make, build, iterations):
    g, v = build()
    ref = solve_lm(g, v)
    flood = solve_gbp(g, v, GBPConfig(max_iterations=iterations, tolerance=0.0))
    res = solve_gbp(g, v, GBPConfig(max_iterations=iterations, tolerance=0.0, schedule=make()))
    assert max_gap(flood.values, ref.values) < 1e-7
    assert max_gap(res.values, ref.values) < 1e-7


def test_a_schedule_object_restarts_on_a_new_engine():
    g, v = pose2_loop()
    sched = ResidualPriority()
    a = solve_gbp(g, v, GBPConfig(max_iterations=40, tolerance=0.0, schedule=sched))
    b = solve_gbp(g, v, GBPConfig(max_iterations=40, tolerance=0.0, schedule=sched))
    assert max_gap(a.values, b.values) == 0.0


def test_tree_sweep_root_is_the_anchor_or_the_given_key():
    g, v, engine = _engine(lambda: vector_chain(9))
    sweep = TreeSweep()
    sweep.masks(engine, 1)
    assert sweep.levels == 8  # rooted at the prior's x0, the chain's end
    sweep = TreeSweep(root=int(engine.vars.keys[4]))
    sweep.masks(engine, 1)
    assert sweep.levels == 4


@pytest.mark.parametrize("kwargs", [{"fraction": 0.0}, {"fraction": 1.5}, {"max_age": 0}])
def test_residual_priority_rejects_bad_settings(kwargs):
    with pytest.raises(ValueError, match=next(iter(kwargs))):
        ResidualPriority(**kwargs)
