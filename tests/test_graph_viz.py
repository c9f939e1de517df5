"""Graph pictures: DOT text, matplotlib drawing, covariance ellipses; the user's
matplotlib backend left alone."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import gtsam
import numpy as np

sys.path.insert(0, str(Path(__file__).parent / "solvers"))
from gbp_graphs import pose2_loop, vector_chain  # noqa: E402

from gbp_gtsam.graph_viz import (  # noqa: E402
    _position_covariance,
    draw_graph,
    ellipse,
    plot_covariance_ellipses,
    to_dot,
)
from gbp_gtsam.scenarios.simulation.simulator import PlannerConfig, Simulator  # noqa: E402
from gbp_gtsam.solvers import GBPConfig, solve_gbp, solve_lm  # noqa: E402


def test_dot_has_every_variable_factor_and_edge():
    g, v = pose2_loop()
    text = to_dot(g, v)
    keys = sorted(int(k) for k in g.keyVector())
    for k in keys:
        assert f"  v{k} [label=" in text
    assert text.count("shape=box") == g.size()
    edges = sum(len(g.at(i).keys()) for i in range(g.size()))
    assert text.count(" -- ") == edges
    assert text.count('!"') == len(keys) + g.size()  # every node pinned at a position
    assert 'label="BetweenFactorPose2"' in text and 'label="PriorFactorPose2"' in text
    assert "pos=" not in to_dot(g)  # no values: Graphviz lays it out


def test_planner_joint_graph_exports_with_kind_names():
    sim = Simulator(PlannerConfig.gbpplanner_circle(horizon=2.0))
    sim.spawn([-3.0, 0.0], [3.0, 0.0])
    sim.spawn([3.0, 0.2], [-3.0, 0.2])
    sim.step()
    graph, values = sim.joint_graph()
    text = to_dot(graph, values)
    assert text.count("shape=ellipse") == values.size()
    for name in ("dynamics", "pose"):
        assert f'label="{name}"' in text
    ax = draw_graph(graph, values)
    assert len(ax.lines) > graph.size()


def test_draw_graph_places_variables_at_their_positions(tmp_path):
    g, v = vector_chain(6)
    ax = draw_graph(g, v)
    pts = ax.lines[-1].get_xydata()  # the variables, drawn last
    want = np.array([v.atVector(k)[:2] for k in sorted(int(k) for k in g.keyVector())])
    np.testing.assert_allclose(pts, want)
    ax.figure.savefig(tmp_path / "graph.png")
    assert (tmp_path / "graph.png").stat().st_size > 1000


def test_pose2_position_covariance_is_rotated_into_world_axes():
    v = gtsam.Values()
    v.insert(1, gtsam.Pose2(0.0, 0.0, np.pi / 2))
    cov = np.diag([4.0, 1.0, 0.1])  # along the pose's x (world y) 2 σ, across 1 σ
    np.testing.assert_allclose(_position_covariance(v, 1, cov), np.diag([1.0, 4.0]), atol=1e-12)
    e = ellipse(np.zeros(2), np.diag([1.0, 4.0]), n_sigma=2.0)
    assert np.isclose(e.width, 8.0) and np.isclose(e.height, 4.0)  # 2σ: 2·2·√4, 2·2·√1


def test_covariance_ellipses_gbp_and_lm_side_by_side(tmp_path):
    g, v = vector_chain(7, tree=True)
    gbp = solve_gbp(g, v, GBPConfig(max_iterations=100))
    lm = solve_lm(g, v)
    fig = plot_covariance_ellipses({"GBP": gbp, "LM": lm}, path=tmp_path / "e.png", graph=g)
    assert len(fig.axes) == 2
    for ax, res in zip(fig.axes, (gbp, lm), strict=True):
        assert len(ax.patches) == 7
        k = sorted(int(k) for k in g.keyVector())[3]
        w = np.sqrt(np.linalg.eigvalsh(res.marginal_covariance(k)[:2, :2]))
        widths = sorted([(p.width, p.height) for p in ax.patches], key=lambda x: x[0])
        assert any(np.allclose(sorted(x), sorted(4 * w), rtol=1e-6) for x in widths)
    assert (tmp_path / "e.png").stat().st_size > 1000


_KEEPS_BACKEND = """
import sys
from pathlib import Path

import matplotlib

matplotlib.use("svg")  # the user's choice, not Agg
sys.path.insert(0, sys.argv[2])
from gbp_graphs import vector_chain

from gbp_gtsam.graph_viz import draw_graph, plot_covariance_ellipses
from gbp_gtsam.solvers import GBPConfig, solve_gbp, solve_lm

assert matplotlib.get_backend() == "svg", matplotlib.get_backend()
out = Path(sys.argv[1])
g, v = vector_chain(5, tree=True)
gbp = solve_gbp(g, v, GBPConfig(max_iterations=50))
plot_covariance_ellipses({"GBP": gbp, "LM": solve_lm(g, v)}, path=out / "e.png", graph=g)
draw_graph(g, v).figure.savefig(out / "graph.png")
assert matplotlib.get_backend() == "svg", matplotlib.get_backend()
"""


def test_graph_viz_keeps_the_users_backend_and_still_writes_its_files(tmp_path):
    """Importing :mod:`gbp_gtsam.graph_viz` leaves the user's backend as it was (here
    ``svg``, set before the import); its figures still save as PNG."""
    env = {k: v for k, v in os.environ.items() if k != "MPLBACKEND"}
    helpers = str(Path(__file__).parent / "solvers")
    proc = subprocess.run([sys.executable, "-c", _KEEPS_BACKEND, str(tmp_path), helpers],
                          env=env, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    for name in ("e.png", "graph.png"):
        assert (tmp_path / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
