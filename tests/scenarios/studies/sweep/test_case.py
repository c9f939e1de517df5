"""A sweep case: plain data with a stable id; duplicates are refused."""

from __future__ import annotations

import json

import numpy as np
import pytest

from gbp_gtsam.scenarios.studies.sweep import Case, case_id, run_sweep

from . import sweep_cases


def test_case_is_plain_data_with_stable_id():
    a = Case("a", {"x": 1, "y": [1, 2], "planning__comms_failure": 0.3}, seed=3)
    b = Case("a", {"planning__comms_failure": 0.3, "y": (1, 2), "x": 1}, seed=3)
    assert a == b and a.id == b.id == case_id(a) and hash(a) == hash(b)
    assert len(a.id) == 16 and int(a.id, 16) >= 0
    assert Case("a", {"x": 1}, seed=4).id != Case("a", {"x": 1}, seed=3).id
    assert Case.from_dict(json.loads(json.dumps(a.to_dict()))) == a
    assert b.params["y"] == [1, 2]
    assert a.rng().normal() == np.random.default_rng(3).normal()
    with pytest.raises(TypeError, match="JSON-serialisable"):
        Case("bad", {"obj": object()})
    with pytest.raises(TypeError, match="seed"):
        Case("bad", {}, seed=1.5)
    with pytest.raises(AttributeError):
        a.seed = 5  # frozen
    with pytest.raises(ValueError, match="duplicate case"):
        run_sweep([a, b], sweep_cases.draw, "unused", executor="serial")
