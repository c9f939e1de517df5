"""Fixtures of the runtime tests."""

import pytest


@pytest.fixture
def no_leaks():
    """Processes and sockets of this test process before the test; checks after it."""
    import os

    def sockets():
        n = 0
        for fd in os.listdir("/proc/self/fd"):
            try:
                n += os.readlink(f"/proc/self/fd/{fd}").startswith("socket:")
            except OSError:
                pass
        return n

    before = sockets()
    pids: list[int] = []
    yield pids
    for pid in pids:
        with pytest.raises(ProcessLookupError):  # reaped: no such process
            os.kill(pid, 0)
    assert sockets() <= before, "sockets left open"
