"""Helpers of the runtime tests: scenario runners with a chosen Simulator."""

import numpy as np

from gbp_gtsam.scenarios.config.scenario import load_scenario
from gbp_gtsam.scenarios.runs import ScenarioRunner


def runner(name, robots, sim_cls=None, tracking_jacobian=None, **sim_kw):
    """A ScenarioRunner of a shipped scenario with ``robots`` robots, its Simulator
    replaced by ``sim_cls(config, field, bounds=..., **sim_kw)`` (None: the batched one);
    ``tracking_jacobian``: the scenario's ``tracking.tracking_jacobian`` (None: as shipped)."""
    sc = load_scenario(name).replace(robots__count=robots)
    if tracking_jacobian is not None:
        sc = sc.replace(tracking__tracking_jacobian=tracking_jacobian)
    r = ScenarioRunner(sc)
    if sim_cls is not None:
        r.sim = sim_cls(r.config, r.field, bounds=tuple(sc.map.bounds), **sim_kw)
        if sc.robots.arrive_rule == "exit_line":  # as build_team gives the batched one
            r.sim.set_exits(sc.map.exit_lines())
    return r


def lockstep(runners, steps, check):
    """Step ``runners`` together (spawning as the scenario says); ``check(runners, i)``
    after every timestep."""
    for r in runners:
        r.spawn_due()
    for i in range(steps):
        for r in runners:
            r.step()
        check(runners, i)


def max_mean_gap(a, b):
    assert [r.rid for r in a.sim.robots] == [r.rid for r in b.sim.robots]
    pairs = list(zip(a.sim.robots, b.sim.robots, strict=True))
    gaps = [np.abs(ra.mean - rb.mean).max() for ra, rb in pairs]
    gaps += [np.abs(ra.state - rb.state).max() for ra, rb in pairs]
    return max(gaps, default=0.0)
