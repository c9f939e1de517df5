"""Batched Lie groups in GTSAM's conventions: Rot2, Pose2, Rot3, Pose3.

A batch of ``n`` group elements is one numpy array:

========  ==============  ============================  ================
group     element shape   representation                tangent (order)
========  ==============  ============================  ================
Rot2      ``()``          angle θ in (-π, π] (rad)      ``(θ,)``
Pose2     ``(3,)``        ``[x, y, θ]`` (m, m, rad)     ``(x, y, θ)``
Rot3      ``(3, 3)``      rotation matrix               ``(ω,)`` 3
Pose3     ``(4, 4)``      homogeneous matrix            ``(ω, v)`` 6
========  ==============  ============================  ================

The chart is GTSAM's (4.3): ``retract(x, δ) = x · Exp(δ)`` and
``local(x, y) = Log(x⁻¹ y)``, so a Jacobian "with respect to a variable" is with
respect to ``δ`` in ``x · Exp(δ)`` at ``δ = 0``, the convention of GTSAM's factors.
:meth:`LieGroup.dlog` is ``∂ Log(Exp(ξ) Exp(δ)) / ∂δ`` at ``δ = 0`` (GTSAM's
``LogmapDerivative``), and :meth:`LieGroup.adjoint` is GTSAM's ``AdjointMap``:
``x · Exp(δ) = Exp(Ad_x δ) · x``.

Every operation is vectorised over the leading batch axis; small-angle and
near-π cases use series or a separate formula (no division by ``sin θ`` near 0 or π).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any, Generic, TypeAlias, TypeVar, cast

import gtsam
import numpy as np
import numpy.typing as npt

#: A batch of elements, tangent vectors, angles or matrices.
Array: TypeAlias = npt.NDArray[np.float64]
#: Indices into a batch.
IntArray: TypeAlias = npt.NDArray[np.intp]
#: One element as :meth:`LieGroup.from_gtsam` gives it (a ``Rot2`` is a scalar angle).
Element: TypeAlias = "Array | np.float64"
#: The GTSAM types of the groups' elements.
GtsamElement: TypeAlias = "gtsam.Rot2 | gtsam.Pose2 | gtsam.Rot3 | gtsam.Pose3"
#: The GTSAM type of one element of a group (``gtsam.Pose2``, …).
G = TypeVar("G", bound=GtsamElement)

#: below this angle (rad) the closed forms are replaced by their Taylor series
_SMALL = 1e-4


def wrap(theta: Array) -> Array:
    """Angles wrapped to (-π, π] as GTSAM's ``Rot2.theta()`` gives them (to rounding)."""
    out = theta - (2.0 * np.pi) * np.round(theta * (0.5 / np.pi))
    low = np.flatnonzero(out <= -np.pi)  # (np.where on a random mask is ~20x slower)
    if low.size:
        out[low] += 2.0 * np.pi
    return out


def skew(w: Array) -> Array:
    """``(n, 3)`` vectors → ``(n, 3, 3)`` cross-product matrices ``[w]×``."""
    n = w.shape[0]
    out = np.zeros((n, 3, 3))
    out[:, 0, 1], out[:, 0, 2] = -w[:, 2], w[:, 1]
    out[:, 1, 0], out[:, 1, 2] = w[:, 2], -w[:, 0]
    out[:, 2, 0], out[:, 2, 1] = -w[:, 1], w[:, 0]
    return out


def _small(theta: Array) -> tuple[IntArray, Array]:
    """Indices where ``|θ| < _SMALL`` and a copy of ``θ`` with 1 there (safe to divide)."""
    small = np.flatnonzero(np.abs(theta) < _SMALL)
    safe = theta.copy() if small.size else theta
    if small.size:
        safe[small] = 1.0
    return small, safe


def _series(
    theta: Array, closed: Callable[[Array], Array], series: Callable[[Array], Array]
) -> Array:
    """``closed(θ)`` where ``|θ| >= _SMALL``, ``series(θ)`` below (no 0/0). The few small
    angles are patched by index (``np.where`` on a mask is slow on large batches)."""
    small, safe = _small(theta)
    out = np.asarray(closed(safe), dtype=float)
    if small.size:
        out = out.copy() if out.base is not None else out
        out[small] = series(theta[small])
    return out


def half_cot(theta: Array) -> Array:
    """``(θ/2) cot(θ/2)`` (series near 0; 0 at ±π)."""
    return _series(theta, lambda t: 0.5 * t / np.tan(0.5 * t), lambda t: 1.0 - t * t / 12.0)


class LieGroup(Generic[G]):
    """A batched Lie group (see the module docstring for the representations); ``G`` is
    the GTSAM type of one element."""

    name: str = ""
    #: tangent dimension
    dim: int = 0
    #: shape of one element
    shape: tuple[int, ...] = ()

    # -- GTSAM interchange -------------------------------------------------------------
    def from_gtsam(self, obj: G) -> Element:
        """One GTSAM object → one element ``shape``."""
        raise NotImplementedError

    def to_gtsam(self, x: Array) -> G:
        """One element ``shape`` → the GTSAM object."""
        raise NotImplementedError

    def at(self, values: gtsam.Values, key: int) -> G:
        """``values.at<Type>(key)``."""
        # the accessor is looked up by name, so mypy cannot see that it returns a G
        return cast(G, getattr(values, "at" + self.name)(int(key)))

    def read(self, values: gtsam.Values, keys: Sequence[int]) -> Array:
        """Elements of ``keys`` in ``values``, stacked ``(n, *shape)``."""
        out = np.empty((len(keys), *self.shape))
        for i, k in enumerate(keys):
            out[i] = self.from_gtsam(self.at(values, k))
        return out

    def insert(self, values: gtsam.Values, keys: Sequence[int], x: Array) -> None:
        """Insert ``x`` ``(n, *shape)`` into ``values`` under ``keys``."""
        for k, xi in zip(keys, x, strict=True):
            obj: GtsamElement = self.to_gtsam(xi)
            values.insert(int(k), obj)

    # -- group operations --------------------------------------------------------------
    def identity(self, n: int) -> Array:
        raise NotImplementedError

    def compose(self, a: Array, b: Array) -> Array:
        raise NotImplementedError

    def inverse(self, a: Array) -> Array:
        raise NotImplementedError

    def between(self, a: Array, b: Array) -> Array:
        """``a⁻¹ b``."""
        return self.compose(self.inverse(a), b)

    def expmap(self, v: Array) -> Array:
        """``(n, dim)`` tangent vectors → elements."""
        raise NotImplementedError

    def logmap(self, x: Array) -> Array:
        """Elements → ``(n, dim)`` tangent vectors (GTSAM's ``Logmap``)."""
        raise NotImplementedError

    def retract(self, x: Array, v: Array) -> Array:
        """``x · Exp(v)``, GTSAM's ``retract``."""
        return self.compose(x, self.expmap(v))

    def local(self, x: Array, y: Array) -> Array:
        """``Log(x⁻¹ y)``, GTSAM's ``localCoordinates``."""
        return self.logmap(self.between(x, y))

    def adjoint(self, x: Array) -> Array:
        """``(n, dim, dim)`` adjoint matrices (GTSAM's ``AdjointMap``)."""
        raise NotImplementedError

    def dlog(self, v: Array) -> Array:
        """``(n, dim, dim)``: ``∂ Log(Exp(v) Exp(δ)) / ∂δ`` at 0 (GTSAM's ``LogmapDerivative``)."""
        raise NotImplementedError

    def __repr__(self) -> str:
        return f"lie.{self.name}"


class _Rot2(LieGroup[gtsam.Rot2]):
    name, dim, shape = "Rot2", 1, ()

    def from_gtsam(self, obj: gtsam.Rot2) -> np.float64:
        return np.float64(obj.theta())

    def to_gtsam(self, x: Array) -> gtsam.Rot2:
        return gtsam.Rot2(float(x))

    def identity(self, n: int) -> Array:
        return np.zeros(n)

    def compose(self, a: Array, b: Array) -> Array:
        return wrap(a + b)

    def inverse(self, a: Array) -> Array:
        return wrap(-a)

    def between(self, a: Array, b: Array) -> Array:
        return wrap(b - a)

    def expmap(self, v: Array) -> Array:
        return wrap(v[:, 0])

    def logmap(self, x: Array) -> Array:
        return wrap(x)[:, None]

    def adjoint(self, x: Array) -> Array:
        return np.ones((x.shape[0], 1, 1))

    def dlog(self, v: Array) -> Array:
        return np.ones((v.shape[0], 1, 1))


class _Pose2(LieGroup[gtsam.Pose2]):
    name, dim, shape = "Pose2", 3, (3,)

    def from_gtsam(self, obj: gtsam.Pose2) -> Array:
        return np.array([obj.x(), obj.y(), obj.theta()])

    def to_gtsam(self, x: Array) -> gtsam.Pose2:
        return gtsam.Pose2(float(x[0]), float(x[1]), float(x[2]))

    def read(self, values: gtsam.Values, keys: Sequence[int]) -> Array:
        return np.array([self.from_gtsam(values.atPose2(int(k))) for k in keys]).reshape(-1, 3)

    def identity(self, n: int) -> Array:
        return np.zeros((n, 3))

    def compose(self, a: Array, b: Array) -> Array:
        c, s = np.cos(a[:, 2]), np.sin(a[:, 2])
        out = np.empty(np.broadcast_shapes(a.shape, b.shape))
        out[:, 0] = a[:, 0] + c * b[:, 0] - s * b[:, 1]
        out[:, 1] = a[:, 1] + s * b[:, 0] + c * b[:, 1]
        out[:, 2] = wrap(a[:, 2] + b[:, 2])
        return out

    def inverse(self, a: Array) -> Array:
        c, s = np.cos(a[:, 2]), np.sin(a[:, 2])
        out = np.empty_like(a)
        out[:, 0] = -(c * a[:, 0] + s * a[:, 1])
        out[:, 1] = -(-s * a[:, 0] + c * a[:, 1])
        out[:, 2] = wrap(-a[:, 2])
        return out

    def between(self, a: Array, b: Array) -> Array:
        c, s = np.cos(a[:, 2]), np.sin(a[:, 2])
        dx, dy = b[:, 0] - a[:, 0], b[:, 1] - a[:, 1]
        out = np.empty(np.broadcast_shapes(a.shape, b.shape))
        out[:, 0] = c * dx + s * dy
        out[:, 1] = -s * dx + c * dy
        out[:, 2] = wrap(b[:, 2] - a[:, 2])
        return out

    def expmap(self, v: Array) -> Array:
        th = v[:, 2]
        a = _series(th, lambda t: np.sin(t) / t, lambda t: 1.0 - t * t / 6.0)
        b = _series(th, lambda t: (1.0 - np.cos(t)) / t, lambda t: t / 2.0 - t**3 / 24.0)
        out = np.empty_like(v)
        out[:, 0] = a * v[:, 0] - b * v[:, 1]
        out[:, 1] = b * v[:, 0] + a * v[:, 1]
        out[:, 2] = wrap(th)
        return out

    def logmap(self, x: Array) -> Array:
        th = wrap(x[:, 2])
        # V⁻¹ = [[a, b], [-b, a]] with a = (θ/2) cot(θ/2), b = θ/2
        a = half_cot(th)
        b = 0.5 * th
        out = np.empty_like(x)
        out[:, 0] = a * x[:, 0] + b * x[:, 1]
        out[:, 1] = -b * x[:, 0] + a * x[:, 1]
        out[:, 2] = th
        return out

    def adjoint(self, x: Array) -> Array:
        c, s = np.cos(x[:, 2]), np.sin(x[:, 2])
        out = np.zeros((x.shape[0], 3, 3))
        out[:, 0, 0], out[:, 0, 1], out[:, 0, 2] = c, -s, x[:, 1]
        out[:, 1, 0], out[:, 1, 1], out[:, 1, 2] = s, c, -x[:, 0]
        out[:, 2, 2] = 1.0
        return out

    def dlog(self, v: Array) -> Array:
        a, b, p, q = self.dlog_rows(v[:, 0], v[:, 1], v[:, 2])
        out = np.zeros((v.shape[0], 3, 3))
        out[:, 0, 0], out[:, 0, 1], out[:, 0, 2] = a, -b, p
        out[:, 1, 0], out[:, 1, 1], out[:, 1, 2] = b, a, q
        out[:, 2, 2] = 1.0
        return out

    @staticmethod
    def dlog_rows(
        r1: Array, r2: Array, th: Array, cos: Array | None = None, sin: Array | None = None
    ) -> tuple[Array, Array, Array, Array]:
        """The distinct entries ``(a, b, p, q)`` of ``Jr⁻¹(r1, r2, θ) = [[a, -b, p],
        [b, a, q], [0, 0, 1]]``, each ``(n,)`` (``cos``, ``sin``: of θ, if known)."""
        # Jr = [[M, m], [0, 1]], M = [[α, β], [-β, α]] (α = sinθ/θ, β = (1-cosθ)/θ), so
        # Jr⁻¹ = [[M⁻¹, -M⁻¹ m], [0, 1]] with M⁻¹ = [[a, -b], [b, a]]
        c = np.cos(th) if cos is None else cos
        s = np.sin(th) if sin is None else sin
        small, t = _small(th)
        t2 = t * t
        omc = 1.0 - c
        if small.size:
            omc = omc.copy()
            omc[small] = 1.0
        a = 0.5 * t * s / omc
        f1 = (t - s) / t2
        f2 = omc / t2
        if small.size:
            ts = th[small]
            a[small] = 1.0 - ts * ts / 12.0
            f1[small] = ts / 6.0 - ts**3 / 120.0
            f2[small] = 0.5 - ts * ts / 24.0
        b = 0.5 * th
        m1 = r1 * f1 - r2 * f2
        m2 = r1 * f2 + r2 * f1
        return a, b, -(a * m1 - b * m2), -(b * m1 + a * m2)


def _so3_coeffs(theta: Array) -> tuple[Array, Array, Array]:
    """``sinθ/θ``, ``(1-cosθ)/θ²``, ``(θ-sinθ)/θ³`` (series near 0)."""
    A = _series(theta, lambda t: np.sin(t) / t, lambda t: 1.0 - t * t / 6.0)
    B = _series(theta, lambda t: (1.0 - np.cos(t)) / t**2, lambda t: 0.5 - t * t / 24.0)
    C = _series(theta, lambda t: (t - np.sin(t)) / t**3, lambda t: 1.0 / 6.0 - t * t / 120.0)
    return A, B, C


def _so3_exp(w: Array) -> Array:
    th = np.linalg.norm(w, axis=1)
    A, B, _ = _so3_coeffs(th)
    W = skew(w)
    return np.eye(3) + A[:, None, None] * W + B[:, None, None] * (W @ W)


def _so3_log(R: Array) -> Array:
    """Rotation vectors ``(n, 3)`` of ``R`` ``(n, 3, 3)``; a separate formula near π."""
    tr = np.trace(R, axis1=1, axis2=2)
    cos = np.clip(0.5 * (tr - 1.0), -1.0, 1.0)
    sv = 0.5 * np.stack(
        [R[:, 2, 1] - R[:, 1, 2], R[:, 0, 2] - R[:, 2, 0], R[:, 1, 0] - R[:, 0, 1]], axis=1
    )  # sinθ · axis
    sin = np.linalg.norm(sv, axis=1)
    th = np.arctan2(sin, cos)
    scale = _series(th, lambda t: t / np.sin(t), lambda t: 1.0 + t * t / 6.0)
    out = scale[:, None] * sv
    near_pi = cos < -0.9
    if near_pi.any():
        # (R + Rᵀ)/2 - cosθ I = (1 - cosθ) a aᵀ: the axis from its largest column
        Rn, cn, thn, svn = R[near_pi], cos[near_pi], th[near_pi], sv[near_pi]
        S = 0.5 * (Rn + np.swapaxes(Rn, 1, 2)) - cn[:, None, None] * np.eye(3)
        S = S / (1.0 - cn)[:, None, None]
        k = np.argmax(np.diagonal(S, axis1=1, axis2=2), axis=1)
        idx = np.arange(k.size)
        col = S[idx, :, k]
        axis = col / np.sqrt(np.maximum(S[idx, k, k], 1e-300))[:, None]
        axis /= np.linalg.norm(axis, axis=1, keepdims=True)
        sign = np.where(np.einsum("ni,ni->n", axis, svn) < 0.0, -1.0, 1.0)
        out[near_pi] = (sign * thn)[:, None] * axis
    return out


def _so3_dlog(w: Array) -> Array:
    """``Jr⁻¹(ω) = I + ½[ω]× + (1/θ² - cot(θ/2)/(2θ)) [ω]×²``."""
    th = np.linalg.norm(w, axis=1)
    D = _series(
        th, lambda t: 1.0 / t**2 - 0.5 / (t * np.tan(0.5 * t)), lambda t: 1.0 / 12 + t * t / 720
    )
    W = skew(w)
    return np.eye(3) + 0.5 * W + D[:, None, None] * (W @ W)


class _Rot3(LieGroup[gtsam.Rot3]):
    name, dim, shape = "Rot3", 3, (3, 3)

    def from_gtsam(self, obj: gtsam.Rot3) -> Array:
        return np.asarray(obj.matrix(), dtype=float)

    def to_gtsam(self, x: Array) -> gtsam.Rot3:
        return gtsam.Rot3(np.asarray(x, dtype=float))

    def identity(self, n: int) -> Array:
        return np.broadcast_to(np.eye(3), (n, 3, 3)).copy()

    def compose(self, a: Array, b: Array) -> Array:
        return a @ b

    def inverse(self, a: Array) -> Array:
        return np.swapaxes(a, 1, 2).copy()

    def between(self, a: Array, b: Array) -> Array:
        return np.swapaxes(a, 1, 2) @ b

    def expmap(self, v: Array) -> Array:
        return _so3_exp(v)

    def logmap(self, x: Array) -> Array:
        return _so3_log(x)

    def adjoint(self, x: Array) -> Array:
        return np.array(x, dtype=float)

    def dlog(self, v: Array) -> Array:
        return _so3_dlog(v)


def _se3_q(w: Array, v: Array) -> Array:
    """The lower-left block ``Q`` of the right Jacobian ``Jr([ω, v]) = [[J, 0], [Q, J]]``
    (Barfoot's ``Q`` of the left Jacobian at ``(-v, -ω)``)."""
    th = np.linalg.norm(w, axis=1)
    c1 = _series(th, lambda t: (t - np.sin(t)) / t**3, lambda t: 1 / 6 - t * t / 120)
    c2 = _series(
        th, lambda t: (t * t + 2 * np.cos(t) - 2) / (2 * t**4), lambda t: 1 / 24 - t * t / 720
    )
    c3 = _series(
        th,
        lambda t: (2 * t + t * np.cos(t) - 3 * np.sin(t)) / (2 * t**5),
        lambda t: 1 / 120 - t * t / 2520,
    )
    W, V = skew(w), skew(v)
    WV, VW = W @ V, V @ W
    WVW = WV @ W

    def e(x: Array) -> Array:
        return x[:, None, None]

    return (
        -0.5 * V
        + e(c1) * (WV + VW - WVW)
        - e(c2) * (W @ WV + VW @ W - 3.0 * WVW)
        + e(c3) * (WVW @ W + W @ WVW)
    )


class _Pose3(LieGroup[gtsam.Pose3]):
    name, dim, shape = "Pose3", 6, (4, 4)

    def from_gtsam(self, obj: gtsam.Pose3) -> Array:
        return np.asarray(obj.matrix(), dtype=float)

    def to_gtsam(self, x: Array) -> gtsam.Pose3:
        return gtsam.Pose3(np.asarray(x, dtype=float))

    def identity(self, n: int) -> Array:
        return np.broadcast_to(np.eye(4), (n, 4, 4)).copy()

    def compose(self, a: Array, b: Array) -> Array:
        return a @ b

    def inverse(self, a: Array) -> Array:
        out = np.zeros_like(a)
        Rt = np.swapaxes(a[:, :3, :3], 1, 2)
        out[:, :3, :3] = Rt
        out[:, :3, 3] = -np.einsum("nij,nj->ni", Rt, a[:, :3, 3])
        out[:, 3, 3] = 1.0
        return out

    def between(self, a: Array, b: Array) -> Array:
        out = np.zeros(np.broadcast_shapes(a.shape, b.shape))
        Rt = np.swapaxes(a[:, :3, :3], 1, 2)
        out[:, :3, :3] = Rt @ b[:, :3, :3]
        out[:, :3, 3] = np.einsum("nij,nj->ni", Rt, b[:, :3, 3] - a[:, :3, 3])
        out[:, 3, 3] = 1.0
        return out

    def expmap(self, xi: Array) -> Array:
        w, v = xi[:, :3], xi[:, 3:]
        th = np.linalg.norm(w, axis=1)
        A, B, C = _so3_coeffs(th)
        W = skew(w)
        W2 = W @ W
        out = np.zeros((xi.shape[0], 4, 4))
        out[:, :3, :3] = np.eye(3) + A[:, None, None] * W + B[:, None, None] * W2
        Jl = np.eye(3) + B[:, None, None] * W + C[:, None, None] * W2
        out[:, :3, 3] = np.einsum("nij,nj->ni", Jl, v)
        out[:, 3, 3] = 1.0
        return out

    def logmap(self, x: Array) -> Array:
        w = _so3_log(x[:, :3, :3])
        th = np.linalg.norm(w, axis=1)
        D = _series(
            th,
            lambda t: (1.0 - 0.5 * t / np.tan(0.5 * t)) / t**2,
            lambda t: 1.0 / 12 + t * t / 720,
        )
        W = skew(w)
        Vinv = np.eye(3) - 0.5 * W + D[:, None, None] * (W @ W)
        return np.concatenate([w, np.einsum("nij,nj->ni", Vinv, x[:, :3, 3])], axis=1)

    def adjoint(self, x: Array) -> Array:
        R, t = x[:, :3, :3], x[:, :3, 3]
        out = np.zeros((x.shape[0], 6, 6))
        out[:, :3, :3] = R
        out[:, 3:, 3:] = R
        out[:, 3:, :3] = skew(t) @ R
        return out

    def dlog(self, xi: Array) -> Array:
        w, v = xi[:, :3], xi[:, 3:]
        Jw = _so3_dlog(w)
        out = np.zeros((xi.shape[0], 6, 6))
        out[:, :3, :3] = Jw
        out[:, 3:, 3:] = Jw
        out[:, 3:, :3] = -Jw @ _se3_q(w, v) @ Jw
        return out


Rot2 = _Rot2()
Pose2 = _Pose2()
Rot3 = _Rot3()
Pose3 = _Pose3()

#: The batched groups by GTSAM type name.
GROUPS: dict[str, LieGroup[Any]] = {g.name: g for g in (Rot2, Pose2, Rot3, Pose3)}

#: The space name of vector-valued variables (``Values.insert(key, np.ndarray)``).
VECTOR = "vector"
#: The space name of manifold variables of another type (kept on GTSAM's own path).
OTHER = "other"


def space_names(values: gtsam.Values, keys: Sequence[int]) -> list[str]:
    """Per key, ``"vector"``, the name of its group in :data:`GROUPS`, or ``"other"``."""
    pose2 = {int(k) for k in gtsam.utilities.allPose2s(values).keys()}
    pose3 = {int(k) for k in gtsam.utilities.allPose3s(values).keys()}
    out = []
    for k in keys:
        k = int(k)
        if k in pose2:
            out.append("Pose2")
            continue
        if k in pose3:
            out.append("Pose3")
            continue
        name = OTHER
        for candidate in ("Vector", "Rot2", "Rot3"):
            try:
                getattr(values, "at" + candidate)(k)
            except RuntimeError:
                continue
            name = VECTOR if candidate == "Vector" else candidate
            break
        out.append(name)
    return out
