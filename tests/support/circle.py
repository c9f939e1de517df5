"""The circle scenario: N robots on a circle swap to their antipodal points.

The shipped ``circle`` scenario (``gbp-gtsam run circle``) runs through
:func:`gbp_gtsam.scenarios.runs.runner.run_scenario`; :func:`circle_simulator` builds the same
set-up directly on a :class:`Simulator` (the planner benchmark uses it).
"""

from __future__ import annotations

import numpy as np

from gbp_gtsam.scenarios.simulation.simulator import PlannerConfig, Simulator

Array = np.ndarray


def circle_radius(n: int, robot_radius: float) -> float:
    """``max(25, n r / 2)`` m: 25 m up to 50 robots of 1 m, ~π r of arc between robots."""
    return max(25.0, n * robot_radius / 2.0)


def circle_simulator(
    n: int,
    config: PlannerConfig,
    radius: float | None = None,
    field=None,
    simulator: type[Simulator] = Simulator,
) -> Simulator:
    """A ``simulator`` (default :class:`Simulator`) with ``n`` robots evenly on a circle,
    goals antipodal."""
    if n < 1:
        raise ValueError(f"need at least one robot, got {n}")
    R = circle_radius(n, config.robots.radius) if radius is None else radius
    sim = simulator(config, field)
    th = 2 * np.pi * np.arange(n) / n
    for t in th:
        p = R * np.array([np.cos(t), np.sin(t)])
        sim.spawn(p, -p)
    return sim
