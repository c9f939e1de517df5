"""The viewer page in a real browser (headless Chromium over the DevTools protocol).

The page exposes what its last render drew (``window.viewerState``); these tests drive it to
chosen times and compare that with the run's own files. Skipped only when no Chromium is
installed (``.ci/run`` installs Debian's). With ``GBP_GTSAM_UPDATE_FIGURES=1`` the screenshot
is also written to ``docs/figures/viewer.png`` (the README's and the guide's picture).
"""

from __future__ import annotations

import io
import json
import os
from pathlib import Path

import numpy as np
import pytest
from support.chromium import Chromium, find_chromium

from gbp_gtsam.cli import main
from gbp_gtsam.scenarios.runs.metrics import distance_to_path
from gbp_gtsam.viewer import build_view_data, write_view
from gbp_gtsam.viewer.expected import expected_state, trajectory_rows

pytestmark = pytest.mark.skipif(
    find_chromium() is None,
    reason="no Chromium found: apt-get install chromium (or set GBP_GTSAM_CHROMIUM)",
)
ROOT = Path(__file__).resolve().parents[2]
STATE = "window.viewerState && (viewerState.ready || viewerState.error) && viewerState"


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("junction")
    args = ["run", "junction", "--robots", "14", "--steps", "260", "--comms-failure", "0.2"]
    assert main([*args, "--out", str(out), "--no-progress", "--no-gif"]) in (0, 3)
    return out


@pytest.fixture(scope="module")
def browser():
    with Chromium(width=1200, height=760) as b:
        yield b


def _open(browser, page: Path, fragment: str = "", network: bool = False) -> dict:
    browser.open(page.resolve().as_uri() + fragment, network_events=network)
    st = browser.wait_for(STATE, timeout=60)
    assert st["error"] is None, st["error"]
    browser.next_frames(2)
    return browser.evaluate("viewerState")


def _csv(run_dir: Path) -> np.ndarray:
    return trajectory_rows(run_dir)


def _expected(run_dir: Path, t: float) -> dict:
    """What the page should draw at time t, from the run's files."""
    return expected_state(run_dir, t)


def _not_blank(png: bytes) -> None:
    from PIL import Image

    img = np.asarray(Image.open(io.BytesIO(png)).convert("RGB"))
    assert img.shape[0] > 300 and img.shape[1] > 300
    colours = np.unique(img.reshape(-1, 3), axis=0)
    assert len(colours) > 50, "screenshot has almost no colours"
    # saturated pixels: the robots and horizons (the map and UI are grey or white)
    sat = img.max(axis=2).astype(int) - img.min(axis=2)
    assert (sat > 80).sum() > 200, "no coloured robots visible"


def test_page_state_matches_the_run_files(run_dir, browser, tmp_path):
    t, robot = 17.0, 4
    st = _open(browser, run_dir / "view.html", f"#t={t}&robot={robot}")
    exp = _expected(run_dir, t)
    assert st["time"] == pytest.approx(exp["time"])
    assert st["timeIndex"] == exp["timeIndex"]
    for key in ("robotsPresent", "linksDrawn", "linksUp", "linksDown", "radioOff",
                "horizonsDrawn"):
        assert st[key] == exp[key], key
    assert st["robotsDrawn"] == exp["robotsPresent"]  # the fitted view shows every robot
    assert exp["linksDrawn"] > 0 and exp["radioOff"] > 0 and exp["linksDown"] > 0
    sel = st["selected"]
    row = exp["rows"][robot]
    assert sel["id"] == robot and sel["present"]
    assert [sel["x"], sel["y"]] == pytest.approx(row[2:4], abs=0.0051)
    assert [sel["vx"], sel["vy"]] == pytest.approx(row[4:6], abs=0.0051)
    assert sel["speed"] == pytest.approx(np.hypot(row[4], row[5]), abs=0.01)
    path = json.loads((run_dir / "paths.json").read_text())[robot]["path"]
    dev = distance_to_path(row[2:4][None], np.asarray(path))[0]
    assert sel["deviation"] == pytest.approx(dev, abs=0.012)  # cm-rounded path and position
    png = browser.screenshot(tmp_path / "viewer.png")
    _not_blank(png)
    if os.environ.get("GBP_GTSAM_UPDATE_FIGURES"):
        _save_figure(browser, run_dir, t)


def _save_figure(browser, run_dir: Path, t: float) -> None:
    """The docs' screenshot: the crossing at time t, the robot nearest its centre selected."""
    from PIL import Image

    rows = _expected(run_dir, t)["rows"]
    j = min(rows, key=lambda r: np.hypot(*rows[r][2:4]))
    browser.evaluate(f"location.hash = 't={t}&robot={j}&view=-24,24,-16,16'")
    browser.next_frames(3)
    png = browser.screenshot()
    img = Image.open(io.BytesIO(png)).convert("RGB").quantize(colors=128)
    img.save(ROOT / "docs" / "figures" / "viewer.png", optimize=True)


def test_hash_time_play_hover_click_and_zoom(run_dir, browser):
    st = _open(browser, run_dir / "view.html", "#t=5")
    exp = _expected(run_dir, 5.0)
    assert st["timeIndex"] == exp["timeIndex"] and st["selected"] is None
    browser.evaluate("location.hash = 't=12.3'")
    browser.next_frames(3)
    exp = _expected(run_dir, 12.3)
    st = browser.evaluate("viewerState")
    assert st["timeIndex"] == exp["timeIndex"] and st["robotsPresent"] == exp["robotsPresent"]
    # hover, then click the robot with the smallest id present
    j = min(exp["rows"])
    x, y = exp["rows"][j][2:4]
    rect = browser.evaluate("(() => { const r = document.getElementById('view')"
                            ".getBoundingClientRect(); return [r.left, r.top]; })()")
    v = st["view"]
    px = rect[0] + (x - v["cx"]) * v["scale"] + v["width"] / 2
    py = rect[1] + v["height"] / 2 - (y - v["cy"]) * v["scale"]
    browser.send("Input.dispatchMouseEvent", {"type": "mouseMoved", "x": px, "y": py})
    browser.next_frames(2)
    info = browser.evaluate("document.getElementById('info-body').textContent")
    assert info.startswith(f"robot{j}") and "path deviation" in info
    for kind in ("mousePressed", "mouseReleased"):
        browser.send("Input.dispatchMouseEvent",
                     {"type": kind, "x": px, "y": py, "button": "left", "clickCount": 1})
    browser.next_frames(2)
    assert browser.evaluate("viewerState.selected && viewerState.selected.id") == j
    # zoom in around the robot: the scale grows, the robot stays under the cursor
    browser.send("Input.dispatchMouseEvent",
                 {"type": "mouseWheel", "x": px, "y": py, "deltaX": 0, "deltaY": -400})
    browser.next_frames(2)
    v2 = browser.evaluate("viewerState.view")
    assert v2["scale"] > 1.5 * v["scale"]
    assert (x - v2["cx"]) * v2["scale"] + v2["width"] / 2 == pytest.approx(px - rect[0], abs=1.0)
    st = browser.evaluate("viewerState")
    assert 0 < st["robotsDrawn"] <= st["robotsPresent"]
    # play: time advances by itself, then pauses
    browser.evaluate("viewer.setIndex(0)")
    browser.next_frames(2)
    assert browser.evaluate("viewerState.timeIndex") == 0
    browser.evaluate("viewer.play()")
    browser.wait_for("viewerState.time > 0.5", timeout=20)
    browser.evaluate("viewer.pause()")
    browser.next_frames(2)
    assert browser.evaluate("viewerState.playing") is False
    # step buttons move one timestep
    i0 = browser.evaluate("viewerState.timeIndex")
    assert i0 > 0
    browser.evaluate("document.getElementById('btn-fwd').click()")
    browser.next_frames(2)
    assert browser.evaluate("viewerState.timeIndex") == i0 + 1


def test_collisions_and_flags_are_drawn(browser, tmp_path):
    from gbp_gtsam.scenarios.runs import RunRecord

    # robot 1 drives through robot 0: in contact at samples 3-5 (distance < 2 m)
    xs = [8.0, 6.0, 4.0, 1.5, 0.5, 1.5, 4.0, 6.0, 8.0, 10.0]
    pos = np.array([[[0.0, 0.0], [x, 0.3], [-6.0, 5.0]] for x in xs])
    T = len(xs)
    rec = RunRecord(
        times=np.arange(T) * 0.5,
        positions=pos,
        velocities=np.zeros_like(pos),
        radii=np.ones(3),
        paths=[np.array([[0.0, 0.0], [1.0, 0.0]]), np.array([[8.0, 0.3], [-8.0, 0.3]]),
               np.array([[-6.0, 5.0], [6.0, 5.0]])],
        starts=pos[0],
        goals=pos[-1],
        spawn_times=np.zeros(3),
    )
    status = [{"robot": j, "arrived": j != 2, "arrival_time": None, "max_speed": 1.0,
               "flags": ["stuck", "not_arrived"] if j == 2 else []} for j in range(3)]
    write_view(tmp_path, build_view_data(rec, None, {"robot_status": status}))
    for t, contacts in ((0.5, 0), (1.5, 1), (2.5, 1), (4.5, 0)):
        st = _open(browser, tmp_path / "view.html", f"#t={t}&robot=2")
        assert st["collisionsShown"] == contacts, t
        assert st["flaggedDrawn"] == 1 and st["robotsDrawn"] == 3
        assert st["selected"]["flags"] == ["stuck", "not_arrived"]
        assert st["linksDrawn"] == 0 and st["stride"] is None  # nothing recorded: none drawn
    text = browser.evaluate("document.getElementById('event-list').textContent")
    assert "robots 0 & 1" in text


def test_a_run_without_timesteps_says_so(browser, tmp_path):
    from gbp_gtsam.scenarios.runs import RunRecord

    z = np.zeros((0, 0, 2))
    rec = RunRecord(times=np.zeros(0), positions=z, velocities=z, radii=np.zeros(0), paths=[],
                    starts=np.zeros((0, 2)), goals=np.zeros((0, 2)), spawn_times=np.zeros(0))
    html, _ = write_view(tmp_path, build_view_data(rec, None, {}))
    browser.open(html.resolve().as_uri())
    st = browser.wait_for(STATE, timeout=60)
    assert "no timesteps" in st["error"]
    assert "no timesteps" in browser.evaluate("document.getElementById('loading').textContent")


def test_no_request_leaves_the_page(run_dir, browser):
    browser.events.clear()
    _open(browser, run_dir / "view.html", network=True)
    urls = [e["params"]["request"]["url"] for e in browser.events
            if e.get("method") == "Network.requestWillBeSent"]
    assert urls and all(u.startswith(("file:", "data:", "blob:")) for u in urls), urls


@pytest.mark.slow
def test_large_run_loads_and_plays(browser, tmp_path):
    """1,200 robots × 7,000 timesteps (synthetic, every robot always present)."""
    from support.synthetic import synthetic_metrics, synthetic_record

    rec = synthetic_record(1200, 7000)
    metrics = synthetic_metrics(rec, flagged=range(0, 1200, 100))
    metrics.update(inter_robot_events=[], environment_events=[])
    html, _ = write_view(tmp_path, build_view_data(rec, None, metrics))
    assert html.stat().st_size < 60e6
    browser.timeout = 300
    st = _open(browser, html, "#t=350")
    assert st["robotsPresent"] == 1200 and st["flaggedDrawn"] == 12
    assert st["loadMs"] < 30_000
    bench = browser.evaluate("viewer.bench(30)")
    assert bench["meanMs"] < 100, bench  # at least 10 frames per second
    browser.evaluate("viewer.setIndex(0)")
    browser.next_frames(2)
    browser.evaluate("viewer.play()")
    r0 = browser.evaluate("viewerState.renders")
    browser.wait_for("viewerState.time > 1.0", timeout=30)
    browser.evaluate("viewer.pause()")
    assert browser.evaluate("viewerState.renders") > r0


def test_a_users_planning_factors_are_named_on_the_page(browser, tmp_path):
    """A run with a factor of the user's own (the worked example's speed cap) says so on the
    page's summary line, from metrics.json's config block."""
    import sys

    sys.path.insert(0, str(ROOT / "examples" / "planner_factor"))
    from my_factors import SpeedLimitFactor

    from gbp_gtsam.app import run_scenario
    from gbp_gtsam.scenarios import PlanningFactor, load_scenario

    cap = PlanningFactor(SpeedLimitFactor(sigma=0.05), on="interior", params={"v_max": 3.0})
    sc = load_scenario("junction").replace(robots__count=3, planning__factors=(cap,))
    run_scenario(sc, tmp_path, steps=20, progress=False, gif=False)
    _open(browser, tmp_path / "view.html")
    summary = browser.evaluate("document.getElementById('summary').textContent")
    assert "own factors: speed_limit on interior (my_factors:SpeedLimitFactor)" in summary
