"""The student edition of the library: ``rl_course`` without a solution, beside the workbook.

    python -m rl_course.instructor.release --out workbook   # writes workbook/package and the wheel beside it
    pip install workbook/rl_course-<version>-py3-none-any.whl   # what a student runs, in a fresh environment

Every function or class that a notebook's TODO cell defines (``td_target``,
``NatureCNN``, ...) is replaced, in the library module that defines it, by
``lesson(notebook, name)``: a stand-in that runs the student's own definition
(``rl_course.lessons``). The instructor's folder, ``rl_course/instructor`` (the
grader, the benchmarks, the release, the training runs and the checks' answer key), stays out. The checks answer instead
from the values recorded here, by running every visible check call of the
notebooks on the library's reference solutions (``rl_course.checks._key``).
"""

from __future__ import annotations

import ast
import contextlib
import importlib.util
import io
import json
import pickle
import re
import shutil
import subprocess
import sys
import tomllib
from pathlib import Path

import nbformat

from rl_course.checks import _key
from rl_course.instructor.lesson_index import LIBRARY, lesson_names, reference

TESTING_SECTION = "# Testing the course"  # environment.txt's pins from this line on are the instructor's, not students'
README = """# rl-course, student edition

The helper library of the course's workbook. It holds no solution: where a later
notebook builds on an earlier TODO, it runs your own definition from your copy of
that notebook in the workbook folder (see `rl_course/lessons.py`).
"""


def without_solutions(source: str, lessons: dict[str, str]) -> str:
    """A module's source with each top-level definition of a lesson replaced by its stand-in."""
    tree = ast.parse(source)
    found = [node for node in tree.body if isinstance(node, (ast.FunctionDef, ast.ClassDef)) and node.name in lessons]
    if not found:
        return source
    lines = source.splitlines()
    for node in reversed(found):  # from the end, so that earlier line numbers stay valid
        first = min([node.lineno] + [decorator.lineno for decorator in node.decorator_list]) - 1
        lines[first:node.end_lineno] = [f'{node.name} = lesson("{lessons[node.name]}", "{node.name}")']
    # the stand-ins' import goes after the docstring and the __future__ import, before every definition
    header = [node for node in tree.body[:2] if isinstance(node, ast.Expr) or
              (isinstance(node, ast.ImportFrom) and node.module == "__future__")]
    after = header[-1].end_lineno if header else 0
    lines.insert(after, "from rl_course.lessons import lesson")
    return "\n".join(lines) + "\n"


def left_out(relative: Path) -> bool:
    """Whether the library file at ``relative`` stays out of the student edition: the instructor's folder."""
    return relative.parts[0] == "instructor" or "__pycache__" in relative.parts


def write_package(notebooks: list[Path], out: Path) -> Path:
    """Write the student edition's installable source tree to ``out``; return its package folder."""
    lessons = lesson_names(notebooks)
    if out.exists():
        shutil.rmtree(out)
    package = out / "rl_course"
    for path in sorted(LIBRARY.rglob("*")):
        relative = path.relative_to(LIBRARY)
        if path.is_dir() or left_out(relative):
            continue
        target = package / relative
        target.parent.mkdir(parents=True, exist_ok=True)
        if path.suffix == ".py" and relative.parts[0] != "checks":  # the checks define functions named as lessons
            target.write_text(without_solutions(path.read_text(encoding="utf-8"), lessons), encoding="utf-8")
        else:
            shutil.copyfile(path, target)
    (package / "checks" / _key.RECORDED_KEY.name).write_bytes(pickle.dumps(recorded_answers(notebooks)))
    pyproject = (LIBRARY.parent / "pyproject.toml").read_text(encoding="utf-8")
    # the course's tests stay behind: drop their table (up to the next table, or the end)
    pyproject = re.sub(r"\n\[tool\.pytest\.ini_options\]\n(?:(?!\n\[).)*", "", pyproject, flags=re.DOTALL)
    pyproject = re.sub(r"^# The pinned versions.*?\n^dependencies = \[.*?\]\n", pinned_dependencies(pyproject),
                       pyproject, count=1, flags=re.DOTALL | re.MULTILINE)
    (out / "pyproject.toml").write_text(pyproject.replace('"rl_course.pretrained" = ', '"rl_course.checks" = '
                                                          '["recorded_key.pkl"]\n"rl_course.pretrained" = '))
    (out / "README.md").write_text(README)
    return package


def build_wheel(package_source: Path, out: Path) -> Path:
    """Build the student edition's wheel from ``package_source`` (the folder :func:`write_package` wrote) into
    ``out``; return its path. The wheel declares the pinned packages: installing it is the whole install."""
    flags = ["--no-build-isolation"] if importlib.util.find_spec("setuptools") else []  # builds here, no download
    built = subprocess.run([sys.executable, "-m", "pip", "wheel", "--quiet", "--no-deps", *flags, "--wheel-dir",
                            str(out), str(package_source)], capture_output=True, text=True, check=False)
    if built.returncode != 0:
        raise RuntimeError(f"pip wheel of {package_source} failed:\n{built.stderr[-2000:]}")
    version = tomllib.loads((package_source / "pyproject.toml").read_text(encoding="utf-8"))["project"]["version"]
    return out / f"rl_course-{version}-py3-none-any.whl"


def pinned_dependencies(pyproject: str) -> str:
    """The student edition's ``dependencies``: the course's pins (environment.txt, down to its testing
    section), and the library's own requirements that no pin names, so that one ``pip install`` of the
    wheel sets up what the workbook needs."""
    pins = []
    for line in (LIBRARY.parent / "environment.txt").read_text(encoding="utf-8").splitlines():
        if line.startswith(TESTING_SECTION):
            break
        if line.strip() and not line.startswith(("#", "-")):
            pins.append(line.split("#")[0].strip())
    pinned = {re.split(r"[\[=<>!~ ]", pin)[0].lower() for pin in pins}
    own = tomllib.loads(pyproject)["project"]["dependencies"]
    names = pins + [requirement for requirement in own if re.split(r"[\[=<>!~ ]", requirement)[0].lower() not in pinned]
    return ("# The packages the workbook needs, pinned as the course's environment.txt pins them\n"
            f"dependencies = {json.dumps(names)}\n")


def without_hidden_tests(source: str) -> str:
    """A cell's source as the student edition shows it, as far as its checks go: its hidden tests removed."""
    lines, kept, hidden = source.splitlines(), [], False
    for line in lines:
        marker = line.strip()
        if marker == "### BEGIN HIDDEN TESTS":
            hidden = True
        elif marker == "### END HIDDEN TESTS":
            hidden = False
        elif not hidden:
            kept.append(line)
    return "\n".join(kept)


def visible_check_calls(notebook) -> list[tuple[str, list[str], dict]]:
    """``(check, argument names, keyword arguments)`` of every ``check.NAME(...)`` call the student edition shows."""
    calls = []
    for cell in notebook.cells:
        if cell.cell_type != "code" or "check." not in cell.source:
            continue
        shown = without_hidden_tests(cell.source)
        for node in ast.walk(ast.parse(shown)):
            if (isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute)
                    and isinstance(node.func.value, ast.Name) and node.func.value.id == "check"):
                names = [arg.id for arg in node.args if isinstance(arg, ast.Name)]
                calls.append((node.func.attr, names, {k.arg: ast.literal_eval(k.value) for k in node.keywords}))
    return calls


def recorded_answers(notebooks: list[Path]) -> dict:
    """Run every visible check call on the reference solutions; return the answers the checks asked for."""
    from rl_course import checks
    with _key.recording() as answers:
        for path in notebooks:
            for check, names, keywords in visible_check_calls(nbformat.read(path, as_version=4)):
                solutions = [reference(name) for name in names]
                if None in solutions:  # called on a notebook object, not on a lesson: it needs no answer
                    continue
                with contextlib.redirect_stdout(io.StringIO()):
                    getattr(checks, check)(*solutions, **keywords)
    return answers
