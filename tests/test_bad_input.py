"""Bad input (issue 13): the CLI's help, version, list and progress, the sweep's executor
options and its workers on SIGKILL, the guide's dated samples. (How a run ends and what
it leaves: tests/scenarios/runs/test_outcomes.py.)
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from gbp_gtsam.cli import (
    EXIT_BAD_INPUT,
    main,
)
from gbp_gtsam.scenarios.config.scenario import load_scenario
from gbp_gtsam.scenarios.runs import (
    progress_bar,
)

SWEEP_SCRIPT = """
import sys, time
from gbp_gtsam.scenarios.studies.sweep import Case, run_sweep

def slow(case):
    time.sleep(120)
    return {}

if __name__ == "__main__":
    cases = [Case("a", {}, 0), Case("b", {}, 1)]
    run_sweep(cases, slow, sys.argv[1], executor="process", workers=2, progress=False)
"""


def _children(pid: int) -> set[int]:
    """Every live descendant of ``pid`` (from /proc)."""
    kids: dict[int, list[int]] = {}
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                ppid = int((d / "stat").read_text().rsplit(")", 1)[1].split()[1])
            except (OSError, IndexError, ValueError):
                continue
            kids.setdefault(ppid, []).append(int(d.name))
    out, todo = set(), [pid]
    while todo:
        for c in kids.get(todo.pop(), []):
            out.add(c)
            todo.append(c)
    return out


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
def test_sigkill_of_a_process_sweep_takes_its_workers_along(tmp_path):
    script = tmp_path / "sweep_script.py"
    script.write_text(SWEEP_SCRIPT)
    proc = subprocess.Popen([sys.executable, str(script), str(tmp_path / "sweep")])
    try:
        deadline = time.monotonic() + 60
        while len(list((tmp_path / "sweep").glob("cases/*.running"))) < 2:
            assert time.monotonic() < deadline and proc.poll() is None
            time.sleep(0.2)
        family = _children(proc.pid)  # the two workers and the resource tracker
        assert len(family) >= 3
        proc.kill()
        proc.wait()
        deadline = time.monotonic() + 15
        while any(_alive(p) for p in family) and time.monotonic() < deadline:
            time.sleep(0.2)
        assert not [p for p in family if _alive(p)]
    finally:
        proc.kill()
        for p in _children(proc.pid):
            os.kill(p, signal.SIGKILL)


# -------------------------------------------------------------------------------- CLI


def test_version_and_help(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["--version"])
    assert exc.value.code == 0
    from importlib.metadata import version

    assert capsys.readouterr().out.strip() == f"gbp-gtsam {version('gbp_gtsam')}"
    for args in ([], ["run"], ["experiment"], ["list"], ["view"]):
        with pytest.raises(SystemExit):
            main([*args, "--help"])
        text = capsys.readouterr().out
        assert "``" not in text
    with pytest.raises(SystemExit):
        main(["run", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert "(default: the scenario's solver, gbp)" in text  # --solver
    assert "--no-progress no progress on stderr" in text
    assert "--no-gif skip run.gif" in text
    assert "at most this many timesteps (a cap" in text
    for code in ("0 ran, every robot arrived", "2 bad input", "3 ran, some robots did not",
                 "4 the guard flagged", "130 interrupted"):
        assert code in text


def test_scheduler_needs_the_dask_executor(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["experiment", "table1", "--scheduler", "tcp://127.0.0.1:8786"])
    assert exc.value.code == EXIT_BAD_INPUT
    assert "--scheduler needs --executor dask" in capsys.readouterr().err


def test_an_unreachable_dask_scheduler_is_a_quick_clear_error(tmp_path, monkeypatch, capsys):
    pytest.importorskip("distributed")
    from gbp_gtsam.scenarios.studies.sweep import executors

    monkeypatch.setattr(executors, "SCHEDULER_TIMEOUT", 1.0)
    t0 = time.perf_counter()
    code = main(["experiment", "table1", "--executor", "dask", "--scheduler",
                 "tcp://127.0.0.1:9", "--out", str(tmp_path), "--no-progress"])
    assert code == EXIT_BAD_INPUT and time.perf_counter() - t0 < 20
    err = capsys.readouterr().err
    assert "no Dask scheduler answered at 'tcp://127.0.0.1:9' within 1 s" in err
    assert "Traceback" not in err


def test_list_shows_robots_mode_planner_map_duration_and_file(capsys):
    assert main(["list"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0].split() == ["name", "robots", "mode", "planner", "map", "duration", "file"]
    row = next(r.split() for r in lines if r.startswith("junction "))
    sc = load_scenario("junction")
    assert row[1:6] == [str(sc.robots.count), sc.mode, sc.planner, sc.map.name, f"{sc.duration:g}"]
    assert row[-1].endswith("junction.toml")


def test_progress_outside_a_terminal_is_a_line_per_tenth(capsys):
    show = progress_bar(True, "run ")
    for i in range(1, 101):
        show(i, 100)
    lines = capsys.readouterr().err.splitlines()
    assert [ln.split()[1] for ln in lines] == [f"{10 * k}/100" for k in range(1, 11)]
    assert progress_bar(False) is None


def test_examples_numbers_in_the_guide_are_dated_samples():
    guide = (Path(__file__).parents[1] / "docs" / "guide.md").read_text(encoding="utf-8")
    assert "7.412e+02" not in guide and "about 40 iterations" not in guide
