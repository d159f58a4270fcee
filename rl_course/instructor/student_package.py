"""The student edition of the library: ``rl_course`` without a solution, beside the workbook.

    python -m rl_course.instructor.release --out workbook   # writes workbook/package and the wheel beside it
    pip install workbook/rl_course-<version>-py3-none-any.whl   # what a student runs, in a fresh environment

Each lesson module (``rl_course/lessons/dqn_cartpole.py``: the functions and
classes that notebook 02's TODO cells define) is replaced whole by stand-ins,
``td_target = lesson("02_dqn_cartpole", "td_target")``, that run the student's own
definitions (``rl_course.lessons.lesson``); the rest of the library, which imports
the lessons by name, is copied as it is. The instructor's folder, ``rl_course/instructor`` (the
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
from rl_course.instructor import lesson_index
from rl_course.instructor.lesson_index import LIBRARY, edition_stamp, lesson_names, reference

TESTING_SECTION = "# Testing the course"  # environment.txt's pins from this line on are the instructor's, not students'
README = """# rl-course, student edition

The helper library of the course's workbook. It holds no solution: where a later
notebook builds on an earlier TODO, it runs your own definition from your copy of
that notebook in the workbook folder (see `rl_course/lessons.py`).
"""


def stand_in_module(path: Path, lessons: dict[str, str]) -> str:
    """A lesson module as the student edition holds it: its docstring, and a stand-in for each of its lessons
    that runs the student's own definition (:func:`rl_course.lessons.lesson`)."""
    names = lesson_index.module_definitions(path)
    strangers = [name for name in names if name not in lessons]
    if strangers:
        raise ValueError(f"{path.name} defines {strangers}, which no TODO cell defines: a lesson module holds its "
                         "notebook's lessons and nothing else")
    docstring = ast.get_docstring(ast.parse(path.read_text(encoding="utf-8"))) or ""
    lines = [f'"""{docstring}', "", "The student edition: each name runs your own definition, from your notebook.",
             '"""', "", "from rl_course.lessons import lesson", ""]
    lines += [f'{name} = lesson("{lessons[name]}", "{name}")' for name in names]
    return "\n".join(lines) + "\n"


RELEASE_FILE = "release.json"  # in the student package: the release it was built from


def release_stamp(notebooks: list[Path]) -> dict:
    """What the student edition was released from: the course's commit (where it is a git checkout) and the
    edition stamp of each notebook, as the release writes them into the student notebooks."""
    done = subprocess.run(["git", "-C", str(LIBRARY.parent), "rev-parse", "--short", "HEAD"], capture_output=True,
                          text=True, check=False)
    return {"commit": done.stdout.strip() if done.returncode == 0 else None,
            "editions": {path.name: edition_stamp(nbformat.read(path, as_version=4)) for path in notebooks}}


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
        if relative.parent.name == "lessons" and path.suffix == ".py" and path.name != "__init__.py":
            target.write_text(stand_in_module(path, lessons), encoding="utf-8")
        else:
            shutil.copyfile(path, target)
    (package / "checks" / _key.RECORDED_KEY.name).write_bytes(pickle.dumps(recorded_answers(notebooks)))
    (package / RELEASE_FILE).write_text(json.dumps(release_stamp(notebooks), indent=1) + "\n", encoding="utf-8")
    pyproject = (LIBRARY.parent / "pyproject.toml").read_text(encoding="utf-8")
    # the course's tests stay behind: drop their table (up to the next table, or the end)
    pyproject = re.sub(r"\n\[tool\.pytest\.ini_options\]\n(?:(?!\n\[).)*", "", pyproject, flags=re.DOTALL)
    pyproject = re.sub(r"^# The pinned versions.*?\n^dependencies = \[.*?\]\n", pinned_dependencies(pyproject),
                       pyproject, count=1, flags=re.DOTALL | re.MULTILINE)
    package_data = f'"rl_course" = ["{RELEASE_FILE}"]\n"rl_course.checks" = ["recorded_key.pkl"]\n'
    (out / "pyproject.toml").write_text(pyproject.replace('"rl_course.pretrained" = ',
                                                          package_data + '"rl_course.pretrained" = '))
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


def project_name(requirement: str) -> str:
    """The package a requirement names, as pip compares them: ``"gymnasium[atari]==1.2.2"`` -> ``"gymnasium"``."""
    return re.split(r"[\[=<>!~ ]", requirement)[0].lower()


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
    pinned = {project_name(pin) for pin in pins}
    own = tomllib.loads(pyproject)["project"]["dependencies"]
    names = pins + [requirement for requirement in own if project_name(requirement) not in pinned]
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
