"""The boundaries the package's layout promises: which way imports go, and where Drake enters.

Domains in dependency order (a module imports only from its own domain and those before it):
common → autonomy → humans → gaze → trackers → evaluation → viz → robot → sim → tools → study → cli.
Before viz/, pydrake enters only in a domain's ``systems/`` package; nothing imports ``cli``.
"""

from __future__ import annotations

import ast
import re
import subprocess
import sys
from pathlib import Path

import pytest

from tests.support import REPO, manual_text

PACKAGE = REPO / "drake_sa"
DOMAINS = ("common", "autonomy", "humans", "gaze", "trackers", "evaluation", "viz", "robot", "sim",
           "tools", "study", "cli")
#: Imported by everyone (the exceptions' root and the version).
ROOT_MODULES = ("drake_sa", "drake_sa.errors")
#: Modules of viz/, robot/ and sim/ that must stay free of Drake: the command line reads them for
#: its choices, and the display and hull math is tested without a diagram.
PURE_SIM_MODULES = ("drake_sa.sim.conditions", "drake_sa.viz.display_math", "drake_sa.robot.hull",
                    "drake_sa.robot.config")


def _module_name(path: Path) -> str:
    parts = path.relative_to(REPO).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


MODULES = {_module_name(p): p for p in sorted(PACKAGE.rglob("*.py"))}


def _imports(path: Path, top_level_only: bool) -> set[str]:
    """The drake_sa modules ``path`` imports (anywhere, or at module level only)."""
    tree = ast.parse(path.read_text(), str(path))
    nodes = tree.body if top_level_only else list(ast.walk(tree))
    found = set()
    for node in nodes:
        if isinstance(node, ast.Import):
            found.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            found.add(node.module)
            # `from drake_sa.cli import bench` imports the module drake_sa.cli.bench.
            found.update(f"{node.module}.{a.name}" for a in node.names
                         if f"{node.module}.{a.name}" in MODULES)
    return {m for m in found if m == "drake_sa" or m.startswith("drake_sa.")}


def _domain(module: str) -> str | None:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 and parts[1] in DOMAINS else None


def _is_pure(module: str) -> bool:
    domain = _domain(module)
    if module in ROOT_MODULES or module in PURE_SIM_MODULES:
        return True
    return domain in ("common", "autonomy", "trackers", "humans", "gaze", "evaluation", "cli") \
        and ".systems" not in module


def test_every_module_belongs_to_a_domain():
    stray = [m for m in MODULES if _domain(m) is None and m not in ROOT_MODULES]
    assert stray == [], f"modules outside the domain folders: {stray}"


@pytest.mark.parametrize("module", sorted(MODULES))
def test_imports_go_down_the_domain_order(module):
    domain = _domain(module)
    if domain is None:
        allowed = set()
    else:
        allowed = set(DOMAINS[:DOMAINS.index(domain) + 1])
    upward = sorted(m for m in _imports(MODULES[module], top_level_only=False)
                    if m not in ROOT_MODULES and _domain(m) not in allowed)
    assert upward == [], f"{module} ({domain}) imports from a later domain: {upward}"


def test_nothing_imports_the_command_line():
    importers = sorted(m for m, p in MODULES.items() if _domain(m) != "cli"
                       and any(_domain(i) == "cli" for i in _imports(p, top_level_only=False)))
    assert importers == []


def test_no_import_cycles():
    graph = {m: {i for i in _imports(p, top_level_only=True) if i in MODULES and i != m}
             for m, p in MODULES.items()}
    state: dict[str, int] = {}  # 1: on the stack, 2: done
    cycles = []

    def visit(m: str, stack: list[str]) -> None:
        state[m] = 1
        for n in sorted(graph[m]):
            if state.get(n) == 1:
                cycles.append(stack[stack.index(n):] + [n])
            elif n not in state:
                visit(n, stack + [n])
        state[m] = 2

    for m in sorted(graph):
        if m not in state:
            visit(m, [m])
    assert cycles == []


def _loads_pydrake(code: str) -> bool:
    run = subprocess.run([sys.executable, "-c", code + "\nimport sys\n"
                          "print('pydrake' in sys.modules)"],
                         capture_output=True, text=True, cwd=REPO, timeout=120)
    assert run.returncode == 0, run.stderr
    return run.stdout.strip().splitlines()[-1] == "True"


PURE = sorted(m for m in MODULES if _is_pure(m) and not m.endswith("__main__"))


def test_the_pure_list_covers_the_math():
    # Guards the classification above: the math of every domain is in it.
    for module in ("drake_sa.autonomy.huber", "drake_sa.humans.joystick_user",
                   "drake_sa.gaze.likelihood", "drake_sa.trackers.pupil",
                   "drake_sa.evaluation.replay", "drake_sa.sim.conditions", "drake_sa.cli"):
        assert module in PURE


def test_pure_modules_import_without_drake():
    # One interpreter imports them one after another (one each took 30 s of the suite): the
    # first whose import brings pydrake in is the one that loads it, even if through another.
    code = ("import importlib, sys\n"
            f"for module in {PURE!r}:\n"
            "    importlib.import_module(module)\n"
            "    if 'pydrake' in sys.modules:\n"
            "        print('LOADS', module)\n"
            "        break\n"
            "print('pydrake' in sys.modules)")
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=REPO,
                         timeout=300)
    assert run.returncode == 0, run.stderr
    assert run.stdout.strip().splitlines()[-1] == "False", (
        f"importing {run.stdout.split('LOADS ')[1].split()[0]} loads pydrake")


@pytest.mark.parametrize("argv", [["--help"], ["replay", "--help"], ["study", "--help"],
                                  ["simulate", "--help"], ["bench", "--help"], ["--version"]])
def test_help_loads_no_drake(argv):
    code = (f"from drake_sa.cli import main\ntry:\n    main({argv!r})\nexcept SystemExit:\n"
            "    pass")
    assert not _loads_pydrake(code)


def _readme_inside() -> str:
    text = manual_text()
    match = re.search(r"\n## What is inside\n(.*?)(?:\n## |\Z)", text, re.S)
    assert match, "the manual has no 'What is inside' section"
    return match.group(1)


def test_the_readme_lists_every_module():
    inside = _readme_inside()
    missing = []
    for module, path in MODULES.items():
        if path.name == "__init__.py":
            continue
        if not re.search(rf"\b{re.escape(path.stem)}\b", inside):
            missing.append(module)
    assert missing == [], f"docs/inside.md ('What is inside') does not list {missing}"


def test_the_slow_files_listed_first_exist():
    from tests.conftest import SLOW_FILES_FIRST

    assert [f for f in SLOW_FILES_FIRST if not (REPO / f).is_file()] == []
