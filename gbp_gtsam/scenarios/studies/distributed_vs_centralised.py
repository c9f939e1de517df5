"""GBP against the joint LM optimum: the gap between distributed GBP and the centralised
optimum in operation (per timestep of runs) and at frozen planner states, and the compute
time of each; its cases, CSVs and figures."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from gbp_gtsam.scenarios.studies.statistics import count_or_default, mean_std, number
from gbp_gtsam.scenarios.studies.sweep.case import Case
from gbp_gtsam.scenarios.studies.writers import ok_records, pyplot, write_csv
from gbp_gtsam.viz import plain_text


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
        """One case per frozen state and setting (seed 0)."""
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
        """``(axis, value, overrides)`` of every setting, one axis at a time from the
        baseline (which appears on every axis)."""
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
        """The frozen-state cases, then per seed (``seeds``; None: the experiment's) every
        setting's recorded-gap and timing runs and an LM run per r_comms, ``robots`` robots
        each (None: the experiment's)."""
        default = self.full_seeds if full else self.seeds
        n_seeds = count_or_default(seeds, default, "seeds", self.name)
        n = count_or_default(robots, self.full_robots if full else self.robots, "robots", self.name)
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
        """``dvc_frozen.csv`` (the gap after 10, 25, ... iterations per state and setting)
        and its figure."""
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
        paths = {"frozen_csv": write_csv(out_dir / "dvc_frozen.csv", rows)}
        if recs:
            plt = pyplot()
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
        """Write ``dvc_summary.csv`` (a row per setting), ``dvc_gaps.csv`` (the gap per
        timestep), ``dvc_frozen.csv``, and the figures of the gap, the gap per timestep,
        the compute time and the frozen states; ``text``: a line per frozen run and
        setting."""
        ok = ok_records(records)
        frozen = self._frozen_report(ok, out_dir)
        rows, series = self._summary(ok)
        paths = {
            "csv": write_csv(out_dir / "dvc_summary.csv", rows),
            "gaps_csv": write_csv(out_dir / "dvc_gaps.csv", series),
            "gap_png": out_dir / "dvc_gap.png",
            "series_png": out_dir / "dvc_gap_per_step.png",
            "time_png": out_dir / "dvc_time.png",
        }
        plt = pyplot()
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
        gap, timing, lm_time = _by_kind(ok)
        rows, series = [], []
        for axis, value, over in self._settings():
            k = _dvc_setting(over)
            recs = gap.get(k, [])
            if not recs and k not in timing:
                continue
            lm = lm_time.get(over["planning__r_comms"], [])
            rows.append(_summary_row(axis, value, over, recs, timing.get(k, []), lm))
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
        where = plain_text(self.scenario)
        fig.suptitle(f"Distributed GBP vs the joint LM optimum in operation ({where})")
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


def _by_kind(
    ok: Sequence[Mapping[str, Any]],
) -> tuple[
    dict[tuple[Any, ...], list[Mapping[str, Any]]],
    dict[tuple[Any, ...], list[float]],
    dict[float, list[float]],
]:
    """The ok records of the recorded-gap runs per setting, the GBP wall times per timestep
    per setting, and the LM wall times per timestep per r_comms."""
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
    return gap, timing, lm_time


def _summary_row(
    axis: str,
    value: float | str,
    over: Mapping[str, Any],
    recs: Sequence[Mapping[str, Any]],
    gbp_time: Sequence[float],
    lm_time: Sequence[float],
) -> dict[str, Any]:
    """The summary of one setting: its gap over the recorded-gap runs ``recs``, and the GBP
    and LM wall times per timestep."""
    gaps_all = [g for r in recs for g in r["result"].get("gaps", [])]
    vel_all = [g for r in recs for g in r["result"].get("gaps_velocity", [])]
    gm, _ = mean_std(gaps_all)
    return {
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
        "gap_velocity_mean": mean_std(vel_all)[0],
        "gap_velocity_max": max(vel_all) if vel_all else math.nan,
        "gap_final_mean": mean_std([number(r["result"].get("gap_final")) for r in recs])[0],
        "gbp_time_per_step_s": mean_std(gbp_time)[0],
        "lm_time_per_step_s": mean_std(lm_time)[0],
        "gap_run_time_per_step_s": mean_std(
            [r["result"]["wall_time_per_step_s"] for r in recs]
        )[0],
    }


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
