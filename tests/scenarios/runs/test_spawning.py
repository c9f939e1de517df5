"""The spawn schedule and the spawn passes (gbp_gtsam.scenarios.runs.spawning), on a stub
simulator: who spawns when, who waits, and what the log keeps."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np

from gbp_gtsam.scenarios.config.scenario import load_scenario
from gbp_gtsam.scenarios.runs import PendingSpawn, ScenarioRunner, SpawnLog
from gbp_gtsam.scenarios.runs.spawning import spawn_pass, spawn_schedule


class StubSim:
    """Robots that stay where they spawn; ``time`` set by the test."""

    def __init__(self) -> None:
        self.time = 0.0
        self.robots: list = []

    def spawn(self, start, goal, path=None) -> int:
        self.robots.append(SimpleNamespace(state=np.array([*start, 0.0, 0.0]), radius=1.0))
        return len(self.robots) - 1


def _pending(start, due):
    return PendingSpawn(np.array(start, float), np.array([50.0, 0.0]), due)


def test_a_blocked_start_queues_its_robots_in_due_order_and_a_free_one_does_not_wait():
    sim = StubSim()
    log = SpawnLog([_pending([0, 0], 0.0), _pending([0, 0], 0.0), _pending([10, 0], 0.0),
                    _pending([20, 0], 5.0)])
    spawn_pass(sim, log, radius=1.0, route=lambda p: None)
    # the second robot at (0, 0) waits for the first; the one at (10, 0) spawns; the last
    # is not due yet
    assert sorted(log.spawned) == [0, 1]
    assert [tuple(p.start) for p in log.pending] == [(0.0, 0.0), (20.0, 0.0)]
    assert log.queue == [(0.0, 1)] and log.not_due(sim.time) == 1
    first = log.spawned[0]
    assert first.due == 0.0 and first.spawned_at == 0.0
    np.testing.assert_array_equal(first.path, [[0.0, 0.0], [50.0, 0.0]])  # a line: no route
    sim.robots[0].state[:2] = [-5.0, 0.0]  # the first robot moved away
    sim.time = 1.0
    spawn_pass(sim, log, radius=1.0, route=lambda p: np.stack([p.start, p.goal]))
    assert sorted(log.spawned) == [0, 1, 2] and log.spawned[2].spawned_at == 1.0
    assert log.queue[-1] == (1.0, 0) and log.not_due(sim.time) == 1


def test_the_schedule_is_the_runners_and_is_seeded():
    sc = load_scenario("junction").replace(robots__count=10, robots__spawn_rate=2.0)
    a = spawn_schedule(sc, np.random.default_rng(sc.seed))
    b = ScenarioRunner(sc).spawns.pending
    assert [p.due for p in a] == [i / 2.0 for i in range(10)]
    for p, q in zip(a, b, strict=True):
        np.testing.assert_array_equal(p.start, q.start)
        np.testing.assert_array_equal(p.goal, q.goal)


def test_the_runners_views_of_the_log():
    runner = ScenarioRunner(load_scenario("circle").replace(robots__count=3))
    runner.start()
    assert runner.pending is runner.spawns.pending and not runner.pending
    assert runner.queue_log is runner.spawns.queue and runner.queue_log == [(0.0, 0)]
    assert set(runner.paths) == set(runner.meta) == set(runner.spawns.spawned) == {0, 1, 2}
    assert runner.meta[0]["spawned_at"] == runner.spawns.spawned[0].spawned_at == 0.0
