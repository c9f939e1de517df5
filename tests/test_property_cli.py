"""Property-based test of ``gbp-gtsam run`` over the parameter table (issue 25).

Hypothesis draws ``--set`` values and whole scenario files from the parameters' own metadata
(:data:`gbp_gtsam.scenarios.config.params.SECTIONS`: kind, range, choices), valid values and
invalid ones (out of range, on an open bound, NaN/inf, of another type, a word not among the
choices), plus hostile sizes the single-key ranges accept (1e9, 1e300). It runs the CLI
in-process (a few runs through a real subprocess) with two robots at most and two timesteps,
and asserts:

* the exit code is 0, 2, 3 or 4, never a traceback (an exception escaping ``main``);
* every refusal (exit 2) is one ``gbp-gtsam: error:`` paragraph naming a key: one of the
  invalid keys drawn when there is one, else some key of the table (a combination);
* a refusal writes no results; every accepted run writes a complete folder (its
  ``run_complete.json`` and every file it lists, metrics.json, trajectories.csv, paths.json,
  view_data.json, view.html).

The default profile (derandomized: the same examples on every machine) runs in about a
minute; ``-m slow`` runs a bigger one.
"""

from __future__ import annotations

import contextlib
import dataclasses
import io
import json
import math
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Any

import pytest
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

from gbp_gtsam.cli import main
from gbp_gtsam.scenarios.config.params import SECTIONS

FAST = settings(max_examples=30, deadline=None, derandomize=True, database=None,
                suppress_health_check=[HealthCheck.too_slow])
BIG = settings(max_examples=400, deadline=None, derandomize=True, database=None,
               suppress_health_check=[HealthCheck.too_slow])

#: valid values kept cheap to run (two timesteps of at most four robots)
CHEAP = {
    "robots.count": (1, 4), "planning.internal_iterations": (0, 12),
    "planning.external_iterations": (0, 12), "planning.horizon": (0.5, 8.0),
    "duration": (0.05, 30.0), "robots.radius": (0.2, 4.0), "robots.v_target": (0.2, 20.0),
    "robots.circle_radius": (1.0, 45.0), "rrtstar.iterations": (1, 200),
    "rrtstar.check_spacing": (0.5, 10.0), "rrtstar.step": (0.5, 20.0),
    "map.resolution": (0.2, 2.0), "robots.arrive_variable": (0, 4),
    "tracking.tracking_delay": (0, 30), "planning.dt": (0.01, 1.0), "seed": (0, 2**32),
}
#: keys whose every valid value runs the same in two steps (no work grows with them)
UNBOUNDED_OK = ("planning.r_comms", "planning.guard_margin", "robots.spawn_rate",
                "planning.horizon_leash", "tracking.s_v", "tracking.d_a", "tracking.r_switch",
                "tracking.waypoint_threshold", "robots.arrive_tol", "planning.obstacle_distance",
                "planning.guard_speed_factor", "rrtstar.margin")
SKIP = {"planning.factors", "robots.streams"}  # lists of tables (test_factors.py, test_streams.py)
RESULTS = ("metrics.json", "trajectories.csv", "paths.json", "view_data.json", "view.html",
           "run_complete.json")


@dataclasses.dataclass(frozen=True)
class Param:
    key: str  # "planning.horizon", or "seed" at the top level
    field: dataclasses.Field[Any]


PARAMS = [
    Param(f"{s}.{f.name}" if s else f.name, f)
    for s, cls in SECTIONS.items()
    for f in dataclasses.fields(cls)
    if (f"{s}.{f.name}" if s else f.name) not in SKIP
]
KEYS = [p.key for p in PARAMS]


def _valid(p: Param) -> st.SearchStrategy[Any]:
    m, kind = p.field.metadata, p.field.metadata["kind"]
    if m["choices"]:
        return st.sampled_from(m["choices"])
    if kind is bool:
        return st.booleans()
    if kind is str:
        return st.text(max_size=12)
    if kind is tuple:
        pt = st.tuples(st.floats(-45, 45), st.floats(-45, 45)).map(list)
        return st.lists(pt, min_size=1, max_size=3)
    lo, hi = m["lo"], m["hi"]
    if p.key in CHEAP:
        lo, hi = CHEAP[p.key]
    elif p.key not in UNBOUNDED_OK and hi is None:
        hi = (lo or 0.0) + 100.0
    if kind is int:
        return st.integers(int(lo or 0) + bool(m["open_lo"]), int(hi if hi is not None else 10**6))
    lo = 0.0 if lo is None else lo
    if lo > 0 and hi is not None and hi / lo > 1e6:  # a σ in [1e-20, 1e20]: log-uniform
        return st.floats(math.log10(lo), math.log10(hi)).map(lambda e: 10.0**e)
    return st.floats(lo, hi if hi is not None else 1e300,
                     exclude_min=m["open_lo"] and lo == m["lo"], exclude_max=bool(m["open_hi"]),
                     allow_nan=False, allow_infinity=False)


def _invalid(p: Param) -> st.SearchStrategy[Any]:
    m, kind = p.field.metadata, p.field.metadata["kind"]
    wrong_type = st.sampled_from(["abc", [1, 2], {"a": 1}] + ([True] if kind is not bool else [3]))
    if m["choices"]:
        return st.one_of(st.text(min_size=1, max_size=8).filter(lambda t: t not in m["choices"]),
                         st.just(1))
    if kind is bool:
        return st.sampled_from([1, "yes", 0.0])
    if kind is str:
        return st.sampled_from([1, 2.5, [1], True])
    if kind is tuple:
        return st.sampled_from([3, [[1.0, "a"]], [[True, 1.0]], [[1.0, 2.0, 3.0]], ["xy"]])
    bad: list[st.SearchStrategy[Any]] = [wrong_type, st.sampled_from([math.nan, math.inf,
                                                                     -math.inf])]
    if m["lo"] is not None:
        lo = m["lo"]
        bad.append(st.floats(lo - 1e6, lo, exclude_max=not m["open_lo"]).filter(
            lambda x: x < lo or (m["open_lo"] and x == lo)))
    if m["hi"] is not None:
        hi = m["hi"]
        bad.append(st.floats(hi, hi + 1e6, exclude_min=not m["open_hi"]).filter(
            lambda x: x > hi or (m["open_hi"] and x == hi)))
    if kind is int:
        bad.append(st.sampled_from([2.5, 1e3 + 0.5]))
    return st.one_of(bad)


def _hostile(p: Param) -> st.SearchStrategy[Any]:
    """Sizes a single key's range accepts but no run can do: refused by config/limits.py."""
    m = p.field.metadata
    if m["kind"] not in (int, float) or m["choices"] or m["hi"] is not None:
        return _valid(p)
    if p.key in UNBOUNDED_OK:
        return st.sampled_from([1e9, 1e300])
    if p.key in ("planning.horizon", "duration"):
        return st.sampled_from([1e9, 1e300])
    if p.key == "rrtstar.check_spacing":
        return st.sampled_from([1e-9, 1e-300])
    return _valid(p)


@st.composite
def draws(draw: st.DrawFn, n: int = 3) -> list[tuple[Param, Any, bool]]:
    """1..n (param, value, valid) draws over distinct keys."""
    ps = draw(st.lists(st.sampled_from(PARAMS), min_size=1, max_size=n, unique_by=lambda p: p.key))
    out = []
    for p in ps:
        how = draw(st.sampled_from(["valid", "valid", "invalid", "hostile"]))
        value = draw(_invalid(p) if how == "invalid" else _hostile(p) if how == "hostile"
                     else _valid(p))
        out.append((p, value, how != "invalid"))
    return out


def toml_value(v: Any) -> str:
    """``v`` as a TOML value (inf and nan as TOML writes them)."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        return ("inf" if v > 0 else "-inf") if math.isinf(v) else repr(v)
    if isinstance(v, str):  # a basic string: control characters escaped, the rest as is
        return '"' + "".join(
            f"\\u{ord(c):04x}" if ord(c) < 0x20 or ord(c) == 0x7F or c in '"\\' else c
            for c in v
        ) + '"'

    if isinstance(v, list):
        return "[" + ", ".join(toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{k} = {toml_value(x)}" for k, x in v.items()) + "}"
    raise TypeError(v)


def run_cli(args: list[str]) -> tuple[int, str]:
    """``main(args)`` in-process: its exit code and stderr (an escaping exception fails)."""
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        try:
            code = main(args)
        except SystemExit as exc:  # argparse's own refusals
            code = int(exc.code or 0)
    return code, err.getvalue()


def check_outcome(code: int, err: str, out: Path, drawn: list[tuple[Param, Any, bool]]) -> None:
    event(f"exit {code}")  # (pytest --hypothesis-show-statistics: how the draws ended)
    assert code in (0, 2, 3, 4), (code, err)
    assert "Traceback" not in err, err
    if code == 2:
        paragraph = err.strip()
        assert paragraph.startswith(("gbp-gtsam: error:", "usage:")), err
        invalid = [p.key for p, _, ok in drawn if not ok]
        names = invalid or KEYS
        leaf = [k.split(".")[-1] for k in names]
        assert any(k in err for k in names + leaf), (invalid, err)
        assert not (out / "metrics.json").exists() and not (out / "run_complete.json").exists()
        return
    assert not any(not ok for _, _, ok in drawn), ("an invalid value was accepted", drawn)
    marker = json.loads((out / "run_complete.json").read_text())
    for name in [*RESULTS, *marker["files"]]:
        assert (out / name).is_file() and (out / name).stat().st_size > 0, name


BASE = ["--set", "robots.count=2", "--steps", "2", "--no-progress", "--no-gif"]


@FAST
@given(drawn=draws())
def test_set_values_from_the_parameter_table(drawn):
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "out"
        sets = [x for p, v, _ in drawn for x in ("--set", f"{p.key}={toml_value(v)}")]
        code, err = run_cli(["run", "circle", *BASE, *sets, "--out", str(out)])
        check_outcome(code, err, out, drawn)


MAPS = st.sampled_from([
    {"bounds": [-50.0, 50.0, -50.0, 50.0]},
    {"bounds": [-50.0, 50.0, -50.0, 50.0], "walled": True,
     "boxes": [[-5.0, 5.0, -5.0, 5.0]]},
    {"bounds": [-50.0, 50.0, -50.0, 50.0], "polygons": [[[-4.0, 8.0], [4.0, 8.0], [0.0, 14.0]]]},
    {"bounds": [-1e308, 1e308, -1e308, 1e308]},  # hostile: refused by the coordinate limit
    {"bounds": [50.0, -50.0, -50.0, 50.0]},  # invalid: xmin > xmax
    {"tiles": {"grid": ["┼" * 200] * 200, "tile_size": 10.0, "corridor_width": 0.5}},
])


@st.composite
def scenario_files(draw: st.DrawFn) -> tuple[str, list[tuple[Param, Any, bool]]]:
    """A scenario file's text with a few drawn keys, and the draws."""
    drawn = draw(draws(n=4))
    geometry = draw(MAPS)
    tables: dict[str, dict[str, Any]] = {"": {}, "map": dict(geometry), "robots": {"count": 2}}
    for p, v, _ in drawn:
        section, _, name = p.key.rpartition(".")
        tables.setdefault(section, {})[name] = v
    lines = [f"{k} = {toml_value(v)}" for k, v in tables.pop("").items()]
    for section, body in tables.items():
        lines.append(f"[{section}]")
        lines += [f"{k} = {toml_value(v)}" for k, v in body.items()]
    hostile_map = geometry.get("bounds", [0])[0] == -1e308 or "tiles" in geometry
    bad_map = geometry.get("bounds", [0, 1])[0] > geometry.get("bounds", [0, 1])[1]
    if hostile_map or bad_map:
        drawn = [*drawn, (Param("map.bounds" if not hostile_map or "bounds" in geometry
                                else "tiles.grid", dataclasses.field()), None, False)]
    return "\n".join(lines) + "\n", drawn


@FAST
@given(case=scenario_files())
def test_scenario_files_from_the_parameter_table(case):
    text, drawn = case
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "drawn.toml"
        path.write_text(text, encoding="utf-8")
        out = Path(tmp) / "out"
        code, err = run_cli(["run", str(path), "--steps", "2", "--no-progress", "--no-gif",
                             "--out", str(out)])
        check_outcome(code, err, out, drawn)
        if code == 2:
            assert str(path) in err or err.startswith("usage:"), err  # the file is named


@settings(max_examples=3, deadline=None, derandomize=True, database=None)
@given(drawn=draws(n=2))
def test_the_shell_command_never_prints_a_traceback(drawn):
    """Three of the same draws through a real process (python -m gbp_gtsam)."""
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "out"
        sets = [x for p, v, _ in drawn for x in ("--set", f"{p.key}={toml_value(v)}")]
        res = subprocess.run(
            [sys.executable, "-m", "gbp_gtsam", "run", "circle", *BASE, *sets, "--out",
             str(out)],
            capture_output=True, text=True, timeout=300, env={**__import__("os").environ,
                                                             "MPLBACKEND": "Agg"},
        )
        check_outcome(res.returncode, res.stderr, out, drawn)


@pytest.mark.slow
@BIG
@given(drawn=draws(n=4))
def test_set_values_bigger_profile(drawn):
    test_set_values_from_the_parameter_table.hypothesis.inner_test(drawn)  # type: ignore[attr-defined]


@pytest.mark.slow
@BIG
@given(case=scenario_files())
def test_scenario_files_bigger_profile(case):
    test_scenario_files_from_the_parameter_table.hypothesis.inner_test(case)  # type: ignore[attr-defined]
