"""The one validator: malformed scenario files, ``--set``, PlannerConfig and combinations.

``tests/data/bad_scenarios/*.toml`` is a corpus of malformed files, one per case; the first
line of each says ``# expect: TEXT`` (the key, or what the error must say). Every one must
end ``gbp-gtsam run FILE --steps 1`` with exit code 2 and a one-paragraph error naming the
file and TEXT, before anything runs (no results folder), without a traceback.
"""

from __future__ import annotations

import dataclasses
import math
import re
import subprocess
import sys
import time
import tracemalloc
import warnings
from importlib import resources
from pathlib import Path

import numpy as np
import pytest

from gbp_gtsam.cli import main
from gbp_gtsam.scenarios.config.overrides import set_overrides
from gbp_gtsam.scenarios.config.params import (
    SECTIONS,
    SIGMA_MAX,
    SIGMA_MIN,
    PlanningSpec,
    accepted,
    check_value,
    parameter_table,
    section_of,
)
from gbp_gtsam.scenarios.config.scenario import (
    FIELD_BYTES_PER_PIXEL,
    Scenario,
    ScenarioError,
    ScenarioWarning,
    load_scenario,
)
from gbp_gtsam.scenarios.config.timesteps import horizon_timesteps
from gbp_gtsam.scenarios.planning.config import KEYWORDS, PlannerConfig
from gbp_gtsam.scenarios.runs import ScenarioRunner

DATA = resources.files("gbp_gtsam.scenarios.config") / "data"

BAD = Path(__file__).resolve().parents[2] / "data" / "bad_scenarios"
CORPUS = sorted(BAD.glob("*.toml"))
DOCS = Path(__file__).resolve().parents[3] / "docs" / "scenarios.md"


def _expect(path: Path) -> str:
    first = path.read_bytes().split(b"\n", 1)[0].decode("ascii")
    assert first.startswith("# expect: "), path
    return first[len("# expect: ") :]


def test_the_corpus_covers_every_class():
    assert len(CORPUS) >= 20
    names = {p.stem for p in CORPUS}
    for case in (
        "horizon_below_time_unit",
        "r_comms_zero",
        "start_equals_goal",
        "rrtstar_goal_walled_in",
        "sigma_dynamics_tiny",
        "not_utf8",
        "binary",
        "field_too_large",
        "goal_outside_bounds",
        "start_outside_open_map",
        # sizes, memory and shapes (issue 25; FIFOs, device links and sparse files are made
        # at run time: tests/scenarios/config/test_limits.py)
        "horizon_huge",
        "duration_too_many_steps",
        "robot_steps_too_many",
        "tiles_too_many",
        "polygon_too_many_vertices",
        "bounds_huge",
        "nested_deep",
        "check_spacing_tiny",
        "max_field_past_memory",
        "start_boolean",
        "goal_numeric_string",
        "orca_with_lm",
        "orca_with_record_gap",
    ):
        assert case in names


@pytest.mark.parametrize("path", CORPUS, ids=lambda p: p.stem)
def test_every_bad_file_is_a_clean_error_with_exit_code_2(path, tmp_path, capsys):
    out = tmp_path / "out"
    t = time.perf_counter()
    code = main(["run", str(path), "--steps", "1", "--out", str(out), "--no-progress"])
    err = capsys.readouterr().err.strip()
    assert time.perf_counter() - t < 30, "refused only after the work it bounds"  # (minutes)
    assert code == 2, err
    assert err.startswith("gbp-gtsam: error: ") and "Traceback" not in err
    assert "\n\n" not in err and len(err.splitlines()) <= 3, err  # one paragraph
    assert str(path) in err and _expect(path) in err, err
    assert not out.exists()  # refused before anything ran


def test_a_bad_file_exits_2_from_the_shell_without_a_traceback(tmp_path):
    path = BAD / "horizon_below_time_unit.toml"
    res = subprocess.run(
        [sys.executable, "-m", "gbp_gtsam", "run", str(path), "--steps", "1", "--out",
         str(tmp_path / "o")],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert res.returncode == 2
    assert "Traceback" not in res.stderr and "planning.horizon = 0.05" in res.stderr
    assert "0.1 s" in res.stderr  # the accepted range: r / (2 v) = 1 / 10 s


# -- the validator -----------------------------------------------------------------------
def _field(cls, name):
    return {f.name: f for f in dataclasses.fields(cls)}[name]


def test_check_value_types_ranges_and_choices():
    f = _field(PlanningSpec, "comms_failure")
    assert check_value(f, 1) == 1.0 and isinstance(check_value(f, 1), float)
    for bad in (1.5, -0.1, True, "0.3", math.nan, math.inf):
        with pytest.raises(ScenarioError, match=r"comms_failure = .*: expected a number in"):
            check_value(f, bad, "planning.")
    r = _field(PlanningSpec, "r_comms")  # open at 0
    assert accepted(r) == "a number > 0"
    with pytest.raises(ScenarioError, match=r"planning\.r_comms = 0\.0: expected a number > 0 m"):
        check_value(r, 0.0, "planning.")
    it = _field(PlanningSpec, "internal_iterations")
    with pytest.raises(ScenarioError, match="expected an integer in"):
        check_value(it, 2.0)
    sch = _field(PlanningSpec, "schedule")
    with pytest.raises(ScenarioError, match="expected one of interleave-evenly"):
        check_value(sch, "random")
    opt = _field(PlanningSpec, "inter_robot_damping")
    assert check_value(opt, None) is None and check_value(opt, 0.5) == 0.5
    with pytest.raises(ScenarioError, match=r"in \[0, 0\.99\] \(or left out\)"):
        check_value(opt, -1.0)


def test_one_validator_file_set_and_python_say_the_same(tmp_path, capsys):
    """r_comms = 0 (two validators disagreed): the file, --set and PlannerConfig all refuse
    it with the same words."""
    body = "planning.r_comms = 0.0: expected a number > 0 m"
    with pytest.raises(ScenarioError, match=body) as file_err:
        load_scenario(BAD / "r_comms_zero.toml")
    with pytest.raises(ScenarioError, match=body):
        PlannerConfig(r_comms=0.0)
    code = main(["run", "junction", "--set", "planning.r_comms=0", "--out", str(tmp_path)])
    assert code == 2 and body in capsys.readouterr().err
    assert body in str(file_err.value)


def test_old_names_are_refused_naming_the_new_name():
    with pytest.raises(TypeError, match=r"T_I=\.\.\.\): renamed; use internal_iterations="):
        PlannerConfig(T_I=4)
    with pytest.raises(TypeError, match="gamma.*comms_failure"):
        PlannerConfig(gamma=0.1)
    with pytest.raises(TypeError, match="unknown key"):
        PlannerConfig(colour="red")
    with pytest.raises(ScenarioError, match=r"--set planning\.T_E: renamed; use planning\."
                       r"external_iterations"):
        set_overrides(["planning.T_E=3"])
    with pytest.raises(ScenarioError, match=r"planning\.sigma_tracking: renamed; use tracking\."):
        set_overrides(["planning.sigma_tracking=0.2"])
    with pytest.raises(ScenarioError, match="unknown section 'tracker'"):
        set_overrides(["tracker.r_switch=2"])


def _other_value(f: dataclasses.Field):
    """A valid value of field ``f`` other than its default."""
    m, d = f.metadata, f.default
    if m["choices"]:
        return next(c for c in m["choices"] if c != d)
    if m["kind"] is bool:
        return not d
    if m["kind"] is int:
        return d + 1
    if m["hi"] is not None:
        return (max(m["lo"] or 0.0, 0.0) + m["hi"]) / 2 if d != 0.5 else 0.25
    return 0.5 if d is None or d == 0 else d * 1.5


@pytest.mark.parametrize("name", sorted(KEYWORDS))
def test_every_planner_parameter_is_settable_from_a_file_and_set(name, tmp_path):
    """Each field the planner reads: written in a file's section, and given as --set, it
    reaches the PlannerConfig the run uses (in the section it belongs to)."""
    section = section_of(name)
    attr = KEYWORDS[name]
    assert attr == (section or "run")
    f = _field(SECTIONS[section], name)
    if f.metadata.get("items") is not None:
        pytest.skip("a list of tables: tests/scenarios/config/test_factors.py")
    value = _other_value(f)
    base = load_scenario("junction").replace(robots__count=2)
    if name == "arrive_variable":  # a planned variable arrives by the goal rule only
        base = base.replace(robots__arrive_rule="goal")
    by_set = set_overrides([f"{section + '.' if section else ''}{name}={_toml(value)}"])
    got = PlannerConfig.from_scenario(base.replace(**by_set)).value(name)
    assert got == value and got != f.default
    text = (DATA / "junction.toml").read_text("utf-8")
    line = f"{name} = {_toml(value)}"
    if re.search(rf"^{name} = ", text, flags=re.M):  # the file sets it: change it there
        text = re.sub(rf"^{name} = .*$", line, text, count=1, flags=re.M)
    elif not section:
        text = line + "\n" + text
    elif f"[{section}]\n" in text:
        text = text.replace(f"[{section}]\n", f"[{section}]\n{line}\n", 1)
    else:
        text += f"\n[{section}]\n{line}\n"
    if name == "arrive_variable":
        text = text.replace('arrive_rule = "exit_line"', 'arrive_rule = "goal"')
    path = tmp_path / "one.toml"
    path.write_text(text, encoding="utf-8")
    assert getattr(getattr(PlannerConfig.from_scenario(load_scenario(path)), attr), name) == value


def _toml(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return f'"{v}"'
    return repr(v)


def test_the_runner_uses_the_scenario_with_python_overrides():
    """ScenarioRunner's ``**planner`` overrides land in its scenario (one source of truth),
    validated like a file."""
    base = load_scenario("junction").replace(robots__count=2)
    runner = ScenarioRunner(base, solver="lm", warm_start=False, r_switch=3.0)
    assert runner.config == PlannerConfig.from_scenario(runner.scenario)
    assert (runner.scenario.solver, runner.scenario.planning.warm_start) == ("lm", False)
    assert runner.scenario.tracking.r_switch == 3.0
    with pytest.raises(ScenarioError, match=r"tracking\.r_switch = -1\.0"):
        ScenarioRunner(base, r_switch=-1.0)


def test_planner_config_is_the_sections_fields():
    """PlannerConfig declares nothing of its own: it is the scenario's sections, and every
    keyword it takes is a field of the section it lands in (same name, default, metadata)."""
    assert [(f.name, f.type) for f in dataclasses.fields(PlannerConfig)] == [
        ("run", "RunSpec"),
        ("robots", "RobotsSpec"),
        ("planning", "PlanningSpec"),
        ("tracking", "TrackingSpec"),
    ]
    cfg = PlannerConfig()
    for name, attr in KEYWORDS.items():
        spec = getattr(cfg, attr)
        assert SECTIONS[spec.SECTION] is type(spec)
        assert cfg.value(name) == _field(type(spec), name).default
    planning = {f.name for f in dataclasses.fields(SECTIONS["planning"])}
    assert planning <= set(KEYWORDS) and {"radius", "mode", "r_switch"} <= set(KEYWORDS)
    assert "count" not in KEYWORDS and "duration" not in KEYWORDS  # not the planner's


# -- combinations ------------------------------------------------------------------------
@pytest.mark.parametrize(
    "radius, v, horizon",
    [(1.0, 5.0, 0.1), (1.0, 5.0, 0.0999), (2.0, 5.0, 0.2), (2.0, 5.0, 0.19), (0.3, 2.0, 0.075),
     (1.0, 2.0, 10.0), (3.0, 0.5, 2.9)],
)
def test_horizon_check_agrees_with_the_horizon_grid(radius, v, horizon):
    """The validator accepts a horizon exactly when the planner can build its grid."""
    try:
        horizon_timesteps(radius, v, horizon)
        buildable = True
    except ValueError:
        buildable = False
    base = load_scenario("junction_solo")
    change = dict(robots__radius=radius, robots__v_target=v, planning__horizon=horizon)
    if buildable:
        base.replace(**change)
        PlannerConfig(radius=radius, v_target=v, horizon=horizon)
    else:
        with pytest.raises(ScenarioError, match=r"planning\.horizon = .*time unit"):
            base.replace(**change)
        with pytest.raises(ScenarioError, match=r"planning\.horizon"):
            PlannerConfig(radius=radius, v_target=v, horizon=horizon)


def test_robots_due_after_the_duration_warn_with_the_count():
    """40 robots at 0.5 /s are due at 0, 2, ..., 78 s: in 60 s the 30 due before 60 s spawn,
    10 never do."""
    s = load_scenario("junction")
    with pytest.warns(ScenarioWarning, match=r"10 robot\(s\) are due after duration = 60 s"):
        s.replace(robots__spawn_rate=0.5)
    with warnings.catch_warnings():
        warnings.simplefilter("error", ScenarioWarning)
        s.replace(robots__spawn_rate=1.0)  # due up to 39 s


def test_the_field_estimate_bounds_the_measured_memory():
    """FIELD_BYTES_PER_PIXEL bounds tracemalloc's peak while the field is built, within 2x."""
    s = load_scenario("junction").replace(map__resolution=0.5)
    h, w = s.map.image_shape(0.5)
    tracemalloc.start()
    s.map.distance_field(0.5)
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    assert FIELD_BYTES_PER_PIXEL / 2 <= peak / (h * w) <= FIELD_BYTES_PER_PIXEL
    assert s.field_megabytes() == pytest.approx(h * w * FIELD_BYTES_PER_PIXEL / 1e6)
    with pytest.raises(ScenarioError, match=r"map\.max_field_mb = 1 MB"):
        s.replace(map__max_field_mb=1.0)


def test_rrtstar_check_lets_a_gap_through():
    """The walled-in goal of the corpus, with a 6 m gap in one wall: reachable, accepted."""
    text = (BAD / "rrtstar_goal_walled_in.toml").read_text("utf-8")
    text = text.replace("[20.0, 22.0, 20.0, 40.0]", "[20.0, 22.0, 20.0, 27.0], "
                        "[20.0, 22.0, 33.0, 40.0]")
    import tomllib

    Scenario.from_dict(tomllib.loads(text), source="gap.toml")


def test_rrtstar_running_out_of_budget_is_a_clean_error(tmp_path, capsys, monkeypatch):
    from gbp_gtsam.scenarios.world import NoPathFound, RRTStar

    def fail(self, start, goal, *args, **kwargs):
        raise NoPathFound(start, goal, "3000 iterations")

    monkeypatch.setattr(RRTStar, "plan", fail)
    code = main(["run", "complex_solo", "--steps", "1", "--out", str(tmp_path / "o"),
                 "--no-progress", "--no-gif"])
    err = capsys.readouterr().err
    assert code == 2 and "Traceback" not in err
    assert "complex_solo.toml: planner = 'rrtstar' found no global path" in err


@pytest.mark.parametrize("sigma", [SIGMA_MIN, SIGMA_MAX])
def test_sigma_bounds_run(sigma):
    """Every factor's σ at either bound runs (finite states or a guard flag, no exception)."""
    s = load_scenario("junction_solo").replace(
        mode="pt", planning__sigma_dynamics=sigma, planning__sigma_inter_robot=sigma,
        planning__sigma_obstacle=sigma, tracking__sigma_tracking=sigma,
    )
    runner = ScenarioRunner(s)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        rec = runner.run(steps=5)
    assert runner.outcome == "completed" and np.isfinite(rec.positions[-1]).all()


# -- docs -----------------------------------------------------------------------------------
def test_the_docs_parameter_tables_are_the_metadata():
    text = DOCS.read_text("utf-8")
    for section in SECTIONS:
        label = section or "top level"
        begin = f"<!-- parameters: {label} -->\n"
        assert begin in text, begin
        table = text.split(begin, 1)[1].split("\n<!-- end -->", 1)[0]
        assert table.strip() == parameter_table(section), (
            f"docs/scenarios.md's {label} table is stale: paste "
            f"gbp_gtsam.scenarios.config.params.parameter_table({section!r})"
        )
