"""Where a result came from: the versions of Python, the platform and the libraries."""

from __future__ import annotations

import platform
from functools import lru_cache
from importlib import metadata

import numpy as np


@lru_cache(maxsize=1)
def versions() -> dict[str, str | None]:
    """Python, platform, numpy, gtsam and gbp_gtsam versions (None if not installed)."""

    def version(dist: str) -> str | None:
        try:
            return metadata.version(dist)
        except metadata.PackageNotFoundError:
            return None

    from gbp_gtsam import __version__

    return {
        "python": platform.python_version(),
        "platform": platform.platform(),
        "numpy": np.__version__,
        "gtsam": version("gtsam"),
        "gbp_gtsam": version("gbp_gtsam") or __version__,
    }
