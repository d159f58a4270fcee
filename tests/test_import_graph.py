"""The package's imports in layers: no module of rl_course imports, at any depth or time, one that imports it back.

Every import statement counts, the lazy ones inside functions too (they run when the function does), except
those under ``if TYPE_CHECKING:``, which never run. A circle would mean a module below the lessons reaching up
into them, which is how ``import rl_course.ppo`` for CartPole once loaded Box2D.
"""

import ast
import subprocess
import sys
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1] / "rl_course"


def module_name(path: Path) -> str:
    parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


MODULES = {module_name(path): path for path in PACKAGE.rglob("*.py")}


def run_time_imports(path: Path) -> set[str]:
    """The rl_course modules ``path``'s import statements name, those under ``if TYPE_CHECKING:`` left out."""
    tree = ast.parse(path.read_text())
    skipped = {id(node) for guard in ast.walk(tree) if isinstance(guard, ast.If)
               and isinstance(guard.test, ast.Name) and guard.test.id == "TYPE_CHECKING"
               for statement in guard.body for node in ast.walk(statement)}
    package = module_name(path) if path.name == "__init__.py" else module_name(path).rpartition(".")[0]
    named = set()
    for node in ast.walk(tree):
        if id(node) in skipped:
            continue
        if isinstance(node, ast.Import):
            named |= {alias.name for alias in node.names}
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                base = ".".join([*package.split(".")[:len(package.split(".")) - node.level + 1], *filter(None, [base])])
            named |= {f"{base}.{alias.name}" if f"{base}.{alias.name}" in MODULES else base for alias in node.names}
    return {name for name in named if name in MODULES}


def circle() -> list[str] | None:
    """One circle of the import graph, as the modules along it, or None."""
    graph = {name: run_time_imports(path) - {name} for name, path in MODULES.items()}
    state: dict[str, str] = {}
    trail: list[str] = []

    def visit(name):
        state[name] = "open"
        trail.append(name)
        for following in sorted(graph[name]):
            if state.get(following) == "open":
                return [*trail[trail.index(following):], following]
            if following not in state and (found := visit(following)):
                return found
        state[name] = "done"
        trail.pop()
        return None

    for name in sorted(graph):
        if name not in state and (found := visit(name)):
            return found
    return None


def test_the_package_s_import_graph_has_no_circle():
    found = circle()
    assert found is None, "an import circle: " + " -> ".join(found)


def test_the_graph_sees_a_lazy_import():  # the test is not vacuous: a function's import is an edge
    assert "rl_course.lessons.td3_carracing" in run_time_imports(PACKAGE / "pretrained" / "__init__.py")


def test_cartpole_s_policy_gradients_load_neither_box2d_nor_opencv():
    probe = ("import sys, rl_course.policy_search, rl_course.ppo\n"
             "print(sorted(m for m in ('Box2D', 'cv2', 'pygame') if m in sys.modules))")
    done = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, timeout=300, check=True)
    assert done.stdout.strip() == "[]"
