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


def check_jacobians(
    graph: gtsam.NonlinearFactorGraph,
    initial: gtsam.Values,
    seed: int = 0,
    rel_tol: float = 1e-3,
    warn: bool = True,
) -> list[Mismatch]:
    """The user-written factors of ``graph`` whose Jacobian at ``initial`` disagrees with a
    directional central difference (see the module docstring); warns for each."""
    rng = np.random.default_rng(seed)
    out: list[Mismatch] = []
    for i in range(graph.size()):
        f = graph.at(i)
        if f is None or not _checked(f):
            continue
        keys = [int(k) for k in f.keys()]
        try:
            xs = [np.asarray(initial.atVector(k), dtype=float) for k in keys]
        except RuntimeError:
            continue  # a manifold value: not checked here
        dirs = [rng.normal(size=x.size) for x in xs]
        norm = np.sqrt(sum(float(d @ d) for d in dirs)) or 1.0
        dirs = [d / norm for d in dirs]
        eps = 1e-6 * max(1.0, max(float(np.abs(x).max(initial=0.0)) for x in xs))
        plus, minus = gtsam.Values(initial), gtsam.Values(initial)
        for k, x, d in zip(keys, xs, dirs, strict=True):
            plus.update(k, x + eps * d)
            minus.update(k, x - eps * d)
        try:
            A, _ = f.linearize(initial).jacobian()
            numeric = (f.whitenedError(plus) - f.whitenedError(minus)) / (2 * eps)
        except (RuntimeError, ValueError):
            continue  # a factor that cannot be evaluated here is the solver's to report
        analytic = A @ np.concatenate(dirs)
        scale = max(float(np.abs(analytic).max(initial=0.0)), float(np.abs(numeric).max()))
        if scale == 0.0:
            continue
        rel = float(np.abs(analytic - numeric).max()) / scale
        if rel > rel_tol:
            out.append(Mismatch(i, tuple(keys), rel))
            if warn:
                names = ", ".join(gtsam.DefaultKeyFormatter(k) for k in keys)
                warnings.warn(
                    f"factor {i} ({type(f).__name__} on {names}): its Jacobian disagrees with "
                    f"central differences of its error at the initial values (relative "
                    f"error {rel:.2g} along a random direction): a wrong sign or formula? "
                    "(gbp_gtsam.testing.assert_jacobians_match checks a kind's)",
                    JacobianMismatchWarning,
                    stacklevel=3,
                )
    return out
