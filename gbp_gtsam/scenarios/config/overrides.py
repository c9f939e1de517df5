"""``--set SECTION.KEY=VALUE`` items (the CLI's ``run`` and ``experiment``) read as
:meth:`Scenario.replace <gbp_gtsam.scenarios.config.scenario.Scenario.replace>` keywords."""

from __future__ import annotations

import dataclasses
import tomllib
from collections.abc import Sequence
from typing import Any

from gbp_gtsam.scenarios.config.errors import ScenarioError, did_you_mean
from gbp_gtsam.scenarios.config.params import SECTIONS, unknown_key

__all__ = ["set_overrides"]


def set_overrides(items: Sequence[str]) -> dict[str, Any]:
    """``--set section.key=value`` items as :meth:`Scenario.replace` keywords.

    The key is checked here (unknown or renamed keys name the new name); the value by the
    scenario's validator in :meth:`Scenario.replace`, as a file's would be.
    """
    out: dict[str, Any] = {}
    for item in items:
        key, sep, raw = item.partition("=")
        key = key.strip()
        if not sep or not key:
            raise ScenarioError(f"--set {item!r}: expected SECTION.KEY=VALUE")
        if any(c in item for c in "\n\r\x00"):  # TOML would read the rest as other keys
            raise ScenarioError(
                f"--set {item!r}: a line break (or NUL) in {key}'s value; expected one line "
                "SECTION.KEY=VALUE (one --set per key)"
            )
        try:
            value = tomllib.loads(f"v = {raw.strip()}")["v"]
        except tomllib.TOMLDecodeError:
            value = raw.strip()  # a bare word: a string
        except RecursionError:
            raise ScenarioError(f"--set {key}: its value is nested too deep") from None
        section, dot, name = key.partition(".")
        if not dot:
            section, name = "", key
        if section not in SECTIONS or not section and dot:
            raise ScenarioError(
                f"--set {key}: unknown section {section!r}"
                f"{did_you_mean(section, [s for s in SECTIONS if s])}; expected "
                + ", ".join(f"{s}.KEY" for s in SECTIONS if s)
                + " or a top-level key (mode, planner, seed, duration, ...)"
            )
        names = [f.name for f in dataclasses.fields(SECTIONS[section])]
        if name not in names:
            where = f"{section}." if section else ""
            hint = " (the map's geometry is set in the file)" if section == "map" else ""
            raise ScenarioError(f"--set {unknown_key(where, name, names)}{hint}")
        out[f"{section}__{name}" if section else name] = value
    return out
