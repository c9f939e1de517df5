"""The paper's experiments as data: sweeps of plain-data cases run by ``run_sweep``.

Each experiment is a small frozen dataclass listing its axes and defaults (change a field
with :func:`dataclasses.replace` to run a variant); its :meth:`cases` builds the
:class:`~gbp_gtsam.scenarios.studies.sweep.Case` list, :func:`run_case` runs one case in any
worker, and
its :meth:`report` writes the CSV / Markdown / PNG files from the records::

    from gbp_gtsam.scenarios.studies import experiments
    exp = experiments.EXPERIMENTS["comms-failure"]
    paths = experiments.run_experiment(exp, "out/comms", seeds=2, executor="serial")

Case params (all plain data):

* ``scenario``: a shipped scenario name or a path to a TOML file;
* run options ``solver`` (``"gbp"`` | ``"lm"``), ``steps`` (int or None), ``record_gap``;
* ``tags``: labels for the reports only (modality, axis, ...), never passed on;
* every other key is an override for :meth:`Scenario.replace
  <gbp_gtsam.scenarios.config.scenario.Scenario.replace>` (``mode``, ``planner``, ``duration``,
  ``robots__count``, ``planning__comms_failure``, ...). The scenario's seed is ``case.seed``.
"""

from __future__ import annotations

import csv
import dataclasses
import io
import math
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np

from gbp_gtsam.scenarios.studies.sweep import Case, run_sweep

__all__ = [
    "EXPERIMENTS",
    "PAPER_TABLE1",
    "CommsFailure",
    "DistributedVsCentralised",
    "JunctionFlow",
    "Table1",
    "run_case",
    "run_experiment",
    "table1_rows",
    "table1_markdown",
]

#: Case params that are run options, not scenario overrides.
RUN_KEYS = ("scenario", "solver", "steps", "record_gap", "tags", "frozen")

#: Scalar metrics a case returns (plus the per-robot PPD lists and the gaps, for reports).
SCALAR_METRICS = (
    "robots",
    "robots_arrived",
    "robots_not_spawned",
    "steps",
    "simulated_s",
    "wall_time_s",
    "inter_robot_collisions",
    "environment_collisions",
    "wall_crossings",
    "max_speed",
    "robots_flagged",
    "ppd_rmse",
    "ppd_magics",
    "ppd_rmse_mean",
    "ppd_rmse_std",
    "ppd_magics_mean",
    "ppd_magics_std",
    "makespan",
    "mean_squared_jerk_mean",
    "mean_squared_jerk_std",
    "gap_max",
)


def run_case(case: Case) -> dict[str, Any]:
    """Run one experiment case (top level, so any worker can import it).

    Loads ``case.params["scenario"]``, applies the overrides (see the module docstring),
    seeds the scenario from ``case.seed``, runs
    :func:`~gbp_gtsam.scenarios.runs.runner.run_scenario`
    without plots or progress and returns the scalar metrics, the per-robot PPD values
    (``ppd_rmse_per_robot``, ``ppd_magics_per_robot``) and, if recorded, ``gaps`` (per
    timestep) with their ``gap_mean``.
    """
    from gbp_gtsam.scenarios.config.scenario import load_scenario
    from gbp_gtsam.scenarios.runs.runner import run_scenario

    p = dict(case.params)
    overrides = {k: v for k, v in p.items() if k not in RUN_KEYS}
    scenario = load_scenario(p["scenario"]).replace(seed=case.seed, **overrides)
    if p.get("frozen"):
        return _frozen_case(scenario, p["frozen"])
    m = run_scenario(
        scenario,
        None,
        solver=p.get("solver", "gbp"),
        steps=p.get("steps"),
        record_gap=bool(p.get("record_gap", False)),
        progress=False,
        plots=False,
    )
    out = {k: m.get(k) for k in SCALAR_METRICS}
    if m["outcome"] != "completed" or m["robots_flagged"]:
        # ran, but a robot's state was not physical: recorded, never averaged in
        out["flagged"] = {
            "outcome": m["outcome"],
            "robots": [s["rid"] for s in m["robot_status"] if set(s["flags"]) - {"not_arrived"}],
            "flags": m["flags"],
            "error": m["error"],
        }
    steps = max(int(m.get("steps") or 0), 1)
    out["wall_time_per_step_s"] = m["wall_time_s"] / steps
    if m.get("flow") is not None:
        out["flow"] = m["flow"]
    if m.get("reasons") is not None:  # why robots did not arrive (docs/scenarios.md)
        out["reasons"] = {k: n for k, n in m["reasons"].items() if n}
    out["ppd_rmse_per_robot"] = list(m.get("ppd_rmse_per_robot") or [])
    out["ppd_magics_per_robot"] = list(m.get("ppd_magics_per_robot") or [])
    out["mean_squared_jerk_per_robot"] = list(m.get("mean_squared_jerk_per_robot") or [])
    gaps = m.get("gaps")
    if gaps:
        out["gaps"] = [float(g) for g in gaps]
        out["gaps_velocity"] = [float(g) for g in m.get("gaps_velocity") or []]
        out["gap_mean"] = float(np.mean(gaps))
        out["gap_velocity_mean"] = float(np.mean(out["gaps_velocity"] or [math.nan]))
        out["gap_final"] = float(gaps[-1])
    return out


def _frozen_case(scenario: Any, spec: Mapping[str, Any]) -> dict[str, Any]:
    """A frozen-state case: run ``spec["state_steps"]`` timesteps, then GBP at that state
    for ``spec["iterations"]`` with ``spec["settings"]`` against the joint optimum
    (:func:`~gbp_gtsam.scenarios.studies.frozen.run_frozen`)."""
    from gbp_gtsam.scenarios.runs.runner import ScenarioRunner
    from gbp_gtsam.scenarios.studies.frozen import run_frozen

    runner = ScenarioRunner(scenario)
    runner.start()
    for _ in range(int(spec["state_steps"])):
        runner.step()
    sim = runner.sim
    pos = np.stack([r.state[:2] for r in sim.robots])
    near = np.linalg.norm(pos[:, None] - pos[None], axis=2) < sim.cfg.planning.r_comms
    run = run_frozen(sim, int(spec["iterations"]), **dict(spec.get("settings") or {}))
    return {
        "robots": len(sim.robots),
        "linked_pairs": int((near.sum() - len(sim.robots)) // 2),
        "time_s": round(sim.time, 9),
        "position_gap": [float(g) for g in run.position_gap],
        "velocity_gap": [float(g) for g in run.velocity_gap],
        "final_gap": run.final_gap,
    }


# ----------------------------------------------------------------------------- helpers


def _num(x: Any) -> float:
    """A float, NaN for None."""
    return math.nan if x is None else float(x)


def _write_csv(path: Path, rows: Sequence[Mapping[str, Any]]) -> Path:
    cols: dict[str, None] = {}
    for r in rows:
        cols.update(dict.fromkeys(r))
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=list(cols), restval="", lineterminator="\n")
    w.writeheader()
    for r in rows:
        w.writerow({k: ("" if _isnan(v) else v) for k, v in r.items()})
    path.write_text(buf.getvalue(), encoding="utf-8")
    return path


def _isnan(v: Any) -> bool:
    return isinstance(v, float) and math.isnan(v)


def _is_ok(record: Mapping[str, Any]) -> bool:
    """A case that ran and was not flagged, with its result."""
    return record.get("status") == "ok" and record.get("result") is not None


def _ok(records: Sequence[Mapping[str, Any]]) -> list[Mapping[str, Any]]:
    return [r for r in records if _is_ok(r)]


def _mean_std(values: Sequence[float]) -> tuple[float, float]:
    """Mean and sample standard deviation (ddof 1, as magics' ``statistics.stdev``; NaN for
    fewer than two values)."""
    v = np.array([x for x in values if x is not None and not math.isnan(x)], float)
    if not len(v):
        return math.nan, math.nan
    return float(v.mean()), (float(v.std(ddof=1)) if len(v) > 1 else math.nan)


def _over_runs(values: Sequence[float]) -> tuple[float, float, float]:
    """Mean, sample std and the half-width of the 95 % confidence interval of the mean
    (Student's t with ``n - 1`` degrees of freedom) of per-run values; NaN where undefined."""
    from scipy.stats import t as student_t

    mean, sd = _mean_std(values)
    n = sum(x is not None and not math.isnan(x) for x in values)
    if n < 2:
        return mean, sd, math.nan
    return mean, sd, float(student_t.ppf(0.975, n - 1) * sd / math.sqrt(n))


def _seeds(n: int, paper: Sequence[int] | None = None) -> list[int]:
    """``n`` seeds: the paper's list first (if given), then 0, 1, 2, ... not yet used."""
    out = list(paper or [])[:n]
    k = 0
    while len(out) < n:
        if k not in out:
            out.append(k)
        k += 1
    return out


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


# ----------------------------------------------------------------------------- Table I

#: The paper's Table I: (modality, method, planner) -> (PPD mean, PPD std, inter-robot, env).
PAPER_TABLE1: dict[tuple[str, str, str], tuple[float, float, float, float]] = {
    ("solo", "WT", "RRT*"): (1.03, 0.11, 0.0, 0.0),
    ("solo", "PT", "RRT*"): (0.74, 0.08, 0.0, 0.0),
    ("collaborative", "WT", "RRT*"): (1.00, 0.23, 2.8, 0.0),
    ("collaborative", "PT", "RRT*"): (0.86, 0.25, 11.9, 0.0),
    ("collaborative", "WT", "SP"): (0.64, 0.11, 0.0, 0.0),
    ("collaborative", "PT", "SP"): (0.54, 0.10, 0.0, 0.0),
}

PLANNER_LABEL = {"rrtstar": "RRT*", "sp": "SP", "straight": "straight"}


@dataclass(frozen=True)
class Table1:
    """Table I: the complex environment, solo and collaborative, WT and PT, RRT* and SP.

    ``rows`` are ``(modality, mode, planner)``, mode ``wt``, ``pt`` or ``orca`` (the ORCA
    baseline on the same global paths, :mod:`~gbp_gtsam.scenarios.simulation.orca`); a solo row runs
    ``solo_scenario`` (one robot), a collaborative row ``collab_scenario`` with ``robots``
    robots (``--full``: ``full_robots[planner]`` with radius ``full_radius[planner]``, the
    paper's runs). PPD and jerk mean/std are over all robots of all seeds (per-robot
    values), collisions are per run.
    """

    name: str = "table1"
    solo_scenario: str = "complex_solo"
    collab_scenario: str = "complex"
    rows: tuple[tuple[str, str, str], ...] = (
        ("solo", "wt", "rrtstar"),
        ("solo", "pt", "rrtstar"),
        ("collaborative", "wt", "rrtstar"),
        ("collaborative", "pt", "rrtstar"),
        ("collaborative", "wt", "sp"),
        ("collaborative", "pt", "sp"),
        ("solo", "orca", "rrtstar"),
        ("collaborative", "orca", "rrtstar"),
        ("collaborative", "orca", "sp"),
    )
    seeds: int = 2
    robots: int = 4
    duration: float = 60.0
    full_seeds: int = 5
    #: the paper's collaborative RRT* seeds (reference notes), used first under ``--full``
    paper_seeds: tuple[int, ...] = (0, 31, 227, 252, 805)
    full_robots: tuple[tuple[str, int], ...] = (("rrtstar", 100), ("sp", 190))
    full_radius: tuple[tuple[str, float], ...] = (("rrtstar", 2.0), ("sp", 1.0))
    full_duration: float = 300.0
    #: collaborative robots per second (None: the scenario's)
    spawn_rate: float | None = None
    #: under ``--full``, per planner (unless ``spawn_rate`` is set): 190 SP robots at the
    #: scenario's 0.5 /s would need 380 s to be due, more than the 300 s run (39 of them
    #: never spawned), so they come at 1 /s, all due by 190 s; RRT*'s 100 at 0.5 /s are
    #: due by 200 s (the paper gives no rate)
    full_spawn_rate: tuple[tuple[str, float], ...] = (("sp", 1.0),)

    def cases(
        self, seeds: int | None = None, robots: int | None = None, full: bool = False
    ) -> list[Case]:
        n_seeds = seeds or (self.full_seeds if full else self.seeds)
        out = []
        for modality, mode, planner in self.rows:
            solo = modality == "solo"
            params: dict[str, Any] = {
                "scenario": self.solo_scenario if solo else self.collab_scenario,
                "mode": mode,
                "planner": planner,
                "duration": self.full_duration if full else self.duration,
                "tags": {"modality": modality},
            }
            if not solo:
                n = robots or (dict(self.full_robots)[planner] if full else self.robots)
                params["robots__count"] = n
                if full:
                    params["robots__radius"] = dict(self.full_radius)[planner]
                rate = self.spawn_rate
                if rate is None and full:
                    rate = dict(self.full_spawn_rate).get(planner)
                if rate is not None:
                    params["robots__spawn_rate"] = rate
            for s in _seeds(n_seeds, self.paper_seeds if full else None):
                out.append(Case(f"table1-{modality}-{mode}-{planner}-s{s}", params, s))
        return out

    def report(self, records: Sequence[Mapping[str, Any]], out_dir: Path) -> dict[str, Any]:
        rows = table1_rows(records)
        md = table1_markdown(rows)
        paths = {
            "csv": _write_csv(out_dir / "table1.csv", rows),
            "md": out_dir / "table1.md",
        }
        paths["md"].write_text(md, encoding="utf-8")
        return {"paths": paths, "text": md}


def table1_rows(records: Sequence[Mapping[str, Any]]) -> list[dict[str, Any]]:
    """Aggregate case records into Table I rows (paper order; rows without runs are left out).

    Each row: modality, method (WT/PT/ORCA), planner (RRT*/SP), runs, robots; ours for both
    PPD formulas and the mean squared jerk (m²/s⁶) (mean and std over every robot of every
    run), collisions per run (mean); the
    paper's numbers; and the PT-vs-WT change of the PPD mean in % for the same modality and
    planner (``(PT - WT) / WT · 100``; on the PT row, None on the WT row).
    """
    groups: dict[tuple[str, str, str], list[Mapping[str, Any]]] = {}
    flagged: dict[tuple[str, str, str], int] = {}
    for r in records:
        p = r["case"]["params"]
        key = (
            p.get("tags", {}).get("modality", "collaborative"),
            str(p.get("mode", "")).upper(),
            PLANNER_LABEL.get(p.get("planner", ""), p.get("planner", "")),
        )
        if _is_ok(r):
            groups.setdefault(key, []).append(r["result"])
        elif r.get("status") == "flagged":
            flagged[key] = flagged.get(key, 0) + 1
    rank = {m: i for i, m in enumerate(("solo", "collaborative", "WT", "PT", "ORCA"))}
    planners = list(dict.fromkeys(k[2] for k in PAPER_TABLE1))
    order = sorted(
        set(PAPER_TABLE1) | set(groups),
        key=lambda k: (
            rank.get(k[0], 9),
            planners.index(k[2]) if k[2] in planners else 9,
            k[2],
            rank.get(k[1], 9),
            k[1],
        ),
    )
    rows: list[dict[str, Any]] = []
    for key in order:
        if key not in groups:
            continue
        res = groups[key]
        rmse = [x for r in res for x in (r.get("ppd_rmse_per_robot") or [r.get("ppd_rmse")])]
        mag = [x for r in res for x in (r.get("ppd_magics_per_robot") or [r.get("ppd_magics")])]
        rm, rs = _mean_std([_num(x) for x in rmse])
        mm, ms = _mean_std([_num(x) for x in mag])
        jerk = [x for r in res for x in (r.get("mean_squared_jerk_per_robot") or [])]
        jm, js = _mean_std([_num(x) for x in jerk])
        paper = PAPER_TABLE1.get(key, (math.nan,) * 4)
        per_run = [  # each run's PPD mean over its robots
            _mean_std([_num(x) for x in (r.get("ppd_magics_per_robot") or [r.get("ppd_magics")])])
            for r in res
        ]
        pm, ps, pci = _over_runs([m for m, _ in per_run])
        im, isd, ici = _over_runs([_num(r["inter_robot_collisions"]) for r in res])
        rows.append(
            {
                "modality": key[0],
                "method": key[1],
                "planner": key[2],
                "runs": len(res),
                "runs_flagged": flagged.get(key, 0),
                "ppd_runs_mean": pm,
                "ppd_runs_std": ps,
                "ppd_runs_ci95": pci,
                "inter_robot_runs_std": isd,
                "inter_robot_ci95": ici,
                "robots": float(np.mean([_num(r.get("robots")) for r in res])),
                "ppd_magics_mean": mm,
                "ppd_magics_std": ms,
                "ppd_rmse_mean": rm,
                "ppd_rmse_std": rs,
                "inter_robot": float(np.mean([_num(r["inter_robot_collisions"]) for r in res])),
                "environment": float(np.mean([_num(r["environment_collisions"]) for r in res])),
                "jerk_mean": jm,
                "jerk_std": js,
                "paper_ppd_mean": paper[0],
                "paper_ppd_std": paper[1],
                "paper_inter_robot": paper[2],
                "paper_environment": paper[3],
            }
        )
    by_key = {(r["modality"], r["method"], r["planner"]): r for r in rows}
    for r in rows:
        wt = by_key.get((r["modality"], "WT", r["planner"])) if r["method"] == "PT" else None
        for col, base in (
            ("change_magics_pct", "ppd_magics_mean"),
            ("change_rmse_pct", "ppd_rmse_mean"),
            ("paper_change_pct", "paper_ppd_mean"),
        ):
            r[col] = (
                100.0 * (r[base] - wt[base]) / wt[base]
                if wt is not None and wt[base] and not math.isnan(wt[base])
                else None
            )
    return rows


def _f(v: Any, fmt: str = "{:.2f}") -> str:
    if v is None or _isnan(v):
        return "–"
    return fmt.format(v)


def _pct(v: Any) -> str:
    return "–" if v is None or _isnan(v) else f"{v:+.0f} %"


def table1_markdown(rows: Sequence[Mapping[str, Any]]) -> str:
    """Table I in the paper's layout, ours beside the paper's numbers."""
    head = (
        "| modality | method | planner | runs | PPD mean | PPD std | paper PPD mean | "
        "paper PPD std | PT vs WT | paper PT vs WT | PPD RMSE mean | PPD RMSE std | "
        "PT vs WT (RMSE) | inter-robot | paper | environment | paper | jerk² mean | jerk² std |\n"
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|\n"
    )
    lines = [
        f"| {r['modality']} | {r['method']} | {r['planner']} | {r['runs']} | "
        f"{_f(r['ppd_magics_mean'])} | {_f(r['ppd_magics_std'])} | "
        f"{_f(r['paper_ppd_mean'])} | {_f(r['paper_ppd_std'])} | "
        f"{_pct(r['change_magics_pct'])} | {_pct(r['paper_change_pct'])} | "
        f"{_f(r['ppd_rmse_mean'])} | {_f(r['ppd_rmse_std'])} | {_pct(r['change_rmse_pct'])} | "
        f"{_f(r['inter_robot'], '{:.1f}')} | {_f(r['paper_inter_robot'], '{:.1f}')} | "
        f"{_f(r['environment'], '{:.1f}')} | {_f(r['paper_environment'], '{:.1f}')} | "
        f"{_f(r.get('jerk_mean'), '{:.3g}')} | {_f(r.get('jerk_std'), '{:.3g}')} |"
        for r in rows
    ]
    note = (
        '\nPPD in metres; collisions per run (mean over runs). "PPD mean/std" use magics\' '
        "formula per robot, `sqrt(mean d)` with d the distance to the closest projection onto "
        "the infinite lines through the path's segments, the one behind the paper's numbers: "
        'compare those columns with the paper. "PPD RMSE" is eq. 6 read as `sqrt(mean d²)` '
        "with d the distance to the nearest segment (ours). Mean and sample std (ddof 1) over "
        "every robot of every run; PT vs WT = (PT − WT) / WT of the PPD mean for the same "
        "modality and planner. ORCA: the ORCA baseline (RVO2) on the same global paths (no "
        "paper numbers). jerk²: mean squared jerk per robot, mean of |d³p/dt³|² from third "
        "divided differences of the recorded positions (m²/s⁶), mean and std over robots.\n"
    )
    return head + "\n".join(lines) + "\n" + note + "\n" + table1_runs_markdown(rows)


def _beside(ours: float, ci: float, paper: float) -> str:
    """Whether the paper's value lies within our 95 % interval ("within"), or how far out."""
    if any(math.isnan(x) for x in (ours, ci, paper)):
        return "–"
    gap = abs(ours - paper)
    if gap <= ci:
        return "within"
    return f"outside ({gap / ci:.1f}× the half-width)" if ci > 0 else "outside"


def table1_runs_markdown(rows: Sequence[Mapping[str, Any]]) -> str:
    """The uncertainty of Table I over runs: per row the mean ± std over runs of the runs'
    PPD means (magics) and of the collisions per run, each with its 95 % interval, and
    whether the paper's value lies within it; flagged runs (left out) counted."""
    head = (
        "| modality | method | planner | runs | flagged | PPD over runs | 95 % CI | paper | "
        "paper vs ours | inter-robot over runs | 95 % CI | paper | paper vs ours |\n"
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|\n"
    )
    lines = []
    for r in rows:
        pm, ps, pci = r["ppd_runs_mean"], r["ppd_runs_std"], r["ppd_runs_ci95"]
        im, isd, ici = r["inter_robot"], r["inter_robot_runs_std"], r["inter_robot_ci95"]
        lines.append(
            f"| {r['modality']} | {r['method']} | {r['planner']} | {r['runs']} | "
            f"{r['runs_flagged']} | {_f(pm)} ± {_f(ps)} | ± {_f(pci)} | "
            f"{_f(r['paper_ppd_mean'])} | {_beside(pm, pci, r['paper_ppd_mean'])} | "
            f"{_f(im, '{:.1f}')} ± {_f(isd, '{:.1f}')} | ± {_f(ici, '{:.1f}')} | "
            f"{_f(r['paper_inter_robot'], '{:.1f}')} | "
            f"{_beside(im, ici, r['paper_inter_robot'])} |"
        )
    note = (
        "\nOver runs: each run's PPD mean (magics' formula, mean over its robots), then the "
        "mean ± sample std over runs and the half-width of the 95 % confidence interval of "
        "that mean (Student's t, n − 1 degrees of freedom); the same for the inter-robot "
        "collisions per run. \"flagged\": runs in which the guard flagged a robot (speed "
        "above 3 × v_target, off the map, or non-finite), left out of every column. \"paper "
        "vs ours\": whether the paper's value lies within our interval (the paper gives no "
        "interval of its own: its std is over robots).\n"
    )
    return head + "\n".join(lines) + "\n" + note


# ----------------------------------------------------------------------------- comms failure


@dataclass(frozen=True)
class CommsFailure:
    """Figures 4 and 5: the junction under communication failure γ, WT and PT.

    ``runs`` seeds per (γ, mode); ``--full``: ``full_runs`` runs of ``full_robots`` robots.
    """

    name: str = "comms-failure"
    scenario: str = "junction"
    gammas: tuple[float, ...] = (0.0, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7)
    modes: tuple[str, ...] = ("wt", "pt")
    planner: str = "sp"
    runs: int = 1
    robots: int = 4
    duration: float = 30.0
    full_runs: int = 5
    full_robots: int = 1200
    #: enough for 1,200 robots at the junction's 2 robots/s, plus the last one's crossing
    full_duration: float = 700.0

    def cases(
        self, seeds: int | None = None, robots: int | None = None, full: bool = False
    ) -> list[Case]:
        n_seeds = seeds or (self.full_runs if full else self.runs)
        n = robots or (self.full_robots if full else self.robots)
        out = []
        for g in self.gammas:
            for mode in self.modes:
                params = {
                    "scenario": self.scenario,
                    "mode": mode,
                    "planner": self.planner,
                    "robots__count": n,
                    "planning__comms_failure": float(g),
                    "duration": self.full_duration if full else self.duration,
                }
                for s in range(n_seeds):
                    out.append(Case(f"comms-{mode}-g{g:.2f}-s{s}", params, s))
        return out

    def report(self, records: Sequence[Mapping[str, Any]], out_dir: Path) -> dict[str, Any]:
        runs = []
        for r in _ok(records):
            p, res = r["case"]["params"], r["result"]
            runs.append(
                {
                    "mode": p["mode"].upper(),
                    "gamma": p["planning__comms_failure"],
                    "seed": r["case"]["seed"],
                    "robots": res["robots"],
                    "robots_arrived": res["robots_arrived"],
                    "inter_robot_collisions": res["inter_robot_collisions"],
                    "environment_collisions": res["environment_collisions"],
                    "ppd_rmse": _num(res["ppd_rmse"]),
                    "ppd_magics": _num(res["ppd_magics"]),
                    "makespan": _num(res["makespan"]),
                    "wall_time_s": res["wall_time_s"],
                }
            )
        runs.sort(key=lambda x: (x["mode"] != "WT", x["gamma"], x["seed"]))
        metrics = ("inter_robot_collisions", "environment_collisions", "ppd_rmse", "ppd_magics")
        means = []
        for mode in sorted({x["mode"] for x in runs}, key=lambda m: m != "WT"):
            for g in sorted({x["gamma"] for x in runs if x["mode"] == mode}):
                sel = [x for x in runs if x["mode"] == mode and x["gamma"] == g]
                row: dict[str, Any] = {"mode": mode, "gamma": g, "runs": len(sel)}
                for k in metrics:
                    vals = [_num(x[k]) for x in sel]
                    row[f"{k}_mean"], row[f"{k}_std"] = _mean_std(vals)
                    row[f"{k}_ci95"] = _over_runs(vals)[2]
                means.append(row)
        md = out_dir / "comms_failure.md"
        md.write_text(comms_markdown(means), encoding="utf-8")
        paths = {
            "runs_csv": _write_csv(out_dir / "comms_failure_runs.csv", runs),
            "means_csv": _write_csv(out_dir / "comms_failure_means.csv", means),
            "markdown": md,
            "collisions_png": out_dir / "comms_failure_collisions.png",
            "ppd_png": out_dir / "comms_failure_ppd.png",
        }
        plt = _plt()

        def lines(ax, key: str, ylabel: str) -> None:
            for mode in ("WT", "PT"):
                sel = [m for m in means if m["mode"] == mode]
                if sel:
                    ax.errorbar(
                        [100 * m["gamma"] for m in sel],
                        [m[f"{key}_mean"] for m in sel],
                        yerr=[m[f"{key}_std"] for m in sel],
                        marker="o",
                        capsize=3,
                        label=mode,
                    )
            ax.set_xlabel("communication failure γ [%]")
            ax.set_ylabel(ylabel)
            ax.grid(alpha=0.3)
            ax.legend()

        n_robots = sorted({x["robots"] for x in runs})
        sub = f"junction, {'/'.join(map(str, n_robots))} robots, mean ± std over runs"
        fig, axes = plt.subplots(1, 2, figsize=(10, 4))
        lines(axes[0], "inter_robot_collisions", "inter-robot collisions per run")
        lines(axes[1], "environment_collisions", "environment collisions per run")
        fig.suptitle(f"Collisions vs communication failure ({sub})")
        fig.tight_layout()
        fig.savefig(paths["collisions_png"], dpi=110)
        plt.close(fig)
        fig, axes = plt.subplots(1, 2, figsize=(10, 4))
        lines(axes[0], "ppd_magics", "PPD sqrt(mean|d|) [m] (paper's formula)")
        lines(axes[1], "ppd_rmse", "PPD RMSE [m] (eq. 6)")
        fig.suptitle(f"Path deviation vs communication failure ({sub})")
        fig.tight_layout()
        fig.savefig(paths["ppd_png"], dpi=110)
        plt.close(fig)
        text = "\n".join(
            f"{m['mode']} γ={m['gamma']:.1f}: inter-robot {m['inter_robot_collisions_mean']:.1f}, "
            f"env {m['environment_collisions_mean']:.1f}, PPD magics {m['ppd_magics_mean']:.3f} m, "
            f"RMSE {m['ppd_rmse_mean']:.3f} m ({m['runs']} runs)"
            for m in means
        )
        return {"paths": paths, "text": text}


# ----------------------------------------------------------------------------- GBP vs LM


def comms_markdown(means: Sequence[Mapping[str, Any]]) -> str:
    """Figures 4 and 5 as a table: per γ, WT and PT side by side (mean ± std over runs, and
    the 95 % interval's half-width), and PT − WT of the collisions with whether the two
    intervals overlap."""
    by = {(m["mode"], m["gamma"]): m for m in means}
    head = (
        "| γ | runs | inter-robot WT | inter-robot PT | PT − WT | intervals | environment WT | "
        "environment PT | PPD WT (m) | PPD PT (m) |\n"
        "|---|---|---|---|---|---|---|---|---|---|\n"
    )

    def cell(m: Mapping[str, Any] | None, k: str, fmt: str) -> str:
        if m is None:
            return "–"
        return f"{_f(m[k + '_mean'], fmt)} ± {_f(m[k + '_std'], fmt)} (± {_f(m[k + '_ci95'], fmt)})"

    lines = []
    for g in sorted({m["gamma"] for m in means}):
        wt, pt = by.get(("WT", g)), by.get(("PT", g))
        diff, overlap = "–", "–"
        if wt is not None and pt is not None:
            a, b = wt["inter_robot_collisions_mean"], pt["inter_robot_collisions_mean"]
            ca, cb = wt["inter_robot_collisions_ci95"], pt["inter_robot_collisions_ci95"]
            diff = _f(b - a, "{:+.1f}")
            if not (math.isnan(ca) or math.isnan(cb)):
                overlap = "overlap" if abs(b - a) <= ca + cb else "apart"
        runs = "/".join(str(m["runs"]) for m in (wt, pt) if m is not None)
        lines.append(
            f"| {g:.1f} | {runs} | {cell(wt, 'inter_robot_collisions', '{:.1f}')} | "
            f"{cell(pt, 'inter_robot_collisions', '{:.1f}')} | {diff} | {overlap} | "
            f"{cell(wt, 'environment_collisions', '{:.1f}')} | "
            f"{cell(pt, 'environment_collisions', '{:.1f}')} | "
            f"{cell(wt, 'ppd_magics', '{:.2f}')} | {cell(pt, 'ppd_magics', '{:.2f}')} |"
        )
    note = (
        "\nCollisions per run and PPD (magics' formula, per run over its robots): mean ± sample "
        "std over runs, in brackets the half-width of the 95 % interval of the mean (Student's "
        "t). \"intervals\": whether WT's and PT's collision intervals overlap (\"apart\": the "
        "difference is larger than the spread).\n"
    )
    return head + "\n".join(lines) + "\n" + note


@dataclass(frozen=True)
class DistributedVsCentralised:
    """Gap between distributed GBP and the joint LM optimum, and the compute time of each.

    One axis at a time from the baseline (``baseline_iterations``, γ = 0, ``baseline_r_comms``):
    T_I/T_E over ``iterations``, γ over ``gammas``, r_comms over ``r_comms``. Every GBP
    setting runs twice: with ``record_gap`` (the per-timestep max |GBP − LM| of the means;
    its wall time includes the reference LM solves) and without (the GBP compute time);
    a centralised ``solver="lm"`` run per r_comms gives the LM compute time.
    """

    name: str = "distributed-vs-centralised"
    scenario: str = "circle"
    robots: int = 4
    steps: int = 40
    #: scenario overrides; a 6 m circle so that the robots meet within ``steps``
    overrides: tuple[tuple[str, Any], ...] = (("robots__circle_radius", 6.0),)
    iterations: tuple[tuple[int, int], ...] = ((2, 2), (5, 5), (10, 10), (20, 20))
    gammas: tuple[float, ...] = (0.0, 0.3, 0.6)
    r_comms: tuple[float, ...] = (10.0, 20.0, 40.0)
    baseline_iterations: tuple[int, int] = (10, 10)
    baseline_r_comms: float = 20.0
    seeds: int = 1
    full_robots: int = 20
    full_steps: int = 200
    full_seeds: int = 3
    #: frozen planner states: (label, scenario, timesteps run first, overrides)
    frozen_states: tuple[tuple[str, str, int, tuple[tuple[str, Any], ...]], ...] = (
        ("circle: 4 robots meeting", "circle", 25,
         (("robots__count", 4), ("robots__circle_radius", 6.0))),
        ("junction PT: 12 robots", "junction", 120,
         (("mode", "pt"), ("robots__count", 12), ("tracking__tracking_jacobian", "exact"))),
        ("complex SP PT: 10 robots", "complex", 150,
         (("mode", "pt"), ("planner", "sp"), ("robots__count", 10),
          ("tracking__tracking_jacobian", "exact"))),
        ("junction PT, paper's Jacobian", "junction", 120,
         (("mode", "pt"), ("robots__count", 12), ("tracking__tracking_jacobian", "paper"))),
    )
    #: (label, planner settings) of the frozen runs
    frozen_settings: tuple[tuple[str, tuple[tuple[str, Any], ...]], ...] = (
        ("undamped", ()),
        ("α = 0.3", (("damping", 0.3),)),
        ("α = 0.5", (("damping", 0.5),)),
        ("α = 0.5, switching factors only",
         (("inter_robot_damping", 0.5), ("obstacle_damping", 0.5))),
    )
    frozen_iterations: int = 300

    def _frozen_cases(self) -> list[Case]:
        out = []
        for i, (label, scen, steps, over) in enumerate(self.frozen_states):
            for j, (name, settings) in enumerate(self.frozen_settings):
                params = {
                    "scenario": scen,
                    **dict(over),
                    "frozen": {
                        "state_steps": steps,
                        "iterations": self.frozen_iterations,
                        "settings": dict(settings),
                    },
                    "tags": {"kind": "frozen", "state": label, "setting": name,
                             "order": [i, j]},
                }
                out.append(Case(f"dvc-frozen-{i}-{j}", params, 0))
        return out

    def _settings(self) -> list[tuple[str, float | str, dict[str, Any]]]:
        ti, te = self.baseline_iterations
        base = {
            "planning__internal_iterations": ti,
            "planning__external_iterations": te,
            "planning__comms_failure": 0.0,
            "planning__r_comms": self.baseline_r_comms,
        }
        out: list[tuple[str, float | str, dict[str, Any]]] = []
        for a, b in self.iterations:
            out.append(
                (
                    "iterations",
                    f"{a}/{b}",
                    {
                        **base,
                        "planning__internal_iterations": a,
                        "planning__external_iterations": b,
                    },
                )
            )
        for g in self.gammas:
            out.append(("gamma", float(g), {**base, "planning__comms_failure": float(g)}))
        for r in self.r_comms:
            out.append(("r_comms", float(r), {**base, "planning__r_comms": float(r)}))
        return out

    def cases(
        self, seeds: int | None = None, robots: int | None = None, full: bool = False
    ) -> list[Case]:
        n_seeds = seeds or (self.full_seeds if full else self.seeds)
        n = robots or (self.full_robots if full else self.robots)
        steps = self.full_steps if full else self.steps
        common = {
            "scenario": self.scenario,
            **dict(self.overrides),
            "robots__count": n,
            "steps": steps,
        }
        out: list[Case] = []
        seen: set[str] = set()
        for s in range(n_seeds):
            for axis, value, over in self._settings():
                for kind, extra in (
                    ("gap", {"solver": "gbp", "record_gap": True}),
                    ("time", {"solver": "gbp", "record_gap": False}),
                ):
                    params = {**common, **over, **extra, "tags": {"kind": kind}}
                    c = Case(f"dvc-{kind}-{axis}-{value}-s{s}", params, s)
                    if c.id not in seen:  # the baseline appears on every axis
                        seen.add(c.id)
                        out.append(c)
            for r in sorted({self.baseline_r_comms, *self.r_comms}):
                params = {
                    **common,
                    "planning__r_comms": float(r),
                    "solver": "lm",
                    "record_gap": False,
                    "tags": {"kind": "lm"},
                }
                out.append(Case(f"dvc-lm-r{r}-s{s}", params, s))
        return self._frozen_cases() + out

    def _frozen_report(self, ok: Sequence[Mapping[str, Any]], out_dir: Path) -> dict[str, Any]:
        recs = [r for r in ok if r["case"]["params"].get("tags", {}).get("kind") == "frozen"]
        rows = []
        for r in sorted(recs, key=lambda r: r["case"]["params"]["tags"]["order"]):
            tags, res = r["case"]["params"]["tags"], r["result"]
            g = res["position_gap"]
            row = {"state": tags["state"], "setting": tags["setting"], "robots": res["robots"],
                   "linked_pairs": res["linked_pairs"], "time_s": res["time_s"]}
            for n in (10, 25, 50, 100, 200, len(g)):
                if n <= len(g):
                    row[f"gap_{n}"] = g[n - 1]
            row["velocity_gap_final"] = res["velocity_gap"][-1]
            rows.append(row)
        paths = {"frozen_csv": _write_csv(out_dir / "dvc_frozen.csv", rows)}
        if recs:
            plt = _plt()
            states = list(dict.fromkeys(r["case"]["params"]["tags"]["state"] for r in recs))
            fig, axs = plt.subplots(1, len(states), figsize=(4.2 * len(states), 3.8),
                                    sharey=True, squeeze=False)
            for ax, st in zip(axs[0], states, strict=True):
                for r in recs:
                    tags = r["case"]["params"]["tags"]
                    if tags["state"] == st:
                        g = np.maximum(np.asarray(r["result"]["position_gap"]), 1e-16)
                        ax.plot(np.arange(1, g.size + 1), g, label=tags["setting"])
                ax.set_yscale("log")
                ax.set_title(st, fontsize=9)
                ax.set_xlabel("iterations (T_I = T_E)")
                ax.grid(alpha=0.3)
            axs[0][0].set_ylabel("max |GBP − joint LM| of positions [m]")
            axs[0][-1].legend(fontsize=7)
            fig.suptitle("GBP at frozen planner states vs the joint optimum of the same graph")
            fig.tight_layout()
            paths["frozen_png"] = out_dir / "dvc_frozen.png"
            fig.savefig(paths["frozen_png"], dpi=110)
            plt.close(fig)
        text = "\n".join(
            f"frozen {r['state']}, {r['setting']}: gap after 10/100/{self.frozen_iterations} "
            f"iterations {r.get('gap_10', math.nan):.2g} / {r.get('gap_100', math.nan):.2g} / "
            f"{r.get(f'gap_{self.frozen_iterations}', math.nan):.2g} m"
            for r in rows
        )
        return {"paths": paths, "text": text}

    def report(self, records: Sequence[Mapping[str, Any]], out_dir: Path) -> dict[str, Any]:
        ok = _ok(records)
        frozen = self._frozen_report(ok, out_dir)
        rows, series = self._summary(ok)
        paths = {
            "csv": _write_csv(out_dir / "dvc_summary.csv", rows),
            "gaps_csv": _write_csv(out_dir / "dvc_gaps.csv", series),
            "gap_png": out_dir / "dvc_gap.png",
            "series_png": out_dir / "dvc_gap_per_step.png",
            "time_png": out_dir / "dvc_time.png",
        }
        plt = _plt()
        self._plot_gap(plt, rows, paths["gap_png"])
        self._plot_gap_per_step(plt, rows, series, paths["series_png"])
        self._plot_time(plt, rows, paths["time_png"])
        text = "\n".join(
            f"{r['axis']}={r['value']}: position gap mean {r['gap_mean']:.3g} m, max "
            f"{r['gap_max']:.3g} m; velocity gap mean {r['gap_velocity_mean']:.3g} m/s; "
            f"GBP {1e3 * r['gbp_time_per_step_s']:.1f} ms/step, "
            f"LM {1e3 * r['lm_time_per_step_s']:.1f} ms/step"
            for r in rows
        )
        paths.update(frozen["paths"])
        return {"paths": paths, "text": frozen["text"] + "\n" + text}

    def _summary(
        self, ok: Sequence[Mapping[str, Any]]
    ) -> tuple[list[dict[str, Any]], list[dict[str, Any]]]:
        """One summary row per setting of :meth:`_settings` that ran, and one row per
        (setting, seed, timestep) of the recorded gap."""
        gap: dict[tuple[Any, ...], list[Mapping[str, Any]]] = {}
        timing: dict[tuple[Any, ...], list[float]] = {}
        lm_time: dict[float, list[float]] = {}
        for r in ok:
            p, res = r["case"]["params"], r["result"]
            kind = p.get("tags", {}).get("kind")
            if kind == "gap":
                gap.setdefault(_dvc_setting(p), []).append(r)
            elif kind == "time":
                timing.setdefault(_dvc_setting(p), []).append(res["wall_time_per_step_s"])
            elif kind == "lm":
                lm_time.setdefault(p["planning__r_comms"], []).append(res["wall_time_per_step_s"])
        rows, series = [], []
        for axis, value, over in self._settings():
            k = _dvc_setting(over)
            recs = gap.get(k, [])
            if not recs and k not in timing:
                continue
            gaps_all = [g for r in recs for g in r["result"].get("gaps", [])]
            vel_all = [g for r in recs for g in r["result"].get("gaps_velocity", [])]
            gm, _ = _mean_std(gaps_all)
            lm = lm_time.get(over["planning__r_comms"], [])
            rows.append(
                {
                    "axis": axis,
                    "value": value,
                    "T_I": over["planning__internal_iterations"],
                    "T_E": over["planning__external_iterations"],
                    "gamma": over["planning__comms_failure"],
                    "r_comms": over["planning__r_comms"],
                    "runs": len(recs),
                    "gap_mean": gm,
                    "gap_median": float(np.median(gaps_all)) if gaps_all else math.nan,
                    "gap_max": max(gaps_all) if gaps_all else math.nan,
                    "gap_velocity_mean": _mean_std(vel_all)[0],
                    "gap_velocity_max": max(vel_all) if vel_all else math.nan,
                    "gap_final_mean": _mean_std([_num(r["result"].get("gap_final")) for r in recs])[
                        0
                    ],
                    "gbp_time_per_step_s": _mean_std(timing.get(k, []))[0],
                    "lm_time_per_step_s": _mean_std(lm)[0],
                    "gap_run_time_per_step_s": _mean_std(
                        [r["result"]["wall_time_per_step_s"] for r in recs]
                    )[0],
                }
            )
            for r in recs:
                for i, g in enumerate(r["result"].get("gaps", [])):
                    series.append(
                        {
                            "axis": axis,
                            "value": value,
                            "seed": r["case"]["seed"],
                            "step": i,
                            "gap": g,
                        }
                    )
        return rows, series

    def _plot_gap(self, plt: Any, rows: Sequence[Mapping[str, Any]], path: Path) -> None:
        """Mean and max gap per setting, one panel per axis."""
        fig, axs = plt.subplots(1, 3, figsize=(13, 4))
        for ax, (axis, label) in zip(axs, _DVC_AXES, strict=True):
            sel = [r for r in rows if r["axis"] == axis]
            xs = [str(r["value"]) for r in sel]
            ax.plot(xs, [r["gap_mean"] for r in sel], "o-", label="mean over timesteps")
            ax.plot(xs, [r["gap_max"] for r in sel], "s--", label="max")
            ax.set_yscale("log")
            ax.set_xlabel(label)
            ax.set_ylabel("max |GBP − LM| of positions [m]")
            ax.grid(alpha=0.3)
            ax.legend()
        fig.suptitle(f"Distributed GBP vs the joint LM optimum in operation ({self.scenario})")
        fig.tight_layout()
        fig.savefig(path, dpi=110)
        plt.close(fig)

    def _plot_gap_per_step(
        self,
        plt: Any,
        rows: Sequence[Mapping[str, Any]],
        series: Sequence[Mapping[str, Any]],
        path: Path,
    ) -> None:
        """The gap per timestep (mean over seeds), one line per setting, one panel per axis."""
        fig, axs = plt.subplots(1, 3, figsize=(13, 4), sharey=True)
        for ax, (axis, label) in zip(axs, _DVC_AXES, strict=True):
            for value in [r["value"] for r in rows if r["axis"] == axis]:
                pts = [s for s in series if s["axis"] == axis and s["value"] == value]
                seeds = sorted({s["seed"] for s in pts})
                if not pts:
                    continue
                steps = max(s["step"] for s in pts) + 1
                mat = np.full((len(seeds), steps), np.nan)
                for s in pts:
                    mat[seeds.index(s["seed"]), s["step"]] = s["gap"]
                ax.plot(np.nanmean(mat, axis=0), label=f"{label} = {value}")
            ax.set_yscale("log")
            ax.set_xlabel("timestep")
            ax.grid(alpha=0.3)
            ax.legend(fontsize=8)
        axs[0].set_ylabel("max |GBP − LM| of positions [m]")
        fig.suptitle("Gap per timestep")
        fig.tight_layout()
        fig.savefig(path, dpi=110)
        plt.close(fig)

    def _plot_time(self, plt: Any, rows: Sequence[Mapping[str, Any]], path: Path) -> None:
        """GBP and LM wall time per timestep per setting, one panel per axis."""
        fig, axs = plt.subplots(1, 3, figsize=(13, 4), sharey=True)
        for ax, (axis, label) in zip(axs, _DVC_AXES, strict=True):
            sel = [r for r in rows if r["axis"] == axis]
            xs = [str(r["value"]) for r in sel]
            ax.plot(xs, [1e3 * r["gbp_time_per_step_s"] for r in sel], "o-", label="GBP")
            ax.plot(xs, [1e3 * r["lm_time_per_step_s"] for r in sel], "s--", label="LM")
            ax.set_xlabel(label)
            ax.grid(alpha=0.3)
            ax.legend()
        axs[0].set_ylabel("wall time per timestep [ms]")
        fig.suptitle("Compute time: distributed GBP (all robots, one process) vs centralised LM")
        fig.tight_layout()
        fig.savefig(path, dpi=110)
        plt.close(fig)


def _dvc_setting(p: Mapping[str, Any]) -> tuple[Any, ...]:
    """The setting a distributed-vs-centralised case ran: (T_I, T_E, γ, r_comms)."""
    return (
        p.get("planning__internal_iterations"),
        p.get("planning__external_iterations"),
        p.get("planning__comms_failure"),
        p.get("planning__r_comms"),
    )


#: the swept axes of :class:`DistributedVsCentralised` and their plot labels
_DVC_AXES = (("iterations", "T_I / T_E"), ("gamma", "γ"), ("r_comms", "r_comms [m]"))


# ----------------------------------------------------------------------------- junction flow


@dataclass(frozen=True)
class JunctionFlow:
    """The junction's throughput: sweep the spawn rate λ, measure robots in and out per second.

    A case at λ spawns ``round(λ · spawn_s)`` robots (``--robots`` fixes the count instead),
    due at ``i / λ`` s, and runs until the last is due plus ``drain_s``. Its flow summary
    (:meth:`gbp_gtsam.scenarios.runs.flow.Flow.summary`) gives the in- and out-rate in the steady
    window (first arrival to last due time) and whether both are at least
    ``SUSTAINED_FRACTION`` (0.9) of λ. The largest sustained rate is the largest λ of the
    sweep at which every run, and every run at every smaller λ, is sustained. The paper's
    simulator (magics) reports its junction's output tracking the input up to about 6
    robots/s. ``start_at_rest``: None keeps the scenario's (the shipped junction: robots
    start at rest); False makes robots enter moving at ``v_target`` (case names end in
    ``-moving``, ``-rest`` for True).
    """

    name: str = "junction-flow"
    scenario: str = "junction"
    mode: str = "pt"
    planner: str = "sp"
    comms_failure: float = 0.0
    rates: tuple[float, ...] = (1.0, 2.0, 4.0, 6.0, 8.0)
    spawn_s: float = 40.0
    drain_s: float = 30.0
    runs: int = 1
    full_rates: tuple[float, ...] = (1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0)
    full_spawn_s: float = 120.0
    full_runs: int = 3
    start_at_rest: bool | None = None

    def cases(
        self, seeds: int | None = None, robots: int | None = None, full: bool = False
    ) -> list[Case]:
        n_seeds = seeds or (self.full_runs if full else self.runs)
        entry = ""
        extra: dict[str, Any] = {}
        if self.start_at_rest is not None:
            entry = "-rest" if self.start_at_rest else "-moving"
            extra["planning__start_at_rest"] = bool(self.start_at_rest)
        spawn_s = self.full_spawn_s if full else self.spawn_s
        out = []
        for lam in self.full_rates if full else self.rates:
            if not lam > 0:
                raise ValueError(f"{self.name}: rates: expected spawn rates > 0, got {lam!r}")
            n = robots or max(1, round(lam * spawn_s))
            params = {
                "scenario": self.scenario,
                "mode": self.mode,
                "planner": self.planner,
                "robots__count": n,
                "robots__spawn_rate": float(lam),
                "planning__comms_failure": float(self.comms_failure),
                "duration": (n - 1) / lam + self.drain_s,
                **extra,
            }
            for s in range(n_seeds):
                out.append(Case(f"flow-{self.mode}{entry}-r{lam:g}-n{n}-s{s}", params, s))
        return out

    def report(self, records: Sequence[Mapping[str, Any]], out_dir: Path) -> dict[str, Any]:
        runs = []
        for r in _ok(records):
            p, res = r["case"]["params"], r["result"]
            f = res.get("flow") or {}
            runs.append(
                {
                    "rate": p["robots__spawn_rate"],
                    "seed": r["case"]["seed"],
                    "robots": p["robots__count"],
                    "spawned": f.get("spawned"),
                    "arrived": res["robots_arrived"],
                    "queued_at_end": f.get("queued_at_end"),
                    "in_rate": _num(f.get("in_rate")),
                    "out_rate": _num(f.get("out_rate")),
                    "sustained": f.get("sustained"),
                    "queue_max": f.get("queue_max"),
                    "spawn_delay_mean_s": _num(f.get("spawn_delay_mean_s")),
                    "spawn_delay_max_s": _num(f.get("spawn_delay_max_s")),
                    "inter_robot_collisions": res["inter_robot_collisions"],
                    "environment_collisions": res["environment_collisions"],
                    "not_arrived": " ".join(
                        f"{k}:{n}" for k, n in (res.get("reasons") or {}).items()
                    ),
                    "wall_time_s": res["wall_time_s"],
                }
            )
        runs.sort(key=lambda x: (x["rate"], x["seed"]))
        means = []
        for lam in sorted({x["rate"] for x in runs}):
            sel = [x for x in runs if x["rate"] == lam]
            row: dict[str, Any] = {"rate": lam, "runs": len(sel)}
            for k in ("in_rate", "out_rate", "spawn_delay_mean_s", "inter_robot_collisions"):
                row[f"{k}_mean"], row[f"{k}_std"] = _mean_std([_num(x[k]) for x in sel])
            row["sustained_runs"] = sum(bool(x["sustained"]) for x in sel)
            means.append(row)
        largest = None
        for m in means:  # every run at this and every smaller rate sustained
            if m["sustained_runs"] != m["runs"]:
                break
            largest = m["rate"]
        paths = {
            "runs_csv": _write_csv(out_dir / "junction_flow_runs.csv", runs),
            "means_csv": _write_csv(out_dir / "junction_flow_means.csv", means),
            "png": out_dir / "junction_flow.png",
        }
        plt = _plt()
        fig, (a1, a2) = plt.subplots(1, 2, figsize=(10, 4))
        lam = [m["rate"] for m in means]
        top = max(lam, default=1.0)
        a1.plot([0, top], [0, top], "k--", lw=0.8, label="output = input")
        for key, label in (("in_rate", "in (spawned)"), ("out_rate", "out (arrived)")):
            a1.errorbar(lam, [m[f"{key}_mean"] for m in means],
                        yerr=[m[f"{key}_std"] for m in means], marker="o", capsize=3,
                        label=label)
        if largest is not None:
            a1.axvline(largest, color="0.5", lw=0.8, label=f"largest sustained: {largest:g}/s")
        a1.set_xlabel("requested spawn rate λ [robots/s]")
        a1.set_ylabel("measured rate in the steady window [robots/s]")
        a1.grid(alpha=0.3)
        a1.legend(fontsize=8)
        a2.errorbar(lam, [m["spawn_delay_mean_s_mean"] for m in means],
                    yerr=[m["spawn_delay_mean_s_std"] for m in means], marker="o", capsize=3)
        a2.set_xlabel("requested spawn rate λ [robots/s]")
        a2.set_ylabel("mean wait in the spawn queue [s]")
        a2.grid(alpha=0.3)
        fig.suptitle(f"{self.scenario}: flow vs spawn rate ({self.mode.upper()}, "
                     f"γ = {self.comms_failure:g})")
        fig.tight_layout()
        fig.savefig(paths["png"], dpi=110)
        plt.close(fig)
        text = "\n".join(
            f"λ={m['rate']:g}/s: in {m['in_rate_mean']:.2f}/s, out {m['out_rate_mean']:.2f}/s, "
            f"queue wait {m['spawn_delay_mean_s_mean']:.2f} s, sustained in "
            f"{m['sustained_runs']}/{m['runs']} runs"
            for m in means
        )
        text += "\nlargest sustained spawn rate: " + (
            "none of the rates swept" if largest is None else f"{largest:g} robots/s"
        )
        return {"paths": paths, "text": text, "largest_sustained": largest}


# ----------------------------------------------------------------------------- running

#: The experiments by CLI name (frozen dataclasses: ``dataclasses.replace`` to change one).
EXPERIMENTS: dict[str, Table1 | CommsFailure | DistributedVsCentralised | JunctionFlow] = {
    "table1": Table1(),
    "comms-failure": CommsFailure(),
    "distributed-vs-centralised": DistributedVsCentralised(),
    "junction-flow": JunctionFlow(),
}


def run_experiment(
    experiment: Table1 | CommsFailure | DistributedVsCentralised | JunctionFlow | str,
    out_dir: str | os.PathLike,
    *,
    seeds: int | None = None,
    robots: int | None = None,
    full: bool = False,
    executor: str = "process",
    workers: int | None = None,
    scheduler: str | None = None,
    progress: bool = True,
    duration: float | None = None,
    **changes: Any,
) -> dict[str, Any]:
    """Run (or resume) an experiment's sweep into ``out_dir`` and write its report files.

    ``changes`` replace fields of the experiment first (e.g. ``gammas=(0.0, 0.5)``);
    ``duration`` (s) the simulated time of its runs (``full_duration`` with ``full``), for
    the experiments that have one (Table I, communication failure).

    Returns:
        ``{"records", "paths" (name -> file), "text" (a printable summary), "ran" (how many
        cases ran this time; 0 when everything was resumed)}``.
    """
    exp = EXPERIMENTS[experiment] if isinstance(experiment, str) else experiment
    if duration is not None:
        if not hasattr(exp, "duration"):
            raise ValueError(f"experiment {exp.name!r} has no duration to set")
        if not duration > 0:
            raise ValueError(f"duration must be > 0 s, got {duration}")
        changes["full_duration" if full else "duration"] = float(duration)
    if changes:
        exp = dataclasses.replace(exp, **changes)
    out = Path(out_dir)
    cases = exp.cases(seeds=seeds, robots=robots, full=full)
    out.mkdir(parents=True, exist_ok=True)
    started = datetime.now(UTC).isoformat(timespec="milliseconds")
    records = run_sweep(
        cases,
        run_case,
        out,
        executor=executor,  # type: ignore[arg-type]
        workers=workers,
        scheduler=scheduler,
        progress=progress,
    )
    # records resumed from disk started before this call
    ran = sum(1 for r in records if r.get("timing", {}).get("started", "") >= started)
    rep = exp.report(records, out)
    failed = [r for r in records if r["status"] == "failed"]
    flagged = [r for r in records if r["status"] == "flagged"]
    text = rep["text"]
    if failed:
        text += f"\n{len(failed)} case(s) failed, e.g. {failed[0]['case']['name']}: " + str(
            (failed[0].get("error") or {}).get("message")
        )
    if flagged:
        text += (
            f"\n{len(flagged)} case(s) flagged (non-physical robot states; left out of the "
            "means above): "
            + "; ".join(
                f"{r['case']['name']}: robots {r['result']['flagged']['robots']} "
                f"{ {k: v for k, v in r['result']['flagged']['flags'].items() if v} }"
                for r in flagged
            )
        )
    return {
        "records": records,
        "paths": rep["paths"],
        "text": text,
        "ran": ran,
        "failed": len(failed),
        "flagged": len(flagged),
    }
