"""Tiny case functions for the sweep tests (importable by spawned worker processes), and the
cases they run."""

from __future__ import annotations

import os
import time
import uuid
from pathlib import Path

import numpy as np

from gbp_gtsam.scenarios.studies.sweep import Case


def draw(case: Case) -> dict:
    """Draw numbers from ``case.seed``; ``params`` may ask to sleep, raise or kill the process."""
    p = case.params
    rng = np.random.default_rng(case.seed)
    time.sleep(p.get("sleep", 0.01))
    if p.get("fail"):
        raise ValueError(f"case {case.name} asked to fail")
    if p.get("exit"):
        os._exit(3)
    if p.get("interrupt"):
        raise KeyboardInterrupt
    return {
        "value": float(rng.normal()),
        "draws": rng.integers(0, 1000, size=3).tolist(),
        "scale": np.float64(p.get("scale", 1.0)) * 2,  # numpy scalars are converted
        "nested": {"mean": float(rng.uniform())},
    }


def recording(case: Case) -> dict:
    """Like :func:`draw`, and leaves a marker file per execution in ``params["marker_dir"]``."""
    marker_dir = Path(case.params["marker_dir"])
    (marker_dir / f"{case.name}.{uuid.uuid4().hex}").touch()
    return draw(case)


def flaky(case: Case) -> dict:
    """Fails on the first execution of each case, succeeds afterwards."""
    flag = Path(case.params["state_dir"], case.name)
    if not flag.exists():
        flag.touch()
        raise RuntimeError("first attempt fails")
    return draw(case)


def not_a_dict(case: Case) -> list:
    return [case.seed]


def make_cases(n: int = 4, **params) -> list[Case]:
    # the first case is slow: in parallel executors the others finish before it
    return [
        Case(f"c{i}", {"scenario": "junction", "sleep": 0.6 if i == 0 else 0.01, **params}, 100 + i)
        for i in range(n)
    ]


def results_of(records: list[dict]) -> list[dict]:
    return [r["result"] for r in records]
