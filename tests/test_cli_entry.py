"""The ``planner`` command's entry point and the cost of ``import planner``.

A stop signal that arrives while the command is still importing ends it with the command's own
one line and exit code (128 + the signal's number); ``import planner`` loads none of the heavy
libraries, so that window is short; and each module imports first on its own (no import cycle
hidden by the package's import order).
"""

import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from planner._entry import STOP_SIGNALS, interrupted_line

ROOT = Path(__file__).resolve().parent.parent


def _python(code: str, *, timeout: float = 120) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    command = [sys.executable, "-c", code]
    return subprocess.run(command, capture_output=True, text=True, timeout=timeout, env=env)


@pytest.mark.parametrize("signum", STOP_SIGNALS, ids=[signal.Signals(s).name for s in STOP_SIGNALS])
def test_a_stop_signal_before_the_command_starts_gives_its_line_and_code(signum):
    run = _python(
        "import os, time, planner._entry as e\n"
        "e.install()\n"
        f"os.kill(os.getpid(), {int(signum)})\n"
        "time.sleep(30)\n"
    )
    assert run.returncode == 128 + signum
    assert run.stdout == ""
    assert run.stderr == interrupted_line(signum) + "\n"


@pytest.mark.parametrize("signum", STOP_SIGNALS, ids=[signal.Signals(s).name for s in STOP_SIGNALS])
def test_a_stop_signal_after_the_command_finished_leaves_its_outcome(signum):
    """A signal once the command has returned (its output complete): ignored, the command's exit code.

    Held out: a Ctrl-C during the second of interpreter shutdown after a sweep, when Python has
    reset its handlers to the default action, killed the finished run (status -2, no line).
    """
    run = _python(
        "import os, sys, time, planner._entry as e\n"
        "sys.argv = ['planner', '--version']\n"
        "try:\n"
        "    code = e.main()\n"
        "except SystemExit as exc:\n"
        "    code = exc.code\n"
        f"os.kill(os.getpid(), {int(signum)})\n"
        "time.sleep(0.2)\n"
        "sys.exit(code)\n"
    )
    assert run.returncode == 0 and run.stderr == "", run.stderr
    assert run.stdout.startswith("planner ")


def test_the_line_names_the_signal_unless_it_is_sigint():
    assert interrupted_line(signal.SIGINT) == "planner: interrupted"
    assert interrupted_line(signal.SIGTERM) == "planner: interrupted (SIGTERM)"


def test_the_entry_point_runs_the_command():
    run = _python("import sys, planner._entry as e\nsys.argv = ['planner', '--version']\nsys.exit(e.main())")
    assert run.returncode == 0, run.stderr
    assert "planner" in run.stdout and run.stderr == ""


def test_import_planner_loads_no_heavy_library():
    heavy = ("numpy", "pinocchio", "casadi", "coal", "osqp", "toppra", "planner.ik", "planner.trajopt")
    run = _python(f"import sys, planner; print([m for m in {heavy!r} if m in sys.modules])")
    assert run.returncode == 0, run.stderr
    assert run.stdout.strip() == "[]"


def test_the_public_names_resolve_at_first_use():
    run = _python(
        "import planner\n"
        "for name in planner.__all__:\n"
        "    getattr(planner, name)\n"
        "assert set(planner.__all__) <= set(dir(planner))\n"
        "try:\n"
        "    planner.no_such_name\n"
        "except AttributeError as exc:\n"
        "    print(exc)\n"
    )
    assert run.returncode == 0, run.stderr
    assert "no_such_name" in run.stdout


def _modules() -> list[str]:
    names = []
    for path in sorted((ROOT / "planner").rglob("*.py")):
        parts = path.relative_to(ROOT).with_suffix("").parts
        if parts[-1] == "__main__":
            continue
        names.append(".".join(parts[:-1] if parts[-1] == "__init__" else parts))
    return names


# the modules that an import cycle once broke when imported first (planner.trajectory via the
# collision certificate, planner.planning via trajopt's collision gap)
@pytest.mark.parametrize("module", ["planner.trajectory", "planner.planning", "planner.export"])
def test_a_module_imports_first_on_its_own(module):
    run = _python(f"import {module}")
    assert run.returncode == 0, run.stderr


@pytest.mark.slow
def test_every_module_imports_first_on_its_own():
    failed = {}
    for module in _modules():
        run = _python(f"import {module}")
        if run.returncode != 0:
            failed[module] = run.stderr.strip().splitlines()[-1]
    assert not failed, failed


@pytest.mark.parametrize("signum", STOP_SIGNALS, ids=[signal.Signals(s).name for s in STOP_SIGNALS])
def test_python_m_planner_cli_ignores_a_stop_signal_after_its_command_returned(signum):
    """``python -m planner.cli`` (the signal tests' command) is covered as the installed one is.

    Held out: after its command's handlers were put back, a SIGINT gave a traceback and status
    -2, a SIGTERM or SIGHUP killed the finished command (-15, -1): the outcome of a complete run.
    """
    run = _python(
        "import os, runpy, sys, time\n"
        "sys.argv = ['planner.cli', '--version']\n"
        "try:\n"
        "    runpy.run_module('planner.cli', run_name='__main__', alter_sys=True)\n"
        "except SystemExit as exc:\n"
        "    code = exc.code\n"
        f"os.kill(os.getpid(), {int(signum)})\n"
        "time.sleep(0.2)\n"
        "sys.exit(code)\n"
    )
    assert run.returncode == 0 and run.stderr == "", (run.returncode, run.stderr)
    assert run.stdout.startswith("planner ")


@pytest.mark.parametrize("module", ["argparse", "json", "numpy"])
@pytest.mark.parametrize("signum", STOP_SIGNALS, ids=[signal.Signals(s).name for s in STOP_SIGNALS])
def test_python_m_planner_cli_stopped_while_it_imports(signum, module):
    """A stop signal while ``python -m planner.cli`` imports its modules: the command's line and code.

    The signal is sent by an import hook the moment ``module`` is first imported on the way to the
    command (after ``import planner``, which loads only the error classes). Held out (round
    four): ``planner/cli.py`` run as ``__main__`` imported NumPy (0.1–0.3 s) before its last
    line installed the handlers: a SIGINT then printed a KeyboardInterrupt traceback (status
    −2), a SIGTERM or SIGHUP killed it silently (−15, −1).
    """
    run = _python(
        "import os, runpy, sys\n"
        "class Hook:\n"
        "    def find_spec(self, name, path=None, target=None):\n"
        f"        if name == {module!r}:\n"
        "            sys.meta_path.remove(self)\n"
        f"            os.kill(os.getpid(), {int(signum)})\n"
        "        return None\n"
        f"sys.modules.pop({module!r}, None)\n"
        "sys.meta_path.insert(0, Hook())\n"
        "sys.argv = ['planner.cli', 'list']\n"
        "runpy.run_module('planner.cli', run_name='__main__', alter_sys=True)\n"
    )
    assert run.returncode == 128 + signum, (run.returncode, run.stderr[-2000:])
    assert run.stdout == ""
    assert run.stderr == interrupted_line(signum) + "\n"


def test_an_interrupt_caught_out_of_an_exec_keeps_the_commands_exit_code(tmp_path):
    """Under ``python -m``, an interrupt caught after it left ``exec(text)`` keeps the exit code.

    The KeyboardInterrupt of a stop signal leaves an ``exec`` when it lands as a dataclass is
    made while a module imports; it must not turn the command's exit code into a death by
    SIGINT. Held out: ``python -m planner.cli view`` sent SIGHUP while it imported ``planner.robots``
    printed SIGHUP's line and exited 130. The module below is run as ``python -m`` (as the
    signal tests run the command); on the old code its status is -2 (killed by SIGINT).
    """
    (tmp_path / "caught_in_exec.py").write_text(
        "import sys\n"
        "from planner._entry import main\n"
        "def command():\n"
        "    try:\n"
        "        exec('raise KeyboardInterrupt')\n"
        "    except KeyboardInterrupt:\n"
        "        return 129\n"
        "    return 0\n"
        "sys.exit(main(command))\n"
    )
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT), str(tmp_path)])}
    run = subprocess.run(
        [sys.executable, "-m", "caught_in_exec"], capture_output=True, text=True, timeout=120, env=env
    )
    assert run.returncode == 129, (run.returncode, run.stderr)
    assert run.stdout == "" and run.stderr == ""
