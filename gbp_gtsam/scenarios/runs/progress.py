"""Progress of a run on stderr (a bar on a terminal, lines in a log)."""

from __future__ import annotations

import sys
import time
from collections.abc import Callable


def progress_bar(
    enabled: bool = True, label: str = "", interval: float = 30.0
) -> Callable[[int, int], None] | None:
    """Progress on stderr: a bar on a terminal; otherwise one line at every 10 % of the run
    or ``interval`` seconds, whichever comes first (None when disabled)."""
    if not enabled:
        return None
    t0 = time.perf_counter()
    if not sys.stderr.isatty():
        last = {"decile": 0, "t": t0}

        def lines(i: int, n: int) -> None:
            now = time.perf_counter()
            decile = int(10 * i / max(n, 1))
            if decile > last["decile"] or now - last["t"] >= interval or i >= n:
                if i >= n and last.get("done"):
                    return
                last.update(decile=decile, t=now, done=i >= n)
                sys.stderr.write(
                    f"{label.strip() or 'progress'}: {i}/{n} ({100 * i / max(n, 1):.0f} %), "
                    f"{now - t0:.0f} s\n"
                )
                sys.stderr.flush()

        return lines

    def show(i: int, n: int) -> None:
        w = 30
        f = int(w * i / max(n, 1))
        el = time.perf_counter() - t0
        eta = el / i * (n - i) if i else 0.0
        sys.stderr.write(
            f"\r{label}[{'#' * f}{'.' * (w - f)}] {i}/{n}  {el:5.0f}s  eta {eta:4.0f}s"
        )
        if i >= n:
            sys.stderr.write("\n")
        sys.stderr.flush()

    return show
