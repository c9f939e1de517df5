"""The runner's spawn pass with a long queue: 1,200 junction robots all due at once.

After 400 timesteps (robots spawning as their starts free up) the spawn pass is timed 20
times (CPU, ``time.process_time``). Run it against two checkouts to compare:

    PYTHONPATH=. python benchmarks/bench_spawn_queue.py
"""

import time
import warnings

from gbp_gtsam.scenarios.config.scenario import load_scenario
from gbp_gtsam.scenarios.runs import ScenarioRunner

warnings.simplefilter("ignore")
sc = load_scenario("junction").replace(
    mode="pt", robots__count=1200, robots__spawn_rate=1000.0, duration=700
)
r = ScenarioRunner(sc)
r.spawn_due()  # every robot is due: one spawns per free start, the rest queue
for _ in range(400):
    r.step()
alive, queued = len(r.sim.robots), len(r.pending)
t = time.process_time()
for _ in range(20):
    r.spawn_due()
ms = 1e3 * (time.process_time() - t) / 20
print(f"alive {alive}, queued {queued}: spawn pass {ms:.2f} ms CPU")
