"""Run every fenced ```python block of README.md and docs/*.md, so the docs cannot rot.

Each file's blocks run in order in one namespace (a later block may use names an
earlier one defined), in a fresh temporary working directory, with matplotlib's
Agg backend. Blocks that must not run are fenced as ```text (or ```bash).
"""

from __future__ import annotations

import re
import sys
import types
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
