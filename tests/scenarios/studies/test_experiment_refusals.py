"""``gbp-gtsam experiment`` refuses bad options up front (issue 25): exit 2, one error naming
the option (or the case and key), before a case runs or a folder is made; as ``run`` does.
"""

from __future__ import annotations

import pytest

from gbp_gtsam import cli
from gbp_gtsam.scenarios.config.errors import ScenarioError
from gbp_gtsam.scenarios.studies import EXPERIMENTS
from gbp_gtsam.scenarios.studies.cases import check_cases
from gbp_gtsam.scenarios.studies.experiments import MAX_CASES
from gbp_gtsam.scenarios.studies.sweep import Case


def _refused(capsys, *args: str) -> str:
    code = cli.main(["experiment", *args, "--no-progress", "--executor", "serial"])
    err = capsys.readouterr().err.strip()
    assert code == cli.EXIT_BAD_INPUT, err
    assert err.startswith("gbp-gtsam: error: ") and "Traceback" not in err, err
    assert len(err.splitlines()) == 1, err
    return err


def test_out_naming_a_file_is_refused_and_the_file_kept(tmp_path, capsys):
    f = tmp_path / "notes.txt"
    f.write_text("mine")
    err = _refused(capsys, "junction-flow", "--out", str(f), "--seeds", "1")
    assert f"results folder {f}: is an existing file" in err
    assert f.read_text() == "mine"


def test_out_that_cannot_be_created_is_refused(tmp_path, capsys):
    f = tmp_path / "notes.txt"
    f.write_text("mine")
    err = _refused(capsys, "junction-flow", "--out", str(f / "sub"), "--seeds", "1")
    assert "cannot be created" in err


@pytest.mark.parametrize("value", ["inf", "-inf", "nan", "0", "-1"])
def test_duration_must_be_finite_and_positive(tmp_path, capsys, value):
    out = tmp_path / "o"
    err = _refused(capsys, "comms-failure", "--out", str(out), f"--duration={value}")
    assert f"--duration = {float(value)!r}" in err and "finite number > 0" in err
    assert not out.exists()


def test_robots_beyond_the_range_is_refused_before_any_case_runs(tmp_path, capsys):
    out = tmp_path / "o"
    err = _refused(capsys, "table1", "--out", str(out), "--robots", "100001")
    assert "robots.count = 100001: expected an integer in [1, 100000]" in err
    assert "case table1-" in err
    assert not out.exists()  # (it ran all 16 cases to failure and exited 1)


def test_a_hundred_million_seeds_are_refused_from_an_estimate(tmp_path, capsys):
    out = tmp_path / "o"
    err = _refused(capsys, "table1", "--out", str(out), "--seeds", "100000000")
    per_seed = len(EXPERIMENTS["table1"].cases(seeds=1))
    assert f"{per_seed * 100_000_000:,} cases ({per_seed} settings x 100000000 seeds)" in err
    assert f"at most {MAX_CASES:,}" in err and f"{MAX_CASES // per_seed:,} seeds" in err
    assert not out.exists()


@pytest.mark.parametrize("name", sorted(EXPERIMENTS))
def test_the_estimate_is_the_count_built(name):
    """The refusal's estimate (fixed cases + per-seed cases x seeds, from one and two seeds)
    is the count built, here for 3 and 7 seeds; at the limit it refuses one seed more."""
    from gbp_gtsam.scenarios.studies.experiments import _check_count

    exp = EXPERIMENTS[name]
    one, two = len(exp.cases(seeds=1)), len(exp.cases(seeds=2))
    for seeds in (3, 7):
        assert len(exp.cases(seeds=seeds)) == (one - (two - one)) + (two - one) * seeds
    most = (MAX_CASES - (2 * one - two)) // (two - one)
    _check_count(exp, most, None, False)
    with pytest.raises(ValueError, match="MAX_CASES"):
        _check_count(exp, most + 1, None, False)


def test_check_cases_names_the_case_and_key_and_passes_the_shipped_ones():
    good = Case("ok", {"scenario": "circle", "robots__count": 2}, 0)
    check_cases([good])
    bad = Case("bad-case", {"scenario": "circle", "planning__horizon": 1e9}, 0)
    with pytest.raises(ScenarioError, match=r"case bad-case: circle\.toml: planning\.horizon"):
        check_cases([good, bad])
    for exp in EXPERIMENTS.values():  # every shipped setting is valid
        check_cases(exp.cases())


@pytest.mark.parametrize(
    ("item", "expected"),
    [
        ("planning.comms_failure=0.5", "--set planning.comms_failure: experiment "
         "'comms-failure' sets planning.comms_failure itself in its cases"),
        ("robots.count=3", "--set robots.count: experiment 'comms-failure' sets robots.count"),
        ("mode=pt", "--set mode: experiment 'comms-failure' sets mode itself"),
        ("seed=3", "--set seed: an experiment's runs take their seeds from the sweep"),
        ("planning.horizn=2", "planning.horizn"),
        ("planning.horizon=-1", "planning.horizon = -1"),
        ("planning.horizon", "expected SECTION.KEY=VALUE"),
    ],
)
def test_experiment_set_is_refused_before_any_case_runs(tmp_path, capsys, item, expected):
    out = tmp_path / "o"
    err = _refused(capsys, "comms-failure", "--out", str(out), "--set", item)
    assert expected in err, err
    assert not out.exists()


@pytest.mark.parametrize("name", sorted(EXPERIMENTS))
@pytest.mark.parametrize(
    ("kw", "value"),
    [
        ("seeds", 0),
        ("seeds", -1),
        ("seeds", 10**9),
        ("seeds", True),
        ("seeds", 2.5),
        ("robots", 0),
        ("robots", -5),
        ("robots", 1.5),
    ],
)
def test_a_study_s_cases_refuse_a_count_that_is_not_one(name, kw, value):
    # From Python as from the CLI: 0 is not read as "the default" and a huge seed count is
    # refused before billions of cases are built (it used to run range(10**9)).
    exp = EXPERIMENTS[name]
    expected = rf"{exp.name}: {kw} = {value!r}: expected an integer >= 1"
    with pytest.raises(ValueError, match=expected):
        exp.cases(**{kw: value})


@pytest.mark.parametrize("name", sorted(EXPERIMENTS))
def test_a_study_s_cases_take_the_default_for_none_and_scale_with_seeds(name):
    exp = EXPERIMENTS[name]
    assert exp.cases(seeds=None) == exp.cases()
    one, two = len(exp.cases(seeds=1)), len(exp.cases(seeds=2))
    assert two > one >= 1
