"""Draw the junction and complex maps with their lane graphs, a lane route and an RRT* path.

Run from the repository root::

    PYTHONPATH=. python docs/figures/make_world_figures.py

Writes ``docs/figures/world_junction.png`` and ``docs/figures/world_complex.png``.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from gbp_gtsam.scenarios.world import LanePlanner, Map, RRTStar, lane_graph  # noqa: E402

OUT = Path(__file__).resolve().parent


def draw_lanes(ax: plt.Axes, world: Map) -> None:
    """The lane graph: grey polylines, an arrow per edge, terminals as squares."""
    g = lane_graph(world)
    for geo in g.geometry:
        ax.plot(geo[:, 0], geo[:, 1], color="0.55", lw=0.7, zorder=2)
        # arrow on the longest segment, at its middle
        seg = int(np.argmax(np.linalg.norm(np.diff(geo, axis=0), axis=1)))
        a, b = geo[seg], geo[seg + 1]
        mid, d = (a + b) / 2, (b - a) / np.linalg.norm(b - a)
        ax.annotate(
            "",
            xy=mid + 0.01 * np.ptp(world.bounds[:2]) * d,
            xytext=mid,
            arrowprops={"arrowstyle": "->", "color": "0.35", "lw": 0.8},
            zorder=3,
        )
    t = g.nodes[g.terminals]
    ax.scatter(t[:, 0], t[:, 1], marker="s", s=28, color="tab:green", zorder=4, label="dead ends")


def draw_map(ax: plt.Axes, world: Map) -> None:
    occ, extent = world.occupancy(0.25)
    ax.imshow(occ, extent=extent, origin="upper", cmap="Greys", vmin=0, vmax=1.6, zorder=0)
    ax.set_xlim(extent[0], extent[1])
    ax.set_ylim(extent[2], extent[3])
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")


def figure(world: Map, pairs: list[tuple[int, int]], path: Path, rrt_pair: tuple[int, int]) -> None:
    ends = world.dead_ends()
    rows, cols = world.tiles.shape if world.tiles else (1, 1)
    fig, ax = plt.subplots(figsize=(2 + 0.9 * cols, 1.2 + 0.9 * rows) if cols > 1 else (7.5, 5))
    draw_map(ax, world)
    draw_lanes(ax, world)
    sp = LanePlanner()
    colours = ["tab:blue", "tab:orange", "tab:purple", "tab:cyan"]
    for (a, b), c in zip(pairs, colours, strict=False):
        route = sp.plan(ends[a], ends[b], world, np.random.default_rng(0), 1.0)
        ax.plot(route[:, 0], route[:, 1], color=c, lw=2.0, zorder=5, label=f"SP route {a}→{b}")
    a, b = rrt_pair
    res = RRTStar(max_iterations=3000).solve(ends[a], ends[b], world, np.random.default_rng(0), 2.0)
    for k in range(1, len(res.nodes)):
        p = res.nodes[[res.parents[k], k]]
        ax.plot(p[:, 0], p[:, 1], color="tab:red", lw=0.25, alpha=0.35, zorder=1)
    ax.plot(res.path[:, 0], res.path[:, 1], color="tab:red", lw=2.0, zorder=6,
            label=f"RRT* {a}→{b} ({res.cost:.0f} m)")
    for i, e in enumerate(ends):
        ax.annotate(str(i), e, xytext=(4, 4), textcoords="offset points", fontsize=8, zorder=7)
    ax.set_title(
        f"{world.name}: lane graph (drive on the right),\nSP routes and an RRT* path (r = 2 m)"
    )
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
    print(f"wrote {path}")


def main() -> None:
    figure(Map.junction(), [(3, 1), (1, 3), (3, 2)], OUT / "world_junction.png", (0, 2))
    figure(Map.complex(), [(2, 8), (8, 2)], OUT / "world_complex.png", (0, 7))


if __name__ == "__main__":
    main()
