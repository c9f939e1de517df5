"""The progress line on stderr and the bar on a terminal."""

from __future__ import annotations

import io

from gbp_gtsam.scenarios.studies.sweep import run_sweep
from gbp_gtsam.scenarios.studies.sweep.progress import Progress, hms

from . import sweep_cases


def test_progress_output(tmp_path, capsys):
    run_sweep(sweep_cases.make_cases(2), sweep_cases.draw, tmp_path, executor="serial")
    err = capsys.readouterr().err
    assert "sweep: 2/2 done, 0 failed" in err and "\r" not in err
    cases = sweep_cases.make_cases(2)
    run_sweep(cases, sweep_cases.draw, tmp_path, executor="serial", progress=False)
    assert capsys.readouterr().err == ""

    class TTY(io.StringIO):
        def isatty(self) -> bool:
            return True

    stream = TTY()
    bar = Progress(total=4, skipped=1, enabled=True, stream=stream)
    bar.update("ok", "a")
    bar.update("failed", "b")
    bar.close()
    out = stream.getvalue()
    assert out.startswith("\r[") and out.endswith("\n")
    assert "3/4 done, 1 resumed, 1 failed" in out and "ETA" in out


def test_elapsed_and_eta_read_as_minutes_then_hours():
    assert hms(65.4) == "01:05" and hms(3599.6) == "1:00:00" and hms(3725) == "1:02:05"
