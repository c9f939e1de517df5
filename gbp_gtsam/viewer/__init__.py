"""A self-contained browser viewer of runs: ``view.html`` and its data ``view_data.json``.

``write_run_view`` is what every run calls; ``gbp-gtsam view DIR`` rebuilds and opens the
page of a results folder; ``load_view_data`` reads the data in Python (docs/viewer.md).
"""

from gbp_gtsam.viewer.data import (
    ViewData,
    ViewOptions,
    build_view_data,
    decode_view_data,
    load_view_data,
    record_from_folder,
    view_data_from_folder,
)
from gbp_gtsam.viewer.html import render_html, write_run_view, write_view

__all__ = [
    "ViewData",
    "ViewOptions",
    "build_view_data",
    "decode_view_data",
    "load_view_data",
    "record_from_folder",
    "render_html",
    "view_data_from_folder",
    "write_run_view",
    "write_view",
]
