"""A slow reference of the distributed planner: one small object per robot.

Each robot keeps its own beliefs, its own factors' messages and, for every
neighbour, its copy of the inter-robot factor. Robots exchange explicit messages
through mailboxes: per ``k``, the variable → factor message of the twin copy
(belief minus the twin's message) and the belief mean. Only the numerical
primitives (the kinds' linearisation, ``chol_solve``) are shared with the engine;
the message bookkeeping is written out here independently.
"""

from __future__ import annotations

import numpy as np

from gbp_gtsam.gaussian import RANK_TOL, chol_solve
from gbp_gtsam.scenarios.simulation.simulator import Links, Simulator
from gbp_gtsam.solvers.schedule import schedule

NOISE = 1e-12


def solve1(A, b, mode):
    X, _ = chol_solve(A[:, :, None], b[:, :, None], singular=mode)
    return X[:, :, 0]


def mean_step(A, r):
    """The belief's Newton step; a belief without full rank keeps its whole mean."""
    X, deficient = chol_solve(A[:, :, None], r[:, None, None], singular="hold", rank_tol=RANK_TOL)
    return np.zeros_like(r) if deficient[0] else X[:, 0, 0]


def clean(lam, eta, ref):
    scale = np.abs(ref).max()
    lam = np.where(np.abs(lam) <= NOISE * scale, 0.0, lam)
    dead = ~np.any(lam != 0.0, axis=1)
    return lam, np.where(dead, 0.0, eta)


class RefRobot:
    """One robot's private graph: K beliefs, factors, messages to its own variables."""

    def __init__(self, sim: Simulator, rid: int):
        K = sim.K
        self.rid = rid
        self.mean = None
        self.bel_lam = np.zeros((K, 4, 4))
        self.bel_eta = np.zeros((K, 4))
        # factor id -> {"vars": [(rid, k), ...], "msg": {slot: (lam, eta)}, "inc": {...}}
        self.factors: dict[tuple, dict] = {}
        for k in (0, K - 1):
            self.factors[("pose", k)] = self._f([(rid, k)])
        for k in range(K - 1):
            self.factors[("dyn", k)] = self._f([(rid, k), (rid, k + 1)])
        if sim.model.term("obstacle") is not None:
            for k in range(1, K - 1):
                self.factors[("obs", k)] = self._f([(rid, k)])

    @staticmethod
    def _f(vars_):
        z = (np.zeros((4, 4)), np.zeros(4))
        return {"vars": vars_, "msg": {s: z for s in range(len(vars_))},
                "inc": {s: z for s in range(len(vars_))}, "pot": None, "seen": None}


class ReferenceSimulator(Simulator):
    """The Simulator with its batched solve replaced by per-robot message passing."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self.ref: dict[int, RefRobot] = {}

    def solve_timestep(self, links: Links) -> np.ndarray:
        K = self.K
        rob = {r.rid: r for r in self.robots}
        for rid in list(self.ref):
            if rid not in rob:
                del self.ref[rid]
        fresh = []
        for r in self.robots:
            if r.rid not in self.ref:
                self.ref[r.rid] = RefRobot(self, r.rid)
                fresh.append(r.rid)
            self.ref[r.rid].mean = r.mean.copy()
        # topology: inter-robot copies owned by a, towards b
        wanted = {}
        for a, b, up in zip(links.a, links.b, links.up, strict=True):
            ra, rb = self.robots[a], self.robots[b]
            wanted[(ra.rid, rb.rid)] = bool(up)
        for rr in self.ref.values():
            for fid in [f for f in rr.factors if f[0] == "ir"]:
                if (rr.rid, fid[1]) not in wanted:
                    del rr.factors[fid]
        for (ra, rb), _ in wanted.items():
            me = self.ref[ra]
            for k in range(1, K):
                if ("ir", rb, k) not in me.factors:
                    f = RefRobot._f([(ra, k), (rb, k)])
                    f["seen"] = rob[rb].mean[k].copy()
                    me.factors[("ir", rb, k)] = f
        # new anchors, then beliefs and means from messages
        lam_p = 1.0 / self.cfg.planning.sigma_pose**2
        for r in self.robots:
            me = self.ref[r.rid]
            me.factors[("pose", 0)]["msg"][0] = (np.eye(4) * lam_p, lam_p * r.state)
            me.factors[("pose", K - 1)]["msg"][0] = (np.eye(4) * lam_p, lam_p * r.horizon)
            for f in me.factors.values():
                f["pot"] = None
            self._beliefs(me)
        for rid in fresh:  # a new robot first solves its own anchored chain (a tree)
            me = self.ref[rid]
            for _ in range(K - 1):
                self._cavities(me)
                for k in range(K - 1):
                    self._update_factor(me, ("dyn", k), me.factors[("dyn", k)])
                self._beliefs(me)
            self.robots[[r.rid for r in self.robots].index(rid)].mean = me.mean.copy()
        c = self.cfg
        p = c.planning
        internal, external = schedule(p.schedule, p.internal_iterations, p.external_iterations)
        for run_i, run_e in zip(internal, external, strict=True):
            if run_i:
                self._iterate(wanted, external=False)
            if run_e:
                self._iterate(wanted, external=True)
        return np.stack([self.ref[r.rid].mean for r in self.robots])

    def _beliefs(self, me: RefRobot) -> None:
        K = self.K
        lam = np.zeros((K, 4, 4))
        eta = np.zeros((K, 4))
        for f in me.factors.values():
            for s, (rid, k) in enumerate(f["vars"]):
                if rid == me.rid:
                    lam[k] += f["msg"][s][0]
                    eta[k] += f["msg"][s][1]
        me.bel_lam, me.bel_eta = lam, eta
        for k in range(K):
            me.mean[k] = me.mean[k] + mean_step(lam[k], eta[k] - lam[k] @ me.mean[k])

    def _iterate(self, wanted: dict, external: bool) -> None:
        # 1. each robot posts, per neighbour and k, its twin copy's var->factor message
        mailbox = {}
        for me in self.ref.values():
            for fid, f in me.factors.items():
                if fid[0] == "ir":
                    k = fid[2]
                    m = f["msg"][0]
                    mailbox[(me.rid, fid[1], k)] = (
                        me.bel_lam[k] - m[0], me.bel_eta[k] - m[1], me.mean[k].copy()
                    )
        # own-variable cavities, and reception across links that are up
        for me in self.ref.values():
            self._cavities(me)
            for fid, f in me.factors.items():
                # radios carry messages in external iterations only (internal ones are
                # each robot's own business): a link that is down keeps the stale ones
                if external and fid[0] == "ir" and wanted[(me.rid, fid[1])]:
                    lam, eta, mean = mailbox[(fid[1], me.rid, fid[2])]
                    f["inc"][1] = (lam, eta)
                    f["seen"] = mean
        # 2. factor -> own variable messages
        for me in self.ref.values():
            for fid, f in me.factors.items():
                if (fid[0] == "ir") != external:
                    continue
                self._update_factor(me, fid, f)
        # 3. beliefs
        for me in self.ref.values():
            self._beliefs(me)

    @staticmethod
    def _cavities(me: RefRobot) -> None:
        """Every factor's incoming message from each of the robot's own variables."""
        for f in me.factors.values():
            for s, (rid, k) in enumerate(f["vars"]):
                if rid == me.rid:
                    m = f["msg"][s]
                    f["inc"][s] = (me.bel_lam[k] - m[0], me.bel_eta[k] - m[1])

    def _update_factor(self, me: RefRobot, fid: tuple, f: dict) -> None:
        model = self.model
        obstacle, inter = model.term("obstacle"), model.term("inter_robot")
        kind = {
            "pose": model.anchor,
            "dyn": model.dynamics,
            "obs": obstacle.kind if obstacle is not None else None,
            "ir": inter.kind,
        }[fid[0]]
        if f["pot"] is None or not kind.linear:
            xs = []
            for rid, k in f["vars"]:
                xs.append((self.ref[rid].mean[k] if rid == me.rid else f["seen"])[None])
            if fid[0] == "pose":
                r = next(r for r in self.robots if r.rid == me.rid)
                params = {"target": (r.state if fid[1] == 0 else r.horizon)[None]}
            elif fid[0] == "dyn":
                params = {"dt": np.array([self.dts[fid[1]]])}
            elif fid[0] == "ir":
                ra = next(r for r in self.robots if r.rid == me.rid)
                rb = next(r for r in self.robots if r.rid == fid[1])
                mult = self.cfg.planning.safety_multiplier
                ds = inter.kind.safety_distance(ra.radius, rb.radius, mult)
                params = {"d_safe": np.array([float(ds)])}
            else:
                params = {}
            lin = kind.linearize(xs, params)
            f["pot"] = (lin.lam[0], lin.eta[0], bool(lin.active[0]))
        P, q, active = f["pot"]
        a = len(f["vars"])
        for s in range(a):
            if f["vars"][s][0] != me.rid:
                continue  # a copy only sends to its own robot's variable
            if a == 1:
                new = (P, q)
            else:
                r = 1 - s
                Ls, Lr = slice(4 * s, 4 * s + 4), slice(4 * r, 4 * r + 4)
                M = P[Lr, Lr] + f["inc"][r][0]
                rhs = np.concatenate([P[Lr, Ls], (q[Lr] + f["inc"][r][1])[:, None]], axis=1)
                X = solve1(M, rhs, "marginalise")
                lam = P[Ls, Ls] - P[Ls, Lr] @ X[:, :4]
                eta = q[Ls] - P[Ls, Lr] @ X[:, 4]
                new = clean(lam, eta, P[Ls, Ls])
            if not active:
                new = (np.zeros((4, 4)), np.zeros(4))
            f["msg"][s] = new
