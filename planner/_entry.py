"""The ``planner`` command's entry point: the stop signals are handled from its first line.

``import planner.cli`` loads NumPy (about 0.2 s), and a command then imports Pinocchio, CasADi
and the compiled kernels (1–3 s). A SIGINT, SIGTERM or SIGHUP that arrives before
:class:`planner.cli` installs its own handlers ends the process here with the same one line
(``planner: interrupted (SIGTERM)``) and exit code 128 + the signal's number that the command
gives later: nothing has been written yet, so there is nothing to clean up.

Before NumPy loads, the command takes one BLAS thread unless the user chose a count
(:mod:`planner._threads`).
"""

import os
import signal

from planner._threads import default_one_blas_thread

#: The signals that stop the command (those the platform has).
STOP_SIGNALS = tuple(getattr(signal, n) for n in ("SIGINT", "SIGTERM", "SIGHUP") if hasattr(signal, n))


def interrupted_line(signum: int) -> str:
    """Return the stderr line after ``signum``: ``planner: interrupted``, and `` (NAME)`` unless SIGINT."""
    name = "" if signum == signal.SIGINT else f" ({signal.Signals(signum).name})"
    return f"planner: interrupted{name}"


def _stop_at_start(signum, frame):
    os.write(2, (interrupted_line(signum) + "\n").encode())
    os._exit(128 + signum)


def install() -> None:
    """Handle the stop signals by :func:`_stop_at_start` until the command installs its own."""
    for signum in STOP_SIGNALS:
        signal.signal(signum, _stop_at_start)


def main(command=None) -> int:
    """Run the ``planner`` command with the stop signals handled throughout; return its exit code.

    ``command`` (no arguments, returns the exit code) is :func:`planner.cli.main` unless
    given: ``python -m planner.cli`` passes its own, so that it is covered as the installed
    ``planner`` command is. Once the command has returned (its output written and printed),
    the stop signals are ignored: the interpreter's shutdown (about a second after a sweep,
    freeing Pinocchio, CasADi and the pool) resets every Python handler to the default
    action, so a signal then killed the process with no line and a negative status, as if the
    finished run had failed. Held out: ``python -m planner.cli`` (what the signal tests run)
    had none of this, so a signal after its command's handlers were put back, while it closed
    its terminal stream, printed its last line or shut down, ended it with a traceback and
    status -2 (SIGINT) or silently with -15 (SIGTERM), -1 (SIGHUP).
    """
    install()
    default_one_blas_thread()
    if command is None:
        from planner.cli import main as command
    try:
        return command()
    finally:
        for signum in STOP_SIGNALS:
            signal.signal(signum, signal.SIG_IGN)
        _forget_caught_interrupt()


def _forget_caught_interrupt() -> None:
    """Clear CPython's record of a KeyboardInterrupt that left an ``exec`` of a string.

    CPython runs ``exec(text)`` through the same routine as a main module, and that routine
    records a KeyboardInterrupt leaving it as "unhandled" even when a caller catches it;
    under ``python -m`` the interpreter then ends the process by SIGINT after its shutdown
    (status −2, exit code 130 to a shell) whatever exit code ``sys.exit`` gave. The command
    turns every stop signal into a KeyboardInterrupt (:class:`planner.cli._Interrupts`), and
    code that ``exec`` s text runs often: a dataclass or named tuple being created while a
    module imports. Held out: ``python -m planner.cli view`` sent SIGHUP as it imported
    ``planner.robots`` printed SIGHUP's line and then died by SIGINT (4 of 120 signalled
    runs). The routine resets the record each time it starts, so one ``exec`` that completes
    clears it. The installed ``planner`` script is a file, whose ``sys.exit`` code is final,
    but the same call is harmless there.
    """
    exec("pass")
