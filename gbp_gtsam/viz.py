"""Plots and animations of planner runs (matplotlib, Agg; GIF through Pillow).

Every figure here is drawn on its own Agg canvas (:func:`figure`), not through pyplot:
importing or calling this module leaves the user's matplotlib backend and pyplot's list of
figures as they were, and works headless whatever the backend.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any, Protocol, TypeAlias

import matplotlib
import numpy as np
import numpy.typing as npt
from matplotlib.animation import FuncAnimation, PillowWriter
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.patches import Circle

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.collections import EllipseCollection, PathCollection
    from matplotlib.text import Text
    from matplotlib.transforms import BboxBase
    from PIL.Image import Image as PILImage

#: Positions, colours, times (float64).
FloatArray: TypeAlias = npt.NDArray[np.float64]
#: One recorded horizon snapshot: ``(t, robot ids, (n, K, 2) horizon means)``.
Horizon: TypeAlias = "tuple[float, npt.ArrayLike, npt.ArrayLike]"


class MapLike(Protocol):
    """What the plots read of a map (:class:`~gbp_gtsam.scenarios.world.map.Map`)."""

    @property
    def bounds(self) -> tuple[float, float, float, float]: ...

    def occupancy(
        self, resolution: float
    ) -> tuple[npt.NDArray[Any], tuple[float, float, float, float]]: ...


class Record(Protocol):
    """What the plots read of a run
    (:class:`~gbp_gtsam.scenarios.runs.runner.RunRecord`)."""

    @property
    def times(self) -> npt.ArrayLike: ...

    @property
    def positions(self) -> FloatArray: ...

    @property
    def paths(self) -> Sequence[FloatArray]: ...

    @property
    def goals(self) -> npt.ArrayLike: ...

    @property
    def horizons(self) -> Sequence[Horizon]: ...


class _Robots(Protocol):
    @property
    def radius(self) -> float: ...


class _Config(Protocol):
    @property
    def robots(self) -> _Robots: ...


class Animated(Protocol):
    """What :func:`animate` reads of a simulator
    (:class:`~gbp_gtsam.scenarios.simulation.simulator.Simulator`): its configuration's
    robot radius and its horizons ``(t, robot ids, (n, K, 2) means)``."""

    @property
    def cfg(self) -> _Config: ...

    @property
    def horizons(self) -> Sequence[tuple[float, Any, FloatArray]]: ...


class _AggCanvas(Protocol):
    """The Agg canvas's blitting and pixel access as used here (untyped in matplotlib)."""

    def draw(self) -> None: ...

    def get_width_height(self) -> tuple[int, int]: ...

    def copy_from_bbox(self, bbox: BboxBase, /) -> object: ...

    def restore_region(self, region: object, /) -> None: ...

    def buffer_rgba(self) -> memoryview: ...


def plain_text(text: str) -> str:
    """``text`` as matplotlib draws it literally: characters that are not printable as
    their escapes (``\\x01``: no font has a glyph for them) and ``$`` escaped (an even
    count would start mathtext, which refuses malformed input at draw time). For titles
    made from user data (scenario names)."""
    out = "".join(c if c.isprintable() else repr(c)[1:-1] for c in text)
    return out.replace("$", r"\$")


def figure(**kwargs: Any) -> Figure:
    """A :class:`~matplotlib.figure.Figure` (``kwargs``: its ``figsize``, ``dpi``, …) on
    its own Agg canvas: headless, not registered with pyplot (nothing to close), the
    user's backend untouched. ``figure(...).subplots(...)`` is ``plt.subplots(...)``."""
    fig = Figure(**kwargs)
    FigureCanvasAgg(fig)
    return fig


def _axes(**kwargs: Any) -> tuple[Figure, Axes]:
    """A :func:`figure` and its one axes."""
    fig = figure(**kwargs)
    ax: Axes = fig.subplots()
    return fig, ax


def plot_trajectories(traj: FloatArray, path: str | Path) -> None:
    """PNG of every robot's path; ``traj`` rows ``t, robot, x, y, vx, vy``."""
    fig, ax = _axes(figsize=(6, 6))
    for rid in np.unique(traj[:, 1]):
        rows = traj[traj[:, 1] == rid]
        ax.plot(rows[:, 2], rows[:, 3], lw=0.8)
        ax.plot(rows[0, 2], rows[0, 3], "k.", ms=3)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    fig.savefig(path, dpi=100)


def animate(sim: Animated, path: str | Path, max_frames: int = 60, fps: int = 10) -> None:
    """GIF: robots as circles, their horizon variables as dots (frames subsampled)."""
    frames = sim.horizons
    idx = np.unique(np.linspace(0, len(frames) - 1, min(max_frames, len(frames))).astype(int))
    allp = np.concatenate([f[2].reshape(-1, 2) for f in frames])
    lo, hi = allp.min(0) - 2, allp.max(0) + 2
    radius = sim.cfg.robots.radius
    fig, ax = _axes(figsize=(4, 4), dpi=60)

    def draw(i: int) -> None:
        ax.clear()
        t, _, hz = frames[idx[i]]
        ax.set_xlim(lo[0], hi[0])
        ax.set_ylim(lo[1], hi[1])
        ax.set_aspect("equal")
        ax.set_title(f"t = {t:.1f} s", fontsize=8)
        for h in hz:
            ax.add_patch(Circle(h[0], radius, fill=False, lw=0.8))
            ax.plot(h[1:, 0], h[1:, 1], ".", ms=1.5)

    anim = FuncAnimation(fig, draw, frames=len(idx))
    anim.save(str(path), writer=PillowWriter(fps=fps))


def _draw_map(ax: Axes, world: MapLike, resolution: float | None = None) -> None:
    """The map's obstacles (grey) under everything else."""
    xmin, xmax, ymin, ymax = world.bounds
    span = max(xmax - xmin, ymax - ymin)
    res = resolution or max(span / 600.0, 0.05)
    occ, extent = world.occupancy(res)
    if occ.any():
        ax.imshow(
            occ,
            extent=extent,
            origin="upper",
            cmap="Greys",
            vmin=0,
            vmax=1.6,
            interpolation="nearest",
            zorder=0,
        )
    ax.set_xlim(xmin, xmax)
    ax.set_ylim(ymin, ymax)
    ax.set_aspect("equal")


def robot_colours(n: int) -> FloatArray:
    """``(n, 4)`` RGBA colours, all different: tab10/tab20 for few robots, else hues spaced
    by the golden ratio with three saturation/value levels (neighbouring ids contrast)."""
    if n <= 10:
        return np.asarray(matplotlib.colormaps["tab10"](np.arange(n)), dtype=np.float64)
    if n <= 20:
        return np.asarray(matplotlib.colormaps["tab20"](np.arange(n)), dtype=np.float64)
    j = np.arange(n)
    h = (j * 0.6180339887498949) % 1.0
    s = np.array([0.85, 0.55, 0.95])[j % 3]
    v = np.array([0.85, 0.95, 0.6])[(j // 3) % 3]
    rgb = matplotlib.colors.hsv_to_rgb(np.stack([h, s, v], axis=1))
    return np.concatenate([rgb, np.ones((n, 1))], axis=1)


def plot_run(
    world: MapLike,
    rec: Record,
    path: str | Path,
    title: str = "",
    status: Sequence[Mapping[str, Any]] | None = None,
) -> None:
    """PNG of a run: map, every robot's global path (dashed), trajectory (solid), start (dot)
    and goal (cross), with a legend; one distinct colour per robot.

    ``rec`` is a :class:`~gbp_gtsam.scenarios.runs.runner.RunRecord`; ``status`` (optional) is
    ``metrics.json``'s ``robot_status``: robots that did not arrive get a hollow square at
    their last position, flagged robots a red ring, and the legend counts them. The figure
    is :func:`run_figure`.
    """
    run_figure(world, rec, title, status).savefig(path, dpi=110)


def run_figure(
    world: MapLike,
    rec: Record,
    title: str = "",
    status: Sequence[Mapping[str, Any]] | None = None,
) -> Figure:
    """The figure of :func:`plot_run`: the legend right of the map (never over it), the
    global paths drawn over the trajectories (dashed, with a white edge)."""
    from matplotlib import patheffects
    from matplotlib.lines import Line2D

    # the legend sits right of the map (never over a corridor): the figure is wider for it
    fig, ax = _axes(figsize=(10.5, 8 * _aspect(world)))
    _draw_map(ax, world)
    n = rec.positions.shape[1]
    colours = robot_colours(n)
    # global paths on top of the trajectories, dashed with a white edge: visible where
    # dozens of trajectories run over them
    halo = [patheffects.Stroke(linewidth=2.0, foreground="white", alpha=0.8),
            patheffects.Normal()]
    for j in range(n):
        gp = np.asarray(rec.paths[j])
        if len(gp):
            ax.plot(gp[:, 0], gp[:, 1], "--", color=colours[j], lw=0.8, dashes=(4, 3),
                    zorder=3, path_effects=halo)
        p = rec.positions[:, j]
        p = p[~np.isnan(p[:, 0])]
        if len(p):
            ax.plot(p[:, 0], p[:, 1], "-", color=colours[j], lw=1.0, alpha=0.8, zorder=2)
            ax.plot(p[0, 0], p[0, 1], "o", color=colours[j], ms=3, zorder=4)
    goals = np.asarray(rec.goals, float).reshape(-1, 2)
    if len(goals):
        ax.scatter(
            goals[:, 0], goals[:, 1], marker="x", s=18, c=colours[: len(goals)], lw=1.0, zorder=4
        )
    handles = [
        Line2D([], [], color="0.3", ls="--", lw=0.8, dashes=(4, 3), label="global path"),
        Line2D([], [], color="0.3", ls="-", lw=1.0, label="trajectory"),
        Line2D([], [], color="0.3", ls="", marker="o", ms=4, label="start"),
        Line2D([], [], color="0.3", ls="", marker="x", ms=5, label="goal"),
    ]
    heading = f"{n} robot{'s' if n != 1 else ''} (one colour each)"
    if status is not None:
        missed = [s["robot"] for s in status if not s.get("arrived")]
        flagged = [s["robot"] for s in status if set(s.get("flags", ())) - {"not_arrived"}]
        for j in missed:
            p = rec.positions[:, j]
            p = p[~np.isnan(p[:, 0])]
            if len(p):
                ax.plot(*p[-1], "s", mfc="none", mec=colours[j], ms=7, mew=1.2, zorder=5)
        for j in flagged:
            p = rec.positions[:, j]
            p = p[~np.isnan(p[:, 0])]
            if len(p):
                ax.plot(*p[-1], "o", mfc="none", mec="red", ms=11, mew=1.2, zorder=5)
        heading = (
            f"{n} robot{'s' if n != 1 else ''}: {n - len(missed)} arrived, "
            f"{len(missed)} not, {len(flagged)} flagged"
        )
        handles.append(
            Line2D([], [], color="0.3", ls="", marker="s", mfc="none", ms=6,
                   label=f"not arrived: last position ({len(missed)})")
        )
        if flagged:
            handles.append(
                Line2D([], [], color="red", ls="", marker="o", mfc="none", ms=8,
                       label=f"flagged by the guard ({len(flagged)})")
            )
    ax.legend(handles=handles, loc="upper left", bbox_to_anchor=(1.02, 1.0), fontsize=7,
              title=heading, title_fontsize=7, borderaxespad=0.0)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    if title:
        ax.set_title(plain_text(title), fontsize=8)
    fig.tight_layout()
    return fig


def _aspect(world: MapLike) -> float:
    xmin, xmax, ymin, ymax = world.bounds
    return float(np.clip((ymax - ymin) / max(xmax - xmin, 1e-9), 0.4, 1.5))


def animate_run(
    world: MapLike,
    rec: Record,
    path: str | Path,
    radius: float,
    max_frames: int = 80,
    fps: int = 10,
    *,
    title: str = "",
    progress: Callable[[int, int], None] | None = None,
) -> None:
    """GIF of a run: map, global paths, robots (circles of ``radius`` m) and their horizon
    variables, with axes in metres and the time and robot count in each frame.

    The map, paths and axes are drawn once; each frame restores that background and draws
    only the robots, horizons and time stamp (blitting), then frames share one palette.
    ``progress(i, n)`` is called after each of the ``n`` frames.
    """
    from PIL import Image

    frames = rec.horizons
    if not len(frames):
        return
    idx = np.unique(np.linspace(0, len(frames) - 1, min(max_frames, len(frames))).astype(int))
    n_all = rec.positions.shape[1]
    times = np.asarray(rec.times, float)
    colours = robot_colours(max(n_all, 1))
    fig, ax = _gif_background(world, rec, title)
    robots, dots, stamp = _gif_artists(ax)
    assert isinstance(fig.canvas, FigureCanvasAgg)  # figure() gave it one
    canvas: _AggCanvas = fig.canvas
    canvas.draw()
    background = canvas.copy_from_bbox(fig.bbox)
    images: list[PILImage] = []
    palette = _gif_palette(_rgb(canvas), colours)
    for k, e in enumerate(idx):
        t, rids, hz = frames[int(e)]
        rids = np.asarray(rids, int)
        hz = np.asarray(hz, float).reshape(len(rids), -1, 2)
        c = colours[rids % len(colours)]
        robots.set_offsets(_frame_centres(rec, times, float(t), rids, hz))
        robots.set_widths(np.full(len(rids), 2 * radius))
        robots.set_heights(np.full(len(rids), 2 * radius))
        robots.set_angles(np.zeros(len(rids)))
        robots.set_edgecolor(c)
        dots.set_offsets(hz[:, 1:].reshape(-1, 2))
        # (matplotlib's stubs do not list the (n, 4) RGBA array it takes)
        dots.set_facecolor(np.repeat(c, max(hz.shape[1] - 1, 0), axis=0))  # type: ignore[arg-type]
        count = len(rids)
        stamp.set_text(f"t = {float(t):.1f} s   {count} robot{'s' if count != 1 else ''} present")
        canvas.restore_region(background)
        for artist in (dots, robots, stamp):
            ax.draw_artist(artist)
        rgb = _rgb(canvas)
        images.append(rgb.quantize(palette=palette, dither=Image.Dither.NONE))
        if progress is not None:
            progress(k + 1, len(idx))
    images[0].save(
        str(path),
        save_all=True,
        append_images=images[1:],
        duration=int(1000 / fps),
        loop=0,
        optimize=False,
    )


def _gif_background(world: MapLike, rec: Record, title: str) -> tuple[Figure, Axes]:
    """The static part of every GIF frame: map, global paths, axes and title; ``(fig, ax)``."""
    n_all = rec.positions.shape[1]
    fig, ax = _axes(figsize=(5.5, 5.5 * _aspect(world)), dpi=90)
    _draw_map(ax, world)
    segs = [np.asarray(gp) for gp in rec.paths if len(gp)]
    if segs:
        from matplotlib.collections import LineCollection

        ax.add_collection(LineCollection(segs, colors="0.72", linewidths=0.5, zorder=1))
    ax.set_xlabel("x (m)", fontsize=7)
    ax.set_ylabel("y (m)", fontsize=7)
    ax.tick_params(labelsize=6)
    head = plain_text(title) or "run"
    ax.set_title(f"{head}: {n_all} robot{'s' if n_all != 1 else ''}", fontsize=8)
    fig.tight_layout()
    return fig, ax


def _gif_artists(ax: Axes) -> tuple[EllipseCollection, PathCollection, Text]:
    """The artists redrawn in each frame, empty: robot circles, horizon dots, time stamp."""
    from matplotlib.collections import EllipseCollection

    robots = EllipseCollection(
        [],
        [],
        [],
        units="xy",
        offsets=np.zeros((0, 2)),
        offset_transform=ax.transData,
        facecolors="none",
        linewidths=0.9,
        zorder=3,
    )
    ax.add_collection(robots)
    dots = ax.scatter([], [], s=1.5, lw=0, zorder=2)
    stamp = ax.text(
        0.02,
        0.98,
        "",
        transform=ax.transAxes,
        ha="left",
        va="top",
        fontsize=7,
        zorder=5,
        bbox={"boxstyle": "round,pad=0.25", "fc": "white", "ec": "0.6", "alpha": 0.85},
    )
    return robots, dots, stamp


def _frame_centres(
    rec: Record, times: FloatArray, t: float, rids: npt.NDArray[np.int_], hz: FloatArray
) -> FloatArray:
    """``(n, 2)`` robot centres at frame time ``t``: the recorded true positions where the
    frame falls on a recorded timestep, else the horizons' first means (beliefs)."""
    n_all = rec.positions.shape[1]
    centres = hz[:, 0] if len(rids) else np.zeros((0, 2))
    ti = int(np.searchsorted(times, t - 1e-9))
    if ti < len(times) and abs(times[ti] - t) < 1e-6 and rids.size:
        if rids.max() < n_all:  # the true positions (the horizon's first mean is a belief)
            true = rec.positions[ti, rids]
            ok = ~np.isnan(true[:, 0])
            centres = np.where(ok[:, None], true, centres)
    return centres


def _rgb(canvas: _AggCanvas) -> PILImage:
    """The Agg canvas as a PIL RGB image."""
    from PIL import Image

    rgba = np.asarray(canvas.buffer_rgba())  # (a view: PIL's stubs do not take a memoryview)
    return Image.frombuffer("RGBA", canvas.get_width_height(), rgba).convert("RGB")


def _gif_palette(background: PILImage, colours: FloatArray) -> PILImage:
    """A 256-colour palette image: 128 colours of the static background, then the robots'
    colours (up to 128, evenly sampled), so every frame maps onto the same palette."""
    from PIL import Image

    quantized = background.quantize(colors=128, method=Image.Quantize.MEDIANCUT).getpalette()
    assert quantized is not None  # (a quantised image has a palette)
    bg = quantized[: 128 * 3]
    bg += [255] * (128 * 3 - len(bg))
    rgb = np.unique(np.round(np.asarray(colours)[:, :3] * 255).astype(int), axis=0)
    if len(rgb) > 128:
        rgb = rgb[np.linspace(0, len(rgb) - 1, 128).astype(int)]
    extra = rgb.ravel().tolist()
    extra += extra[-3:] * ((128 * 3 - len(extra)) // 3) if extra else [0] * (128 * 3)
    pal = Image.new("P", (1, 1))
    pal.putpalette(bg + extra[: 128 * 3])
    return pal


def plot_flow(flow: Any, path: str | Path, title: str = "") -> None:
    """PNG of a run's in- and outflow per bin against the requested rate, its steady window,
    and the spawn queue and the robots in the run over time (``flow``: a
    :class:`~gbp_gtsam.scenarios.runs.flow.Flow`; ``flow.png`` of a results folder). The
    figure is :func:`flow_figure`."""
    flow_figure(flow, title).savefig(path, dpi=100)


def flow_figure(flow: Any, title: str = "") -> Figure:
    """The figure of :func:`plot_flow`: two axes, their legends right of them."""
    import math

    s = flow.series()
    mid = (s["t0"] + s["t1"]) / 2
    # legends right of the axes (never over the data); the two windows in the colours of
    # the lines they belong to (in: C0, out: C1), the out window hatched as well
    fig = figure(figsize=(10.5, 5.5))  # headless (its own Agg canvas): the backend untouched
    a1, a2 = fig.subplots(2, 1, sharex=True)
    a1.step(mid, s["in_per_s"], where="mid", color="C0", label="in (spawned)")
    a1.step(mid, s["out_per_s"], where="mid", color="C1", label="out (arrived)")
    if flow.rate > 0:
        a1.axhline(flow.rate, color="k", lw=0.8, ls="--", label=f"requested {flow.rate:g}/s")
    t_a, t_b = flow.window()
    if math.isfinite(t_a):
        lag = flow.lag()
        a1.axvspan(t_a, t_b, color="C0", alpha=0.15, lw=0, zorder=0,
                   label="steady window (in)")
        if t_a + lag < flow.end:  # (the out window may start after the run ended)
            a1.axvspan(t_a + lag, min(t_b + lag, flow.end), facecolor="none",
                       edgecolor="C1", hatch="//", alpha=0.6, lw=0, zorder=0,
                       label=f"shifted by the lag {lag:.1f} s (out)")
    a1.set_ylabel(f"robots/s ({flow.bin:g} s bins)")
    a1.grid(alpha=0.3)
    a2.plot(flow.queue_times, flow.queue, lw=1, color="C2", label="waiting to spawn")
    a2.step(s["t1"], s["present"], where="post", lw=1, color="C3", label="in the run")
    a2.set_xlabel("t [s]")
    a2.set_ylabel("robots")
    a2.grid(alpha=0.3)
    for a in (a1, a2):
        a.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0)
    sm = flow.summary()
    fig.suptitle(
        (plain_text(title) + ": " if title else "")
        + f"in {_rate_text(sm['in_rate'])}/s, out {_rate_text(sm['out_rate'])}/s (steady "
        f"window); {sm['spawned']}/{sm['robots']} spawned, {sm['arrived']} arrived",
        fontsize=9,
    )
    fig.tight_layout()
    return fig


def _rate_text(x: float | None) -> str:
    return "–" if x is None else f"{x:.2f}"
