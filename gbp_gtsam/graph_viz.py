"""Seeing a factor graph: Graphviz DOT, a matplotlib drawing, covariance ellipses.

* :func:`to_dot`: any ``gtsam.NonlinearFactorGraph`` as Graphviz DOT text (variables
  as ellipses, factors as small boxes named by their type or kind); with ``values``,
  nodes are pinned at their 2-D positions (``neato -n``). The planner's joint graph at a
  timestep is ``to_dot(*simulator.joint_graph())``.
* :func:`draw_graph`: the same picture with matplotlib, variables at their positions.
* :func:`plot_covariance_ellipses`: the marginal covariance ellipses of 2-D positions
  of several solves side by side (e.g. GBP and LM).

A variable's 2-D position: a ``Point2``/vector's first two entries, a ``Pose2``'s or
``Pose3``'s translation (x, y). Other variables are placed on a circle.

The drawings are pyplot figures on the user's own backend (to show or save); importing
this module does not touch the backend.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any, Protocol, TypeAlias

import gtsam
import matplotlib
import numpy as np
import numpy.typing as npt
from matplotlib.patches import Ellipse

from gbp_gtsam import lie
from gbp_gtsam.factors.kind import kind_of

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

Array: TypeAlias = npt.NDArray[np.float64]


class Marginals(Protocol):
    """A solve's result as :func:`plot_covariance_ellipses` reads it
    (:class:`~gbp_gtsam.solvers.SolveResult`)."""

    @property
    def values(self) -> gtsam.Values: ...

    def marginal_covariance(self, key: int) -> npt.NDArray[Any]: ...


def _key(k: int) -> str:
    return gtsam.DefaultKeyFormatter(int(k))


def factor_label(factor: object) -> str:
    """A factor's type name, or its kind's name for factors made by a kind."""
    found = kind_of(factor)
    return found[0].name if found is not None else type(factor).__name__


def positions(values: gtsam.Values, keys: Sequence[int] | None = None) -> dict[int, Array]:
    """2-D position ``(2,)`` per key that has one (see the module docstring)."""
    keys = [int(k) for k in (values.keys() if keys is None else keys)]
    out: dict[int, Array] = {}
    for k, space in zip(keys, lie.space_names(values, keys), strict=True):
        if space == lie.VECTOR:
            x = np.asarray(values.atVector(k), dtype=float)
            if x.size >= 2:
                out[k] = x[:2].copy()
        elif space == "Pose2":
            p = values.atPose2(k)
            out[k] = np.array([p.x(), p.y()])
        elif space == "Pose3":
            out[k] = np.asarray(values.atPose3(k).translation(), dtype=float)[:2]
    return out


def _layout(graph: gtsam.NonlinearFactorGraph, values: gtsam.Values | None) -> dict[int, Array]:
    keys = sorted(int(k) for k in graph.keyVector())
    pos = positions(values, [k for k in keys if values.exists(k)]) if values is not None else {}
    missing = [k for k in keys if k not in pos]
    if missing:
        span = max((np.ptp(np.array(list(pos.values())), axis=0).max() if pos else 1.0), 1.0)
        centre = np.mean(np.array(list(pos.values())), axis=0) if pos else np.zeros(2)
        ang = 2 * np.pi * np.arange(len(missing)) / len(missing)
        for k, a in zip(missing, ang, strict=True):
            pos[k] = centre + 0.6 * span * np.array([np.cos(a), np.sin(a)])
    return pos


def to_dot(
    graph: gtsam.NonlinearFactorGraph,
    values: gtsam.Values | None = None,
    *,
    name: str = "factor_graph",
    scale: float = 72.0,
) -> str:
    """Graphviz DOT text of ``graph``: one node per variable (ellipse) and per factor
    (box labelled with its type or kind), an edge from each factor to each of its
    variables. With ``values``, every node gets ``pos="x,y!"`` (points, ``scale`` per
    metre; factors at the centroid of their variables): render with ``neato -n``."""
    pos = _layout(graph, values) if values is not None else None
    lines = [f"graph {name} {{", '  node [fontsize=10];']
    for k in sorted(int(k) for k in graph.keyVector()):
        at = "" if pos is None else f', pos="{pos[k][0] * scale:.1f},{pos[k][1] * scale:.1f}!"'
        lines.append(f'  v{k} [label="{_key(k)}", shape=ellipse{at}];')
    for i in range(graph.size()):
        f = graph.at(i)
        if f is None:
            continue
        keys = [int(k) for k in f.keys()]
        at = ""
        if pos is not None:
            c = np.mean([pos[k] for k in keys], axis=0) * scale
            if len(keys) == 1:
                c = c + np.array([0.3, 0.3]) * scale
            at = f', pos="{c[0]:.1f},{c[1]:.1f}!"'
        label = factor_label(f)
        lines.append(
            f'  f{i} [label="{label}", shape=box, style=filled, fillcolor=gray85, '
            f"width=0.1, height=0.1{at}];"
        )
        lines.extend(f"  f{i} -- v{k};" for k in keys)
    lines.append("}")
    return "\n".join(lines) + "\n"


def draw_graph(
    graph: gtsam.NonlinearFactorGraph,
    values: gtsam.Values | None = None,
    ax: Axes | None = None,
    *,
    labels: bool = True,
) -> Axes:
    """Draw ``graph`` with matplotlib: variables (circles) at their 2-D positions,
    factors (squares, coloured by type) at the centroid of their variables with a line
    to each; unary factors sit next to their variable. Returns the axes (``ax``, or
    those of a new pyplot figure)."""
    if ax is None:
        import matplotlib.pyplot as plt

        _, ax = plt.subplots(figsize=(6, 6))
    pos = _layout(graph, values)
    kinds: dict[str, int] = {}
    colours = matplotlib.color_sequences["tab10"]
    span = max(np.ptp(np.array(list(pos.values())), axis=0).max(), 1e-9) if pos else 1.0
    for i in range(graph.size()):
        f = graph.at(i)
        if f is None:
            continue
        keys = [int(k) for k in f.keys()]
        label = factor_label(f)
        c = colours[kinds.setdefault(label, len(kinds)) % len(colours)]
        pts = np.array([pos[k] for k in keys])
        centre = pts.mean(axis=0)
        if len(keys) == 1:
            centre = centre + 0.03 * span
        for p in pts:
            ax.plot([centre[0], p[0]], [centre[1], p[1]], "-", color=c, lw=0.7, zorder=1)
        ax.plot(*centre, "s", color=c, ms=4, zorder=2)
    for label, j in kinds.items():  # legend entries, one per factor type
        ax.plot([], [], "s", color=colours[j % len(colours)], label=label)
    xy = np.array([pos[k] for k in sorted(pos)])
    ax.plot(xy[:, 0], xy[:, 1], "o", mfc="white", mec="k", ms=7, zorder=3)
    if labels and len(pos) <= 60:
        for k, p in pos.items():
            ax.annotate(_key(k), (p[0], p[1]), fontsize=6, ha="center", va="center", zorder=4)
    ax.set_aspect("equal")
    ax.legend(fontsize=7, loc="best")
    return ax


def _position_covariance(values: gtsam.Values, key: int, cov: Array) -> Array | None:
    """The ``(2, 2)`` covariance of a variable's 2-D position in world axes."""
    space = lie.space_names(values, [key])[0]
    cov = np.asarray(cov, dtype=float)
    out: Array | None = None
    if space == lie.VECTOR:
        out = cov[:2, :2] if cov.shape[0] >= 2 else None
    elif space == "Pose2":  # tangent (x, y) is in the pose's frame: rotate into the world
        th = values.atPose2(key).theta()
        R = np.array([[np.cos(th), -np.sin(th)], [np.sin(th), np.cos(th)]])
        out = R @ cov[:2, :2] @ R.T
    elif space == "Pose3":  # tangent (ω, v): v in the pose's frame
        R = values.atPose3(key).rotation().matrix()
        out = (R @ cov[3:, 3:] @ R.T)[:2, :2]
    return out


def ellipse(mean: Array, cov: Array, n_sigma: float = 2.0, **kwargs: Any) -> Ellipse:
    """The ``n_sigma`` ellipse of a 2-D Gaussian as a matplotlib patch."""
    w, V = np.linalg.eigh(0.5 * (cov + cov.T))
    w = np.maximum(w, 0.0)
    angle = np.degrees(np.arctan2(V[1, 1], V[0, 1]))
    return Ellipse(
        (float(mean[0]), float(mean[1])),
        2 * n_sigma * np.sqrt(w[1]), 2 * n_sigma * np.sqrt(w[0]), angle=angle, **kwargs
    )


def plot_covariance_ellipses(
    results: Mapping[str, Marginals],
    keys: Sequence[int] | None = None,
    path: str | Path | None = None,
    *,
    graph: gtsam.NonlinearFactorGraph | None = None,
    n_sigma: float = 2.0,
) -> Figure:
    """Side by side, one panel per solve: means and ``n_sigma`` ellipses of the marginal
    covariances of the 2-D positions of ``keys`` (default: every key with a position).

    Args:
        results: label → :class:`~gbp_gtsam.solvers.SolveResult` (e.g. ``{"GBP": gbp,
            "LM": lm}``); each must give ``marginal_covariance(key)``.
        graph: drawn faintly under each panel (optional).
        path: save the figure there (PNG) when given.

    Returns:
        The matplotlib figure (a new pyplot figure).
    """
    import matplotlib.pyplot as plt

    n = len(results)
    fig, axes = plt.subplots(1, n, figsize=(5 * n, 5), sharex=True, sharey=True, squeeze=False)
    for ax, (label, res) in zip(axes[0], results.items(), strict=True):
        values = res.values
        pos = positions(values, keys)
        if graph is not None:
            pg = _layout(graph, values)
            for i in range(graph.size()):
                f = graph.at(i)
                ks = [int(k) for k in f.keys()] if f is not None else []
                if len(ks) == 2:
                    a, b = pg[ks[0]], pg[ks[1]]
                    ax.plot([a[0], b[0]], [a[1], b[1]], "-", color="0.85", lw=0.5, zorder=0)
        for k, p in pos.items():
            cov = _position_covariance(values, k, res.marginal_covariance(k))
            if cov is None:
                continue
            ax.add_patch(ellipse(p, cov, n_sigma, fill=False, lw=0.8, color="C0"))
        xy = np.array(list(pos.values()))
        ax.plot(xy[:, 0], xy[:, 1], ".", color="k", ms=3)
        ax.set_title(f"{label}: {n_sigma:g}σ position ellipses", fontsize=9)
        ax.set_aspect("equal")
        ax.set_xlabel("x")
    axes[0][0].set_ylabel("y")
    fig.tight_layout()
    if path is not None:
        fig.savefig(path, dpi=110)
    return fig
