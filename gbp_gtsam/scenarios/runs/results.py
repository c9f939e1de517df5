"""The results folder of a run: its format, written and read in this one module.

A run writes into its folder ``out``:

* ``metrics.json``: the run's report (scenario, seed, versions, collisions, path deviation,
  makespan, per-robot status and times, the distributed-vs-LM gap if recorded);
* ``trajectories.csv``: ``t, robot, x, y, vx, vy`` per timestep and robot;
* ``paths.json``: every robot's start, goal, global path and spawn time;
* ``flow.csv`` (and ``flow.png``): the in- and outflow per time bin;
* ``trajectories.png`` and ``run.gif``: the map, global paths and trajectories;
* ``view.html`` and ``view_data.json``: the browser replay and its data (docs/viewer.md);
* ``run_complete.json`` (:data:`MARKER`): written last, once every other file is in place
  (its absence means the folder is not one complete set of results).

The folder is checked for writability before anything runs (:func:`prepare_output`).
Files are written into a staging folder inside ``out`` and renamed into place; result
files of an earlier run that this run does not rewrite (e.g. ``run.gif`` of a ``--no-gif``
rerun) are removed. Nothing else in ``out`` is touched.
"""

from __future__ import annotations

import json
import os
import shutil
import tempfile
import time
from pathlib import Path

import numpy as np

from gbp_gtsam.scenarios.config.scenario import Scenario
from gbp_gtsam.scenarios.runs.flow import Flow, write_flow
from gbp_gtsam.scenarios.runs.progress import progress_bar
from gbp_gtsam.scenarios.runs.record import RunRecord
from gbp_gtsam.scenarios.runs.report import RunReport, jsonable, round9, run_title


class OutputError(OSError):
    """The results folder cannot be written; raised before the run (:func:`prepare_output`)."""


#: Every file a run writes into its results folder; a rerun into the same folder removes
#: those it does not rewrite (nothing else is ever deleted).
RESULT_FILES = (
    "metrics.json",
    "flow.csv",
    "flow.png",
    "trajectories.csv",
    "paths.json",
    "trajectories.png",
    "run.gif",
    "view.html",
    "view_data.json",
)
#: Written last, once every result file is in place: the folder holds one complete run.
MARKER = "run_complete.json"
_STAGE_PREFIX = ".partial-"

def prepare_output(out: str | Path) -> Path:
    """Create the results folder ``out`` if needed and check it is writable (before a run).

    Leftover staging folders of an earlier, killed run (``.partial-*``) are removed.

    Raises:
        OutputError: ``out`` is an existing file, or cannot be created or written.
    """
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise OutputError(f"results folder {out}: is an existing file; expected a folder")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputError(
            f"results folder {out}: cannot be created ({exc.strerror or exc})"
        ) from None
    try:
        fd, probe = tempfile.mkstemp(dir=out, prefix=".write-test-")
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        raise OutputError(f"results folder {out}: not writable ({exc.strerror or exc})") from None
    for old in out.glob(f"{_STAGE_PREFIX}*"):
        if old.is_dir():
            shutil.rmtree(old, ignore_errors=True)
    return out


def write_results(
    out: Path,
    scenario: Scenario,
    rec: RunRecord,
    report: RunReport,
    plots: bool,
    gif: bool,
    progress: bool = False,
    flow: Flow | None = None,
) -> list[str]:
    """``metrics.json``, ``trajectories.csv``, ``paths.json``, PNG, GIF and viewer into ``out``
    (and ``flow.csv``/``flow.png`` of ``flow``, if given).

    Everything is written into a staging folder inside ``out`` first, then renamed into
    place; result files of an earlier run that are not rewritten are removed; the marker
    :data:`MARKER` is written last. Returns the names of the files written.
    """
    out = prepare_output(out)
    (out / MARKER).unlink(missing_ok=True)  # from here on the folder is not complete
    stage = Path(tempfile.mkdtemp(dir=out, prefix=_STAGE_PREFIX))
    try:
        _write_files(stage, scenario, rec, report, plots, gif, progress)
        if flow is not None:
            write_flow(stage, flow, plot=plots, title=scenario.name)
        written = sorted(p.name for p in stage.iterdir() if p.is_file())
        for name in RESULT_FILES:
            if name not in written:
                (out / name).unlink(missing_ok=True)
        for name in written:
            os.replace(stage / name, out / name)
        atomic_text(
            out / MARKER,
            json.dumps(
                {
                    "scenario": scenario.name,
                    "outcome": report.outcome,
                    "summary": report.summary,
                    "files": written,
                    "finished": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
                },
                indent=1,
            ),
        )
    finally:
        shutil.rmtree(stage, ignore_errors=True)
    return written


def atomic_text(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` through a temporary file beside it, replaced atomically."""
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text(text, encoding="utf-8")
    os.replace(tmp, path)


def _write_files(
    out: Path,
    scenario: Scenario,
    rec: RunRecord,
    report: RunReport,
    plots: bool,
    gif: bool,
    progress: bool,
) -> None:
    (out / "metrics.json").write_text(report.to_json())
    rows = []
    for j in range(rec.positions.shape[1]):
        present = ~np.isnan(rec.positions[:, j, 0])
        for t, p, v in zip(
            rec.times[present], rec.positions[present, j], rec.velocities[present, j], strict=True
        ):
            rows.append((t, j, p[0], p[1], v[0], v[1]))
    rows.sort()
    np.savetxt(
        out / "trajectories.csv",
        np.array(rows).reshape(-1, 6),
        delimiter=",",
        header="t,robot,x,y,vx,vy",
        comments="",
        fmt=["%.4f", "%d", "%.6f", "%.6f", "%.6f", "%.6f"],
    )
    paths = [
        {
            "robot": j,
            "start": rec.starts[j].tolist(),
            "goal": rec.goals[j].tolist(),
            "spawned_at": round9(float(rec.spawn_times[j])),
            "path": np.asarray(rec.paths[j]).tolist(),
        }
        for j in range(len(rec.paths))
    ]
    (out / "paths.json").write_text(json.dumps(paths, indent=1))
    if plots:
        from gbp_gtsam import viz

        viz.plot_run(
            scenario.map,
            rec,
            out / "trajectories.png",
            title=run_title(report),
            status=[x.to_dict() for x in report.robot_status],
        )
        if gif and rec.horizons:
            viz.animate_run(
                scenario.map,
                rec,
                out / "run.gif",
                radius=scenario.robots.radius,
                title=f"{scenario.name}: {scenario.mode.upper()}, {scenario.planner}",
                progress=progress_bar(progress, "run.gif "),
            )
        from gbp_gtsam.viewer import write_run_view

        write_run_view(out, scenario, rec, jsonable(report.to_dict()))
