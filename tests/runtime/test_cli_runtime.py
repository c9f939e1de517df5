"""``gbp-gtsam run SCENARIO --runtime ...`` writes the in-process run's outputs."""

import json
import math

import pytest

from gbp_gtsam.cli import EXIT_NOT_ARRIVED, main


def _numbers(a, b, path="", exact=False):
    """Every leaf of two metrics dicts equal, floats within 1e-9 (``exact``: equal);
    wall times excepted. The path deviations (``ppd*``) are square roots of mean squared
    deviations, ~1e-8 here where robots keep to their lines: their squares are compared
    (the root of a 1e-16 change near zero is 1e-8)."""
    if isinstance(a, dict):
        assert a.keys() == b.keys(), path
        for k in a:
            if k not in ("wall_time_s", "versions", "summary"):  # summary holds the wall time
                _numbers(a[k], b[k], f"{path}.{k}", exact)
    elif isinstance(a, list):
        assert len(a) == len(b), path
        for i, (x, y) in enumerate(zip(a, b, strict=True)):
            _numbers(x, y, f"{path}[{i}]", exact)
    elif isinstance(a, float) and isinstance(b, float) and not exact:
        if path.startswith(".ppd"):
            a, b = a * a, b * b
        assert math.isclose(a, b, rel_tol=1e-9, abs_tol=1e-9), (path, a, b)
    else:
        assert a == b, (path, a, b)


def _run(tmp_path, name, *extra):
    out = tmp_path / name
    code = main(["run", "circle", "--robots", "8", "--steps", "4", "--no-progress", "--no-gif",
                 "--out", str(out), "--accept-flagged", *extra])
    assert code == EXIT_NOT_ARRIVED  # 4 steps: nobody arrives
    return out


def _same_outputs(a, b, exact=False):
    """The same results; ``b``'s ``runtime`` block (networked runs only) aside, which must
    say the run was exact and unflagged."""
    for f in ("trajectories.csv", "paths.json"):
        assert (a / f).read_bytes() == (b / f).read_bytes(), f
    mb = json.loads((b / "metrics.json").read_text())
    block = mb.pop("runtime", None)
    if block is not None:
        assert block["mode"] == "exact" and not block["flagged"], block
        assert block["blocks"]["fresh"] == block["blocks"]["sent"] == block["expected_blocks"]
        assert block["round_timeouts"] == block["blocks"]["missed"] == 0
    _numbers(json.loads((a / "metrics.json").read_text()), mb, exact=exact)
    assert (b / "trajectories.png").exists() and (b / "view.html").exists()


def test_per_robot_runtime_writes_the_in_process_outputs(tmp_path):
    a = _run(tmp_path, "in-process")
    b = _run(tmp_path, "per-robot", "--runtime", "per-robot")
    _same_outputs(a, b)
    assert json.loads((b / "runtime.json").read_text())["runtime"] == "per-robot"


@pytest.mark.slow
def test_zenoh_runtime_writes_the_in_process_outputs(tmp_path):
    """The same files as the per-robot run, every metric equal (not only to 1e-9)."""
    pytest.importorskip("zenoh")
    a = _run(tmp_path, "per-robot", "--runtime", "per-robot")
    b = _run(tmp_path, "zenoh", "--runtime", "zenoh", "--nodes-per-process", "4")
    _same_outputs(a, b, exact=True)
    rt = json.loads((b / "runtime.json").read_text())
    assert rt["workers"] == 2 and rt["timesteps"] == 4
    sent = sum(c["sent"] for c in rt["counters"].values())
    assert sent == rt["expected_blocks"] == sum(c["fresh"] for c in rt["counters"].values())


@pytest.mark.parametrize(
    "extra,match",
    [(["--nodes-per-process", "0"], "nodes-per-process"), (["--faults", "{loss"], "--faults"),
     (["--faults", '{"loss": 2}'], "loss"),
     (["--faults", '{"loss": 0.1}', "--round-timeout", "0"], "round_timeout")],
)
def test_bad_runtime_arguments_are_clear_errors(tmp_path, extra, match):
    with pytest.raises(SystemExit, match=match):
        main(["run", "circle", "--robots", "2", "--steps", "1", "--no-progress",
              "--out", str(tmp_path), "--runtime", "zenoh", *extra])
