"""The docs cannot rot: README.md's and docs/*.md's code, commands and samples are run.

Every ```python block runs (below); every command of a ```bash block is run or checked (see
"every command of the docs"); every printed sample marked ``<!-- sample: COMMAND -->`` is
compared with what COMMAND prints today; every ```toml block parses (a whole scenario file
loads). The documentation site itself is built by ``mkdocs build --strict`` in .ci/run.

Each file's blocks run in order in one namespace (a later block may use names an
earlier one defined), in a fresh temporary working directory, with matplotlib's
Agg backend. Python that must not run is fenced as ```text.
"""

from __future__ import annotations

import contextlib
import io
import os
import re
import shlex
import subprocess
import sys
import types
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import matplotlib
import pytest

matplotlib.use("Agg")

ROOT = Path(__file__).resolve().parents[1]
DOC_FILES = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]

#: A block opens with a line that is exactly ```python and ends at the next ``` line.
_FENCE = re.compile(r"^```python[ \t]*\n(.*?)^```[ \t]*$", re.MULTILINE | re.DOTALL)


def python_blocks(path: Path) -> list[tuple[int, str]]:
    """``(first line number, source)`` of every ```python block of ``path``."""
    text = path.read_text(encoding="utf-8")
    return [(text.count("\n", 0, m.start(1)) + 1, m.group(1)) for m in _FENCE.finditer(text)]


def test_fence_parser_finds_blocks_and_skips_text_fences(tmp_path):
    sample = "a\n```python\nx = 1\n```\n```text\nnot run\n```\n```python\ny = x\n```\n"
    path = tmp_path / "sample.md"
    path.write_text(sample, encoding="utf-8")
    assert python_blocks(path) == [(3, "x = 1\n"), (9, "y = x\n")]


@pytest.mark.parametrize("path", DOC_FILES, ids=lambda p: str(p.relative_to(ROOT)))
def test_python_blocks_run(path: Path, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    # a real module, so that dataclasses, pickling and typing can look the blocks' classes up
    module = types.ModuleType(f"_docs_{path.stem.replace('-', '_')}")
    monkeypatch.setitem(sys.modules, module.__name__, module)
    namespace = module.__dict__
    for line, source in python_blocks(path):
        # pad with blank lines so tracebacks give the line number in the .md file
        # dont_inherit: this file's `from __future__ import annotations` must not leak in
        code = compile("\n" * (line - 1) + source, str(path), "exec", dont_inherit=True)
        try:
            exec(code, namespace)  # noqa: S102 - running our own documentation
        finally:
            import matplotlib.pyplot as plt

            plt.close("all")


def test_every_new_doc_has_runnable_code():
    for name in ("guide.md", "gbp.md", "adding-a-factor.md"):
        assert python_blocks(ROOT / "docs" / name), f"docs/{name} has no ```python block"


def test_guide_numbers_of_the_example_are_what_it_prints():
    """docs/guide.md quotes the example's cost and iteration counts: they must be current."""
    import importlib.util

    from gbp_gtsam.solvers import GBPConfig, solve_gbp, solve_lm

    spec = importlib.util.spec_from_file_location(
        "_guide_example", ROOT / "examples" / "01_centralised_vs_distributed.py"
    )
    example = importlib.util.module_from_spec(spec)
    sys.modules["_guide_example"] = example
    spec.loader.exec_module(example)
    graph, initial = example.build()
    guide = (ROOT / "docs" / "guide.md").read_text(encoding="utf-8")
    cost = graph.error(solve_lm(graph, initial).values)
    assert f"cost (result, reference)       {cost:.3e}, {cost:.3e}" in guide
    damped, plain = (
        solve_gbp(graph, initial, GBPConfig(max_iterations=300, damping=d)) for d in (0.3, 0.0)
    )
    assert damped.converged and plain.converged
    assert (
        f"converges in {damped.iterations} iterations with damping 0.3 and in "
        f"{plain.iterations}\nwithout" in guide
    )


# -- every command of the docs ---------------------------------------------------------------
#
# Every line of a ```bash block of README.md and docs/*.md is a command (a trailing `\`
# continues it, `#` starts a comment) and is classified by `plan`; a command nothing here
# knows fails `test_every_documented_command_is_known`, so a new one cannot slip in untested.
#
# * `gbp-gtsam ...` runs through `gbp_gtsam.cli.main`, the doc file's commands in order in one
#   temporary folder (with `examples/` and `benchmarks/` linked in). In the default run each
#   `run` is capped to a few timesteps (`--steps`) and an `experiment` is parsed only; with
#   `pytest -m slow` every `run` and every experiment without `--full` runs in full, and its
#   exit code must be the documented one (DOCUMENTED_EXIT, else 0).
# * `python examples/...` runs as a subprocess (in full: they take seconds).
# * `python benchmarks/...`: its `--help` must accept every option the docs pass it (the
#   benchmarks themselves take minutes to hours and print measurements, not samples).
# * installing (`python3 -m venv`, `. .venv/bin/activate`, `pip install`) and the checks CI
#   itself runs (`ruff check`, `pytest`, `mypy`, `mkdocs`): `.ci/run` must run the same.
#
# A ```text block right after `<!-- sample: COMMAND -->` is that command's printed output:
# `test_quick_samples_are_what_the_commands_print` (and its slow twin) run COMMAND and find
# every line of the sample in its output, in order: words exactly, numbers to SAMPLE_RTOL,
# numbers below SAMPLE_TINY in magnitude as rounding (any two such agree), the wall-clock
# seconds of a summary line (`N s wall`) not compared, a `...` line skipping any output.

SHELL_FENCE = re.compile(r"^```bash[ \t]*\n(.*?)^```[ \t]*$", re.MULTILINE | re.DOTALL)
SAMPLE = re.compile(
    r"^<!-- sample: (.+?) -->[ \t]*\n```text[ \t]*\n(.*?)^```[ \t]*$", re.MULTILINE | re.DOTALL
)
#: the timesteps a `run` is capped to in the default (quick) test run
QUICK_STEPS = 3
#: samples' numbers agree to this relative tolerance (three significant digits) ...
SAMPLE_RTOL = 5e-3
#: ... and numbers below this in magnitude are rounding (a difference of two optima)
SAMPLE_TINY = 1e-6
#: documented commands that do not exit 0, and why (each is explained where it is shown)
DOCUMENTED_EXIT = {
    # docs/guide.md: the summary samples, both exit code 3
    "gbp-gtsam run circle --robots 2 --no-gif": 3,
    "gbp-gtsam run junction_solo --mode pt --planner straight --seed 1 --duration 20 --no-gif": 3,
    # docs/adding-a-factor.md: the import error it shows
    "gbp-gtsam run examples/planner_factor/junction_speed_limit.toml": 2,
}
#: the samples that take more than a few seconds (`pytest -m slow` compares them)
SLOW_SAMPLES = {
    "gbp-gtsam run junction --mode wt --robots 10 --comms-failure 0.3 --out runs/j-wt",
    "gbp-gtsam run circle --robots 2 --no-gif",
    "gbp-gtsam run junction_solo --mode pt --planner straight --seed 1 --duration 20 --no-gif",
}
INSTALL = ("python3 -m venv", ". .venv/bin/activate", "pip install")
CI_CHECKS = ("ruff check", "pytest", "mypy", "mkdocs serve", "mkdocs build")


@dataclass(frozen=True)
class Step:
    """One documented command: ``kind`` is cli, example, bench, install or ci."""

    kind: str
    text: str
    argv: tuple[str, ...]


def shell_commands(path: Path) -> list[tuple[int, str]]:
    """``(line number, command)`` of every command line of ``path``'s ```bash blocks."""
    text = path.read_text(encoding="utf-8")
    out = []
    for m in SHELL_FENCE.finditer(text):
        first = text.count("\n", 0, m.start(1)) + 1
        pending, start = "", 0
        for k, line in enumerate(m.group(1).splitlines()):
            if not pending:
                start = first + k
            if line.rstrip().endswith("\\"):
                pending += line.rstrip()[:-1] + " "
                continue
            cmd = (pending + line).strip()
            pending = ""
            if cmd and not cmd.startswith("#"):
                out.append((start, cmd))
    return out


def plan(cmd: str) -> list[Step]:
    """The steps of one documented command (``&&`` chains split), or ValueError."""
    steps = []
    for part in re.split(r"\s*&&\s*", cmd):
        argv = tuple(shlex.split(part, comments=True))
        text = " ".join(argv)
        env = argv[1:] if argv and argv[0] == "PYTHONPATH=." else argv
        if any(text.startswith(p) for p in INSTALL):
            steps.append(Step("install", text, argv))
        elif any(text.startswith(p) for p in CI_CHECKS):
            steps.append(Step("ci", text, argv))
        elif argv[:1] == ("gbp-gtsam",):
            steps.append(Step("cli", text, argv[1:]))
        elif argv[:3] == ("python", "-m", "gbp_gtsam"):
            steps.append(Step("cli", text, argv[3:]))
        elif env[:1] == ("python",) and len(env) > 1 and env[1].startswith("examples/"):
            steps.append(Step("example", text, env[1:]))
        elif env[:1] == ("python",) and len(env) > 1 and env[1].startswith("benchmarks/"):
            steps.append(Step("bench", text, env[1:]))
        else:
            raise ValueError(f"a documented command nothing tests: {part!r}")
    return steps


def documented_steps() -> list[tuple[Path, int, Step]]:
    return [(p, line, s) for p in DOC_FILES for line, cmd in shell_commands(p)
            for s in plan(cmd)]


def test_shell_parser_joins_continuations_and_drops_comments(tmp_path):
    path = tmp_path / "s.md"
    path.write_text("```bash\n# a comment\ngbp-gtsam run a \\\n  --seed 2   # why\n\n```\n"
                    "```text\ngbp-gtsam not-run\n```\n", encoding="utf-8")
    assert shell_commands(path) == [(3, "gbp-gtsam run a    --seed 2   # why")]
    assert plan(shell_commands(path)[0][1]) == [
        Step("cli", "gbp-gtsam run a --seed 2", ("run", "a", "--seed", "2"))
    ]
    with pytest.raises(ValueError, match="nothing tests: 'rm -rf x'"):
        plan("pip install . && rm -rf x")


def test_every_documented_command_is_known():
    steps = documented_steps()
    kinds = {s.kind for _, _, s in steps}
    assert {"cli", "example", "bench", "install", "ci"} <= kinds
    ci = (ROOT / ".ci" / "run").read_text(encoding="utf-8")
    for path, line, s in steps:
        where = f"{path.name}:{line}"
        if s.kind == "ci":  # the README's check commands are CI's, verbatim
            head = " ".join(s.argv[:2]) if s.argv[0] in ("ruff", "mkdocs") else s.argv[0]
            if s.text.startswith("mkdocs serve"):
                head = "mkdocs build --strict"
            assert head in ci, f"{where}: {s.text!r}: .ci/run does not run {head!r}"
            if s.argv[:2] == ("ruff", "check"):
                assert s.text in ci, f"{where}: CI's ruff command differs from {s.text!r}"
        elif s.kind == "install":
            assert s.argv[0] in ("python3", ".", "pip"), where
            assert "python3 -m venv .venv" in ci and "pip install --quiet '.[test]'" in ci


def _benchmark_options() -> list[tuple[str, int, Step]]:
    return [(p.name, line, s) for p, line, s in documented_steps() if s.kind == "bench"]


@pytest.mark.parametrize(("doc", "line", "step"), _benchmark_options(),
                         ids=lambda v: v if isinstance(v, str) else None)
def test_documented_benchmark_options_exist(doc, line, step):
    script = ROOT / step.argv[0]
    assert script.is_file(), f"{doc}:{line}: no {step.argv[0]}"
    help_text = subprocess.run(
        [sys.executable, str(script), "--help"], cwd=ROOT, capture_output=True, text=True,
        timeout=120, env={**os.environ, "PYTHONPATH": str(ROOT), "MPLBACKEND": "Agg"},
    )
    assert help_text.returncode == 0, help_text.stderr
    for opt in (a for a in step.argv[1:] if a.startswith("--")):
        assert opt in help_text.stdout, f"{doc}:{line}: {step.argv[0]} has no option {opt}"


def _workdir(tmp_path: Path) -> Path:
    """A fresh folder with the repository's examples/ and benchmarks/ linked in (the
    commands name them relative to a checkout)."""
    for name in ("examples", "benchmarks"):
        (tmp_path / name).symlink_to(ROOT / name, target_is_directory=True)
    return tmp_path


def run_cli(argv: Sequence[str]) -> tuple[int, str]:
    """``gbp-gtsam argv`` in this process: its exit code and everything it printed."""
    from gbp_gtsam.cli import main

    out = io.StringIO()
    # --import-path puts folders on sys.path and PYTHONPATH, and the user's modules land in
    # sys.modules: undone afterwards, so that no later command or test sees them
    path, env, modules = list(sys.path), os.environ.get("PYTHONPATH"), set(sys.modules)
    try:
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(out):
            try:
                code = main(list(argv))
            except SystemExit as exc:  # argparse: --help, or a bad option
                code = int(exc.code or 0)
    finally:
        sys.path[:] = path
        if env is None:
            os.environ.pop("PYTHONPATH", None)
        else:
            os.environ["PYTHONPATH"] = env
        for name in set(sys.modules) - modules:
            if not name.startswith(("gbp_gtsam", "matplotlib", "PIL", "zenoh")):
                del sys.modules[name]
    return code, out.getvalue()


def quick(argv: Sequence[str], slow_max_time: float) -> list[str] | None:
    """The quick form of a documented ``gbp-gtsam`` command, or None to parse it only."""
    argv = list(argv)
    if argv[:1] == ["run"]:
        steps = max(QUICK_STEPS, int(slow_max_time * 10) + 2)  # cover a later --time T
        return [*argv, "--steps", str(steps), "--no-progress", "--no-gif"]
    if argv[:1] == ["view"] and "--png" not in argv:
        return [*argv, "--no-open"] if "--no-open" not in argv else argv
    if argv[:1] == ["experiment"]:
        return None
    return argv


def _times(steps: Sequence[Step]) -> float:
    """The largest ``--time T`` of the commands (0 if none)."""
    ts = [float(s.argv[i + 1]) for s in steps for i, a in enumerate(s.argv) if a == "--time"]
    return max(ts, default=0.0)


def _cli_files() -> list[Path]:
    return [p for p in DOC_FILES if any(s.kind in ("cli", "example") for _, c in
                                        shell_commands(p) for s in plan(c))]


def _run_doc_commands(path: Path, tmp_path: Path, monkeypatch, full: bool) -> None:
    from gbp_gtsam.viewer.chromium import find_chromium

    monkeypatch.chdir(_workdir(tmp_path))
    steps = [s for _, c in shell_commands(path) for s in plan(c) if s.kind in ("cli", "example")]
    latest = _times(steps)
    for s in steps:
        if s.kind == "example":
            r = subprocess.run([sys.executable, *s.argv], capture_output=True, text=True,
                               timeout=900, env={**os.environ, "MPLBACKEND": "Agg"})
            assert r.returncode == 0, f"{path.name}: {s.text}: {r.stderr[-2000:]}"
            continue
        if "--png" in s.argv and find_chromium() is None:
            continue  # (tests/viewer/test_snapshot.py says why it is skipped)
        if "--full" in s.argv:  # the paper's sizes: hours (docs/reproducing.md)
            code, out = run_cli(["experiment", "--help"])
            assert code == 0 and all(a in out or not a.startswith("-") for a in s.argv[1:])
            continue
        argv = list(s.argv) if full else quick(s.argv, latest)
        if argv is None:  # parsed only: the options exist and take these values
            from gbp_gtsam.cli import _parser

            _parser().parse_args(list(s.argv))
            continue
        if full and argv[:1] == ["view"] and "--png" not in argv and "--no-open" not in argv:
            argv.append("--no-open")
        code, out = run_cli(argv)
        want = DOCUMENTED_EXIT.get(s.text, 0)
        allowed = {want} if full else {want, 3} if argv[:1] == ["run"] else {want}
        assert code in allowed, f"{path.name}: {s.text} (ran {argv}) exited {code}:\n{out[-3000:]}"
        assert "Traceback" not in out, out


@pytest.mark.parametrize("path", _cli_files(), ids=lambda p: p.name)
def test_documented_commands_run(path, tmp_path, monkeypatch):
    """Every documented gbp-gtsam / example command, capped to a few timesteps."""
    _run_doc_commands(path, tmp_path, monkeypatch, full=False)


@pytest.mark.slow
@pytest.mark.parametrize("path", _cli_files(), ids=lambda p: p.name)
def test_documented_commands_run_in_full(path, tmp_path, monkeypatch):
    """Every documented gbp-gtsam / example command as written, exit code as documented."""
    _run_doc_commands(path, tmp_path, monkeypatch, full=True)


# -- the printed samples ---------------------------------------------------------------------
_NUMBER = re.compile(r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?")


def _numbers_agree(a: str, b: str) -> bool:
    x, y = float(a), float(b)
    if abs(x) < SAMPLE_TINY and abs(y) < SAMPLE_TINY:
        return True
    return abs(x - y) <= SAMPLE_RTOL * max(abs(x), abs(y))


def line_matches(sample: str, actual: str) -> bool:
    """``actual`` says what ``sample`` says: the same words, numbers within tolerance
    (wall-clock seconds not compared)."""
    s = re.sub(r"\d+ s wall", "_ s wall", sample.strip())
    a = re.sub(r"\d+ s wall", "_ s wall", actual.strip())
    if _NUMBER.split(s) != _NUMBER.split(a):
        return False
    return all(_numbers_agree(x, y) for x, y in zip(_NUMBER.findall(s), _NUMBER.findall(a),
                                                     strict=True))


def sample_matches(sample: str, output: str) -> str | None:
    """None if every line of ``sample`` is found in ``output`` in order (``...`` skips),
    else the first sample line that is not."""
    lines = [ln for ln in output.splitlines() if ln.strip()]
    k = 0
    for want in sample.splitlines():
        if not want.strip() or want.strip() == "...":
            continue
        if want.startswith("$ "):  # the transcript's command line itself
            continue
        while k < len(lines) and not line_matches(want, lines[k]):
            k += 1
        if k == len(lines):
            return want
        k += 1
    return None


def test_sample_comparison_words_exactly_numbers_within_tolerance():
    out = "gbp vs lm\n  keys   12\n  max mean difference   3.1e-09\n  cost  6.6841e+01\n"
    assert sample_matches("gbp vs lm\n  keys   12\n...\n  cost  6.684e+01", out) is None
    assert sample_matches("  max mean difference   2.9e-09", out) is None  # rounding
    assert sample_matches("  cost  6.80e+01", out) == "  cost  6.80e+01"  # a number moved
    assert sample_matches("  keys 12", out) == "  keys 12"  # spacing is part of the words
    assert sample_matches("  kees   12", out) == "  kees   12"  # a word changed
    assert sample_matches("  cost  6.684e+01\ngbp vs lm", out) == "gbp vs lm"  # order
    wall = "c: ran, 600 steps (60 s simulated, 12 s wall); 0 of 2 robots arrived"
    assert line_matches("c: ran, 600 steps (60 s simulated, 47 s wall); 0 of 2 robots arrived",
                        wall)


def documented_samples() -> list[tuple[Path, int, str, str]]:
    out = []
    for p in DOC_FILES:
        text = p.read_text(encoding="utf-8")
        for m in SAMPLE.finditer(text):
            out.append((p, text.count("\n", 0, m.start()) + 1, m.group(1).strip(), m.group(2)))
    return out


def _check_sample(path, line, cmd, sample, tmp_path, monkeypatch) -> None:
    monkeypatch.chdir(_workdir(tmp_path))
    (step,) = plan(cmd)
    # a fresh process, as a user's: nothing another test imported or put on sys.path
    argv = (["-m", "gbp_gtsam", *step.argv, *["--no-progress"] * (step.argv[0] == "run")]
            if step.kind == "cli" else list(step.argv))
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    r = subprocess.run([sys.executable, *argv], capture_output=True, text=True, timeout=1800,
                       env={**env, "MPLBACKEND": "Agg"})
    out = r.stdout + r.stderr
    assert r.returncode == DOCUMENTED_EXIT.get(cmd, 0), out[-3000:]
    missing = sample_matches(sample, out)
    assert missing is None, (
        f"{path.name}:{line}: the sample of {cmd!r} is stale; this line is not in what it "
        f"prints today:\n{missing}\n--- it prints:\n{out[-4000:]}"
    )


@pytest.mark.parametrize(
    ("path", "line", "cmd", "sample"),
    [s for s in documented_samples() if s[2] not in SLOW_SAMPLES],
    ids=lambda v: f"{v.name}" if isinstance(v, Path) else None,
)
def test_quick_samples_are_what_the_commands_print(path, line, cmd, sample, tmp_path,
                                                   monkeypatch):
    _check_sample(path, line, cmd, sample, tmp_path, monkeypatch)


@pytest.mark.slow
@pytest.mark.parametrize(
    ("path", "line", "cmd", "sample"),
    [s for s in documented_samples() if s[2] in SLOW_SAMPLES],
    ids=lambda v: f"{v.name}" if isinstance(v, Path) else None,
)
def test_slow_samples_are_what_the_commands_print(path, line, cmd, sample, tmp_path,
                                                  monkeypatch):
    _check_sample(path, line, cmd, sample, tmp_path, monkeypatch)


def test_every_sample_is_checked():
    samples = documented_samples()
    assert len(samples) >= 5
    assert {c for _, _, c, _ in samples} >= SLOW_SAMPLES


# -- the TOML snippets -----------------------------------------------------------------------
_TOML = re.compile(r"^```toml[ \t]*\n(.*?)^```[ \t]*$", re.MULTILINE | re.DOTALL)


@pytest.mark.parametrize("path", [p for p in DOC_FILES if _TOML.search(p.read_text("utf-8"))],
                         ids=lambda p: p.name)
def test_toml_snippets_parse_and_whole_scenarios_load(path, tmp_path):
    """Every ```toml block is valid TOML; one that is a whole scenario file (a name and a
    [map]) loads and validates as one."""
    import tomllib

    from gbp_gtsam.scenarios.config.scenario import load_scenario

    for k, block in enumerate(_TOML.findall(path.read_text(encoding="utf-8"))):
        table = tomllib.loads(block)
        if "name" in table and "map" in table:
            file = tmp_path / f"snippet{k}.toml"
            file.write_text(block, encoding="utf-8")
            assert load_scenario(file).name == table["name"]
