"""The student edition: solutions out, hidden tests out, clear errors for broken markers."""

import subprocess
import sys

import nbformat
import pytest
from nbformat.v4 import new_code_cell, new_markdown_cell, new_notebook

from rl_course.instructor import release
from tests.conftest import ROOT, WORKBOOK, read

SOURCE = """def td_target(rewards, next_q, dones, gamma):
    ### BEGIN SOLUTION
    # TODO: r + gamma * max Q(s', .) unless done
    return rewards + gamma * (1 - dones) * next_q.max(axis=1)
    ### END SOLUTION"""


def test_a_solution_becomes_its_hint_and_a_stub():
    assert release.student_source(SOURCE, "nb, cell 0") == (
        "def td_target(rewards, next_q, dones, gamma):\n"
        "    # TODO: r + gamma * max Q(s', .) unless done\n"
        "    raise NotImplementedError")


def test_a_hint_over_several_lines_is_kept_whole_and_the_solution_s_comments_are_not():
    source = ("def update(self):\n    ### BEGIN SOLUTION\n"
              "    # TODO: smooth the next actions; the target with the second\n"
              "    #       critic; then the actor step, and return the losses\n"
              "    next_actions = self.smoothed()\n"
              "    # the delayed policy update\n"
              "    return {}\n    ### END SOLUTION")
    assert release.student_source(source, "nb, cell 0") == (
        "def update(self):\n"
        "    # TODO: smooth the next actions; the target with the second\n"
        "    #       critic; then the actor step, and return the losses\n"
        "    raise NotImplementedError")


def test_a_solution_without_hint_gets_a_generic_one():
    source = "x = 1\n### BEGIN SOLUTION\ny = 2\n### END SOLUTION\nprint(y)"
    assert release.student_source(source, "nb") == "x = 1\n# TODO: your code here\nraise NotImplementedError\nprint(y)"


def test_hidden_tests_are_removed_and_visible_code_kept():
    source = "check.f(f)\n### BEGIN HIDDEN TESTS\ncheck.f(f, seed=7)\n### END HIDDEN TESTS\nprint('done')"
    assert release.student_source(source, "nb") == "check.f(f)\nprint('done')"


def test_a_model_answer_becomes_a_line_for_the_students_own_and_the_question_stays():
    notebook = new_notebook(cells=[new_markdown_cell(
        "1. Why does SARSA keep away from the cliff?\n<!-- BEGIN ANSWER -->\n**Answer.** It values its own "
        "exploration.\n<!-- END ANSWER -->\n2. And with epsilon 0?"), new_code_cell("x = 1")])
    released = release.student_notebook(notebook, "lesson.ipynb").cells[0].source
    assert released == f"1. Why does SARSA keep away from the cliff?\n{release.ANSWER_STUB}\n2. And with epsilon 0?"
    with pytest.raises(release.ReleaseError, match=r"lesson.ipynb, cell 0: '<!-- BEGIN ANSWER -->' at line 1"):
        release.student_notebook(new_notebook(cells=[new_markdown_cell("<!-- BEGIN ANSWER -->\nIt is.")]),
                                 "lesson.ipynb")


def test_no_model_answer_reaches_the_workbook():
    for notebook in sorted((ROOT / "notebooks").glob("*.ipynb")):
        edition = release.student_notebook(read(notebook), notebook.name)
        assert not [cell for cell in edition.cells if "BEGIN ANSWER" in cell.source or "**Answer.**" in cell.source]


@pytest.mark.parametrize("source, message", [
    ("### BEGIN SOLUTION\nx = 1", "'### BEGIN SOLUTION' at line 1 has no matching '### END SOLUTION'"),
    ("x = 1\n### END SOLUTION", "line 2 has '### END SOLUTION' with no '### BEGIN SOLUTION' before it"),
    ("### BEGIN SOLUTION\n### BEGIN SOLUTION\n### END SOLUTION", "line 2 opens '### BEGIN SOLUTION' inside"),
    ("### BEGIN HIDDEN TESTS\ncheck()", "'### BEGIN HIDDEN TESTS' at line 1 has no matching"),
])
def test_unbalanced_markers_name_notebook_cell_and_line(source, message):
    with pytest.raises(release.ReleaseError, match=r"lesson.ipynb, cell 3") as error:
        release.student_source(source, "lesson.ipynb, cell 3")
    assert message in str(error.value)


def make_notebook():
    before = new_code_cell("import numpy as np", outputs=[nbformat.v4.new_output("stream", text="setup\n")])
    todo = new_code_cell(SOURCE, outputs=[nbformat.v4.new_output("stream", text="solution output\n")])
    after = new_code_cell("print(1)", outputs=[nbformat.v4.new_output("stream", text="1\n")])
    return new_notebook(cells=[new_markdown_cell("# Title"), before, todo, after], metadata={"widgets": {"state": {}}})


def test_outputs_are_cleared_from_the_first_todo_on():
    edition = release.student_notebook(make_notebook(), "nb")
    assert edition.cells[1].outputs  # setup output before the first TODO is kept
    assert edition.cells[2].outputs == [] and edition.cells[3].outputs == []
    assert "widgets" not in edition.metadata
    assert "BEGIN SOLUTION" not in nbformat.writes(edition)


def test_release_checks_every_notebook_before_writing_any(tmp_path):
    source = tmp_path / "source"
    source.mkdir()
    nbformat.write(make_notebook(), source / "a.ipynb")
    broken = make_notebook()
    broken.cells[2].source = "### BEGIN SOLUTION\nx = 1"
    nbformat.write(broken, source / "b.ipynb")
    with pytest.raises(release.ReleaseError, match=r"b.ipynb, cell 2"):
        release.release(source, tmp_path / "out")
    assert not (tmp_path / "out").exists()


def test_command_line_writes_the_edition_and_reports_bad_input(tmp_path):
    done = subprocess.run([sys.executable, "-m", "rl_course.instructor.release", "--out", str(tmp_path / "out")],
                          capture_output=True, text=True, cwd=ROOT)
    assert done.returncode == 0, done.stderr
    written = sorted(p.name for p in (tmp_path / "out").glob("*.ipynb"))
    assert (tmp_path / "out" / "package" / "rl_course" / "lessons" / "__init__.py").exists()  # the student library
    assert (tmp_path / "out" / "rl_course-0.1.0-py3-none-any.whl").exists()  # and its wheel
    assert written == sorted(p.name for p in (ROOT / "notebooks").glob("*.ipynb"))
    empty = subprocess.run([sys.executable, "-m", "rl_course.instructor.release", "--out", str(tmp_path / "x"),
                            "--source", str(tmp_path)], capture_output=True, text=True)
    assert empty.returncode == 2 and "no notebooks in" in empty.stderr


def test_instructor_notebooks_have_balanced_markers(instructor_notebook):
    notebook = read(instructor_notebook)
    for index, cell in enumerate(notebook.cells):
        for kind in release.MARKERS:
            release.regions(cell.source, kind, f"{instructor_notebook.name}, cell {index}")


def test_each_student_notebook_carries_the_stamp_of_the_release_it_comes_from():
    from rl_course.instructor.lesson_index import edition_stamp
    for path in sorted((ROOT / "notebooks").glob("*.ipynb")):
        stamp = read(WORKBOOK / path.name).metadata["rl_course"]
        assert stamp == {"notebook": path.name, "edition": edition_stamp(read(path))}, path.name
