"""Processes of a process group, read from ``/proc`` (for the signal tests).

A command started with ``start_new_session=True`` leads its own process group; its
forkserver, pool workers and resource tracker inherit the group (they do not call
``setsid``), so a process left behind after the command ends is found by its group id,
whoever its parent is by then.
"""

from __future__ import annotations

import os
import time


def members(group: int) -> list[tuple[int, str]]:
    """Return (pid, command line) of the running processes of the process ``group`` (zombies excluded)."""
    found = []
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            with open(f"/proc/{entry}/stat", encoding="ascii", errors="replace") as fh:
                fields = fh.read().rsplit(")", 1)[1].split()
            with open(f"/proc/{entry}/cmdline", "rb") as fh:
                cmd = fh.read().replace(b"\0", b" ").decode(errors="replace")
        except (OSError, IndexError):
            continue  # ended meanwhile
        state, pgrp = fields[0], int(fields[2])
        if pgrp == group and state not in ("Z", "X"):
            found.append((int(entry), cmd[:120]))
    return found


def wait_until_gone(group: int, *, timeout: float = 10.0) -> list[tuple[int, str]]:
    """Wait until the process ``group`` has no running process; return those left at ``timeout``."""
    end = time.monotonic() + timeout
    left = members(group)
    while left and time.monotonic() < end:
        time.sleep(0.1)
        left = members(group)
    return left


def kill_group(group: int) -> None:
    """SIGKILL what is left of the process ``group`` (a test's safety net; nothing if it is gone)."""
    import signal

    try:
        os.killpg(group, signal.SIGKILL)
    except (ProcessLookupError, PermissionError):
        pass
