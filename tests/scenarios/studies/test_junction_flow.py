"""The junction-flow experiment: its cases per spawn rate, and the largest sustained rate
from synthetic records."""

from __future__ import annotations

import csv
import dataclasses
import math

import pytest

from gbp_gtsam.scenarios.studies import EXPERIMENTS, JunctionFlow


def _record(rate: float, seed: int, sustained: bool) -> dict:
    return {
        "status": "ok",
        "case": {"params": {"robots__spawn_rate": rate, "robots__count": 10}, "seed": seed},
        "result": {
            "robots_arrived": 10, "inter_robot_collisions": 0, "environment_collisions": 0,
            "wall_time_s": 1.0,
            "flow": {"spawned": 10, "queued_at_end": 0, "in_rate": rate,
                     "out_rate": rate if sustained else rate / 2, "sustained": sustained,
                     "queue_max": 1, "spawn_delay_mean_s": 0.1, "spawn_delay_max_s": 0.5},
        },
    }


def test_sweep_cases_and_largest_sustained_rate(tmp_path):
    exp = EXPERIMENTS["junction-flow"]
    assert isinstance(exp, JunctionFlow)
    cases = exp.cases()
    assert [c.params["robots__spawn_rate"] for c in cases] == list(exp.rates)
    for c in cases:
        lam, n = c.params["robots__spawn_rate"], c.params["robots__count"]
        assert n == round(lam * exp.spawn_s)
        assert c.params["duration"] == pytest.approx((n - 1) / lam + exp.drain_s)
    full = exp.cases(full=True)
    assert len(full) == len(exp.full_rates) * exp.full_runs
    # 4/s fails in one of two runs; 6/s is sustained again, but above a failure: 2/s wins
    recs = [_record(1.0, 0, True), _record(1.0, 1, True), _record(2.0, 0, True),
            _record(2.0, 1, True), _record(4.0, 0, True), _record(4.0, 1, False),
            _record(6.0, 0, True), _record(6.0, 1, True)]
    rep = exp.report(recs, tmp_path)
    assert rep["largest_sustained"] == 2.0
    assert "largest sustained spawn rate: 2 robots/s" in rep["text"]
    means = list(csv.DictReader(open(rep["paths"]["means_csv"], newline="")))
    assert [int(m["sustained_runs"]) for m in means] == [2, 2, 1, 2]
    assert math.isclose(float(means[2]["out_rate_mean"]), (4.0 + 2.0) / 2)
    assert rep["paths"]["png"].stat().st_size > 0
    with pytest.raises(ValueError, match="rates"):
        JunctionFlow(rates=(0.0,)).cases()
    # the scenario's entry by default; robots entering moving on request, named so
    assert all("planning__start_at_rest" not in c.params for c in cases)
    moving = dataclasses.replace(exp, start_at_rest=False).cases()
    assert all(c.params["planning__start_at_rest"] is False for c in moving)
    assert moving[0].name.startswith("flow-pt-moving-r1-")
    # why robots did not arrive, per run
    recs[0]["result"]["reasons"] = {"deadlocked": 2, "en_route": 1}
    rep = exp.report(recs, tmp_path)
    runs = list(csv.DictReader(open(rep["paths"]["runs_csv"], newline="")))
    assert runs[0]["not_arrived"] == "deadlocked:2 en_route:1" and runs[1]["not_arrived"] == ""
