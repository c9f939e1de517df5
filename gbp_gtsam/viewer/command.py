"""``gbp-gtsam view DIR``: (re)write a results folder's ``view.html`` and open it."""

from __future__ import annotations

import os
import sys
import webbrowser
from pathlib import Path

from gbp_gtsam.viewer.data import ViewOptions, view_data_from_folder
from gbp_gtsam.viewer.html import write_view


def can_open_browser() -> bool:
    """Whether a graphical browser can be started (a display on Linux/BSD, else assume yes)."""
    if sys.platform.startswith(("linux", "freebsd", "openbsd", "netbsd")):
        return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))
    return True


def view_folder(
    folder: str | Path, *, open_browser: bool = True, options: ViewOptions | None = None
) -> Path:
    """Write ``folder/view.html`` from its ``view_data.json`` (or its trajectories); open it.

    Returns the page's path. Raises ``FileNotFoundError``/``ValueError`` naming the folder or
    file when it is not a results folder.
    """
    folder = Path(folder)
    if not folder.is_dir():
        raise FileNotFoundError(f"{folder}: no such results folder")
    rebuilt = not (folder / "view_data.json").is_file()
    data = view_data_from_folder(folder, options or ViewOptions())
    html, _ = write_view(folder, data, json_name="view_data.json" if rebuilt else None)
    size = html.stat().st_size / 1e6
    note = " (rebuilt from trajectories.csv: no horizons or links)" if rebuilt else ""
    print(f"wrote {html} ({size:.1f} MB){note}", file=sys.stderr)
    if open_browser:
        if can_open_browser() and webbrowser.open(html.resolve().as_uri()):
            print("opened it in the browser", file=sys.stderr)
        else:
            print(f"no browser to open here: open {html} in one", file=sys.stderr)
    return html
