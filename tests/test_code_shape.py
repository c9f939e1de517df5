"""The code's shape rules (issue 24): no function over 80 lines, no module over 600 lines
without its reason written near its top (``# long module: ...``)."""

from __future__ import annotations

import ast
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1] / "gbp_gtsam"
MAX_FUNCTION, MAX_MODULE = 80, 600


def _modules():
    return sorted(PACKAGE.rglob("*.py"))


def test_no_function_is_over_80_lines():
    long = []
    for path in _modules():
        for node in ast.walk(ast.parse(path.read_text("utf-8"))):
            if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
                n = node.end_lineno - node.lineno + 1
                if n > MAX_FUNCTION:
                    long.append(f"{path.relative_to(PACKAGE)}:{node.lineno} {node.name} ({n})")
    assert not long, "functions over 80 lines: " + ", ".join(long)


def test_a_module_over_600_lines_says_why_at_its_top():
    silent = []
    for path in _modules():
        lines = path.read_text("utf-8").splitlines()
        if len(lines) > MAX_MODULE and not any(
            line.startswith("# long module: ") for line in lines[:60]
        ):
            silent.append(f"{path.relative_to(PACKAGE)} ({len(lines)} lines)")
    assert not silent, "modules over 600 lines without '# long module: why': " + ", ".join(
        silent
    )
