"""The lessons in layers: no lesson module, and nothing a notebook imports, loads a later notebook's lessons.

A student works in order: notebook 02 must run with notebook 04's TODO still a TODO. So importing
notebook k's lesson module, or everything notebook k imports and every check it calls, leaves the
lesson modules of the notebooks after k unloaded; and ``import rl_course`` itself loads no checks,
no Box2D and no optimiser hook.
"""

import ast
import json
import subprocess
import sys

import pytest

from rl_course.instructor import lesson_index
from tests.conftest import NOTEBOOKS, read

STEMS = [path.stem for path in NOTEBOOKS]


def loaded_after(code: str) -> dict:
    """Run ``code`` in a fresh Python; return what it loaded: rl_course's modules, and whether Box2D and an
    optimiser hook were."""
    probe = code + """
import json, sys
from torch.optim import optimizer
print(json.dumps({"modules": sorted(m for m in sys.modules if m.startswith("rl_course")),
                  "box2d": "Box2D" in sys.modules, "hooks": len(optimizer._global_optimizer_post_hooks)}))
"""
    done = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, timeout=300, check=False)
    assert done.returncode == 0, done.stderr[-2000:]
    return json.loads(done.stdout.strip().splitlines()[-1])


def later_lessons(modules: list[str], k: int) -> list[str]:
    later = {lesson_index.lesson_module(stem) for stem in STEMS[k + 1:]}
    return sorted(later & set(modules))


def notebook_imports_and_checks(path) -> str:
    """The import statements of the notebook's code cells, and a look-up of every check it calls."""
    statements, checks = [], set()
    for cell in read(path).cells:
        if cell.cell_type != "code":
            continue
        tree = ast.parse(cell.source)
        statements += [ast.unparse(node) for node in tree.body if isinstance(node, (ast.Import, ast.ImportFrom))]
        checks |= {node.func.attr for node in ast.walk(tree) if isinstance(node, ast.Call)
                   and isinstance(node.func, ast.Attribute) and isinstance(node.func.value, ast.Name)
                   and node.func.value.id == "check"}
    return "\n".join([*statements, "from rl_course import check", *(f"check.{name}" for name in sorted(checks))])


def test_importing_rl_course_loads_no_checks_no_box2d_and_no_optimiser_hook():
    loaded = loaded_after("import rl_course")
    assert not [m for m in loaded["modules"] if m.startswith("rl_course.checks")]
    assert not loaded["box2d"] and loaded["hooks"] == 0


@pytest.mark.parametrize("k", range(len(STEMS)), ids=STEMS)
def test_a_lesson_module_and_what_its_notebook_imports_and_checks_load_no_later_lessons(k):
    loaded = loaded_after(f"import {lesson_index.lesson_module(STEMS[k])}\n{notebook_imports_and_checks(NOTEBOOKS[k])}")
    assert later_lessons(loaded["modules"], k) == [], f"{STEMS[k]}'s lessons or imports load a later notebook's"


@pytest.mark.parametrize("k", range(4), ids=STEMS[:4])
def test_the_notebooks_before_the_car_and_the_walker_load_no_box2d(k):
    # where Box2D has no wheel (Linux on ARM), notebooks 01 to 04 still run: README, "Supported platforms"
    assert not loaded_after(notebook_imports_and_checks(NOTEBOOKS[k]))["box2d"], STEMS[k]
