"""What a run's outputs cost next to the run itself: GIF, PNG and the browser viewer.

Runs a shipped scenario (default ``junction``, PT mode, its 40 robots), then times writing
``trajectories.png`` (:func:`gbp_gtsam.viz.plot_run`), ``run.gif``
(:func:`gbp_gtsam.viz.animate_run`) and ``view.html`` + ``view_data.json``
(:func:`gbp_gtsam.viewer.write_run_view`) from its record, each as wall and CPU time and as a
fraction of the run's own time (the baseline, measured in the same process). Target
(issue 13): the GIF adds at most 30 % to a run.
Usage: ``PYTHONPATH=. python benchmarks/bench_outputs.py [--scenario junction] [--mode pt]
[--repeats 3]``
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

from gbp_gtsam import viz  # noqa: E402
from gbp_gtsam.scenarios.config.scenario import load_scenario  # noqa: E402
from gbp_gtsam.scenarios.runs import ScenarioRunner  # noqa: E402
from gbp_gtsam.scenarios.runs.metrics import compute_run_metrics  # noqa: E402
from gbp_gtsam.viewer import write_run_view  # noqa: E402


def _timed(fn) -> tuple[float, float]:
    w, c = time.perf_counter(), time.process_time()
    fn()
    return time.perf_counter() - w, time.process_time() - c


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--scenario", default="junction")
    ap.add_argument("--mode", default="pt")
    ap.add_argument("--repeats", type=int, default=3, help="timings of each output (best kept)")
    args = ap.parse_args()
    s = load_scenario(args.scenario).replace(mode=args.mode)
    runner = ScenarioRunner(s)
    holder = {}
    run_wall, run_cpu = _timed(lambda: holder.setdefault("rec", runner.run()))
    rec = holder["rec"]
    m = compute_run_metrics(rec.positions, rec.radii, rec.times, s.map, rec.paths).to_dict()
    out = Path(tempfile.mkdtemp(prefix="bench-outputs-"))
    title = f"{s.name}: {s.mode.upper()}, {s.planner}"
    jobs = {
        "trajectories.png": lambda: viz.plot_run(s.map, rec, out / "trajectories.png"),
        "run.gif": lambda: viz.animate_run(s.map, rec, out / "run.gif", radius=s.robots.radius,
                                           title=title),
        "view.html+json": lambda: write_run_view(out, s, rec, {**m, "scenario": s.name}),
    }
    print(f"run {s.name} ({s.mode}, {len(rec.paths)} robots, {len(rec.times) - 1} timesteps): "
          f"wall {run_wall:.2f} s, CPU {run_cpu:.2f} s  (baseline)")
    for name, job in jobs.items():
        best = min((_timed(job) for _ in range(args.repeats)), key=lambda x: x[1])
        files = ["view.html", "view_data.json"] if name.startswith("view") else [name]
        size = sum((out / f).stat().st_size for f in files) / 1e3
        print(f"{name:17s}: wall {best[0]:6.2f} s, CPU {best[1]:6.2f} s = "
              f"{100 * best[1] / run_cpu:5.1f} % of the run's CPU ({size:.0f} kB)")
    print("target             : run.gif <= 30 % of the run")


if __name__ == "__main__":
    main()
