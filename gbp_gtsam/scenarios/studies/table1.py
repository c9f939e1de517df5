"""Table I of the paper: the complex environment, solo and collaborative, WT, PT and ORCA,
RRT* and SP; its cases, its rows beside the paper's numbers, and its Markdown tables."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from gbp_gtsam.scenarios.studies.statistics import (
    count_or_default,
    mean_std,
    number,
    over_runs,
    seed_list,
)
from gbp_gtsam.scenarios.studies.sweep.case import Case
from gbp_gtsam.scenarios.studies.writers import cell, is_nan, is_ok, write_csv

#: A row of Table I: (modality, method, planner), e.g. ("solo", "WT", "RRT*").
RowKey = tuple[str, str, str]

#: The paper's Table I: (modality, method, planner) -> (PPD mean, PPD std, inter-robot, env).
PAPER_TABLE1: dict[RowKey, tuple[float, float, float, float]] = {
    ("solo", "WT", "RRT*"): (1.03, 0.11, 0.0, 0.0),
    ("solo", "PT", "RRT*"): (0.74, 0.08, 0.0, 0.0),
    ("collaborative", "WT", "RRT*"): (1.00, 0.23, 2.8, 0.0),
    ("collaborative", "PT", "RRT*"): (0.86, 0.25, 11.9, 0.0),
    ("collaborative", "WT", "SP"): (0.64, 0.11, 0.0, 0.0),
    ("collaborative", "PT", "SP"): (0.54, 0.10, 0.0, 0.0),
}

#: The planners' names in the table.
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
        """Every row's runs: ``seeds`` per row (None: ``seeds``, ``full_seeds`` with
        ``full``), ``robots`` per collaborative run (None: the experiment's)."""
        default = self.full_seeds if full else self.seeds
        n_seeds = count_or_default(seeds, default, "seeds", self.name)
        count_or_default(robots, 1, "robots", self.name)  # refused here if not a count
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
            for s in seed_list(n_seeds, self.paper_seeds if full else None):
                out.append(Case(f"table1-{modality}-{mode}-{planner}-s{s}", params, s))
        return out

    def report(self, records: Sequence[Mapping[str, Any]], out_dir: Path) -> dict[str, Any]:
        """Write ``table1.csv`` (:func:`table1_rows`) and ``table1.md``
        (:func:`table1_markdown`); ``text``: the Markdown."""
        rows = table1_rows(records)
        md = table1_markdown(rows)
        paths = {
            "csv": write_csv(out_dir / "table1.csv", rows),
            "md": out_dir / "table1.md",
        }
        paths["md"].write_text(md, encoding="utf-8")
        return {"paths": paths, "text": md}


def _groups(
    records: Sequence[Mapping[str, Any]],
) -> tuple[dict[RowKey, list[Mapping[str, Any]]], dict[RowKey, int]]:
    """The results of the ok runs per row, and the number of flagged runs per row."""
    groups: dict[RowKey, list[Mapping[str, Any]]] = {}
    flagged: dict[RowKey, int] = {}
    for r in records:
        p = r["case"]["params"]
        key = (
            p.get("tags", {}).get("modality", "collaborative"),
            str(p.get("mode", "")).upper(),
            PLANNER_LABEL.get(p.get("planner", ""), p.get("planner", "")),
        )
        if is_ok(r):
            groups.setdefault(key, []).append(r["result"])
        elif r.get("status") == "flagged":
            flagged[key] = flagged.get(key, 0) + 1
    return groups, flagged


def _paper_order(keys: set[RowKey]) -> list[RowKey]:
    """Solo before collaborative, the paper's planners in its order, then WT, PT, ORCA."""
    rank = {m: i for i, m in enumerate(("solo", "collaborative", "WT", "PT", "ORCA"))}
    planners = list(dict.fromkeys(k[2] for k in PAPER_TABLE1))
    return sorted(
        keys,
        key=lambda k: (
            rank.get(k[0], 9),
            planners.index(k[2]) if k[2] in planners else 9,
            k[2],
            rank.get(k[1], 9),
            k[1],
        ),
    )


def _row(key: RowKey, res: Sequence[Mapping[str, Any]], flagged: int) -> dict[str, Any]:
    """One row of Table I from its runs' results (without the PT-vs-WT changes)."""
    rmse = [x for r in res for x in (r.get("ppd_rmse_per_robot") or [r.get("ppd_rmse")])]
    mag = [x for r in res for x in (r.get("ppd_magics_per_robot") or [r.get("ppd_magics")])]
    rm, rs = mean_std([number(x) for x in rmse])
    mm, ms = mean_std([number(x) for x in mag])
    jerk = [x for r in res for x in (r.get("mean_squared_jerk_per_robot") or [])]
    jm, js = mean_std([number(x) for x in jerk])
    paper = PAPER_TABLE1.get(key, (math.nan,) * 4)
    per_run = [  # each run's PPD mean over its robots
        mean_std([number(x) for x in (r.get("ppd_magics_per_robot") or [r.get("ppd_magics")])])
        for r in res
    ]
    pm, ps, pci = over_runs([m for m, _ in per_run])
    im, isd, ici = over_runs([number(r["inter_robot_collisions"]) for r in res])
    return {
        "modality": key[0],
        "method": key[1],
        "planner": key[2],
        "runs": len(res),
        "runs_flagged": flagged,
        "ppd_runs_mean": pm,
        "ppd_runs_std": ps,
        "ppd_runs_ci95": pci,
        "inter_robot_runs_std": isd,
        "inter_robot_ci95": ici,
        "robots": float(np.mean([number(r.get("robots")) for r in res])),
        "ppd_magics_mean": mm,
        "ppd_magics_std": ms,
        "ppd_rmse_mean": rm,
        "ppd_rmse_std": rs,
        "inter_robot": float(np.mean([number(r["inter_robot_collisions"]) for r in res])),
        "environment": float(np.mean([number(r["environment_collisions"]) for r in res])),
        "jerk_mean": jm,
        "jerk_std": js,
        "paper_ppd_mean": paper[0],
        "paper_ppd_std": paper[1],
        "paper_inter_robot": paper[2],
        "paper_environment": paper[3],
    }


def _add_pt_vs_wt(rows: list[dict[str, Any]]) -> None:
    """Add each row's change of the PPD mean against the WT row of the same modality and
    planner, in % (ours with both formulas, the paper's); None but on PT rows."""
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


def table1_rows(records: Sequence[Mapping[str, Any]]) -> list[dict[str, Any]]:
    """Aggregate case records into Table I rows (paper order; rows without runs are left out).

    Each row: modality, method (WT/PT/ORCA), planner (RRT*/SP), runs, robots; ours for both
    PPD formulas and the mean squared jerk (m²/s⁶) (mean and std over every robot of every
    run), collisions per run (mean); the
    paper's numbers; and the PT-vs-WT change of the PPD mean in % for the same modality and
    planner (``(PT - WT) / WT · 100``; on the PT row, None on the WT row).
    """
    groups, flagged = _groups(records)
    rows = [
        _row(key, groups[key], flagged.get(key, 0))
        for key in _paper_order(set(PAPER_TABLE1) | set(groups))
        if key in groups
    ]
    _add_pt_vs_wt(rows)
    return rows


def _pct(v: Any) -> str:
    return "–" if v is None or is_nan(v) else f"{v:+.0f} %"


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
        f"{cell(r['ppd_magics_mean'])} | {cell(r['ppd_magics_std'])} | "
        f"{cell(r['paper_ppd_mean'])} | {cell(r['paper_ppd_std'])} | "
        f"{_pct(r['change_magics_pct'])} | {_pct(r['paper_change_pct'])} | "
        f"{cell(r['ppd_rmse_mean'])} | {cell(r['ppd_rmse_std'])} | "
        f"{_pct(r['change_rmse_pct'])} | "
        f"{cell(r['inter_robot'], '{:.1f}')} | {cell(r['paper_inter_robot'], '{:.1f}')} | "
        f"{cell(r['environment'], '{:.1f}')} | {cell(r['paper_environment'], '{:.1f}')} | "
        f"{cell(r.get('jerk_mean'), '{:.3g}')} | {cell(r.get('jerk_std'), '{:.3g}')} |"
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
            f"{r['runs_flagged']} | {cell(pm)} ± {cell(ps)} | ± {cell(pci)} | "
            f"{cell(r['paper_ppd_mean'])} | {_beside(pm, pci, r['paper_ppd_mean'])} | "
            f"{cell(im, '{:.1f}')} ± {cell(isd, '{:.1f}')} | ± {cell(ici, '{:.1f}')} | "
            f"{cell(r['paper_inter_robot'], '{:.1f}')} | "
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
