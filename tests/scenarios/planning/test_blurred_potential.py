"""``planning.obstacle_field = "blurred_image"`` in the planner: validated, wired into the
obstacle term, and run by the batched GBP planner and the joint LM graph alike.

The independent answer for the planner is the joint LM optimum of a frozen junction state
(:func:`~gbp_gtsam.testing.assert_planner_reaches_joint_optimum`), built from the kinds'
``gtsam.CustomFactor``s; the potential acts there (the same state's optimum with the signed
distance is elsewhere).
"""

from __future__ import annotations

import numpy as np
import pytest

from gbp_gtsam.factors import BlurredField, DistanceField, ObstacleFactor
from gbp_gtsam.scenarios.config.scenario import ScenarioError, load_scenario
from gbp_gtsam.scenarios.runs.runner import ScenarioRunner, run_scenario
from gbp_gtsam.scenarios.studies.frozen import run_frozen
from gbp_gtsam.testing import assert_planner_reaches_joint_optimum

#: wide enough to reach the junction's lanes (4 m from the walls): 2 + 2 · 1.5 = 5 m
BLURRED = {
    "planning__obstacle_field": "blurred_image",
    "planning__obstacle_blur": 1.5,
    "planning__obstacle_expansion": 2.0,
}


def _scenario(**over):
    return load_scenario("junction").replace(
        robots__count=6, duration=20.0, tracking__tracking_jacobian="exact", **over
    )


def _obstacle_kind(sim) -> ObstacleFactor:
    (term,) = [t for t in sim.model.terms if t.name == "obstacle"]
    assert isinstance(term.kind, ObstacleFactor)
    return term.kind


@pytest.mark.parametrize(
    ("key", "value", "match"),
    [
        ("planning__obstacle_field", "blurry", r"obstacle_field = 'blurry': expected one of sdf, "
                                              r"blurred_image"),
        ("planning__obstacle_blur", 0.0, r"obstacle_blur = 0\.0: expected a number in \(0, "),
        ("planning__obstacle_blur", float("nan"), r"obstacle_blur = nan"),
        ("planning__obstacle_blur_support", -1.0, r"obstacle_blur_support = -1\.0"),
        ("planning__obstacle_expansion", -0.5, r"obstacle_expansion = -0\.5: expected a number"),
    ],
)
def test_bad_potential_settings_are_refused_by_name(key, value, match):
    with pytest.raises(ScenarioError, match=match):
        load_scenario("junction").replace(**{key: value})


def test_the_setting_reaches_the_obstacle_term():
    sdf = ScenarioRunner(_scenario())
    blurred = ScenarioRunner(_scenario(**BLURRED))
    assert isinstance(_obstacle_kind(sdf.sim).field, DistanceField)
    fld = _obstacle_kind(blurred.sim).field
    assert isinstance(fld, BlurredField)
    assert (fld.blur, fld.support, fld.expansion) == (1.5, 2.0, 2.0)
    assert fld.extent == blurred.field.extent and fld.image.shape == blurred.field.image.shape
    assert _obstacle_kind(blurred.sim).sigma == _obstacle_kind(sdf.sim).sigma  # the same σ_o


@pytest.fixture(scope="module")
def blurred_state():
    runner = ScenarioRunner(_scenario(**BLURRED))
    runner.start()
    for _ in range(40):
        runner.step()
    return runner.sim


def test_batched_gbp_reaches_the_joint_lm_optimum_with_the_blurred_potential(blurred_state):
    sim = blurred_state
    kind = _obstacle_kind(sim)
    pos = np.concatenate([r.mean[1:-1, :2] for r in sim.robots])
    assert (kind.field.value(pos) > 0).sum() >= 10  # the potential acts on this state
    run = assert_planner_reaches_joint_optimum(sim, 300, 1e-8, damping=0.5)
    # and it matters: the same state's optimum with the signed distance field is elsewhere
    other = run_frozen(sim, 1, damping=0.5, obstacle_field="sdf").optimum
    assert np.abs(run.optimum - other).max() > 1e-3


@pytest.mark.slow
def test_the_joint_lm_solver_in_the_loop_runs_with_it():
    """solver = 'lm' (the centralised reference in the loop) and GBP both plan the
    junction with the blurred potential, without an environment collision."""
    for solver in ("lm", "gbp"):
        rep = run_scenario(_scenario(**BLURRED), solver=solver, progress=False, steps=60)
        assert rep.environment_collisions == 0 and rep.max_speed > 1.0
