"""A cheap look at users' Jacobians before solving: one directional finite difference.

A hand-written Jacobian with a wrong sign or formula does not crash anything: GBP's messages
grow without bound and LM rejects every step, and neither can say why. So before solving,
each factor whose Jacobian a user wrote (a plain ``gtsam.CustomFactor``, or a
:class:`~gbp_gtsam.factors.FactorKind` defined outside this package) is compared, at the
initial values, with a central difference of its whitened error along one random direction:

    | A d - (w(x + ε d) - w(x - ε d)) / 2ε |  >  rel_tol · max(|A d|, |finite difference|)

(``A`` the whitened Jacobian, ``w`` the whitened error, ``d`` a seeded random unit direction,
``ε`` scaled to the variables). A mismatch issues a :class:`JacobianMismatchWarning` naming the
factor (a kink, e.g. a hinge at its activation boundary, can mismatch legitimately, so this
warns rather than refuses); a solve that then fails to converge says so in its ``reason``.
A kind's Jacobian is code: a few of its factors are checked, once per kind and process
(:func:`check_jacobians` says which).
GTSAM's built-in factors and this package's own kinds (tested against finite differences)
are not checked. Factors on non-vector values and robust noise models are skipped.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from typing import TypeGuard

import gtsam
import numpy as np

from gbp_gtsam.factors.kind import kind_of

Array = np.ndarray


class JacobianMismatchWarning(UserWarning):
    """A factor's Jacobian disagrees with finite differences of its error."""


@dataclass(frozen=True)
class Mismatch:
    """Factor ``index`` of the graph (keys ``keys``) whose Jacobian, along one direction,
    is off by ``relative_error`` (relative to the larger of the two directional derivatives)."""

    index: int
    keys: tuple[int, ...]
    relative_error: float


def _checked(factor: object) -> TypeGuard[gtsam.CustomFactor]:
    if not isinstance(factor, gtsam.CustomFactor):
        return False
    if isinstance(factor.noiseModel(), gtsam.noiseModel.Robust):
        return False
    found = kind_of(factor)
    return found is None or not type(found[0]).__module__.startswith("gbp_gtsam.")


#: per process, the factor kinds already checked: group key -> the relative error of a
#: mismatch found (None: they matched). A kind's Jacobian is code, not data: once is enough.
_CHECKED: dict[tuple[object, ...], float | None] = {}

#: factors checked per kind (the first and a seeded sample) and plain CustomFactors per solve
PER_KIND = 3
PLAIN = 8


def check_jacobians(
    graph: gtsam.NonlinearFactorGraph,
    initial: gtsam.Values,
    seed: int = 0,
    rel_tol: float = 1e-3,
    warn: bool = True,
) -> list[Mismatch]:
    """The user-written factors of ``graph`` whose Jacobian at ``initial`` disagrees with a
    directional central difference (see the module docstring); warns for each.

    Samples: of each user :class:`~gbp_gtsam.factors.FactorKind`, :data:`PER_KIND`
    instances the first time the kind is seen in this process (a kind seen before is
    not checked again; a mismatch found then is reported again, on its first factor
    here); of plain ``CustomFactor`` s (one Python function each, which GTSAM does not
    expose), the first :data:`PLAIN` and a seeded sample, :data:`PLAIN` in all.
    """
    rng = np.random.default_rng(seed)
    out: list[Mismatch] = []
    for bucket, indices in _buckets(graph).items():
        if bucket in _CHECKED:
            rel = _CHECKED[bucket]
            if rel is not None:
                i = indices[0]
                keys = tuple(int(k) for k in graph.at(i).keys())
                out.append(Mismatch(i, keys, rel))
                if warn:
                    _warn(graph.at(i), i, list(keys), rel)
            continue
        n = PLAIN if bucket == ("plain",) else PER_KIND
        picked = (
            indices[:1]
            + sorted(
                rng.choice(indices[1:], size=min(n - 1, len(indices) - 1), replace=False).tolist()
            )
            if len(indices) > 1
            else indices
        )
        found = [m for i in picked if (m := _check_one(graph, initial, i, rng, rel_tol, warn))]
        out.extend(found)
        if bucket != ("plain",):
            _CHECKED[bucket] = max((m.relative_error for m in found), default=None)
    return sorted(out, key=lambda m: m.index)


def _buckets(graph: gtsam.NonlinearFactorGraph) -> dict[tuple[object, ...], list[int]]:
    """Graph indices of the checked factors, per kind (its group key) and ``("plain",)``."""
    from gbp_gtsam.solvers.graph import group_key

    out: dict[tuple[object, ...], list[int]] = {}
    for i in range(graph.size()):
        f = graph.at(i)
        if f is None or not _checked(f):
            continue
        found = kind_of(f)
        key = ("plain",) if found is None else ("kind", *group_key(found[0]))
        out.setdefault(key, []).append(i)
    return out


def _check_one(
    graph: gtsam.NonlinearFactorGraph,
    initial: gtsam.Values,
    i: int,
    rng: np.random.Generator,
    rel_tol: float,
    warn: bool,
) -> Mismatch | None:
    """Factor ``i`` against a central difference along a random direction (only its own
    keys are copied: a copy of the whole ``initial`` per factor made the check quadratic)."""
    f = graph.at(i)
    assert _checked(f)
    keys = [int(k) for k in f.keys()]
    try:
        xs = [np.asarray(initial.atVector(k), dtype=float) for k in keys]
    except RuntimeError:
        return None  # a manifold value: not checked here
    dirs = [rng.normal(size=x.size) for x in xs]
    norm = np.sqrt(sum(float(d @ d) for d in dirs)) or 1.0
    dirs = [d / norm for d in dirs]
    eps = 1e-6 * max(1.0, max(float(np.abs(x).max(initial=0.0)) for x in xs))
    here, plus, minus = gtsam.Values(), gtsam.Values(), gtsam.Values()
    for k, x, d in zip(keys, xs, dirs, strict=True):
        here.insert(k, x)
        plus.insert(k, x + eps * d)
        minus.insert(k, x - eps * d)
    try:
        A, _ = f.linearize(here).jacobian()
        numeric = (f.whitenedError(plus) - f.whitenedError(minus)) / (2 * eps)
    except (RuntimeError, ValueError):
        return None  # a factor that cannot be evaluated here is the solver's to report
    analytic = A @ np.concatenate(dirs)
    scale = max(float(np.abs(analytic).max(initial=0.0)), float(np.abs(numeric).max()))
    if scale == 0.0:
        return None
    rel = float(np.abs(analytic - numeric).max()) / scale
    if rel <= rel_tol:
        return None
    if warn:
        _warn(f, i, keys, rel)
    return Mismatch(i, tuple(keys), rel)


def _warn(f: object, i: int, keys: list[int], rel: float) -> None:
    names = ", ".join(gtsam.DefaultKeyFormatter(k) for k in keys)
    warnings.warn(
        f"factor {i} ({type(f).__name__} on {names}): its Jacobian disagrees with "
        f"central differences of its error at the initial values (relative "
        f"error {rel:.2g} along a random direction): a wrong sign or formula? "
        "(gbp_gtsam.testing.assert_jacobians_match checks a kind's)",
        JacobianMismatchWarning,
        stacklevel=5,
    )
