"""Size and speed of the browser viewer on a synthetic large run (default 1,200 × 7,000).

Builds :func:`tests.support.synthetic.synthetic_record` (every robot present at every
timestep: the worst case for size), then times building the view data and writing
``view.html`` + ``view_data.json``, and reports the file sizes against the raw size of what
they hold (float64 positions and velocities every timestep, horizon means and link pairs at
the stored frames). With ``--browser`` it opens the page in headless Chromium and reports the
load time, the render time per frame over the run (``viewer.bench``) and the frame rate while
playing.
With ``--run DIR`` it measures a real run's results folder instead (its ``view.html``,
written again from its ``view_data.json``) and, in the browser, compares the page's state at
``--check-times`` with the run's files (:func:`gbp_gtsam.viewer.expected.expected_state`).
Usage: ``PYTHONPATH=. python benchmarks/bench_viewer.py [--robots 1200] [--steps 7000]
[--browser] [--out DIR]`` or ``... --run DIR [--check-times 50 300 600]``
"""

from __future__ import annotations

import argparse
import resource
import tempfile
import time
from pathlib import Path

import numpy as np

from gbp_gtsam.viewer import ViewOptions, build_view_data, write_view
from tests.support.synthetic import synthetic_metrics, synthetic_record


def _blob_bytes(b) -> int:
    return len(b["data"]) if b else 0


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--robots", type=int, default=1200)
    ap.add_argument("--steps", type=int, default=7000)
    ap.add_argument("--max-horizon-points", type=int, default=ViewOptions().max_horizon_points)
    ap.add_argument("--browser", action="store_true", help="load and play it in Chromium")
    ap.add_argument("--out", default=None, help="folder for view.html (default: a temp dir)")
    ap.add_argument("--run", default=None, help="a real run's results folder to measure")
    ap.add_argument("--check-times", type=float, nargs="*", default=[50.0, 300.0, 600.0])
    args = ap.parse_args()
    if args.run:
        bench_run(Path(args.run), args.check_times)
        return
    tmp = None
    out = Path(args.out) if args.out else Path(tmp := tempfile.mkdtemp(prefix="bench-viewer-"))

    t = time.perf_counter()
    rec = synthetic_record(args.robots, args.steps)
    metrics = synthetic_metrics(rec, flagged=range(0, args.robots, 50))
    metrics.update(inter_robot_events=[], environment_events=[])
    t_make = time.perf_counter() - t
    opts = ViewOptions(max_horizon_points=args.max_horizon_points)
    t = time.perf_counter()
    data = build_view_data(rec, None, metrics, planner="sp", meta={"scenario": "synthetic"},
                           options=opts)
    t_build = time.perf_counter() - t
    t = time.perf_counter()
    html, js = write_view(out, data)
    t_write = time.perf_counter() - t

    T, N = rec.positions.shape[:2]
    fr = data["frames"]
    F = fr["index"]["shape"][0]
    H = fr["horizon"]["robot"]["shape"][0]
    L = fr["links"]["pairs"]["shape"][0]
    raw = T * N * 2 * 8 * 2 + H * fr["K"] * 2 * 8 + L * (2 * 8 + 1)
    mb = 1e6
    print(f"synthetic run      : {N} robots x {T - 1} timesteps, all present (worst case)")
    print(f"stored frames      : {F} (stride {fr['stride']} timesteps), {H * fr['K']} horizon "
          f"points, {L} link pairs")
    parts = {
        "positions": _blob_bytes(data["trajectories"]["position"]),
        "velocities": _blob_bytes(data["trajectories"]["velocity"]),
        "horizons": _blob_bytes(fr["horizon"]["mean"]) + _blob_bytes(fr["horizon"]["robot"]),
        "links+radios": sum(_blob_bytes(b) for b in fr["links"].values()),
    }
    for k, v in parts.items():
        print(f"  {k:16s} : {v / mb:8.2f} MB (base64)")
    print(f"view.html          : {html.stat().st_size / mb:8.2f} MB")
    print(f"view_data.json     : {js.stat().st_size / mb:8.2f} MB")
    print(f"raw float64 data   : {raw / mb:8.2f} MB  (baseline; file is "
          f"{raw / html.stat().st_size:.1f}x smaller)")
    per = parts["positions"] * 3 / 4 / (T * N * 2)
    print(f"positions          : {per:.2f} bytes per value after zlib (before base64)")
    print(f"synthesise record  : {t_make:6.2f} s")
    print(f"build view data    : {t_build:6.2f} s")
    print(f"write both files   : {t_write:6.2f} s")
    print(f"peak RSS           : {resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1e3:.0f} MB")
    if args.browser:
        from tests.support.chromium import Chromium

        with Chromium(width=1280, height=800, timeout=300) as b:
            t = time.perf_counter()
            b.open(html.resolve().as_uri())
            st = b.wait_for("window.viewerState && (viewerState.ready || viewerState.error) "
                            "&& viewerState", timeout=300)
            t_load = time.perf_counter() - t
            if st.get("error"):
                raise SystemExit(f"viewer error: {st['error']}")
            print(f"browser load       : {t_load:6.2f} s wall (page's own decode+first render "
                  f"{st['loadMs'] / 1e3:.2f} s)")
            _render_and_play(b, out)
    if tmp:
        print(f"(files in {tmp})")


def _render_and_play(b, out: Path) -> None:
    """The page's render time per frame, its frame rate while playing and a screenshot."""
    bench = b.evaluate("viewer.bench(60)")
    print(f"render per frame   : mean {bench['meanMs']:.1f} ms, p95 {bench['p95Ms']:.1f} "
          f"ms, max {bench['maxMs']:.1f} ms over {bench['frames']} frames")
    b.evaluate("viewer.setIndex(0); viewer.play()")
    r0 = b.evaluate("viewerState.renders")
    time.sleep(3.0)
    r1, t1 = b.evaluate("[viewerState.renders, viewerState.time]")
    b.evaluate("viewer.pause()")
    print(f"playing (1x)       : {(r1 - r0) / 3.0:.1f} frames/s, t advanced to {t1:.2f} s")
    png = b.screenshot(out / "bench_screenshot.png")
    print(f"screenshot         : {len(png) / 1e3:.0f} kB -> {out / 'bench_screenshot.png'}")


def bench_run(folder: Path, check_times: list[float]) -> None:
    """A real run's page: sizes, build time, and in the browser load, render, play and the
    page's state against the run's files at ``check_times``."""
    from gbp_gtsam.viewer.command import view_folder
    from gbp_gtsam.viewer.expected import expected_state, trajectory_rows
    from tests.support.chromium import Chromium

    t = time.perf_counter()
    html = view_folder(folder, open_browser=False)
    t_write = time.perf_counter() - t
    mb = 1e6
    rows = trajectory_rows(folder)
    robots, steps = int(np.unique(rows[:, 1]).size), int(np.unique(rows[:, 0]).size) - 1
    print(f"run                : {folder} ({robots} robots, {steps} timesteps, "
          f"{rows.shape[0]} robot states)")
    for name in ("view.html", "view_data.json", "trajectories.csv"):
        print(f"{name:19s}: {(folder / name).stat().st_size / mb:8.2f} MB")
    print(f"write view.html    : {t_write:6.2f} s")
    with Chromium(width=1280, height=800, timeout=300) as b:
        t = time.perf_counter()
        b.open(html.resolve().as_uri())
        st = b.wait_for("window.viewerState && (viewerState.ready || viewerState.error) "
                        "&& viewerState", timeout=300)
        print(f"browser load       : {time.perf_counter() - t:6.2f} s wall (page's own "
              f"decode+first render {st['loadMs'] / 1e3:.2f} s)")
        if st.get("error"):
            raise SystemExit(f"viewer error: {st['error']}")
        keys = ("robotsPresent", "linksDrawn", "linksUp", "linksDown", "radioOff",
                "horizonsDrawn")
        bad = 0
        for tc in check_times:
            b.evaluate(f"location.hash = 't={tc}'")
            b.next_frames(3)
            page = b.evaluate("viewerState")
            exp = expected_state(folder, tc, rows)
            same = page["timeIndex"] == exp["timeIndex"] and all(
                page[k] == exp[k] for k in keys)
            bad += not same
            print(f"t = {tc:7.1f} s      : page " + ", ".join(f"{k} {page[k]}" for k in keys)
                  + ("  = the run's files" if same else
                     "  != files: " + ", ".join(f"{k} {exp[k]}" for k in keys)))
        _render_and_play(b, folder)
    if bad:
        raise SystemExit(f"{bad} check time(s) where the page differs from the run's files")


if __name__ == "__main__":
    main()
