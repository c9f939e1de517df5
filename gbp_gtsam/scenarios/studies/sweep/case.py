"""One case of a sweep: plain data (name, JSON params, seed) with a stable id."""

from __future__ import annotations

import dataclasses
import hashlib
import json
from collections.abc import Mapping
from typing import Any

import numpy as np


def json_default(obj: Any) -> Any:
    """``json.dumps`` fallback: numpy scalars and arrays become Python numbers and lists."""
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    raise TypeError(f"{type(obj).__name__} object is not JSON serialisable")


def canonical_json(obj: Any) -> str:
    """Sorted-key, compact JSON without NaN (what a case's id is hashed from)."""
    return json.dumps(obj, sort_keys=True, separators=(",", ":"), allow_nan=False)


@dataclasses.dataclass(frozen=True)
class Case:
    """One simulation case: plain data only, so it can be sent to any worker.

    Attributes:
        name: a human-readable label (need not be unique, but the id must be).
        params: JSON-serialisable dict, e.g. ``{"scenario": "junction", "mode": "pt",
            "planning__comms_failure": 0.3}``; stored as its JSON round-trip (tuples
            become lists).
        seed: the seed ``fn`` must derive all its randomness from.
    """

    name: str
    params: dict[str, Any] = dataclasses.field(default_factory=dict)
    seed: int = 0

    def __post_init__(self) -> None:
        if not isinstance(self.name, str):
            raise TypeError(f"Case.name = {self.name!r}: expected a string")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int | np.integer):
            raise TypeError(f"Case {self.name!r}: seed = {self.seed!r}: expected an integer")
        if not isinstance(self.params, Mapping):
            raise TypeError(f"Case {self.name!r}: params = {self.params!r}: expected a dict")
        try:
            params = json.loads(canonical_json(dict(self.params)))
        except (TypeError, ValueError) as exc:
            raise TypeError(
                f"Case {self.name!r}: params must be JSON-serialisable (str keys, finite "
                f"numbers, strings, bools, None, lists, dicts): {exc}"
            ) from None
        object.__setattr__(self, "seed", int(self.seed))
        object.__setattr__(self, "params", params)

    def __hash__(self) -> int:
        return hash(self.id)

    def to_dict(self) -> dict[str, Any]:
        """Plain data: ``{"name", "params", "seed"}``."""
        return {"name": self.name, "params": self.params, "seed": self.seed}

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> Case:
        """Inverse of :meth:`to_dict`."""
        return cls(name=d["name"], params=dict(d.get("params", {})), seed=d.get("seed", 0))

    @property
    def id(self) -> str:
        """Stable id: the first 16 hex digits of SHA-256 of the case's sorted-key JSON."""
        return case_id(self)

    def rng(self) -> np.random.Generator:
        """``numpy.random.default_rng(self.seed)``."""
        return np.random.default_rng(self.seed)


def case_id(case: Case) -> str:
    """The stable id of ``case`` (names its result file ``cases/<id>.json``)."""
    return hashlib.sha256(canonical_json(case.to_dict()).encode()).hexdigest()[:16]
