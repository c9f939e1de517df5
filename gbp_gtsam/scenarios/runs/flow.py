"""Flow through a scenario with spawning: robots in and out per second, and the spawn queue.

A run with ``spawn_rate`` λ > 0 makes robot ``i`` *due* at ``i / λ`` seconds. It *spawns* at
the first timestep at or after that at which its start point is free (no robot's bounding
circle within 0.5 m of its own, see :meth:`ScenarioRunner.spawn_due
<gbp_gtsam.scenarios.runs.runner.ScenarioRunner.spawn_due>`); until then it waits in the spawn
queue. It *arrives* when it comes within ``robots.arrive_tol`` of its goal (its radius when
that is left out; the horizon variable ``robots.arrive_variable`` when set), or with
``robots.arrive_rule = "exit_line"`` when it crosses its exit's line (the junction); with
``despawn`` it then leaves. The simulator decides (its robots' ``arrived_at``). From these
three times per robot and the queue length per timestep:

* **inflow** and **outflow** per time bin: robots spawned / arrived in the bin divided by the
  bin's length (robots/s);
* the **lag** ``L``: the median travel time (arrival minus spawn) of the robots that arrived;
* the **steady window** ``[t_a, t_b] = [L, last due time]``: from when the first robots have
  crossed (the pipe is full) to when the input stops. The **in-rate** is the robots spawned in
  it divided by its length, the **out-rate** the robots arrived in the same window shifted by
  the lag, ``[t_a + L, t_b + L]`` (cut at the end of the run), divided by the same length, so
  that a junction passing every robot on with the same delay has equal rates;
* **sustained**: both rates at least ``tolerance`` (0.9) times the requested λ, i.e. the
  input is not held back by the queue and the output keeps up with it (undecided, None, when
  the steady window is shorter than the lag).

The largest λ at which a junction run is sustained is measured by the ``junction-flow``
experiment (:class:`gbp_gtsam.scenarios.studies.experiments.JunctionFlow`).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from gbp_gtsam.scenarios.runs.spawning import SpawnLog

if TYPE_CHECKING:
    from gbp_gtsam.scenarios.runs.diagnosis import RunState

Array = np.ndarray

#: a run is sustained when its in- and out-rates are at least this fraction of the request
SUSTAINED_FRACTION = 0.9


@dataclass(frozen=True)
class Flow:
    """The in- and outflow of one run.

    Attributes:
        rate: requested spawn rate λ (robots/s; 0: everyone due at t = 0).
        due: ``(N,)`` s, when each robot (all of the scenario's, spawned or not) was due.
        spawned: ``(N,)`` s, when it spawned (NaN: still queued at the end).
        arrived: ``(N,)`` s, when it arrived (NaN: not arrived).
        queue_times: ``(T,)`` s, the timesteps.
        queue: ``(T,)`` robots due but not spawned after the spawn pass of each timestep.
        end: s, the simulated time the run ended.
        bin: s, the bin width of :meth:`series`.
    """

    rate: float
    due: Array = field(repr=False)
    spawned: Array = field(repr=False)
    arrived: Array = field(repr=False)
    queue_times: Array = field(repr=False)
    queue: Array = field(repr=False)
    end: float
    bin: float = 5.0

    def __post_init__(self) -> None:
        n = len(self.due)
        for name in ("spawned", "arrived"):
            if np.shape(getattr(self, name)) != (n,):
                raise ValueError(f"Flow.{name}: expected shape ({n},), got "
                                 f"{np.shape(getattr(self, name))}")
        if np.shape(self.queue) != np.shape(self.queue_times):
            raise ValueError(f"Flow.queue: expected shape {np.shape(self.queue_times)}, got "
                             f"{np.shape(self.queue)}")
        if not self.bin > 0:
            raise ValueError(f"Flow.bin: expected a bin width > 0 s, got {self.bin!r}")

    @property
    def meaningful(self) -> bool:
        """Whether the run has a flow to show: two or more robots spawning at a rate λ > 0
        (with every robot due at t = 0, as on ``circle``, or a single robot, there is no
        in-rate and no steady window: no ``flow.png``; ``flow.csv`` is still written)."""
        return self.rate > 0 and len(self.due) > 1

    # ---- time series -----------------------------------------------------------------------
    def edges(self) -> Array:
        """Bin edges ``(B+1,)`` s from 0 to the end of the run (the last bin may be shorter)."""
        k = max(1, math.ceil(self.end / self.bin - 1e-9))
        return np.minimum(np.arange(k + 1) * self.bin, self.end) if self.end > 0 else np.zeros(2)

    def series(self) -> dict[str, Array]:
        """Per bin ``(B,)``: ``t0``, ``t1`` (s), ``robots_in``, ``robots_out`` (counts),
        ``in_per_s``, ``out_per_s`` (robots/s), ``present`` (robots in the run at ``t1``),
        ``queue_mean`` and ``queue_max`` (robots waiting to spawn over the bin)."""
        e = self.edges()
        t0, t1 = e[:-1], e[1:]
        width = np.where(t1 > t0, t1 - t0, np.nan)
        n_in = _count(self.spawned, e)
        n_out = _count(self.arrived, e)
        cum_in = np.cumsum(n_in)
        cum_out = np.cumsum(n_out)
        q_mean = np.full(len(t0), np.nan)
        q_max = np.full(len(t0), np.nan)
        qt, q = np.asarray(self.queue_times, float), np.asarray(self.queue, float)
        for j in range(len(t0)):
            sel = (qt >= t0[j]) & ((qt < t1[j]) | ((j == len(t0) - 1) & (qt <= t1[j])))
            if sel.any():
                q_mean[j] = q[sel].mean()
                q_max[j] = q[sel].max()
        return {
            "t0": t0,
            "t1": t1,
            "robots_in": n_in,
            "robots_out": n_out,
            "in_per_s": n_in / width,
            "out_per_s": n_out / width,
            "present": cum_in - cum_out,
            "queue_mean": q_mean,
            "queue_max": q_max,
        }

    # ---- the steady window --------------------------------------------------------------------
    def lag(self) -> float:
        """Median travel time (s) of the robots that arrived (NaN if none)."""
        ok = np.isfinite(self.arrived) & np.isfinite(self.spawned)
        return float(np.median(self.arrived[ok] - self.spawned[ok])) if ok.any() else math.nan

    def window(self) -> tuple[float, float]:
        """The input's steady window ``(t_a, t_b) = (lag, last due time)`` s (NaN, NaN if
        there is no rate, no arrival, or the input stops before the lag)."""
        lag = self.lag()
        if self.rate <= 0 or not math.isfinite(lag) or not len(self.due):
            return math.nan, math.nan
        t_b = float(min(np.max(self.due), self.end))
        return (lag, t_b) if t_b > lag else (math.nan, math.nan)

    def rates(self) -> tuple[float, float]:
        """In-rate over the steady window and out-rate over it shifted by the lag (robots/s;
        the shifted window is cut at the end of the run)."""
        t_a, t_b = self.window()
        if not math.isfinite(t_a):
            return math.nan, math.nan
        lag = self.lag()
        o_a, o_b = t_a + lag, min(t_b + lag, self.end + 1e-9)
        n_in = int(np.count_nonzero((self.spawned >= t_a) & (self.spawned < t_b)))
        n_out = int(np.count_nonzero((self.arrived >= o_a) & (self.arrived < o_b)))
        return n_in / (t_b - t_a), (n_out / (o_b - o_a) if o_b > o_a else math.nan)

    def summary(self, tolerance: float = SUSTAINED_FRACTION) -> dict[str, Any]:
        """Plain-data summary: counts, the steady window's rates, the queue and spawn delays.

        ``sustained`` is None without a rate or a window (nothing arrived before the input
        stopped), or when the window is shorter than the lag (too short to tell).
        """
        t_a, t_b = self.window()
        r_in, r_out = self.rates()
        spawned = np.isfinite(self.spawned)
        delay = self.spawned[spawned] - self.due[spawned]
        sustained = None  # also when the window is shorter than the lag: too short to tell
        if math.isfinite(r_in) and math.isfinite(r_out) and t_b - t_a >= self.lag():
            sustained = bool(r_in >= tolerance * self.rate and r_out >= tolerance * self.rate)
        return {
            "spawn_rate": self.rate,
            "robots": int(len(self.due)),
            "spawned": int(spawned.sum()),
            "arrived": int(np.isfinite(self.arrived).sum()),
            "queued_at_end": int(np.count_nonzero(~spawned & (self.due <= self.end + 1e-9))),
            "not_due_at_end": int(np.count_nonzero(~spawned & (self.due > self.end + 1e-9))),
            "window_s": [_f(t_a), _f(t_b)],
            "lag_s": _f(self.lag()),
            "in_rate": _f(r_in),
            "out_rate": _f(r_out),
            "sustained": sustained,
            "sustained_fraction": tolerance,
            "queue_max": int(np.max(self.queue)) if len(self.queue) else 0,
            "queue_mean": float(np.mean(self.queue)) if len(self.queue) else 0.0,
            "spawn_delay_mean_s": float(delay.mean()) if len(delay) else None,
            "spawn_delay_max_s": float(delay.max()) if len(delay) else None,
        }


def _f(x: float) -> float | None:
    return None if not math.isfinite(x) else float(x)


def _count(times: Array, edges: Array) -> Array:
    """Finite ``times`` per bin of ``edges`` (the last bin closed on the right)."""
    t = np.asarray(times, float)
    t = t[np.isfinite(t)]
    counts, _ = np.histogram(t, bins=edges) if len(edges) > 1 and edges[-1] > edges[0] else (
        np.zeros(max(len(edges) - 1, 1), int), None)
    return counts.astype(int)


def flow_of(runner: RunState, bin: float = 5.0) -> Flow:
    """The :class:`Flow` of a (finished or running) :class:`ScenarioRunner`: its spawn log,
    its robots' arrival times and its clock."""
    sim = runner.sim
    return flow_from_spawns(runner.spawns, arrival_times(sim), rate=float(
        runner.scenario.robots.spawn_rate), end=float(sim.time), bin=bin)


def arrival_times(sim: Any) -> dict[int, float]:
    """By robot id, when each robot of the simulator ``sim`` (alive or finished) that has
    arrived did (s)."""
    robots = {r.rid: r for r in (*sim.finished, *sim.robots)}
    return {rid: math.nan if r.arrived_at is None else float(r.arrived_at)
            for rid, r in robots.items() if r.arrived}


def flow_from_spawns(
    spawns: SpawnLog, arrived: Mapping[int, float], rate: float, end: float, bin: float = 5.0
) -> Flow:
    """The :class:`Flow` of a spawn log: every robot's due and spawn time, its arrival time
    from ``arrived`` (by robot id; NaN if absent) and the queue after every pass."""
    ids = sorted(spawns.spawned)
    pending = spawns.pending
    due = [spawns.spawned[i].due for i in ids] + [p.due for p in pending]
    spawned = [spawns.spawned[i].spawned_at for i in ids] + [math.nan] * len(pending)
    came = [arrived.get(i, math.nan) for i in ids] + [math.nan] * len(pending)
    qt = np.array([t for t, _ in spawns.queue], float)
    q = np.array([n for _, n in spawns.queue], float)
    return Flow(
        rate=rate,
        due=np.array(due, float),
        spawned=np.array(spawned, float),
        arrived=np.array(came, float),
        queue_times=qt,
        queue=q,
        end=end,
        bin=bin,
    )


def write_flow_table(out: Path, flow: Flow) -> Path:
    """``flow.csv`` (per bin, see :meth:`Flow.series`) into ``out``; returns its path. (Its
    plot, ``flow.png``, is :func:`gbp_gtsam.viz.plot_flow`.)"""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    s = flow.series()
    cols = list(s)
    table = np.column_stack([s[c] for c in cols])
    path = out / "flow.csv"
    np.savetxt(
        path, table, delimiter=",", header=",".join(cols), comments="",
        fmt=["%.3f", "%.3f", "%d", "%d", "%.4f", "%.4f", "%d", "%.3f", "%.0f"],
    )
    return path
