"""A sweep's progress on stderr: a one-line bar on a terminal, a line now and then elsewhere."""

from __future__ import annotations

import math
import sys
import time
from typing import TextIO


def hms(seconds: float) -> str:
    """``MM:SS``, or ``H:MM:SS`` from an hour on."""
    s = int(round(seconds))
    if s >= 3600:
        return f"{s // 3600:d}:{s // 60 % 60:02d}:{s % 60:02d}"
    return f"{s // 60:02d}:{s % 60:02d}"


class Progress:
    """A one-line progress bar on a TTY; otherwise a line at most every ``interval`` s.

    ``total`` cases, of which ``skipped`` were resumed (they count as done); ``enabled``
    False (or no cases) shows nothing; ``stream`` defaults to ``sys.stderr``.
    """

    def __init__(self, total: int, skipped: int, enabled: bool, stream: TextIO | None = None):
        self.stream = stream if stream is not None else sys.stderr
        self.total, self.skipped = total, skipped
        self.done, self.failed, self.flagged = skipped, 0, 0
        self.enabled = enabled and total > 0
        self.tty = self.enabled and bool(getattr(self.stream, "isatty", lambda: False)())
        self.interval = 0.1 if self.tty else 5.0
        self.t0 = time.monotonic()
        self.last = -math.inf

    def update(self, status: str | None = None, name: str = "") -> None:
        """A case ``name`` finished with ``status`` (None: nothing finished, redraw the bar)."""
        if status is not None:
            self.done += 1
            self.failed += status == "failed"
            self.flagged += status == "flagged"
        self._show(name, status, final=False)

    def close(self) -> None:
        """The last line (ends the bar on a TTY)."""
        self._show("", None, final=True)

    def _line(self) -> str:
        elapsed = time.monotonic() - self.t0
        ran = self.done - self.skipped
        left = self.total - self.done
        eta = hms(elapsed / ran * left) if ran else "--:--"
        parts = [f"{self.done}/{self.total} done"]
        if self.skipped:
            parts.append(f"{self.skipped} resumed")
        parts.append(f"{self.failed} failed")
        if self.flagged:
            parts.append(f"{self.flagged} flagged")
        parts += [f"{hms(elapsed)} elapsed", f"ETA {eta}"]
        return ", ".join(parts)

    def _show(self, name: str, status: str | None, final: bool) -> None:
        if not self.enabled or not (self.tty or final or status is not None):
            return
        now = time.monotonic()
        if not final and now - self.last < self.interval:
            return
        self.last = now
        if self.tty:
            width = 24
            filled = int(width * self.done / self.total)
            bar = "#" * filled + "." * (width - filled)
            self.stream.write(f"\r[{bar}] {self._line()}\x1b[K" + ("\n" if final else ""))
        else:
            last = f" (last: {name} {status})" if status is not None else ""
            self.stream.write(f"sweep: {self._line()}{last}\n")
        self.stream.flush()
