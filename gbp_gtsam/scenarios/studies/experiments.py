"""The paper's experiments by name, and :func:`run_experiment`: run (or resume) one's sweep
and write its report.

Each experiment is a small frozen dataclass listing its axes and defaults (change a field
with :func:`dataclasses.replace` to run a variant), one module each: :mod:`.table1`,
:mod:`.comms_failure`, :mod:`.distributed_vs_centralised`, :mod:`.junction_flow`. Its
:meth:`cases` builds the :class:`~gbp_gtsam.scenarios.studies.sweep.Case` list,
:func:`~gbp_gtsam.scenarios.studies.cases.run_case` runs one case in any worker (the case
params are described there), and its :meth:`report` writes the CSV / Markdown / PNG files
from the records::

    from gbp_gtsam.scenarios.studies import EXPERIMENTS, run_experiment
    exp = EXPERIMENTS["comms-failure"]
    paths = run_experiment(exp, "out/comms", seeds=2, executor="serial")
"""

from __future__ import annotations

import dataclasses
import math
import os
from collections.abc import Mapping, Sequence
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from gbp_gtsam.scenarios.runs.results import prepare_output
from gbp_gtsam.scenarios.studies.cases import check_cases, run_case
from gbp_gtsam.scenarios.studies.comms_failure import CommsFailure
from gbp_gtsam.scenarios.studies.distributed_vs_centralised import DistributedVsCentralised
from gbp_gtsam.scenarios.studies.junction_flow import JunctionFlow
from gbp_gtsam.scenarios.studies.sweep.case import Case
from gbp_gtsam.scenarios.studies.sweep.runner import Executor, check_workers, run_sweep
from gbp_gtsam.scenarios.studies.table1 import Table1

__all__ = ["EXPERIMENTS", "MAX_CASES", "Experiment", "run_experiment", "with_settings"]

#: A sweep of at most this many cases (each a run of seconds to minutes; the largest
#: shipped experiment, distributed-vs-centralised with --full, has 85):
#: ``--seeds 100000000`` built 1.6e9 cases before running one.
MAX_CASES = 100_000

#: One of the paper's experiments.
Experiment = Table1 | CommsFailure | DistributedVsCentralised | JunctionFlow

#: The experiments by CLI name (frozen dataclasses: ``dataclasses.replace`` to change one).
EXPERIMENTS: dict[str, Experiment] = {
    "table1": Table1(),
    "comms-failure": CommsFailure(),
    "distributed-vs-centralised": DistributedVsCentralised(),
    "junction-flow": JunctionFlow(),
}


def _with_changes(
    experiment: Experiment | str, full: bool, duration: float | None, changes: dict[str, Any]
) -> Experiment:
    """The experiment (by name or itself) with ``changes`` and ``duration`` applied."""
    exp = EXPERIMENTS[experiment] if isinstance(experiment, str) else experiment
    if duration is not None:
        if not hasattr(exp, "duration"):
            raise ValueError(f"experiment {exp.name!r} has no duration to set")
        if not (math.isfinite(duration) and duration > 0):
            raise ValueError(f"--duration = {duration!r}: expected a finite number > 0 (s)")
        changes["full_duration" if full else "duration"] = float(duration)
    if changes:
        exp = dataclasses.replace(exp, **changes)
    return exp


def _check_count(exp: Experiment, seeds: int | None, robots: int | None, full: bool) -> None:
    """At most :data:`MAX_CASES` cases, estimated from one seed's before they are built."""
    if seeds is None:
        return  # the experiment's own counts
    if seeds < 1:
        raise ValueError(f"--seeds = {seeds!r}: expected an integer >= 1")
    one = len(exp.cases(seeds=1, robots=robots, full=full))
    per_seed = max(len(exp.cases(seeds=2, robots=robots, full=full)) - one, 1)
    fixed = one - per_seed  # cases run once whatever the seeds (the frozen states)
    total = fixed + per_seed * seeds
    if total > MAX_CASES:
        raise ValueError(
            f"--seeds = {seeds}: {fixed + per_seed * seeds:,} cases ({per_seed} settings x "
            f"{seeds} seeds" + (f" + {fixed}" if fixed else "") + f"), expected at most "
            f"{MAX_CASES:,} (MAX_CASES of gbp_gtsam.scenarios.studies.experiments): at most "
            f"{(MAX_CASES - fixed) // per_seed:,} seeds for {exp.name}"
        )


def with_settings(cases: Sequence[Case], settings: Mapping[str, Any], name: str) -> list[Case]:
    """``cases`` with the scenario overrides ``settings`` (``--set``: ``section__key`` ->
    value) added to every case's params; a case's id changes with them, so a folder resumed
    with other settings runs its cases anew beside the old ones.

    Raises:
        ValueError: a key the experiment itself sets per case (an axis such as
            ``planning__comms_failure``, or ``mode``, ``duration``, ``robots__count``), or
            ``seed`` (the cases' seeds are the sweep's: ``--seeds``).
    """
    if not settings:
        return list(cases)
    if "seed" in settings:
        raise ValueError("--set seed: an experiment's runs take their seeds from the sweep "
                         "(0 .. --seeds - 1); expected --seeds N")
    for c in cases:
        both = sorted(set(settings) & set(c.params))
        if both:
            key = both[0].replace("__", ".", 1)
            raise ValueError(
                f"--set {key}: experiment {name!r} sets {key} itself in its cases (case "
                f"{c.name}: {key} = {c.params[both[0]]!r}); expected a key it does not sweep "
                "or set (e.g. planning.horizon, tracking.sigma_tracking)"
            )
    return [Case(c.name, {**c.params, **settings}, c.seed) for c in cases]


def _settings_line(settings: Mapping[str, Any]) -> str:
    """The report's first line when every run had ``settings`` (``--set``), else ""."""
    if not settings:
        return ""
    items = ", ".join(f"{k.replace('__', '.', 1)} = {v!r}" for k, v in sorted(settings.items()))
    return f"settings of every run: {items}\n"


def _summary(text: str, records: Sequence[Mapping[str, Any]]) -> str:
    """The report's text, then the failed cases (one named) and the flagged ones."""
    failed = [r for r in records if r["status"] == "failed"]
    flagged = [r for r in records if r["status"] == "flagged"]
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
    return text


def run_experiment(
    experiment: Experiment | str,
    out_dir: str | os.PathLike[str],
    *,
    seeds: int | None = None,
    robots: int | None = None,
    full: bool = False,
    executor: Executor = "process",
    workers: int | None = None,
    scheduler: str | None = None,
    progress: bool = True,
    duration: float | None = None,
    settings: Mapping[str, Any] | None = None,
    **changes: Any,
) -> dict[str, Any]:
    """Run (or resume) an experiment's sweep into ``out_dir`` and write its report files.

    ``changes`` replace fields of the experiment first (e.g. ``gammas=(0.0, 0.5)``);
    ``duration`` (s) the simulated time of its runs (``full_duration`` with ``full``), for
    the experiments that have one (Table I, communication failure); ``settings`` scenario
    overrides for every case (:func:`with_settings`; the CLI's ``--set``).

    Returns:
        ``{"records", "paths" (name -> file), "text" (a printable summary), "ran" (how many
        cases ran this time; 0 when everything was resumed)}``.
    """
    exp = _with_changes(experiment, full, duration, changes)
    out = Path(out_dir)
    _check_count(exp, seeds, robots, full)
    cases = with_settings(exp.cases(seeds=seeds, robots=robots, full=full), settings or {},
                          exp.name)
    check_cases(cases)  # every setting valid before anything runs (ScenarioError)
    check_workers(executor, workers, scheduler)
    prepare_output(out)  # a folder that can be written (OutputError)
    started = datetime.now(UTC).isoformat(timespec="milliseconds")
    records = run_sweep(
        cases,
        run_case,
        out,
        executor=executor,
        workers=workers,
        scheduler=scheduler,
        progress=progress,
    )
    # records resumed from disk started before this call
    ran = sum(1 for r in records if r.get("timing", {}).get("started", "") >= started)
    rep = exp.report(records, out)
    return {
        "records": records,
        "paths": rep["paths"],
        "text": _settings_line(settings or {}) + _summary(rep["text"], records),
        "ran": ran,
        "failed": sum(r["status"] == "failed" for r in records),
        "flagged": sum(r["status"] == "flagged" for r in records),
    }
