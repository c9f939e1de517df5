"""Run the junction with the user's speed cap (``my_factors.SpeedLimitFactor``) and without it.

What it shows, in order:

1. the factor reaches the planner from the scenario file ``junction_speed_limit.toml``
   (``[[planning.factors]]``, nothing in ``gbp_gtsam`` edited) and from Python
   (:class:`~gbp_gtsam.scenarios.config.factors.PlanningFactor`): both give the same run;
2. its effect: the fastest robot of the run with the cap against the same run without it;
3. the distributed planner with the factor in it reaches the centralised joint optimum
   (Levenberg–Marquardt over every robot's horizon graph, the cap included) at a frozen state
   of the run: the largest horizon-position gap after ``--iterations`` damped GBP passes.

Run it from the repository's root (the example's folder goes on the path, as
``gbp-gtsam run ... --import-path examples/planner_factor`` does for the CLI)::

    python examples/planner_factor/run_speed_limit.py [--duration 30] [--robots 40]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))  # the user's module: my_factors

from my_factors import SpeedLimitFactor  # noqa: E402

from gbp_gtsam.scenarios.config.factors import PlanningFactor  # noqa: E402
from gbp_gtsam.scenarios.config.scenario import load_scenario  # noqa: E402
from gbp_gtsam.scenarios.runs.runner import ScenarioRunner, run_scenario  # noqa: E402
from gbp_gtsam.scenarios.studies.frozen import run_frozen  # noqa: E402

#: the cap of junction_speed_limit.toml: SpeedLimitFactor(sigma=0.05), v_max = 3 m/s
FILE_SIGMA, V_MAX = 0.05, 3.0


def main(argv: list[str] | None = None) -> dict[str, float]:
    """Parse ``argv``, run, print; return the measured figures."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=30.0, help="simulated seconds")
    parser.add_argument("--robots", type=int, default=40, help="robots in the junction")
    parser.add_argument("--sigma", type=float, default=FILE_SIGMA, help="the cap's σ (m/s)")
    parser.add_argument("--frozen-at", type=int, default=30, help="timestep of the check")
    parser.add_argument("--iterations", type=int, default=400, help="GBP passes at it")
    parser.add_argument("--damping", type=float, default=0.5, help="their message damping")
    args = parser.parse_args(argv)
    size = {"duration": args.duration, "robots__count": args.robots}
    quiet = {"progress": False}

    # 1. the factor from Python, and (at the file's σ) from the scenario file: the same run
    cap = PlanningFactor(SpeedLimitFactor(sigma=args.sigma), on="interior", params={"v_max": V_MAX})
    plain = load_scenario("junction").replace(**size)
    capped_scenario = plain.replace(planning__factors=(cap,))
    capped = run_scenario(capped_scenario, **quiet)
    if args.sigma == FILE_SIGMA:
        from_file = load_scenario(HERE / "junction_speed_limit.toml").replace(**size)
        again = run_scenario(from_file, **quiet)
        assert again.max_speed == capped.max_speed, "the file and Python runs differ"
        assert again.config["planning"]["factors"][0]["kind"] == "my_factors:SpeedLimitFactor"

    # 2. its effect: the fastest robot with and without the cap
    free = run_scenario(plain, **quiet)
    print(f"max speed without the cap: {free.max_speed:.2f} m/s")
    print(f"max speed with v_max = {V_MAX:g} m/s, sigma = {args.sigma:g} m/s: "
          f"{capped.max_speed:.2f} m/s")

    # 3. the distributed planner against the joint optimum with the cap in it (with the
    # tracking factor's exact Jacobian: under the paper's eq. 5 GBP's fixed point is not an
    # optimum of any cost, docs/reproducing.md#frozen-states-is-gbps-fixed-point-the-joint-optimum)
    runner = ScenarioRunner(capped_scenario, tracking_jacobian="exact")
    runner.start()
    for _ in range(args.frozen_at):
        runner.step()
    frozen = run_frozen(runner.sim, args.iterations, damping=args.damping)
    print(
        f"frozen after {args.frozen_at} timesteps, {len(runner.sim.robots)} robots: GBP "
        f"(damping {args.damping:g}) {frozen.final_gap:.1e} m from the joint LM optimum after "
        f"{args.iterations} iterations"
    )
    return {
        "max_speed_free": float(free.max_speed),
        "max_speed_capped": float(capped.max_speed),
        "frozen_gap": frozen.final_gap,
    }


if __name__ == "__main__":
    main()
