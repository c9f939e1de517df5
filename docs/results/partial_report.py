"""An experiment's report of the runs its sweep has finished so far.

A sweep stopped before its end (the 600-robot comms-failure sweep, whose jammed PT runs
take 15–30 minutes each) keeps every finished run in its folder; ``gbp-gtsam experiment``
writes its report only when every case has run. This writes the experiment's own report
files (for comms-failure: ``comms_failure.md``, the per-run and per-setting CSVs and the two
figures) from every finished record in the folder's ``cases/`` (status ``ok``; the
manifest lists only the last sweep's cases, and a sweep resumed over part of the cases
leaves the others' records out of it) into OUT, and prints how many runs each setting has,
so that a table of unequal run counts says so.

    python docs/results/partial_report.py comms-failure runs/comms-600 OUT [--seeds 3]
"""

from __future__ import annotations

import argparse
import collections
from pathlib import Path

from gbp_gtsam.scenarios.studies import EXPERIMENTS
from gbp_gtsam.scenarios.studies.sweep.store import read_record


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("experiment", choices=sorted(EXPERIMENTS))
    ap.add_argument("folder", type=Path, help="the sweep's results folder (its cases/*.json)")
    ap.add_argument("out", type=Path, help="where the report files go (made if missing)")
    ap.add_argument("--seeds", type=int, help="only the runs of seeds 0 .. SEEDS - 1")
    args = ap.parse_args()
    found = [read_record(f) for f in sorted((args.folder / "cases").glob("*.json"))]
    records = [r for r in found if r is not None and r.get("status") == "ok"]
    if args.seeds is not None:
        records = [r for r in records if r["case"]["seed"] < args.seeds]
    records.sort(key=lambda r: r["case"]["name"])
    if not records:
        raise SystemExit(f"{args.folder}: no finished record (cases/*.json with status ok)")
    args.out.mkdir(parents=True, exist_ok=True)
    rep = EXPERIMENTS[args.experiment].report(records, args.out)
    counts = collections.Counter(
        tuple(sorted((k, v) for k, v in r["case"]["params"].items() if k != "tags"))
        for r in records
    )
    print(f"{len(records)} finished runs in {args.folder}; runs per setting:")
    for key, n in sorted(counts.items()):
        print(f"  {n}  " + ", ".join(f"{k}={v}" for k, v in key))
    print(rep.get("text", ""))


if __name__ == "__main__":
    main()
