"""``[[planning.factors]]``: a user's factor kind named in a scenario file, validated before a
run (``gbp_gtsam.scenarios.config.factors``).

The kinds live in a module written to a temporary folder, i.e. outside the package and not on
the Python path until a test puts it there: the file alone must never make it importable.
"""

from __future__ import annotations

import textwrap

import numpy as np
import pytest
from support.user_kinds import Spacing, StepSmoothing

from gbp_gtsam.scenarios.config.errors import ScenarioError
from gbp_gtsam.scenarios.config.factors import PLACEMENTS, PlanningFactor
from gbp_gtsam.scenarios.config.scenario import load_scenario

USER_MODULE = '''
from dataclasses import dataclass, field
from typing import ClassVar
import numpy as np
from gbp_gtsam.factors import FactorKind

IMPORTED = True

@dataclass(frozen=True)
class Cap(FactorKind):
    sigma: float = 0.1
    name: ClassVar[str] = "cap"
    param_shapes: ClassVar[dict] = {"v_max": ()}
    dims = (4,)
    residual_dim = 1

    def __post_init__(self):
        if not self.sigma > 0:
            raise ValueError(f"sigma = {self.sigma}: expected > 0")

    def residual(self, xs, params):
        return np.maximum(0.0, np.linalg.norm(xs[0][:, 2:], axis=1) - params["v_max"])[:, None]

    def information(self, params, batch):
        return np.full((batch, 1, 1), self.sigma**-2)

@dataclass(frozen=True)
class Planar(Cap):
    name: ClassVar[str] = "planar"
    dims = (2,)

@dataclass(frozen=True)
class Raises(Cap):
    name: ClassVar[str] = "raises"
    def residual(self, xs, params):
        raise RuntimeError("my bug")

@dataclass(frozen=True)
class Unhashable(Cap):
    name: ClassVar[str] = "unhashable"
    table: list = field(default_factory=list)

class NotAKind:
    pass
'''


@pytest.fixture
def user_module(tmp_path, monkeypatch):
    """``user_factors_mod`` in a folder of its own, put on the path (as --import-path does)."""
    folder = tmp_path / "mine"
    folder.mkdir()
    (folder / "user_factors_mod.py").write_text(USER_MODULE, encoding="utf-8")
    (folder / "broken_mod.py").write_text("raise ImportError('half-written')\n", encoding="utf-8")
    monkeypatch.syspath_prepend(str(folder))
    return folder


def _table(**changes):
    table = {"kind": "user_factors_mod:Cap", "on": "interior", "options": {"sigma": 0.05},
             "params": {"v_max": 3.0}}
    return {k: v for k, v in {**table, **changes}.items() if v is not None}


def _scenario_file(folder, tables):
    text = (
        'name = "mine"\nduration = 5.0\n[map]\nname = "empty"\nbounds = [-40.0, 40.0, -40.0, '
        '40.0]\n[robots]\ncount = 2\nlayout = "circle"\n'
    )
    for t in tables:
        text += "[[planning.factors]]\n" + "".join(
            f"{k} = {_toml(v)}\n" for k, v in t.items()
        )
    path = folder / "mine.toml"
    path.write_text(text, encoding="utf-8")
    return path


def _toml(v):
    if isinstance(v, str):
        return f'"{v}"'
    if isinstance(v, dict):
        return "{ " + ", ".join(f"{k} = {_toml(x)}" for k, x in v.items()) + " }"
    if isinstance(v, list):
        return "[" + ", ".join(_toml(x) for x in v) + "]"
    return repr(v)


def test_a_factor_table_loads_the_users_kind_with_its_options_and_params(user_module):
    path = _scenario_file(user_module, [_table()])
    (factor,) = load_scenario(path).planning.factors
    assert type(factor.kind).__module__ == "user_factors_mod"
    assert factor.kind.sigma == 0.05 and factor.on == "interior" and factor.name == "cap"
    assert factor.params == {"v_max": 3.0}
    assert factor.to_dict() == {"kind": "user_factors_mod:Cap", "on": "interior",
                                "name": "cap", "options": {"sigma": 0.05},
                                "params": {"v_max": 3.0}}


def test_a_factor_round_trips_through_its_plain_form(user_module):
    """What metrics.json's config block holds is a table the file format reads back."""
    sc = load_scenario(_scenario_file(user_module, [_table(), _table(name="cap_last", on="last")]))
    for i, f in enumerate(sc.planning.factors):
        again = PlanningFactor.coerce(f.to_dict(), f"planning.factors[{i}]")
        assert again == f and again.to_dict() == f.to_dict()
    assert sc.to_dict()["planning"]["factors"] == [f.to_dict() for f in sc.planning.factors]


def test_a_module_not_on_the_path_is_not_imported_from_the_files_folder(tmp_path):
    """The file's own folder is never added: the module next to it stays unloaded."""
    (tmp_path / "next_to_it.py").write_text("raise SystemExit('must not run')\n", "utf-8")
    path = _scenario_file(tmp_path, [_table(kind="next_to_it:Cap")])
    with pytest.raises(ScenarioError, match=r"planning\.factors\[0\]\.kind = 'next_to_it:Cap': "
                       r"no module named 'next_to_it'.*--import-path"):
        load_scenario(path)


@pytest.mark.parametrize(
    ("table", "pattern"),
    [
        (_table(kind="user_factors_mod"),
         r"\.kind = 'user_factors_mod': expected \"module:Class\""),
        (_table(kind="user_factors_mod:Nope"), r"module 'user_factors_mod' has no 'Nope'"),
        (_table(kind="user_factors_mod:NotAKind"), r"NotAKind is not a subclass of .*FactorKind"),
        (_table(kind="user_factors_mod:IMPORTED"), r"IMPORTED is not a subclass"),
        (_table(kind="broken_mod:Cap"), r"importing 'broken_mod' raised ImportError: half-written"),
        (_table(on="middle"),
         r"\.on = 'middle': expected one of all, interior, last, steps, pairs"),
        (_table(on=None), r"\.on: missing"),
        (_table(kind=None), r"\.kind: missing"),
        (_table(options={"sigma": -1.0}), r"\.options = \{'sigma': -1.0\}: Cap\(\.\.\.\) raised "
         r"ValueError: sigma = -1.0: expected > 0"),
        (_table(options={"sigmaa": 1.0}), r"\.options = .*unexpected keyword argument 'sigmaa'"),
        (_table(params={"vmax": 3.0}), r"params = \{'vmax': 3.0\}: .*v_max"),
        (_table(params={}), r"params = \{\}: .*v_max"),
        (_table(params={"v_max": [1.0, 2.0]}), r"params = .*v_max.*shape"),
        (_table(kind="user_factors_mod:Planar"), r"slots are \(2,\).*dims = \(4,\)"),
        (_table(on="steps"), r"on = 'steps' needs 2 slot\(s\).*dims = \(4, 4\)"),
        (_table(kind="user_factors_mod:Raises"), r"trial linearisation .* raised RuntimeError: "
         r"my bug"),
        (_table(kind="user_factors_mod:Unhashable"), r"not hashable.*frozen=True"),
        (_table(name="tracking"), r"name = 'tracking': the planner's own factor group"),
        (_table(colour="red"), r"\.colour: unknown key"),
        (_table(params=3.0), r"\.params = 3.0: expected a table"),
    ],
)
def test_a_bad_factor_table_is_refused_before_the_run_naming_the_key(user_module, table,
                                                                       pattern):
    path = _scenario_file(user_module, [table])
    with pytest.raises(ScenarioError, match=pattern) as info:
        load_scenario(path)
    assert str(info.value).startswith(f"{path}: planning.factors")


def test_two_factors_need_distinct_names(user_module):
    path = _scenario_file(user_module, [_table(), _table(on="last")])
    dup = r"planning\.factors\[1\]\.name = 'cap': planning\.factors\[0\] has this name"
    with pytest.raises(ScenarioError, match=dup):
        load_scenario(path)
    sc = load_scenario(_scenario_file(user_module, [_table(), _table(on="last", name="cap2")]))
    assert [f.name for f in sc.planning.factors] == ["cap", "cap2"]


def test_from_python_the_same_checks_apply():
    with pytest.raises(ScenarioError, match="expected an instance of a gbp_gtsam.factors"):
        PlanningFactor("support.user_kinds:Spacing", on="pairs")
    with pytest.raises(ScenarioError, match="on = 'all' needs 1 slot"):
        PlanningFactor(StepSmoothing(), on="all")
    with pytest.raises(ScenarioError, match=r"params = \{\}: .*'d'"):
        PlanningFactor(Spacing(), on="pairs")
    ok = PlanningFactor(Spacing(), on="pairs", params={"d": np.float64(4.0)})
    assert ok.to_dict()["kind"] == "support.user_kinds:Spacing"
    assert ok.to_dict()["options"] == {"sigma": 5.0} and ok.to_dict()["params"] == {"d": 4.0}


def test_every_placement_is_documented():
    assert set(PLACEMENTS) == {"all", "interior", "last", "steps", "pairs"}
    assert all(PLACEMENTS.values())


def test_a_scenario_replaced_with_factors_validates_them(user_module):
    sc = load_scenario("junction").replace(robots__count=2)
    with pytest.raises(ScenarioError, match=r"planning\.factors\[0\]\.on = 'anywhere'"):
        sc.replace(planning__factors=[_table(on="anywhere")])
    got = sc.replace(planning__factors=[_table()])
    assert got.planning.factors[0].kind.sigma == 0.05
    text = textwrap.dedent(str(got.to_dict()["planning"]["factors"]))
    assert "user_factors_mod:Cap" in text
