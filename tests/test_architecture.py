"""docs/architecture.md names every module of the package (as `path/from/gbp_gtsam.py`)."""

from __future__ import annotations

from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_every_module_is_named_in_the_architecture_page():
    text = (ROOT / "docs" / "architecture.md").read_text("utf-8")
    package = ROOT / "gbp_gtsam"
    missing = [
        rel
        for rel in (p.relative_to(package).as_posix() for p in sorted(package.rglob("*.py")))
        if f"`{rel}`" not in text
    ]
    assert not missing, "docs/architecture.md does not name: " + ", ".join(missing)


def test_the_architecture_page_names_no_module_that_is_gone():
    import re

    text = (ROOT / "docs" / "architecture.md").read_text("utf-8")
    named = set(re.findall(r"`((?:[a-z_]+/)*[a-z_0-9]+\.py)`", text)) - {
        "tests/test_architecture.py"  # (this test, named where the page says what checks it)
    }
    gone = sorted(n for n in named if not (ROOT / "gbp_gtsam" / n).exists())
    assert not gone, "docs/architecture.md names modules that do not exist: " + ", ".join(gone)
