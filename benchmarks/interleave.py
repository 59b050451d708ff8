"""A benchmark against another checkout in the same run, and the machine line of its report.

:class:`Other` runs the calling script again as a worker (``--worker``) with ``PYTHONPATH`` the
other tree, and sends it one JSON request per line; the script answers each with one JSON line
(its own ``worker()``). The two trees' calls can then alternate on the same inputs, each timed in
its own process. :func:`machine` writes the report's last line: the cores, when the run
started, and the load average before and after (the machine is shared: say how busy it was).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time


class Other:
    """The worker process of ``script`` on the checkout ``tree``: ``other(request) -> answer``."""

    def __init__(self, script: str, tree: str):
        self._proc = subprocess.Popen(
            [sys.executable, script, "--worker"],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            text=True,
            env=dict(os.environ, PYTHONPATH=tree),
        )

    def __call__(self, request: dict) -> dict:
        """Send one request (a JSON object) and return the worker's answer."""
        assert self._proc.stdin is not None and self._proc.stdout is not None
        self._proc.stdin.write(json.dumps(request) + "\n")
        self._proc.stdin.flush()
        return json.loads(self._proc.stdout.readline())

    def close(self) -> None:
        """End the worker (its stdin closed) and wait for it."""
        assert self._proc.stdin is not None
        self._proc.stdin.close()
        self._proc.wait()


def start() -> tuple[tuple[float, float, float], str]:
    """Return (the load average now, the time now as "YYYY-mm-dd HH:MM UTC"): a run's start."""
    return os.getloadavg(), time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime())


def machine(load_before: tuple[float, float, float], started: str) -> str:
    """The report's machine line: the cores, the start (:func:`start`), the load before and now."""
    load_after = os.getloadavg()
    return (
        f"Machine: {os.cpu_count()} cores, shared with other jobs; run started {started}; load average"
        f" {load_before[0]:.2f} before, {load_after[0]:.2f} after."
    )
