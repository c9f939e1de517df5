"""What the networked runtime accounts for in a run: ``metrics.json``'s ``runtime`` block.

Its own module so that the simulator that fills it (:mod:`gbp_gtsam.runtime.network`) and the
scenario runs on the runtime (:mod:`gbp_gtsam.runtime.scenario`) both import it without
importing each other.
"""

from __future__ import annotations

from typing import Any

from gbp_gtsam.runtime.options import RuntimeOptions


def runtime_block(
    opt: RuntimeOptions, stats: dict[str, Any], expected_blocks: int, failure: BaseException | None
) -> dict[str, Any]:
    """``metrics.json``'s ``runtime`` block: the mode, the robot-to-robot block counts
    (totals and per robot), the round timeouts, and ``flags`` (``flagged``: the run's
    numbers are not the exact synchronous ones although no fault was injected, or the
    counts are incomplete):

    * ``round_timeout_without_faults``: a pass went on without a neighbour's block while
      no fault was injected (deadline mode);
    * ``worker_restarted``: a worker process died and was restarted (its robots followed
      their last plans for a timestep);
    * ``counters_incomplete``: a worker did not report its counters;
    * ``failed``: the run stopped with an error (``metrics.json``'s ``error``).
    """
    robots = stats["robots"]
    names = ("sent", "lost", "received", "fresh", "late", "missed", "superseded", "expired",
             "pending", "timeouts")
    totals = {k: sum(r.get(k, 0) for r in robots.values()) for k in names}
    faults = opt.faults.any
    flags = []
    if totals["timeouts"] and not faults:
        flags.append("round_timeout_without_faults")
    if stats["restarts"]:
        flags.append("worker_restarted")
    if stats["missing_workers"]:
        flags.append("counters_incomplete")
    if failure is not None:
        flags.append("failed")
    return {
        "mode": "exact" if opt.exact else "deadline",
        "round_timeout_s": opt.round_timeout,
        "hard_limit_s": opt.hard_limit if opt.exact else None,
        "faults_injected": faults,
        "expected_blocks": int(expected_blocks),
        "blocks": {k: totals[k] for k in names if k != "timeouts"},
        "round_timeouts": totals["timeouts"],
        "restarts": stats["restarts"],
        "per_robot": {
            str(rid): {"fresh": r["fresh"], "late": r["late"], "missed": r["missed"],
                       "round_timeouts": r["timeouts"]}
            for rid, r in sorted(robots.items())
        },
        "flagged": bool(flags),
        "flags": flags,
    }
