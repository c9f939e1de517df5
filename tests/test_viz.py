"""Plots and GIFs of runs: the PNG's legend and colours, the GIF's frames, title and stamp;
the user's matplotlib backend left alone."""

import os
import subprocess
import sys

import numpy as np
import pytest
from PIL import Image

from gbp_gtsam import viz
from gbp_gtsam.scenarios.config.scenario import load_scenario
from gbp_gtsam.scenarios.runs import ScenarioRunner


@pytest.fixture(scope="module")
def junction():
    s = load_scenario("junction").replace(robots__count=5)
    rec = ScenarioRunner(s).run(steps=40)
    return s, rec


@pytest.fixture
def figures(monkeypatch):
    """The figures the functions draw (captured for inspection)."""
    made = []
    real = viz.figure
    monkeypatch.setattr(viz, "figure", lambda **kw: made.append(real(**kw)) or made[-1])
    return made


@pytest.mark.parametrize("n", [1, 7, 20, 40, 1200])
def test_robot_colours_are_all_different(n):
    c = viz.robot_colours(n)
    assert c.shape == (n, 4)
    assert len(np.unique(np.round(c, 6), axis=0)) == n


def test_trajectories_png_has_a_legend_and_marks_goals(junction, figures, tmp_path):
    s, rec = junction
    viz.plot_run(s.map, rec, tmp_path / "t.png", title="a title")
    assert Image.open(tmp_path / "t.png").size[0] > 500
    ax = figures[-1].axes[0]
    labels = [t.get_text() for t in ax.get_legend().get_texts()]
    assert labels == ["global path", "trajectory", "start", "goal"]
    assert ax.get_legend().get_title().get_text() == "5 robots (one colour each)"
    dashed = [ln for ln in ax.lines if ln.get_linestyle() == "--"]
    assert len(dashed) == 5  # one global path per robot
    goals = ax.collections[-1].get_offsets()
    np.testing.assert_allclose(goals, rec.goals)
    colours = {tuple(np.round(ln.get_color(), 4)) for ln in dashed}
    assert len(colours) == 5


def test_gif_frames_title_stamp_axes_and_progress(junction, figures, tmp_path):
    s, rec = junction
    calls = []
    path = tmp_path / "run.gif"
    viz.animate_run(s.map, rec, path, radius=1.0, max_frames=12, title="junction: PT, sp",
                    progress=lambda i, n: calls.append((i, n)))
    gif = Image.open(path)
    assert gif.n_frames == 12
    assert calls == [(i, 12) for i in range(1, 13)]
    ax = figures[-1].axes[0]
    assert ax.get_title() == "junction: PT, sp: 5 robots"
    assert ax.get_xlabel() == "x (m)" and ax.get_ylabel() == "y (m)"
    assert len(ax.get_xticks()) > 2  # axes with ticks
    stamp = ax.texts[-1].get_text()
    t_last, ids, _ = rec.horizons[-1]
    assert stamp == f"t = {t_last:.1f} s   {len(ids)} robot{'s' if len(ids) != 1 else ''} present"
    # frames differ (robots move) and are not blank
    gif.seek(0)
    first = np.asarray(gif.convert("RGB"))
    gif.seek(11)
    last = np.asarray(gif.convert("RGB"))
    assert (first != last).any(axis=2).sum() > 100
    assert len(np.unique(last.reshape(-1, 3), axis=0)) > 5


_KEEPS_BACKEND = """
import sys
from pathlib import Path
from types import SimpleNamespace

import matplotlib

matplotlib.use("svg")  # the user's choice, not Agg
import matplotlib.pyplot as plt
import numpy as np

from gbp_gtsam import viz
from gbp_gtsam.scenarios.config.scenario import load_scenario

assert matplotlib.get_backend() == "svg", matplotlib.get_backend()
out = Path(sys.argv[1])
world = load_scenario("junction").map
t = np.arange(5) * 0.5
pos = np.stack([np.c_[-10 + 4 * t, 0 * t], np.c_[0 * t, -10 + 4 * t]], axis=1)  # (T, 2, 2)
rec = SimpleNamespace(
    times=t,
    positions=pos,
    paths=[np.array([[-10.0, 0.0], [10.0, 0.0]]), np.array([[0.0, -10.0], [0.0, 10.0]])],
    goals=np.array([[10.0, 0.0], [0.0, 10.0]]),
    horizons=[(ti, [0, 1], pos[i][:, None, :] + np.arange(4)[None, :, None]) for i, ti in
              enumerate(t)],
)
viz.plot_run(world, rec, out / "run.png", title="svg backend")
viz.animate_run(world, rec, out / "run.gif", radius=1.0, max_frames=3)
viz.plot_trajectories(np.array([[0, 0, 0, 0, 0, 0], [1, 0, 1, 1, 0, 0]], float), out / "t.png")
assert matplotlib.get_backend() == "svg", matplotlib.get_backend()
assert plt.get_fignums() == []  # nothing left open in pyplot
"""


def test_viz_keeps_the_users_backend_and_still_writes_its_files(tmp_path):
    """Importing and calling :mod:`gbp_gtsam.viz` leaves the user's backend as it was
    (here ``svg``, set before the import) and writes PNG and GIF files all the same."""
    env = {k: v for k, v in os.environ.items() if k != "MPLBACKEND"}
    proc = subprocess.run([sys.executable, "-c", _KEEPS_BACKEND, str(tmp_path)], env=env,
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert Image.open(tmp_path / "run.png").format == "PNG"
    assert Image.open(tmp_path / "t.png").format == "PNG"
    gif = Image.open(tmp_path / "run.gif")
    assert gif.format == "GIF" and gif.n_frames == 3


def _overlap(a, b) -> bool:
    return a.x0 < b.x1 and b.x0 < a.x1 and a.y0 < b.y1 and b.y0 < a.y1


def test_legend_is_beside_the_map_and_paths_are_drawn_over_trajectories(junction):
    """On ``complex`` the legend used to cover corridors, and 40 trajectories hid the
    dashed global paths: the legend is outside the axes, the paths on top with an edge."""
    s, rec = junction
    fig = viz.run_figure(load_scenario("complex").map, rec, title="complex")
    fig.canvas.draw()
    ax = fig.axes[0]
    renderer = fig.canvas.get_renderer()
    legend = ax.get_legend().get_window_extent(renderer)
    assert not _overlap(legend, ax.get_window_extent(renderer))
    assert legend.x1 <= fig.bbox.x1 + 1  # and not cut off
    dashed = [ln for ln in ax.lines if ln.get_linestyle() == "--"]
    solid = [ln for ln in ax.lines if ln.get_linestyle() == "-"]
    assert dashed and solid
    assert min(ln.get_zorder() for ln in dashed) > max(ln.get_zorder() for ln in solid)
    assert all(ln.get_path_effects() for ln in dashed)


def test_flow_png_legends_beside_the_data_and_windows_told_apart():
    import dataclasses

    from gbp_gtsam.scenarios.runs.flow import Flow

    n = 40
    due = np.arange(n) / 2.0
    flow = Flow(rate=2.0, due=due, spawned=due + 0.1, arrived=due + 5.0,
                queue_times=np.arange(0, 40, 0.5), queue=np.zeros(80), end=40.0)
    assert flow.meaningful and not dataclasses.replace(flow, rate=0.0).meaningful
    fig = viz.flow_figure(flow, "synthetic")
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    for ax in fig.axes:
        legend = ax.get_legend().get_window_extent(renderer)
        assert not any(_overlap(legend, a.get_window_extent(renderer)) for a in fig.axes)
    spans = [p for p in fig.axes[0].patches if p.get_label().startswith(("steady", "shifted"))]
    assert len(spans) == 2
    (a, b) = spans
    looks = [(tuple(np.round(p.get_facecolor(), 3)), p.get_hatch()) for p in (a, b)]
    assert looks[0] != looks[1]
    assert looks[0][0][:3] != looks[1][0][:3] or looks[0][1] != looks[1][1]


HOSTILE_TITLES = ["x\x01y", r"$\frac$", "a $b$ c", "tab\there", "naïve – ünïcode"]


@pytest.mark.parametrize("title", HOSTILE_TITLES, ids=range(len(HOSTILE_TITLES)))
def test_a_title_from_user_data_is_drawn_as_written(junction, tmp_path, title):
    """A scenario name becomes the plots' titles: a control character used to draw a
    missing-glyph box (with matplotlib's warning) and ``$\\frac$`` made the PNG's draw raise
    (mathtext). Now each is drawn literally, its escapes visible, with no warning."""
    import warnings

    from gbp_gtsam.scenarios.runs.flow import Flow

    s, rec = junction
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        fig = viz.run_figure(s.map, rec, title=title)
        fig.savefig(tmp_path / "t.png")
        drawn = fig.axes[0].get_title()
        fig, _ = viz._gif_background(s.map, rec, title)
        fig.savefig(tmp_path / "g.png")
        due = np.arange(4) / 2.0
        flow = Flow(rate=2.0, due=due, spawned=due, arrived=due + 5.0,
                    queue_times=np.arange(0, 10, 0.5), queue=np.zeros(20), end=10.0)
        viz.flow_figure(flow, title).savefig(tmp_path / "f.png")
    assert drawn == viz.plain_text(title)
    assert drawn.replace("\\$", "$") == "".join(
        c if c.isprintable() else repr(c)[1:-1] for c in title
    )
    assert "$" not in drawn.replace("\\$", "")  # every $ escaped: no mathtext
