"""GTSAM's own factors as batched kinds: Prior, Between, Range, Bearing, BearingRange.

:func:`translate` turns one GTSAM factor into ``(kind, params)`` with the same
residual, Jacobians and noise as the factor (GTSAM 4.3's conventions: local
coordinates ``Log(z⁻¹ h)``, exact ``LogmapDerivative`` and ``Between`` Jacobians),
or returns None for a factor it does not know (it then keeps the per-factor path).
``analyse`` calls it once per factor, so a graph of built-ins is solved by the
batched kernels. Per-instance parameters are the measurement ``z`` (a group element
in :mod:`gbp_gtsam.lie`'s representation, a vector, or a scalar) and the noise's
square-root information ``R`` ``(m, m)`` (GTSAM's ``noiseModel().R()``,
``RᵀR = Σ⁻¹``). Robust noise models with a Huber, Cauchy or Tukey estimator are
translated when their weights match ours exactly (:func:`robust_of`); any other
robust model keeps the per-factor path.

=========================================  ================================  ==========
GTSAM factor                               kind                              residual
=========================================  ================================  ==========
``PriorFactor{Vector,Point2,Point3}``      :class:`PriorKind` (linear)       ``x - z``
``PriorFactor{Rot2,Pose2,Rot3,Pose3}``     :class:`PriorKind`                ``Log(z⁻¹x)``
``BetweenFactor{Vector,Point2,Point3}``    :class:`BetweenKind` (linear)     ``x2-x1-z``
``BetweenFactor{Rot2,Pose2,Rot3,Pose3}``   :class:`BetweenKind`              ``Log(z⁻¹x1⁻¹x2)``
``RangeFactor{2,3,2D,3D,Pose2,Pose3}``     :class:`RangeKind`                ``|t2-t1|-z``
``BearingFactor{2D,Pose2}``                :class:`BearingKind`              angle
``BearingRangeFactor{2D,Pose2}``           :class:`BearingRangeKind`         both
=========================================  ================================  ==========
"""

# long module: every GTSAM built-in this module translates shares one translate() and its noise
# and robust-model checks; one kind per factor type, each short.

from __future__ import annotations

import functools
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, cast

import gtsam
import numpy as np

from gbp_gtsam import lie
from gbp_gtsam.factors.kind import FactorKind, Params

Array = np.ndarray

_V = lie.VECTOR


def _info(params: Params, batch: int) -> Array:
    R = params["R"]
    return np.swapaxes(R, 1, 2) @ R


def _whitened_errors(kind: FactorKind, xs: Sequence[Array], params: Params) -> Array:
    """``½|R e|²`` per instance (robust: ``ρ(|R e|)``) from the residual alone: what
    :meth:`FactorKind.errors` gives, without forming ``RᵀR``."""
    from gbp_gtsam.factors.kind import _robust_rho

    e = np.asarray(kind.residual(xs, params), dtype=float)
    R = params["R"]
    m = e.shape[1]
    sq = np.zeros(e.shape[0])
    for i in range(m):
        w = R[:, i, i] * e[:, i]
        for k in range(i + 1, m):  # R is upper triangular (GTSAM's sqrt information)
            w = w + R[:, i, k] * e[:, k]
        sq += w * w
    return _robust_rho(kind.robust, np.sqrt(sq))


@functools.cache
def _off_diagonal(D: int) -> tuple[tuple[Array, Array], tuple[Array, Array]]:
    """Index arrays of the strict upper triangle of a ``(D, D)`` matrix and its mirror."""
    i, j = np.triu_indices(D, 1)
    return (i, j), (j, i)


#: batches up to this size form their potentials with einsum (measured on Pose3 betweens,
#: D = 12, m = 6: 7-50x faster than the row loop at B = 8-64, about even at 512)
_SMALL_BATCH = 256


def potentials_from_whitened(
    A: Array, b: Array, x0: Array | None, robust: tuple[str, float] | None
) -> tuple[Array, Array, Array]:
    """Batch-last potentials from whitened Jacobians ``A`` ``(m, D, B)`` and ``b`` ``(m, B)``
    (``|A δ - b|²``, ``b = -R e``) at chart point ``x0`` ``(D, B)`` (None: 0).

    Returns ``η = Aᵀ(A x0 + b)`` ``(D, B)``, ``Λ = AᵀA`` ``(D, D, B)`` and the error
    ``½|b|²`` ``(B,)`` (robust: ``ρ(|b|)``, with ``A, b`` scaled by ``√w``), each entry
    one ``(B,)`` row (no ``(B, D, D)`` temporaries, nothing to transpose).
    """
    from gbp_gtsam.factors.kind import _robust_rho, _robust_weight

    m, D, B = A.shape
    sq = b[0] * b[0]
    for k in range(1, m):
        sq += b[k] * b[k]
    r = np.sqrt(sq)
    err = _robust_rho(robust, r)
    if robust is not None:
        scale = np.sqrt(_robust_weight(robust, r))
        A = A * scale
        b = b * scale
    if B <= _SMALL_BATCH:  # a few factors: one einsum, not D(D+1)/2·m calls on (B,) rows
        lam = np.einsum("kib,kjb->ijb", A, A)
        upper, lower = _off_diagonal(D)
        lam[lower] = lam[upper]  # exactly symmetric, as the row loop's
        if x0 is not None and np.any(x0):
            b = b + np.einsum("kjb,jb->kb", A, x0)
        return np.einsum("kib,kb->ib", A, b), lam, err
    lam = np.empty((D, D, B))
    tmp = np.empty(B)
    for i in range(D):
        for j in range(i, D):
            t = lam[i, j]
            np.multiply(A[0, i], A[0, j], out=t)
            for k in range(1, m):
                t += np.multiply(A[k, i], A[k, j], out=tmp)
    for i in range(D):
        for j in range(i + 1, D):
            lam[j, i] = lam[i, j]
    rhs = b
    if x0 is not None and np.any(x0):
        rhs = b.copy()
        for k in range(m):
            for j in range(D):
                rhs[k] += A[k, j] * x0[j]
    eta = np.empty((D, B))
    for i in range(D):
        t = eta[i]
        np.multiply(A[0, i], rhs[0], out=t)
        for k in range(1, m):
            t += np.multiply(A[k, i], rhs[k], out=tmp)
    return eta, lam, err


def _whiten_rows(
    R: Array, J: Sequence[Sequence[Array | None]], e: Sequence[Array]
) -> tuple[Array, Array]:
    """``A = R J`` ``(m, D, B)`` and ``b = -R e`` ``(m, B)`` from rows: ``R`` ``(B, m, m)``,
    ``J[k][j]`` and ``e[k]`` ``(B,)`` rows (None = 0). Upper-triangular ``R`` (GTSAM's)
    skips the zeros below its diagonal."""
    m = len(e)
    D = len(J[0])
    B = R.shape[0]
    Rr = np.ascontiguousarray(R.reshape(B, m * m).T)  # (m m, B): row i m + k is R_ik
    nonzero = np.asarray(Rr.any(axis=1))
    A = np.zeros((m, D, B))
    b = np.zeros((m, B))
    tmp = np.empty(B)
    for i in range(m):
        for k in range(m):
            if not nonzero[i * m + k]:
                continue
            rik = Rr[i * m + k]
            b[i] -= np.multiply(rik, e[k], out=tmp)
            for j in range(D):
                jkj = J[k][j]
                if jkj is not None:
                    A[i, j] += np.multiply(rik, jkj, out=tmp)
    return A, b


@dataclass(frozen=True)
class PriorKind(FactorKind):
    """GTSAM's ``PriorFactor<T>``: ``e = Local(z, x)``, ``∂e/∂x = LogmapDerivative(e)``.

    Args:
        space: ``"vector"`` or a group of :data:`gbp_gtsam.lie.GROUPS`.
        d: tangent dimension.
        robust: an M-estimator as in :class:`FactorKind`, or None.
    """

    space: str = _V
    d: int = 1
    robust: tuple[str, float] | None = None

    @property
    def name(self) -> str:  # type: ignore[override]
        return "PriorFactor" + ("Vector" if self.space == _V else self.space)

    @property
    def linear(self) -> bool:  # type: ignore[override]
        return self.space == _V

    @property
    def dims(self) -> tuple[int, ...]:
        return (self.d,)

    @property
    def spaces(self) -> tuple[str, ...]:
        return (self.space,)

    @property
    def residual_dim(self) -> int:
        return self.d

    @property
    def param_shapes(self) -> dict[str, tuple[int, ...]]:  # type: ignore[override]
        z = (self.d,) if self.space == _V else lie.GROUPS[self.space].shape
        return {"z": z, "R": (self.d, self.d)}

    def error(self, xs: Sequence[Array], params: Params) -> tuple[Array, tuple[Array, ...]]:
        x, z = xs[0], params["z"]
        B = x.shape[0]
        if self.space == _V:
            return x - z, (np.broadcast_to(np.eye(self.d), (B, self.d, self.d)).copy(),)
        G = lie.GROUPS[self.space]
        e = G.local(z, x)
        return e, (G.dlog(e),)

    def information(self, params: Params, batch: int) -> Array:
        return _info(params, batch)

    def errors(self, xs: Sequence[Array], params: Params) -> Array:
        return _whitened_errors(self, xs, params)

    def residual(self, xs: Sequence[Array], params: Params) -> Array:
        x, z = xs[0], params["z"]
        return x - z if self.space == _V else lie.GROUPS[self.space].local(z, x)

    def linearize_batch_last(
        self, xs: Sequence[Array], params: Params, x0: Array | None
    ) -> tuple[Array, Array, Array]:
        """Potentials ``(η (D, B), Λ (D, D, B), error (B,))`` at ``xs``, chart point ``x0``
        ``(D, B)`` (the GBP engine's fast path; the numbers of :meth:`linearize`)."""
        if self.space == "Pose2":
            x, z = xs[0], params["z"]
            e = lie.Pose2.local(z, x).T  # (3, B)
            a, b, p, q = lie.Pose2.dlog_rows(e[0], e[1], e[2])
            one = np.ones_like(a)
            rows: list[list[Array | None]] = [[a, -b, p], [b, a, q], [None, None, one]]
            A, bw = _whiten_rows(params["R"], rows, list(e))
        else:
            e, (J,) = self.error(xs, params)
            A = np.einsum("bik,bkj->ijb", params["R"], J)
            bw = -np.einsum("bik,bk->ib", params["R"], e)
        return potentials_from_whitened(A, bw, x0, self.robust)


@dataclass(frozen=True)
class BetweenKind(FactorKind):
    """GTSAM's ``BetweenFactor<T>``: ``e = Local(z, x1⁻¹ x2)``.

    Jacobians: ``∂e/∂x2 = Jr⁻¹(e)``, ``∂e/∂x1 = -Jr⁻¹(e) Ad(h⁻¹)`` with ``h = x1⁻¹x2``
    (vectors: ``-I``, ``I``).
    """

    space: str = _V
    d: int = 1
    robust: tuple[str, float] | None = None

    @property
    def name(self) -> str:  # type: ignore[override]
        return "BetweenFactor" + ("Vector" if self.space == _V else self.space)

    @property
    def linear(self) -> bool:  # type: ignore[override]
        return self.space == _V

    @property
    def dims(self) -> tuple[int, ...]:
        return (self.d, self.d)

    @property
    def spaces(self) -> tuple[str, ...]:
        return (self.space, self.space)

    @property
    def residual_dim(self) -> int:
        return self.d

    @property
    def param_shapes(self) -> dict[str, tuple[int, ...]]:  # type: ignore[override]
        z = (self.d,) if self.space == _V else lie.GROUPS[self.space].shape
        return {"z": z, "R": (self.d, self.d)}

    def error(self, xs: Sequence[Array], params: Params) -> tuple[Array, tuple[Array, ...]]:
        x1, x2 = xs
        z = params["z"]
        B = x1.shape[0]
        if self.space == _V:
            eye = np.broadcast_to(np.eye(self.d), (B, self.d, self.d))
            return x2 - x1 - z, (-eye, eye.copy())
        G = lie.GROUPS[self.space]
        h = G.between(x1, x2)
        e = G.local(z, h)
        J2 = G.dlog(e)
        J1 = -J2 @ G.adjoint(G.inverse(h))
        return e, (J1, J2)

    def information(self, params: Params, batch: int) -> Array:
        return _info(params, batch)

    def errors(self, xs: Sequence[Array], params: Params) -> Array:
        return _whitened_errors(self, xs, params)

    def residual(self, xs: Sequence[Array], params: Params) -> Array:
        x1, x2 = xs
        if self.space == _V:
            d: Array = x2 - x1 - params["z"]
            return d
        G = lie.GROUPS[self.space]
        e: Array = G.local(params["z"], G.between(x1, x2))
        return e

    def linearize_batch_last(
        self, xs: Sequence[Array], params: Params, x0: Array | None
    ) -> tuple[Array, Array, Array]:
        """Potentials ``(η (D, B), Λ (D, D, B), error (B,))`` at ``xs``, chart point ``x0``
        ``(D, B)`` (the GBP engine's fast path; the numbers of :meth:`linearize`)."""
        if self.space != "Pose2":
            e, (J1, J2) = self.error(xs, params)
            J = np.concatenate([J1, J2], axis=2)
            A = np.einsum("bik,bkj->ijb", params["R"], J)
            bw = -np.einsum("bik,bk->ib", params["R"], e)
            return potentials_from_whitened(A, bw, x0, self.robust)
        x1, x2, z = xs[0].T, xs[1].T, params["z"].T  # (3, B) rows
        c1, s1 = np.cos(x1[2]), np.sin(x1[2])
        c2, s2 = np.cos(x2[2]), np.sin(x2[2])
        cz, sz = np.cos(z[2]), np.sin(z[2])
        dx, dy = x2[0] - x1[0], x2[1] - x1[1]
        hx, hy, ht = c1 * dx + s1 * dy, c1 * dy - s1 * dx, lie.wrap(x2[2] - x1[2])
        ch, sh = c2 * c1 + s2 * s1, s2 * c1 - c2 * s1  # of ht = θ2 - θ1
        ux, uy = hx - z[0], hy - z[1]
        yx, yy, yt = cz * ux + sz * uy, cz * uy - sz * ux, lie.wrap(ht - z[2])
        cy, sy = ch * cz + sh * sz, sh * cz - ch * sz  # of yt = ht - θz
        # e = Log(y) = [V⁻¹ t, θ] with V⁻¹ = [[a, b], [-b, a]], and Jr⁻¹(e) =
        # [[a, -b, p], [b, a, q], [0, 0, 1]] (the same a, b: both depend on θ only)
        a, b = lie.half_cot(yt), 0.5 * yt
        ex, ey = a * yx + b * yy, a * yy - b * yx
        a, b, p, q = lie.Pose2.dlog_rows(ex, ey, yt, cy, sy)
        # J1 = -Jr⁻¹ Ad(h⁻¹), Ad(h⁻¹) = [[ch, sh, ty], [-sh, ch, -tx], [0, 0, 1]] with
        # (tx, ty) = -R(h)ᵀ t_h
        tx, ty = -(ch * hx + sh * hy), -(ch * hy - sh * hx)
        one = np.ones_like(a)
        rows1: list[list[Array | None]] = [
            [-(a * ch + b * sh), -(a * sh - b * ch), -(a * ty + b * tx + p)],
            [-(b * ch - a * sh), -(b * sh + a * ch), -(b * ty - a * tx + q)],
            [None, None, -one],
        ]
        rows = [rows1[0] + [a, -b, p], rows1[1] + [b, a, q], rows1[2] + [None, None, one]]
        A, bw = _whiten_rows(params["R"], rows, [ex, ey, yt])
        return potentials_from_whitened(A, bw, x0, self.robust)


def _translation(x: Array, space: str) -> tuple[Array, Array]:
    """A slot's position ``t`` ``(B, k)`` and ``∂t/∂δ`` ``(B, k, d)`` (``x · Exp(δ)``)."""
    if space == _V:
        k = x.shape[1]
        return x, np.broadcast_to(np.eye(k), (x.shape[0], k, k))
    if space == "Pose2":
        c, s = np.cos(x[:, 2]), np.sin(x[:, 2])
        D = np.zeros((x.shape[0], 2, 3))
        D[:, 0, 0], D[:, 0, 1], D[:, 1, 0], D[:, 1, 1] = c, -s, s, c
        return x[:, :2], D
    if space == "Pose3":
        D = np.zeros((x.shape[0], 3, 6))
        D[:, :, 3:] = x[:, :3, :3]
        return x[:, :3, 3], D
    raise ValueError(f"no position on a {space} variable")


def _space_dim(space: str, k: int) -> int:
    return k if space == _V else lie.GROUPS[space].dim


@dataclass(frozen=True)
class RangeKind(FactorKind):
    """GTSAM's ``RangeFactor``: ``e = |t2 - t1| - z`` between the positions of two
    variables (``Point2``/``Point3`` vectors, the translation of a ``Pose2``/``Pose3``).

    Args:
        spaces_: the two slots' spaces; ``k``: 2 or 3 (the positions' dimension).
    """

    spaces_: tuple[str, str] = (_V, _V)
    k: int = 2
    robust: tuple[str, float] | None = None
    param_shapes = {"z": (), "R": (1, 1)}

    @property
    def name(self) -> str:  # type: ignore[override]
        return "RangeFactor" + "".join("Point" if s == _V else s for s in self.spaces_)

    @property
    def dims(self) -> tuple[int, ...]:
        return tuple(_space_dim(s, self.k) for s in self.spaces_)

    @property
    def spaces(self) -> tuple[str, ...]:
        return self.spaces_

    @property
    def residual_dim(self) -> int:
        return 1

    def error(self, xs: Sequence[Array], params: Params) -> tuple[Array, tuple[Array, ...]]:
        (t1, D1), (t2, D2) = (_translation(x, s) for x, s in zip(xs, self.spaces_, strict=True))
        diff = t2 - t1
        r = np.linalg.norm(diff, axis=1)
        u = (diff / np.maximum(r, 1e-300)[:, None])[:, None, :]  # (B, 1, k)
        return (r - params["z"])[:, None], (-(u @ D1), u @ D2)

    def information(self, params: Params, batch: int) -> Array:
        return _info(params, batch)

    def errors(self, xs: Sequence[Array], params: Params) -> Array:
        return _whitened_errors(self, xs, params)


def _bearing(xs: Sequence[Array], spaces: Sequence[str]) -> tuple[Array, Array, Array]:
    """Bearing angle ``(B,)`` from a Pose2 to a position, and its Jacobians ``(B, 1, d_i)``."""
    pose, other = xs
    t2, D2 = _translation(other, spaces[1])
    c, s = np.cos(pose[:, 2]), np.sin(pose[:, 2])
    gx, gy = t2[:, 0] - pose[:, 0], t2[:, 1] - pose[:, 1]
    dx, dy = c * gx + s * gy, -s * gx + c * gy  # d = R1ᵀ (t2 - t1)
    n2 = np.maximum(dx * dx + dy * dy, 1e-300)
    ax, ay = -dy / n2, dx / n2  # ∂θ/∂d
    B = pose.shape[0]
    J1 = np.empty((B, 1, 3))
    J1[:, 0, 0], J1[:, 0, 1] = -ax, -ay  # ∂d/∂δt = -I
    J1[:, 0, 2] = ax * dy - ay * dx  # ∂d/∂δθ = [dy, -dx]
    # ∂θ/∂t2 = (∂θ/∂d) R1ᵀ
    g = np.stack([ax * c - ay * s, ax * s + ay * c], axis=1)[:, None, :]  # (B, 1, 2)
    return np.arctan2(dy, dx), J1, g @ D2


@dataclass(frozen=True)
class BearingKind(FactorKind):
    """GTSAM's 2-D ``BearingFactor``: the angle of the other variable's position in the
    first (a Pose2)'s frame, against a ``Rot2`` measurement: ``e = wrap(θ - z)``."""

    spaces_: tuple[str, str] = ("Pose2", _V)
    robust: tuple[str, float] | None = None
    param_shapes = {"z": (), "R": (1, 1)}

    @property
    def name(self) -> str:  # type: ignore[override]
        return "BearingFactor" + ("Pose2" if self.spaces_[1] == "Pose2" else "2D")

    @property
    def dims(self) -> tuple[int, ...]:
        return (3, _space_dim(self.spaces_[1], 2))

    @property
    def spaces(self) -> tuple[str, ...]:
        return self.spaces_

    @property
    def residual_dim(self) -> int:
        return 1

    def error(self, xs: Sequence[Array], params: Params) -> tuple[Array, tuple[Array, ...]]:
        th, J1, J2 = _bearing(xs, self.spaces_)
        return lie.wrap(th - params["z"])[:, None], (J1, J2)

    def information(self, params: Params, batch: int) -> Array:
        return _info(params, batch)

    def errors(self, xs: Sequence[Array], params: Params) -> Array:
        return _whitened_errors(self, xs, params)


@dataclass(frozen=True)
class BearingRangeKind(FactorKind):
    """GTSAM's 2-D ``BearingRangeFactor``: ``e = [wrap(θ - z_θ), r - z_r]``."""

    spaces_: tuple[str, str] = ("Pose2", _V)
    robust: tuple[str, float] | None = None
    param_shapes = {"z": (2,), "R": (2, 2)}

    @property
    def name(self) -> str:  # type: ignore[override]
        return "BearingRangeFactor" + ("Pose2" if self.spaces_[1] == "Pose2" else "2D")

    @property
    def dims(self) -> tuple[int, ...]:
        return (3, _space_dim(self.spaces_[1], 2))

    @property
    def spaces(self) -> tuple[str, ...]:
        return self.spaces_

    @property
    def residual_dim(self) -> int:
        return 2

    def error(self, xs: Sequence[Array], params: Params) -> tuple[Array, tuple[Array, ...]]:
        th, B1, B2 = _bearing(xs, self.spaces_)
        e_r, (R1, R2) = RangeKind(self.spaces_, 2).error(xs, {"z": params["z"][:, 1]})
        e = np.concatenate([lie.wrap(th - params["z"][:, 0])[:, None], e_r], axis=1)
        return e, (np.concatenate([B1, R1], axis=1), np.concatenate([B2, R2], axis=1))

    def information(self, params: Params, batch: int) -> Array:
        return _info(params, batch)

    def errors(self, xs: Sequence[Array], params: Params) -> Array:
        return _whitened_errors(self, xs, params)


# -- reading GTSAM factors ---------------------------------------------------------------

_GROUP_TYPES = ("Rot2", "Pose2", "Rot3", "Pose3")
_VECTOR_TYPES = ("Vector", "Point2", "Point3")
_RANGE = {
    "RangeFactor2": ((_V, _V), 2),
    "RangeFactor3": ((_V, _V), 3),
    "RangeFactor2D": (("Pose2", _V), 2),
    "RangeFactor3D": (("Pose3", _V), 3),
    "RangeFactorPose2": (("Pose2", "Pose2"), 2),
    "RangeFactorPose3": (("Pose3", "Pose3"), 3),
}
_BEARING = {"2D": ("Pose2", _V), "Pose2": ("Pose2", "Pose2")}

#: estimator name → our robust-loss name (the weights are compared before use)
_ESTIMATORS = {"Huber": "huber", "Cauchy": "cauchy", "Tukey": "tukey"}


def robust_of(
    noise: gtsam.noiseModel.Robust,
) -> tuple[tuple[str, float], gtsam.noiseModel.Base] | None:
    """``((loss, k), base noise)`` of a GTSAM robust model we reproduce exactly, else None.

    GTSAM does not expose an estimator's parameter, so ``k`` is read off its weight
    function (Huber: ``w(r) r`` for large ``r``; Cauchy: ``r √(w/(1-w))``; Tukey: the
    root of ``w``), then GTSAM's weights and losses are compared with ours at a
    spread of residuals (relative 1e-12), and the model must reweight the whole
    whitened vector at once (block scheme, as ours): anything else returns None.
    """
    from gbp_gtsam.factors.kind import _robust_rho, _robust_weight

    est: Any = noise.robust()  # a Huber, Cauchy, …: GTSAM's stubs type it as the base
    loss = _ESTIMATORS.get(type(est).__name__)
    if loss is None:
        return None
    if loss == "huber":
        r = 1e6
        k = est.weight(r) * r
    elif loss == "cauchy":
        r = 1.0
        w = est.weight(r)
        k = r * np.sqrt(w / (1.0 - w))
    else:  # Tukey: w > 0 exactly on |r| < k; bisect for the edge of the support
        lo, hi = 0.0, 1e9
        for _ in range(200):
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if est.weight(mid) > 0.0 else (lo, mid)
        k = hi
    if not (np.isfinite(k) and k > 0):
        return None
    rs = np.array([0.0, 0.1, 0.5, 0.9, 1.1, 2.0, 5.0, 50.0]) * k
    rs = rs[np.abs(rs - k) > 1e-6 * k]  # keep off the kink
    ours_w = _robust_weight((loss, float(k)), rs)
    ours_rho = _robust_rho((loss, float(k)), rs)
    theirs_w = np.array([est.weight(float(x)) for x in rs])
    theirs_rho = np.array([est.loss(float(x)) for x in rs])
    if not (
        np.allclose(ours_w, theirs_w, rtol=1e-9, atol=1e-12)
        and np.allclose(ours_rho, theirs_rho, rtol=1e-9, atol=1e-12)
    ):
        return None
    base = noise.noise()
    if not isinstance(base, gtsam.noiseModel.Gaussian) or base.isConstrained():
        return None
    # the reweighting scheme: a prior whose whitened residual has one large entry
    # (beyond k) and small ones, linearised: a block scheme scales every row by √w(|r|)
    m = base.dim()
    R = np.asarray(base.R(), dtype=float)
    white = np.full(m, 0.01 * k)
    white[0] = 3.0 * k
    x = np.linalg.solve(R, white)  # R x = white: the residual x - 0 whitens to `white`
    values = gtsam.Values()
    values.insert(0, x)
    A, _ = gtsam.PriorFactorVector(0, np.zeros(m), noise).linearize(values).jacobian()
    scale = np.sqrt(est.weight(float(np.linalg.norm(white))))
    return ((loss, float(k)), base) if np.allclose(A, scale * R, rtol=1e-9, atol=1e-12) else None


def _noise(noise: gtsam.noiseModel.Base) -> tuple[Array, tuple[str, float] | None] | None:
    """``(R, robust)`` of a noise model, or None if it is not translated."""
    robust = None
    if isinstance(noise, gtsam.noiseModel.Robust):
        found = robust_of(noise)
        if found is None:
            return None
        robust, noise = found
    if not isinstance(noise, gtsam.noiseModel.Gaussian) or noise.isConstrained():
        return None
    R = np.asarray(noise.R(), dtype=float)
    m = R.shape[0]
    lower = _LOWER.get(m)
    if lower is None:
        lower = _LOWER.setdefault(m, np.tril_indices(m, -1))
    if R[lower].any():  # an upper-triangular factor of the same information
        R = np.linalg.cholesky(R.T @ R).T
    return R, robust


#: per size m, the indices of the strictly lower triangle of an (m, m) matrix
_LOWER: dict[int, tuple[Array, Array]] = {}


def _read_group(name: str) -> Callable[[Any], Array]:
    G = lie.GROUPS[name]
    if name == "Pose2":
        return lambda m: np.array([m.x(), m.y(), m.theta()])
    return lambda m: np.asarray(G.from_gtsam(m), dtype=float)


def _compose(outer: Callable[[Any], Array], inner: Callable[[Any], Any]) -> Callable[[Any], Array]:
    """``f ↦ outer(inner(f))``."""
    return lambda f: outer(inner(f))


def _flat_vector(v: Any) -> Array:
    return np.asarray(v, dtype=float).ravel()


#: ``(make_kind(robust, z), read measurement)`` of one GTSAM factor type
_Recipe = tuple[Callable[..., FactorKind], Callable[[Any], Array]]


def _recipes() -> dict[str, _Recipe]:
    """Per GTSAM type name: ``(make_kind(robust, z), read measurement)``."""
    out: dict[str, _Recipe] = {}
    kinds: tuple[tuple[str, type[PriorKind | BetweenKind], Callable[[Any], Any]], ...] = (
        ("PriorFactor", PriorKind, lambda f: f.prior()),
        ("BetweenFactor", BetweenKind, lambda f: f.measured()),
    )
    for prefix, cls, read in kinds:
        for name in _GROUP_TYPES:
            conv = _read_group(name)
            dim = lie.GROUPS[name].dim
            out[prefix + name] = (
                lambda robust, z, cls=cls, name=name, dim=dim: cls(name, dim, robust=robust),
                _compose(conv, read),
            )
        for name in _VECTOR_TYPES:
            out[prefix + name] = (
                lambda robust, z, cls=cls: cls(_V, int(z.size), robust=robust),
                _compose(_flat_vector, read),
            )
    for name, (spaces, k) in _RANGE.items():
        out[name] = (
            lambda robust, z, spaces=spaces, k=k: RangeKind(spaces, k, robust=robust),
            lambda f: np.asarray(float(f.measured())),
        )
    for tail, spaces in _BEARING.items():
        out["BearingFactor" + tail] = (
            lambda robust, z, spaces=spaces: BearingKind(spaces, robust=robust),
            lambda f: np.asarray(float(f.measured().theta())),
        )
        out["BearingRangeFactor" + tail] = (
            lambda robust, z, spaces=spaces: BearingRangeKind(spaces, robust=robust),
            lambda f: np.array([f.measured().bearing().theta(), float(f.measured().range())]),
        )
    return out


_RECIPES = _recipes()
#: the GTSAM factor types :func:`translate` turns into kinds
TRANSLATED_TYPES = frozenset(_RECIPES)
_KINDS: dict[
    tuple[str, tuple[str, float] | None, int], FactorKind
] = {}  # (type name, robust, dim) -> kind: one instance per group


def translate(factor: object) -> tuple[FactorKind, dict[str, Array]] | None:
    """``(kind, params)`` equal to a GTSAM built-in factor, or None (keep GTSAM's path)."""
    tname = type(factor).__name__
    recipe = _RECIPES.get(tname)
    if recipe is None:
        return None
    noise = _noise(cast(gtsam.NoiseModelFactor, factor).noiseModel())  # a built-in's type
    if noise is None:
        return None
    R, robust = noise
    make, read = recipe
    z = read(factor)
    key = (tname, robust, z.size)
    kind = _KINDS.get(key)
    if kind is None:
        kind = _KINDS.setdefault(key, make(robust, z))
    if R.shape != (kind.residual_dim, kind.residual_dim):
        return None
    return kind, {"z": z, "R": R}
