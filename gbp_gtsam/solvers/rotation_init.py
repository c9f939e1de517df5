"""Rotation-first initialisation of a pose graph by GBP: chordal rotations, then translations.

Distributed pose-graph optimisers start from the chordal relaxation (Carlone et al.,
"Initialization techniques for 3D SLAM", ICRA 2015): with the rotations as free
matrices, ``R_b = R_a R_z`` is linear in their entries, so the rotations of every
``BetweenFactorPose2/3`` graph are the solution of a linear Gaussian system; each is then
projected onto SO(n), and with the rotations known ``t_b − t_a = R_a t_z`` is linear in
the translations. Both systems are solved here by GBP (flooding on the engine's linear
fast path), so every step stays a local computation:

* Pose2: one 2-d variable per pose, the first column ``(cos θ, sin θ)`` of its rotation;
  a between factor says ``r_b = Rot(θ_z) r_a``;
* Pose3: three 3-d variables per pose, the rows ``ρ_p`` of its rotation; a between factor
  says ``ρ_{b,p} = R_zᵀ ρ_{a,p}`` for each row (three independent systems that share their
  precisions);
* weights: the mean information of the factor's rotation (resp. translation) block;
  pose priors anchor both systems.

Variables outside the pose graph keep their values, except ``Point2`` landmarks observed
by a ``BearingRangeFactor2D`` from a ``Pose2``, which are placed from their first
observation of the new poses (a local computation too).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass

import gtsam
import numpy as np

from gbp_gtsam import lie
from gbp_gtsam.factors.builtin import BearingRangeKind, BetweenKind, PriorKind
from gbp_gtsam.factors.kind import FactorKind, Params
from gbp_gtsam.solvers.graph import FactorGroup, Variables

Array = np.ndarray


@dataclass(frozen=True)
class _RotatedBetween(FactorKind):
    """``e = x_b − M x_a`` on ``d``-vectors, information ``w·I`` (linear)."""

    d: int
    name = "chordal-between"
    linear = True

    @property
    def dims(self) -> tuple[int, ...]:
        return (self.d, self.d)

    @property
    def residual_dim(self) -> int:
        return self.d

    @property
    def param_shapes(self) -> dict[str, tuple[int, ...]]:  # type: ignore[override]
        return {"M": (self.d, self.d), "w": ()}

    def error(self, xs: object, params: Params) -> tuple[Array, tuple[Array, ...]]:
        x1, x2 = (np.asarray(x) for x in xs)  # type: ignore[attr-defined]
        M = np.asarray(params["M"])
        e: Array = x2 - np.einsum("bij,bj->bi", M, x1)
        eye = np.broadcast_to(np.eye(self.d), M.shape).copy()
        return e, (-M, eye)

    def information(self, params: Params, batch: int) -> Array:
        w = np.asarray(params["w"], dtype=float).reshape(batch, 1, 1)
        info: Array = w * np.eye(self.d)
        return info


@dataclass
class InitReport:
    """What the initialisation did: GBP iterations and seconds of each linear solve,
    whether each settled, and the poses it placed."""

    rotation_iterations: int = 0
    translation_iterations: int = 0
    settled: bool = True
    placed: int = 0
    seconds: float = 0.0


@dataclass
class _PoseGraph:
    """The between factors and priors of one pose space, as local pose indices."""

    space: str
    poses: Array  # (n,) variable indices
    a: Array  # (E,) local index of x1
    b: Array  # (E,) local index of x2
    z: Array  # (E, *shape) measurements
    info: Array  # (E, d, d)
    prior: Array  # (P,) local index
    prior_z: Array  # (P, *shape)
    prior_info: Array  # (P, d, d)


def _pose_graph(variables: Variables, groups: list[FactorGroup], space: str) -> _PoseGraph | None:
    """The Pose2/Pose3 between factors and priors of ``groups`` (None: no between)."""
    betw = [g for g in groups if isinstance(g.kind, BetweenKind) and g.kind.space == space]
    pri = [g for g in groups if isinstance(g.kind, PriorKind) and g.kind.space == space]
    if not betw:
        return None

    def stack(gs: list[FactorGroup], name: str) -> Array:
        return np.concatenate([np.asarray(g.params[name]) for g in gs if g.params], axis=0)

    var = np.concatenate([g.var for g in betw], axis=0)
    pvar = np.concatenate([g.var[:, 0] for g in pri]) if pri else np.zeros(0, np.int64)
    poses = np.unique(np.concatenate([var.ravel(), pvar]))
    where = np.full(len(variables.dims), -1, dtype=np.int64)
    where[poses] = np.arange(poses.size)
    R = stack(betw, "R")
    G = lie.GROUPS[space]
    empty = np.zeros((0, *G.shape)), np.zeros((0, G.dim, G.dim))
    pz, pR = (stack(pri, "z"), stack(pri, "R")) if pri else empty
    return _PoseGraph(
        space,
        poses,
        where[var[:, 0]],
        where[var[:, 1]],
        stack(betw, "z"),
        np.einsum("bki,bkj->bij", R, R),
        where[pvar],
        pz,
        np.einsum("bki,bkj->bij", pR, pR),
    )


def _rot_trans_blocks(pg: _PoseGraph) -> tuple[slice, slice]:
    """Tangent slices of the rotation and translation parts (GTSAM's orders)."""
    if pg.space == "Pose2":
        return slice(2, 3), slice(0, 2)
    return slice(0, 3), slice(3, 6)


def _mean_info(info: Array, block: slice) -> Array:
    """``(B,)`` mean diagonal information of a tangent block."""
    sub = info[:, block, block]
    mean: Array = np.einsum("bii->b", sub) / sub.shape[1]
    return mean


def _rotations(pg: _PoseGraph) -> tuple[Array, Array]:
    """Per factor ``(E, k, k)`` the linear map ``M`` of the rotation variables and per
    prior ``(P, r, k)`` the anchored variables' values (``r`` variables per pose)."""
    if pg.space == "Pose2":
        th = pg.z[:, 2]
        c, s = np.cos(th), np.sin(th)
        M = np.stack([np.stack([c, -s], -1), np.stack([s, c], -1)], -2)
        pth = pg.prior_z[:, 2]
        return M, np.stack([np.cos(pth), np.sin(pth)], -1)[:, None, :]
    Rz = pg.z[:, :3, :3]
    return np.swapaxes(Rz, 1, 2), pg.prior_z[:, :3, :3]


#: ``(variables, groups, frames) -> (means (V, d), GBP iterations, converged)``: how a
#: linear vector system is solved (:func:`gbp_gtsam.solvers.outer.solve_linear`;
#: ``frames`` ``(V, d, d)`` or None, see :attr:`gbp_gtsam.solvers.multigrid.Hierarchy.frames`)
LinearSolver = Callable[[Variables, list[FactorGroup], Array | None], tuple[Array, int, bool]]


def _vector_variables(n: int, d: int, start: Array) -> Variables:
    """``n`` vector variables of dimension ``d`` starting at ``start`` ``(n, d)``."""
    return Variables(
        np.arange(n, dtype=np.int64), np.full(n, d), np.ones(n, dtype=bool), list(start)
    )


def _chordal_rotations(
    pg: _PoseGraph, origins: Array, solve: LinearSolver, report: InitReport
) -> Array:
    """Rotations from the chordal system, projected: Pose2 angles ``(n,)``, Pose3
    ``(n, 3, 3)``."""
    n = pg.poses.size
    rot, _ = _rot_trans_blocks(pg)
    M, anchors = _rotations(pg)
    rows = anchors.shape[1]  # variables per pose: 1 (Pose2 column) or 3 (Pose3 rows)
    k = M.shape[1]
    w = _mean_info(pg.info, rot)
    pw = _mean_info(pg.prior_info, rot)
    ids = np.arange(n)[:, None] * rows + np.arange(rows)  # (n, rows)
    between = FactorGroup(
        "chordal-between",
        (k, k),
        np.stack([ids[pg.a].ravel(), ids[pg.b].ravel()], axis=1),
        kind=_RotatedBetween(k),
        params={"M": np.repeat(M, rows, axis=0), "w": np.repeat(w, rows)},
    )
    prior_R = np.sqrt(pw)[:, None, None] * np.eye(k)
    prior = FactorGroup(
        "chordal-prior",
        (k,),
        ids[pg.prior].reshape(-1, 1),
        kind=PriorKind(lie.VECTOR, k),
        params={"z": anchors.reshape(-1, k), "R": np.repeat(prior_R, rows, axis=0)},
    )
    start = _rotation_rows(pg.space, origins).reshape(n * rows, k)
    # a smooth turn of the whole graph moves a pose's rotation variables as its own
    # rotation turns them: Pose2's column by R_i, Pose3's rows by R_iᵀ (multigrid frames)
    R0 = _rotation_matrices(pg.space, origins[:, 2] if pg.space == "Pose2" else origins[:, :3, :3])
    frames = np.repeat(R0 if pg.space == "Pose2" else np.swapaxes(R0, 1, 2), rows, axis=0)
    means, its, settled = solve(_vector_variables(n * rows, k, start), [between, prior], frames)
    report.rotation_iterations, report.settled = its, report.settled and settled
    return _project(pg.space, means.reshape(n, rows, k))


def _rotation_rows(space: str, origins: Array) -> Array:
    """The rotation variables of poses ``origins``: ``(n, 1, 2)`` or ``(n, 3, 3)``."""
    if space == "Pose2":
        th = origins[:, 2]
        return np.stack([np.cos(th), np.sin(th)], -1)[:, None, :]
    return origins[:, :3, :3]


def _project(space: str, x: Array) -> Array:
    """Nearest rotations: Pose2 ``(n, 1, 2)`` → angles ``(n,)``; Pose3 ``(n, 3, 3)`` →
    ``(n, 3, 3)`` by SVD (determinant +1)."""
    if space == "Pose2":
        angles: Array = np.arctan2(x[:, 0, 1], x[:, 0, 0])
        return angles
    U, _, Vt = np.linalg.svd(x)
    flip = np.linalg.det(U @ Vt) < 0
    U[flip, :, -1] *= -1.0
    rot: Array = U @ Vt
    return rot


def _rotation_matrices(space: str, rot: Array) -> Array:
    """``(n, k, k)`` rotation matrices of projected rotations."""
    if space == "Pose2":
        c, s = np.cos(rot), np.sin(rot)
        return np.stack([np.stack([c, -s], -1), np.stack([s, c], -1)], -2)
    return rot


def _translations(
    pg: _PoseGraph, rot: Array, origins: Array, solve: LinearSolver, report: InitReport
) -> Array:
    """Translations ``(n, k)`` given the rotations."""
    n = pg.poses.size
    _, trans = _rot_trans_blocks(pg)
    k = trans.stop - trans.start
    Rm = _rotation_matrices(pg.space, rot)
    tz = pg.z[:, trans] if pg.space == "Pose2" else pg.z[:, :3, 3]
    z = np.einsum("bij,bj->bi", Rm[pg.a], tz)  # t_b - t_a in the world frame
    w = _mean_info(pg.info, trans)
    between = FactorGroup(
        "init-between",
        (k, k),
        np.stack([pg.a, pg.b], axis=1),
        kind=BetweenKind(lie.VECTOR, k),
        params={"z": z, "R": np.sqrt(w)[:, None, None] * np.eye(k)},
    )
    pz = pg.prior_z[:, trans] if pg.space == "Pose2" else pg.prior_z[:, :3, 3]
    pw = _mean_info(pg.prior_info, trans)
    prior = FactorGroup(
        "init-prior",
        (k,),
        pg.prior.reshape(-1, 1),
        kind=PriorKind(lie.VECTOR, k),
        params={"z": pz, "R": np.sqrt(pw)[:, None, None] * np.eye(k)},
    )
    start = origins[:, :2] if pg.space == "Pose2" else origins[:, :3, 3]
    means, its, settled = solve(_vector_variables(n, k, start), [between, prior], None)
    report.translation_iterations, report.settled = its, report.settled and settled
    return means


def _poses(space: str, rot: Array, t: Array) -> Array:
    """Pose elements ``(n, *shape)`` from rotations and translations."""
    if space == "Pose2":
        return np.stack([t[:, 0], t[:, 1], rot], axis=1)
    out = np.zeros((t.shape[0], 4, 4))
    out[:, :3, :3], out[:, :3, 3], out[:, 3, 3] = rot, t, 1.0
    return out


def initial_poses(
    variables: Variables,
    groups: list[FactorGroup],
    origins: dict[str, Array],
    solve: LinearSolver,
) -> tuple[dict[str, tuple[Array, Array]], InitReport]:
    """Rotation-first estimates of the Pose2/Pose3 variables of ``groups``.

    Args:
        origins: per space, the current values ``(V, *shape)`` of the variables of
            ``variables`` (rows by variable index; other rows unused).
        solve: how the two linear systems are solved (by GBP).

    Returns:
        Per space, ``(variable indices (n,), new values (n, *shape))`` of its poses, and
        a report.
    """
    t0 = time.perf_counter()
    report = InitReport()
    out: dict[str, tuple[Array, Array]] = {}
    for space in ("Pose2", "Pose3"):
        pg = _pose_graph(variables, groups, space)
        if pg is None or pg.prior.size == 0:
            continue
        start = origins[space][pg.poses]
        rot = _chordal_rotations(pg, start, solve, report)
        t = _translations(pg, rot, start, solve, report)
        out[space] = (pg.poses, _poses(space, rot, t))
        report.placed += int(pg.poses.size)
    report.seconds = time.perf_counter() - t0
    return out, report


def landmarks_from_bearing_range(
    groups: list[FactorGroup], poses: Array, landmarks: Array
) -> tuple[Array, Array]:
    """``(variable indices, positions (n, 2))`` of ``Point2`` landmarks placed from their
    first ``BearingRangeFactor2D`` observation of a ``Pose2`` (``poses``: ``(V, 3)``
    current pose rows by variable index; ``landmarks`` ``(V, 2)`` unused here but the
    rows of the result replace them)."""
    del landmarks
    ids, pos = [], []
    for g in groups:
        kind = g.kind
        if not (isinstance(kind, BearingRangeKind) and kind.spaces == ("Pose2", lie.VECTOR)):
            continue
        assert g.params is not None
        z = np.asarray(g.params["z"])  # (B, 2): bearing, range
        p = poses[g.var[:, 0]]
        ang = p[:, 2] + z[:, 0]
        xy = p[:, :2] + z[:, 1:2] * np.stack([np.cos(ang), np.sin(ang)], axis=1)
        ids.append(g.var[:, 1])
        pos.append(xy)
    if not ids:
        return np.zeros(0, np.int64), np.zeros((0, 2))
    all_ids, all_pos = np.concatenate(ids), np.concatenate(pos)
    first, at = np.unique(all_ids, return_index=True)
    return first, all_pos[at]


def initialised_values(
    graph_error: Callable[[gtsam.Values], float],
    initial: gtsam.Values,
    variables: Variables,
    groups: list[FactorGroup],
    solve: LinearSolver,
) -> tuple[gtsam.Values, InitReport, bool]:
    """``initial`` with its poses (and bearing-range landmarks) replaced by the
    rotation-first estimates, if that lowers ``graph_error``; returns ``(values, report,
    used)`` (``used`` False: ``initial`` itself, e.g. a start already at the optimum)."""
    origins: dict[str, Array] = {}
    assert variables.space is not None
    V = len(variables.dims)
    for name in ("Pose2", "Pose3"):
        ids = np.flatnonzero(variables.space == name)
        G = lie.GROUPS[name]
        rows = np.zeros((V, *G.shape))
        if ids.size:
            rows[ids] = G.read(variables.origins, variables.keys[ids].tolist())
        origins[name] = rows
    found, report = initial_poses(variables, groups, origins, solve)
    if not found:
        return initial, report, False
    out = gtsam.Values(initial)
    for name, (ids, x) in found.items():
        G = lie.GROUPS[name]
        origins[name][ids] = x
        for i, xi in zip(ids, x, strict=True):
            out.update(int(variables.keys[i]), G.to_gtsam(xi))
    lm_ids, lm_pos = landmarks_from_bearing_range(groups, origins["Pose2"], np.zeros(0))
    for i, p in zip(lm_ids, lm_pos, strict=True):
        key = int(variables.keys[i])  # (a fixed-size Point2 of load2D: re-inserted)
        out.erase(key)
        out.insert(key, np.asarray(p, dtype=float))
    used = graph_error(out) < graph_error(initial)
    return (out if used else initial), report, used
