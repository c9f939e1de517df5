"""Figures 4 and 5 of the paper: the junction under communication failure γ, WT and PT;
its cases, its per-run and per-setting CSVs, its figures and its Markdown table."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from gbp_gtsam.scenarios.studies.statistics import count_or_default, mean_std, number, over_runs
from gbp_gtsam.scenarios.studies.sweep.case import Case
from gbp_gtsam.scenarios.studies.writers import cell, ok_records, pyplot, write_csv

#: The metrics averaged per (mode, γ).
_METRICS = ("inter_robot_collisions", "environment_collisions", "ppd_rmse", "ppd_magics")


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
        """``seeds`` runs (None: ``runs``, ``full_runs`` with ``full``) of ``robots`` robots
        per (γ, mode)."""
        n_seeds = count_or_default(seeds, self.full_runs if full else self.runs, "seeds", self.name)
        n = count_or_default(robots, self.full_robots if full else self.robots, "robots", self.name)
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
        """Write ``comms_failure.md`` (:func:`comms_markdown`), ``comms_failure_runs.csv``
        (one row per run), ``comms_failure_means.csv`` (mean, std and 95 % half-width per
        mode and γ) and the two figures; ``text``: a line per mode and γ."""
        runs = _runs(records)
        means = _means(runs)
        md = out_dir / "comms_failure.md"
        md.write_text(comms_markdown(means), encoding="utf-8")
        paths = {
            "runs_csv": write_csv(out_dir / "comms_failure_runs.csv", runs),
            "means_csv": write_csv(out_dir / "comms_failure_means.csv", means),
            "markdown": md,
            "collisions_png": out_dir / "comms_failure_collisions.png",
            "ppd_png": out_dir / "comms_failure_ppd.png",
        }
        _plot(runs, means, paths["collisions_png"], paths["ppd_png"])
        text = "\n".join(
            f"{m['mode']} γ={m['gamma']:.1f}: inter-robot {m['inter_robot_collisions_mean']:.1f}, "
            f"env {m['environment_collisions_mean']:.1f}, PPD magics {m['ppd_magics_mean']:.3f} m, "
            f"RMSE {m['ppd_rmse_mean']:.3f} m ({m['runs']} runs)"
            for m in means
        )
        return {"paths": paths, "text": text}


def _runs(records: Sequence[Mapping[str, Any]]) -> list[dict[str, Any]]:
    """One row per ok run, WT first, by γ and seed."""
    runs = []
    for r in ok_records(records):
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
                "ppd_rmse": number(res["ppd_rmse"]),
                "ppd_magics": number(res["ppd_magics"]),
                "makespan": number(res["makespan"]),
                "wall_time_s": res["wall_time_s"],
            }
        )
    runs.sort(key=lambda x: (x["mode"] != "WT", x["gamma"], x["seed"]))
    return runs


def _means(runs: Sequence[Mapping[str, Any]]) -> list[dict[str, Any]]:
    """Per mode (WT first) and γ: the runs, and mean, std and 95 % half-width of each
    metric over them."""
    means = []
    for mode in sorted({x["mode"] for x in runs}, key=lambda m: m != "WT"):
        for g in sorted({x["gamma"] for x in runs if x["mode"] == mode}):
            sel = [x for x in runs if x["mode"] == mode and x["gamma"] == g]
            row: dict[str, Any] = {"mode": mode, "gamma": g, "runs": len(sel)}
            for k in _METRICS:
                vals = [number(x[k]) for x in sel]
                row[f"{k}_mean"], row[f"{k}_std"] = mean_std(vals)
                row[f"{k}_ci95"] = over_runs(vals)[2]
            means.append(row)
    return means


def _plot(
    runs: Sequence[Mapping[str, Any]],
    means: Sequence[Mapping[str, Any]],
    collisions_png: Path,
    ppd_png: Path,
) -> None:
    """Figure 4 (collisions against γ) and figure 5 (path deviation against γ)."""
    plt = pyplot()

    def lines(ax: Any, key: str, ylabel: str) -> None:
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
    fig.savefig(collisions_png, dpi=110)
    plt.close(fig)
    fig, axes = plt.subplots(1, 2, figsize=(10, 4))
    lines(axes[0], "ppd_magics", "PPD sqrt(mean|d|) [m] (paper's formula)")
    lines(axes[1], "ppd_rmse", "PPD RMSE [m] (eq. 6)")
    fig.suptitle(f"Path deviation vs communication failure ({sub})")
    fig.tight_layout()
    fig.savefig(ppd_png, dpi=110)
    plt.close(fig)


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

    def spread(m: Mapping[str, Any] | None, k: str, fmt: str) -> str:
        if m is None:
            return "–"
        return (
            f"{cell(m[k + '_mean'], fmt)} ± {cell(m[k + '_std'], fmt)} "
            f"(± {cell(m[k + '_ci95'], fmt)})"
        )

    lines = []
    for g in sorted({m["gamma"] for m in means}):
        wt, pt = by.get(("WT", g)), by.get(("PT", g))
        diff, overlap = "–", "–"
        if wt is not None and pt is not None:
            a, b = wt["inter_robot_collisions_mean"], pt["inter_robot_collisions_mean"]
            ca, cb = wt["inter_robot_collisions_ci95"], pt["inter_robot_collisions_ci95"]
            diff = cell(b - a, "{:+.1f}")
            if not (math.isnan(ca) or math.isnan(cb)):
                overlap = "overlap" if abs(b - a) <= ca + cb else "apart"
        runs = "/".join(str(m["runs"]) for m in (wt, pt) if m is not None)
        lines.append(
            f"| {g:.1f} | {runs} | {spread(wt, 'inter_robot_collisions', '{:.1f}')} | "
            f"{spread(pt, 'inter_robot_collisions', '{:.1f}')} | {diff} | {overlap} | "
            f"{spread(wt, 'environment_collisions', '{:.1f}')} | "
            f"{spread(pt, 'environment_collisions', '{:.1f}')} | "
            f"{spread(wt, 'ppd_magics', '{:.2f}')} | {spread(pt, 'ppd_magics', '{:.2f}')} |"
        )
    note = (
        "\nCollisions per run and PPD (magics' formula, per run over its robots): mean ± sample "
        "std over runs, in brackets the half-width of the 95 % interval of the mean (Student's "
        "t). \"intervals\": whether WT's and PT's collision intervals overlap (\"apart\": the "
        "difference is larger than the spread).\n"
    )
    return head + "\n".join(lines) + "\n" + note
