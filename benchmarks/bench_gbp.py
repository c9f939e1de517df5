"""GBP cost per factor-iteration on a loopy grid of 4-d variables.

Prints, for a rows x cols grid (binary between factors right and down, a unary
prior on every variable), the time per iteration and per factor-iteration of
the batched engine, and, measured in the same run, the same message update
done by a per-factor Python loop (the baseline the batching replaces).

    python benchmarks/bench_gbp.py            # 72 x 72 grid: 10,224 binary factors
    python benchmarks/bench_gbp.py --quick
"""

from __future__ import annotations

import argparse
import time
from dataclasses import dataclass

import numpy as np

from gbp_gtsam.factors import FactorKind
from gbp_gtsam.solvers import EngineOptions, FactorGroup, GBPEngine, Variables


@dataclass(frozen=True)
class Between4(FactorKind):
    name = "between4"
    dims = (4, 4)
    residual_dim = 4
    linear = True
    param_shapes = {"z": (4,)}

    def error(self, xs, p):
        eye = np.broadcast_to(np.eye(4), (xs[0].shape[0], 4, 4))
        return xs[1] - xs[0] - p["z"], (-eye, eye)

    def information(self, p, B):
        return np.broadcast_to(np.eye(4) / 0.3**2, (B, 4, 4))


@dataclass(frozen=True)
class Prior4(FactorKind):
    name = "prior4"
    dims = (4,)
    residual_dim = 4
    linear = True
    param_shapes = {"z": (4,)}

    def error(self, xs, p):
        return xs[0] - p["z"], (np.broadcast_to(np.eye(4), (xs[0].shape[0], 4, 4)),)

    def information(self, p, B):
        return np.broadcast_to(np.eye(4), (B, 4, 4))


def build(rows: int, cols: int, rng: np.random.Generator):
    n = rows * cols
    ids = np.arange(n).reshape(rows, cols)
    pairs = np.concatenate(
        [
            np.stack([ids[:, :-1].ravel(), ids[:, 1:].ravel()], 1),
            np.stack([ids[:-1, :].ravel(), ids[1:, :].ravel()], 1),
        ]
    )
    variables = Variables(
        np.arange(n), np.full(n, 4), np.ones(n, bool), [rng.normal(size=4) for _ in range(n)]
    )
    groups = [
        FactorGroup(
            "prior",
            (4,),
            np.arange(n)[:, None],
            kind=Prior4(),
            params={"z": rng.normal(size=(n, 4))},
        ),
        FactorGroup(
            "between",
            (4, 4),
            pairs,
            kind=Between4(),
            params={"z": rng.normal(size=(len(pairs), 4))},
        ),
    ]
    return variables, groups, pairs


def loop_baseline(pairs, lam_f, beliefs, n_factors: int) -> float:
    """Seconds per factor for a per-factor Python loop doing the same update."""
    t0 = time.perf_counter()
    for f in range(n_factors):
        a, b = pairs[f]
        for s, (i, j) in enumerate(((a, b), (b, a))):
            cav = beliefs[j]
            m = lam_f[4:, 4:] + cav if s == 0 else lam_f[:4, :4] + cav
            k = lam_f[:4, 4:] if s == 0 else lam_f[4:, :4]
            msg = lam_f[:4, :4] - k @ np.linalg.solve(m, k.T)
            beliefs[i] = beliefs[i] * 0.5 + msg * 0.5
    return (time.perf_counter() - t0) / n_factors


def _phase_timers(engine: GBPEngine) -> dict[str, float]:
    """Wrap the engine's per-phase methods (on the instance) to sum their CPU time."""
    acc = {"messages (incl. receiving)": 0.0, "beliefs+means": 0.0}

    def timed(name, f):
        def run(*a, **k):
            t0 = time.process_time()
            out = f(*a, **k)
            acc[name] += time.process_time() - t0
            return out

        return run

    engine._update_messages = timed("messages (incl. receiving)", engine._update_messages)
    # a whole linear binary group receives and sends in one step
    engine._linear_pair_step = timed("messages (incl. receiving)", engine._linear_pair_step)
    engine._update_beliefs = timed("beliefs+means", engine._update_beliefs)
    return acc


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rows", type=int, default=72)
    ap.add_argument("--cols", type=int, default=72)
    ap.add_argument("--iterations", type=int, default=30)
    ap.add_argument("--quick", action="store_true", help="24 x 24 grid, 10 iterations")
    args = ap.parse_args()
    if args.quick:
        args.rows, args.cols, args.iterations = 24, 24, 10
    rng = np.random.default_rng(0)
    variables, groups, pairs = build(args.rows, args.cols, rng)
    engine = GBPEngine(variables, groups, EngineOptions(relinearize="never"))
    engine.iterate()  # linearise once, warm up
    t0, c0 = time.perf_counter(), time.process_time()
    for _ in range(args.iterations):
        engine.iterate()
    dt = (time.perf_counter() - t0) / args.iterations
    cpu = (time.process_time() - c0) / args.iterations
    acc = _phase_timers(engine)
    c0 = time.process_time()
    for _ in range(args.iterations):
        engine.iterate()
    cpu_phases = time.process_time() - c0
    n_bin, n_un = len(pairs), variables.keys.size
    lam_f = np.block([[np.eye(4), -np.eye(4)], [-np.eye(4), np.eye(4)]]) / 0.09
    beliefs = [np.eye(4) * 3.0 for _ in range(variables.keys.size)]
    per_loop = loop_baseline(pairs, lam_f, beliefs, min(2000, n_bin))
    per_batched = dt / n_bin
    print(
        f"grid {args.rows}x{args.cols}: {n_un} variables (4-d), "
        f"{n_bin} binary + {n_un} unary factors"
    )
    print(
        f"batched engine     : {dt * 1e3:8.2f} ms/iteration, "
        f"{per_batched * 1e6:6.3f} us per binary factor-iteration "
        f"({dt / (n_bin + n_un) * 1e6:.3f} us per factor-iteration, all factors)"
    )
    print(f"per-factor loop    : {per_loop * 1e6:8.2f} us per binary factor-iteration (baseline)")
    print(f"speed-up           : {per_loop / per_batched:8.1f}x")
    print("target             : <= 1 us per factor-iteration")
    print(
        f"CPU time           : {cpu * 1e3:8.2f} ms/iteration "
        f"({cpu / (n_bin + n_un) * 1e6:.3f} us per factor-iteration; wall/CPU "
        f"{dt / cpu:.2f}, > 1 when the machine is shared)"
    )
    rest = cpu_phases - sum(acc.values())
    parts = {k: v / args.iterations for k, v in acc.items()}
    parts["rest"] = rest / args.iterations
    print("CPU per phase      : " + ", ".join(f"{k} {v * 1e3:.2f} ms" for k, v in parts.items()))


if __name__ == "__main__":
    main()
