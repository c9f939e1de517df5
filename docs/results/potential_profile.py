"""What the reproduction scripts that compare our obstacle potential with magics' share
(``blurred_field_check.py``, ``magics_comms_check.py``; run as ``python
docs/results/NAME.py``, so this folder is on their import path): which potential a case
ran, and the table of the potentials across an obstacle's side."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np


def potential_of(params: Mapping[str, Any], overrides: Mapping[str, Mapping[str, Any]]) -> str:
    """The name of the potential whose ``overrides`` a case's ``params`` hold ("?" if none)."""
    for name, over in overrides.items():
        if all(params.get(k) == v for k, v in over.items()):
            return name
    return "?"


def profile_table(
    base: Any,
    field: Any,
    fields: Sequence[str],
    overrides: Mapping[str, Mapping[str, Any]],
    x: np.ndarray,
    dist: np.ndarray,
    what: str,
) -> str:
    """Per row of ``x`` (``(n, 4)`` robot states, their centres at ``dist`` m from the side
    named ``what``), for each potential in ``fields`` (``base`` with ``overrides[name]``):
    ``h`` and the pull ``h·|∂h/∂p|/σ_o²``, the size of the obstacle factor's gradient step
    (the cost is ``h²/2σ_o²``), from the planner's own obstacle kind; a Markdown table."""
    from gbp_gtsam.scenarios.planning.config import PlannerConfig
    from gbp_gtsam.scenarios.planning.terms import paper_terms

    cols = {}
    for name in fields:
        sc = base.replace(**overrides[name])
        (kind,) = [t.kind for t in paper_terms(PlannerConfig.from_scenario(sc), field)
                   if t.name == "obstacle"]
        e, (j,) = kind.error((x,), {})
        pull = e[:, 0] * np.linalg.norm(j[:, 0, :2], axis=1) * kind.information({}, 1)[0, 0, 0]
        cols[name] = (e[:, 0], pull)
    head = " | ".join(f"h {n} | pull {n} (1/m)" for n in fields)
    lines = [f"| centre to {what} (m) | {head} |", "|---" * (1 + 2 * len(fields)) + "|"]
    for k, d in enumerate(dist):
        vals = " | ".join(f"{cols[n][0][k]:.3f} | {cols[n][1][k]:.3g}" for n in fields)
        lines.append(f"| {d:g} | {vals} |")
    return "\n".join(lines)
