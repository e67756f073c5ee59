"""The package's architecture: the generic core knows no robot, and no module imports in a
cycle.

* Outside ``raven_wbc/robots/raven/`` no module mentions RAVEN, its propeller or a throttle:
  the core, the controllers, the simulator and the experiments see a RobotModel and its
  external-force model. The project's own names (``raven_wbc``, the command ``raven-wbc``,
  the root exception ``RavenError``) are the package's name, not the robot's.
* Every module imports on its own in a fresh interpreter, and the graph of the package's
  top-level (module-level) imports has no cycle.
"""

from __future__ import annotations

import ast
import re
import subprocess
import sys
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1] / "raven_wbc"
ROBOT_PACKAGE = PACKAGE / "robots" / "raven"
PROJECT_NAMES = re.compile(r"raven_wbc|raven-wbc|RavenError")
MENTION = re.compile(r"raven|throttle|propell", re.IGNORECASE)
MODULES = sorted(
    ".".join(p.relative_to(PACKAGE.parent).with_suffix("").parts).removesuffix(".__init__")
    for p in PACKAGE.rglob("*.py")
)


def generic_modules() -> list[Path]:
    return [p for p in sorted(PACKAGE.rglob("*.py")) if ROBOT_PACKAGE not in p.parents]


def test_the_generic_code_never_mentions_the_robot():
    offending = []
    for path in generic_modules():
        for number, line in enumerate(path.read_text().splitlines(), 1):
            if MENTION.search(PROJECT_NAMES.sub("", line)):
                offending.append(f"{path.relative_to(PACKAGE.parent)}:{number}: {line.strip()}")
    assert not offending, "\n".join(offending)


def test_the_check_finds_a_mention():
    """The pattern the test above applies catches what it must (and not the package name)."""
    assert MENTION.search(PROJECT_NAMES.sub("", 'load("raven_planar")'))
    assert MENTION.search(PROJECT_NAMES.sub("", "throttle = 0.9"))
    assert MENTION.search(PROJECT_NAMES.sub("", "# RAVEN's propeller"))
    assert not MENTION.search(PROJECT_NAMES.sub("", "from raven_wbc.core import model"))
    assert not MENTION.search(PROJECT_NAMES.sub("", "except RavenError:"))
    assert len(generic_modules()) > 40  # the walk found the package


def module_imports(module: str) -> set[str]:
    """The package modules ``module`` imports at module level (not inside functions or
    ``if TYPE_CHECKING:``)."""
    path = PACKAGE.parent / (module.replace(".", "/") + ".py")
    if not path.exists():
        path = PACKAGE.parent / module.replace(".", "/") / "__init__.py"
    tree = ast.parse(path.read_text())
    found: set[str] = set()
    for node in tree.body:  # module level only
        if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test):
            continue
        for sub in ast.walk(node) if not isinstance(node, ast.FunctionDef | ast.ClassDef) else ():
            if isinstance(sub, ast.ImportFrom) and sub.module and sub.level == 0:
                names = [sub.module] + [f"{sub.module}.{a.name}" for a in sub.names]
                found |= {n for n in names if n in MODULES}
            elif isinstance(sub, ast.Import):
                found |= {a.name for a in sub.names if a.name in MODULES}
    found.discard(module)
    return found


def find_cycle(graph: dict[str, set[str]]) -> list[str] | None:
    """A cycle of the directed graph (as a path back to its start), or None.

    A module's import of its own package (``a.b`` importing ``a``) is not counted: the
    package's ``__init__`` runs first anyway.
    """
    state: dict[str, int] = {}
    path: list[str] = []

    def visit(node: str) -> list[str] | None:
        state[node] = 1
        path.append(node)
        for nxt in sorted(graph.get(node, ())):
            if node.startswith(nxt + "."):
                continue
            if state.get(nxt) == 1:
                return path[path.index(nxt) :] + [nxt]
            if nxt not in state and (found := visit(nxt)):
                return found
        path.pop()
        state[node] = 2
        return None

    for node in graph:
        if node not in state and (found := visit(node)):
            return found
    return None


def test_the_cycle_finder_finds_cycles():
    assert find_cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]
    assert find_cycle({"a": {"b"}, "b": set(), "a.x": {"a"}}) is None


def test_the_import_graph_has_no_cycle():
    graph = {m: module_imports(m) for m in MODULES}
    assert sum(len(v) for v in graph.values()) > 100  # the parser found the imports
    cycle = find_cycle(graph)
    assert cycle is None, "import cycle: " + " -> ".join(cycle or [])


def test_every_module_imports_on_its_own():
    script = (
        "import importlib, sys\n"
        "failed = []\n"
        "for name in sys.argv[1:]:\n"
        "    for key in [k for k in sys.modules if k.startswith('raven_wbc')]:\n"
        "        del sys.modules[key]\n"
        "    try:\n"
        "        importlib.import_module(name)\n"
        "    except Exception as exc:\n"
        "        failed.append(f'{name}: {type(exc).__name__}: {exc}')\n"
        "print('\\n'.join(failed))\n"
        "sys.exit(1 if failed else 0)\n"
    )
    proc = subprocess.run(
        [sys.executable, "-c", script, *MODULES], capture_output=True, text=True, check=False
    )
    assert proc.returncode == 0, proc.stdout + proc.stderr
