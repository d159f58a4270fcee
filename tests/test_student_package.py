"""The library's student edition: no solution in it, checks that answer from recorded values, and
later lessons that run the student's own earlier solutions (whole notebooks run on it, in order, in
tests/test_student_install.py)."""

import json
import os
import subprocess
import sys
import textwrap

import nbformat
import pytest

from rl_course.instructor import lesson_index, release, student_package
from tests.conftest import NOTEBOOKS, WORKBOOK, read
from tests.test_workbook import restore


@pytest.fixture(scope="module")
def package(tmp_path_factory):
    return student_package.write_package(NOTEBOOKS, tmp_path_factory.mktemp("student") / "package")


@pytest.fixture(scope="module")
def solved_workbook(tmp_path_factory):
    """A workbook folder whose notebooks have every TODO solved (the instructor's solutions put back)."""
    folder = tmp_path_factory.mktemp("solved")
    for path in NOTEBOOKS:
        nbformat.write(restore(read(WORKBOOK / path.name), read(path)), folder / path.name)
    return folder


def run_in_student_edition(package, workbook, code: str) -> subprocess.CompletedProcess:
    """Run ``code`` in a fresh Python that imports the student edition, in the workbook folder."""
    environment = {**os.environ, "PYTHONPATH": str(package.parent), "RL_COURSE_BUDGET": "quick"}
    return subprocess.run([sys.executable, "-c", textwrap.dedent(code)], cwd=workbook, env=environment,
                          capture_output=True, text=True, timeout=600, check=False)


def test_the_instructors_tools_are_left_out(package):
    assert not (package / "instructor").exists()  # the grader, release, benchmarks, training, the answer key
    assert (package / "checks" / "recorded_key.pkl").exists() and (package / "lessons" / "__init__.py").exists()


def test_each_lesson_module_of_the_student_edition_is_its_stand_ins(package):
    lessons = lesson_index.lesson_names(NOTEBOOKS)
    for path in NOTEBOOKS:
        module = package / "lessons" / lesson_index.lesson_file(path.stem).name
        code = [line for line in module.read_text(encoding="utf-8").split('"""', 2)[2].splitlines() if line.strip()]
        assert code[0] == "from rl_course.lessons import lesson"
        assert sorted(code[1:]) == sorted(f'{name} = lesson("{path.stem}", "{name}")'
                                          for name, stem in lessons.items() if stem == path.stem)


def solution_regions(notebook):
    """The code lines of each solution region (comments and blank lines left out)."""
    for cell in notebook.cells:
        lines = cell.source.splitlines()
        for first, last in release.regions(cell.source, "SOLUTION", "notebook") if cell.cell_type == "code" else []:
            yield [line.strip() for line in lines[first + 1:last] if line.strip() and not line.strip().startswith("#")]


def test_no_file_of_the_package_holds_a_solution(package):
    """No module repeats most of a TODO's solution (a loop's ``for episode in range(n)`` alone is no leak)."""
    files = {path: {line.strip() for line in path.read_text(encoding="utf-8").splitlines()}
             for path in package.rglob("*.py")}
    leaks = []
    for path in NOTEBOOKS:
        notebook = read(path)
        given = {line.strip() for index, cell in enumerate(notebook.cells) if cell.cell_type == "code"
                 for line in release.student_source(cell.source, f"cell {index}").splitlines()}
        for region in solution_regions(notebook):
            solution = set(region) - given
            for file, lines in files.items():
                if len(solution) >= 2 and len(solution & lines) > len(solution) / 2:
                    leaks.append(f"{file.relative_to(package)} holds {len(solution & lines)} of the "
                                 f"{len(solution)} lines of a solution in {path.name}: {sorted(solution & lines)[:4]}")
    assert not leaks, "\n".join(leaks)


def test_every_visible_check_passes_the_solutions_on_recorded_answers_alone(package, solved_workbook):
    calls = [(path.stem, check, names, keywords) for path in NOTEBOOKS
             for check, names, keywords in student_package.visible_check_calls(read(path))
             if all(lesson_index.reference(name) is not None for name in names)]
    done = run_in_student_edition(package, solved_workbook, f"""
        import importlib, json
        import rl_course
        from rl_course import check, lessons
        assert rl_course.__file__.startswith({str(package)!r}), rl_course.__file__
        from pathlib import Path
        from rl_course.checks import _key
        assert not _key.KEY_FOLDER.exists(), "the student edition has the answer key"
        assert not (Path(rl_course.__file__).parent / "instructor").exists()
        for notebook, name, names, keywords in json.loads({json.dumps(calls)!r}):
            getattr(check, name)(*[lessons.your_definition(notebook, n) for n in names], **keywords)
        """)
    assert done.returncode == 0, done.stderr[-3000:]
    assert done.stdout.count("✔") == len(calls) > 20


def test_later_lessons_run_the_students_own_earlier_solutions(package, solved_workbook, tmp_path):
    code = """
        import gymnasium as gym
        import torch
        from rl_course import dqn
        from rl_course.lessons import qlearning
        h = {"hidden": [16], "lr": 1e-3, "batch_size": 8, "buffer_size": 500, "gamma": 0.99,
             "target_update_every": 50, "epsilon_start": 1.0, "epsilon_end": 0.1, "decay_fraction": 0.5,
             "double": True, "max_grad_norm": 10.0}
        agent = dqn.build_dqn_agent(gym.make("CartPole-v1"), h, total_steps=300, seed=0)
        agent.train(300, warmup_steps=100, progress=False)
        print("losses", len(agent.metrics.history["loss"]), "epsilon", qlearning.linear_epsilon(5, 10, 1.0, 0.0, 1.0))
        """
    done = run_in_student_edition(package, solved_workbook, code)
    assert done.returncode == 0, done.stderr[-3000:]
    assert done.stdout.split() == ["losses", "2", "epsilon", "0.5"]
    for path in NOTEBOOKS[:2]:  # the workbook as released: the TODOs still raise
        nbformat.write(read(WORKBOOK / path.name), tmp_path / path.name)
    unsolved = run_in_student_edition(package, tmp_path, code)
    assert unsolved.returncode != 0
    assert unsolved.stderr.strip().splitlines()[-1].endswith(  # one line naming the notebook and the TODO to finish
        "linear_epsilon is still a TODO in 01_qlearning.ipynb: finish it there, save that notebook, and run this "
        "cell again")
    (tmp_path / "elsewhere").mkdir()  # a folder without the workbook's notebooks
    elsewhere = run_in_student_edition(package, tmp_path / "elsewhere", code)
    assert "which is not in" in elsewhere.stderr and "open the notebooks from the workbook folder" in elsewhere.stderr


def test_the_wheel_students_install_carries_the_recorded_answers_and_no_instructor_tool(package, tmp_path):
    import zipfile

    built = subprocess.run([sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", "--no-build-isolation",
                            "-w", str(tmp_path), str(package.parent)], capture_output=True, text=True, timeout=300)
    assert built.returncode == 0, built.stderr
    (wheel,) = tmp_path.glob("rl_course-*.whl")
    names = zipfile.ZipFile(wheel).namelist()
    assert "rl_course/checks/recorded_key.pkl" in names and "rl_course/lessons/__init__.py" in names
    assert not [name for name in names if name.startswith("rl_course/instructor/")]


def test_the_wheel_pins_every_package_it_declares():
    import tomllib

    from rl_course.instructor.student_package import LIBRARY, pinned_dependencies
    declared = tomllib.loads(pinned_dependencies((LIBRARY.parent / "pyproject.toml").read_text()))["dependencies"]
    assert [requirement for requirement in declared if "==" not in requirement] == []
