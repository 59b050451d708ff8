"""The docs quote the tree as it is: kernels, commands, packages, paths, names and options.

The truths are the tree itself: setup.py's ``KERNELS`` (read from its syntax tree), the
``planner`` command's own subcommands and options (its argparse parser), the files of the
clone and the importable names. A new kernel, command, package or option that the docs do
not mention, or a doc that names one that is gone, fails here.
"""

from __future__ import annotations

import ast
import importlib
import re
from pathlib import Path

from planner import cli

ROOT = Path(__file__).resolve().parent.parent
DOCS = sorted([ROOT / "README.md", *(ROOT / "docs").glob("*.md")])
ARCHITECTURE = (ROOT / "docs" / "architecture.md").read_text(encoding="utf-8")
_WORDS = {2: "two", 3: "three", 4: "four", 5: "five", 6: "six", 7: "seven", 8: "eight", 9: "nine"}


def _kernels() -> list[str]:
    """The C sources setup.py builds (its ``KERNELS`` dict's keys)."""
    tree = ast.parse((ROOT / "setup.py").read_text(encoding="utf-8"))
    for node in ast.walk(tree):
        if isinstance(node, ast.Assign) and any(getattr(t, "id", None) == "KERNELS" for t in node.targets):
            return [ast.literal_eval(k) for k in node.value.keys]
    raise AssertionError("setup.py has no KERNELS")


def _subcommands() -> dict[str, set[str]]:
    """The ``planner`` subcommands and each one's long options, from the parser itself."""
    import argparse

    parser = cli.build_parser()
    actions = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    return {
        name: {opt for action in sub._actions for opt in action.option_strings if opt.startswith("--")}
        for name, sub in actions[0].choices.items()
    }


def test_the_compiled_code_section_lists_the_kernels_setup_builds():
    section = ARCHITECTURE.split("## Compiled code", 1)[1].split("\n## ", 1)[0]
    listed = re.findall(r"^\| `(planner/[^`]+\.c)` \|", section, flags=re.M)
    kernels = _kernels()
    assert sorted(listed) == sorted(kernels)
    assert f"{_WORDS[len(kernels)].capitalize()} are hand-written kernels" in section
    assert f"{_WORDS[len(kernels) + 1].capitalize()} parts run compiled C" in section
    assert f"builds the {_WORDS[len(kernels)]}" in section


def test_the_architecture_names_every_command_and_package():
    commands = _subcommands()
    row = next(line for line in ARCHITECTURE.splitlines() if "the `planner` command (" in line)
    named = set(re.findall(r"`([a-z]+)`", row.split("the `planner` command (", 1)[1].split(")", 1)[0]))
    assert named - {"version"} == set(commands)
    packages = sorted(p.name for p in (ROOT / "planner").iterdir() if (p / "__init__.py").is_file())
    assert [p for p in packages if f"`planner/{p}/" not in ARCHITECTURE] == []


def test_quoted_paths_names_and_options_exist():
    """Every repo path, dotted ``planner.`` name and ``planner CMD --option`` the docs quote."""
    commands = _subcommands()
    missing = []
    for doc in DOCS:
        text = doc.read_text(encoding="utf-8")
        for path in set(re.findall(r"`((?:planner|tests|benchmarks|notebooks|docs)/[A-Za-z0-9_./-]+)", text)):
            if not (ROOT / path.rstrip(".").split("::")[0]).exists():
                missing.append((doc.name, path))
        for name in set(re.findall(r"`(planner(?:\.[A-Za-z_]\w*)+)", text)):
            if not _resolves(name):
                missing.append((doc.name, name))
        for command, rest in re.findall(r"planner (\w+)\b([^`\n|]*)", text):
            if command in commands:
                missing += [
                    (doc.name, f"planner {command} {o}")
                    for o in re.findall(r"(--[a-z][a-z-]*)", rest)
                    if o not in commands[command]
                ]
    assert missing == []


def _resolves(dotted: str) -> bool:
    """Whether ``planner.a.b`` is an importable module or an attribute of one."""
    parts = dotted.split(".")
    for i in range(len(parts), 0, -1):
        try:
            obj = importlib.import_module(".".join(parts[:i]))
        except ImportError:
            continue
        for attr in parts[i:]:
            if not hasattr(obj, attr):
                return False
            obj = getattr(obj, attr)
        return True
    return False
