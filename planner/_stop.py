"""A stop request that a library cannot swallow: the command line's signal, checked before a commit.

The command line turns SIGINT, SIGTERM and SIGHUP into a KeyboardInterrupt raised by its
Python signal handler (``planner.cli``). Python runs that handler at the next bytecode of
the main thread, and that bytecode may belong to Python code that a C extension calls: a
KeyboardInterrupt raised there can be lost. CasADi converts a NumPy input with a Python
function (``DM_from_array``) called from C++; an exception raised inside it makes SWIG try
the call's next overload, which succeeds (1,138 of 2,000 signals landing in a call, CasADi
3.6), so the interrupt vanished and the command went on to write its outputs over the
previous ones and then reported the signal (under load: 1 of 36 runs of the interrupted-IPOPT
test, 1 of ~25 signalled ``compare`` runs traced). The handler therefore also
records the signal here (:func:`request`), and the places where stopping matters ask for it
(:func:`check`): before a set of outputs or a file is moved into place
(:mod:`planner._atomic`), and at every step of the progress bars. So the guarantee holds
whatever a library does with the exception: a signal that arrived before the commit leaves
the previous outputs in place.

The record is the process's, set and cleared by the command line around one command
(:func:`clear`); library calls outside a command never see one.
"""

from __future__ import annotations

__all__ = ["request", "requested", "clear", "check"]

_signum: int | None = None


def request(signum: int) -> None:
    """Record the stop signal ``signum`` (the first one is kept)."""
    global _signum
    if _signum is None:
        _signum = signum


def requested() -> int | None:
    """Return the recorded stop signal's number, or None."""
    return _signum


def clear() -> None:
    """Forget the recorded stop signal (a command starts, or has ended)."""
    global _signum
    _signum = None


def check() -> None:
    """Raise KeyboardInterrupt when a stop signal was recorded and not cleared."""
    if _signum is not None:
        raise KeyboardInterrupt
