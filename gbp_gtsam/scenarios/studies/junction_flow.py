"""The junction's throughput: sweep the spawn rate λ, measure robots in and out per second,
and find the largest rate the junction sustains; its cases, CSVs and figure."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from gbp_gtsam.scenarios.studies.statistics import count_or_default, mean_std, number
from gbp_gtsam.scenarios.studies.sweep.case import Case
from gbp_gtsam.scenarios.studies.writers import ok_records, pyplot, write_csv
from gbp_gtsam.viz import plain_text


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
        """``seeds`` runs (None: ``runs``, ``full_runs`` with ``full``) per spawn rate."""
        n_seeds = count_or_default(seeds, self.full_runs if full else self.runs, "seeds", self.name)
        count_or_default(robots, 1, "robots", self.name)  # refused here if not a count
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
        """Write ``junction_flow_runs.csv`` (a row per run), ``junction_flow_means.csv`` (a
        row per rate) and ``junction_flow.png``; ``text``: a line per rate and the largest
        sustained rate (also ``largest_sustained``, None if no rate was)."""
        runs = _runs(records)
        means = _means(runs)
        largest = None
        for m in means:  # every run at this and every smaller rate sustained
            if m["sustained_runs"] != m["runs"]:
                break
            largest = m["rate"]
        paths = {
            "runs_csv": write_csv(out_dir / "junction_flow_runs.csv", runs),
            "means_csv": write_csv(out_dir / "junction_flow_means.csv", means),
            "png": out_dir / "junction_flow.png",
        }
        self._plot(means, largest, paths["png"])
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

    def _plot(self, means: Sequence[Mapping[str, Any]], largest: float | None, path: Path) -> None:
        """Measured in- and out-rate, and the mean wait in the spawn queue, against λ."""
        plt = pyplot()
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
        fig.suptitle(f"{plain_text(self.scenario)}: flow vs spawn rate ({self.mode.upper()}, "
                     f"γ = {self.comms_failure:g})")
        fig.tight_layout()
        fig.savefig(path, dpi=110)
        plt.close(fig)


def _runs(records: Sequence[Mapping[str, Any]]) -> list[dict[str, Any]]:
    """One row per ok run (its flow summary, arrivals, collisions), by rate and seed."""
    runs = []
    for r in ok_records(records):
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
                "in_rate": number(f.get("in_rate")),
                "out_rate": number(f.get("out_rate")),
                "sustained": f.get("sustained"),
                "queue_max": f.get("queue_max"),
                "spawn_delay_mean_s": number(f.get("spawn_delay_mean_s")),
                "spawn_delay_max_s": number(f.get("spawn_delay_max_s")),
                "inter_robot_collisions": res["inter_robot_collisions"],
                "environment_collisions": res["environment_collisions"],
                "not_arrived": " ".join(
                    f"{k}:{n}" for k, n in (res.get("reasons") or {}).items()
                ),
                "wall_time_s": res["wall_time_s"],
            }
        )
    runs.sort(key=lambda x: (x["rate"], x["seed"]))
    return runs


def _means(runs: Sequence[Mapping[str, Any]]) -> list[dict[str, Any]]:
    """Per rate: the runs, mean and std of the rates, the queue wait and the collisions,
    and how many runs were sustained."""
    means = []
    for lam in sorted({x["rate"] for x in runs}):
        sel = [x for x in runs if x["rate"] == lam]
        row: dict[str, Any] = {"rate": lam, "runs": len(sel)}
        for k in ("in_rate", "out_rate", "spawn_delay_mean_s", "inter_robot_collisions"):
            row[f"{k}_mean"], row[f"{k}_std"] = mean_std([number(x[k]) for x in sel])
        row["sustained_runs"] = sum(bool(x["sustained"]) for x in sel)
        means.append(row)
    return means
