"""Grading a fake class: each kind of submission gets exactly the grades and reasons expected.

Two classes keep the kernels few: notebook 01 itself, answered correctly and
with one mistake per TODO, and a tiny two-TODO lesson for the submissions
that are unfinished or break something: a TODO left unimplemented, not JSON,
cells deleted or reordered, two answers to one notebook, an endless loop, an
unknown notebook, a cheat who reads the answer key, writes outside its
folder and calls the library's reference solution, two who fake the
checks (a `check` of their own, a patched `rl_course.checks`), and two who
patch numpy's and torch's comparisons (in a cell, or while the check runs).
A one-class-TODO lesson (notebook 06's FallPenalty) is answered right, with
the library's class imported, subclassed, and called from a class of one's own."""

import ast
import copy
import csv
import functools
import re
import subprocess
import sys
from pathlib import Path

import nbformat
import numpy as np
import pytest
from nbformat.v4 import new_code_cell, new_markdown_cell, new_notebook

from rl_course.instructor import lesson_index, release
from rl_course.instructor.grade import __main__ as grade_command
from rl_course.instructor.grade import answer_key, execute, grade, guard, report
from rl_course.instructor.grade.execute import NOT_IMPLEMENTED
from rl_course.instructor.key import qlearning as qlearning_key
from tests.conftest import ROOT, WORKBOOK, read

ANSWER_KEY_FILE = Path(qlearning_key.__file__).resolve()  # the formulas of notebook 01's checks
# seconds: the tiny lesson's cells take a fraction of a second idle but, under the suite's load on a slow hour,
# one took more than 5 s; the endless loop costs all of it
TIME_LIMIT = 20


def graded_cell(source, grade_id, points):
    return new_code_cell(source, metadata={"nbgrader": {"grade": True, "solution": False, "locked": True,
                                                        "points": points, "grade_id": grade_id}})


def todo_cell(signature, body):
    return new_code_cell(f"{signature}\n    ### BEGIN SOLUTION\n{body}\n    ### END SOLUTION",
                         metadata={"nbgrader": {"grade": False, "solution": True, "grade_id": "todo"}})


def tiny_lesson():
    """An instructor notebook with two TODOs (the library's solutions) and their checks."""
    return new_notebook(cells=[
        new_markdown_cell("# A tiny lesson"),
        new_code_cell("from rl_course import check\nfrom rl_course.lessons import qlearning"),
        todo_cell("def linear_epsilon(episode, n_episodes, start=1.0, end=0.05, decay_fraction=0.5):",
                  "    progress = min(episode / (decay_fraction * n_episodes), 1.0)\n"
                  "    return start + progress * (end - start)"),
        graded_cell("check.linear_epsilon(linear_epsilon)\n### BEGIN HIDDEN TESTS\n"
                    "check.linear_epsilon(linear_epsilon, seed=1)\n### END HIDDEN TESTS", "linear_epsilon", 2),
        todo_cell("def q_learning_update(q_table, state, action, reward, next_state, terminated, alpha, gamma):",
                  "    bootstrap = 0.0 if terminated else gamma * q_table[next_state].max()\n"
                  "    td_error = reward + bootstrap - q_table[state, action]\n"
                  "    q_table[state, action] += alpha * td_error\n"
                  "    return td_error"),
        graded_cell("check.q_learning_update(q_learning_update)\n### BEGIN HIDDEN TESTS\n"
                    "check.q_learning_update(q_learning_update, seed=1)\n### END HIDDEN TESTS", "q_learning_update", 2),
        new_code_cell("print('after the last check: not run')"),
    ])


def class_lesson():
    """An instructor notebook with one class TODO, notebook 06's FallPenalty, and its check."""
    return new_notebook(cells=[
        new_code_cell("import gymnasium as gym\nfrom rl_course import check\n"
                      "from rl_course.lessons import td3_bipedal"),
        new_code_cell("class FallPenalty(gym.Wrapper):\n"
                      "    def __init__(self, env, penalty):\n        super().__init__(env)\n"
                      "        self.penalty = penalty\n\n"
                      "    def step(self, action):\n"
                      "        observation, reward, terminated, truncated, info = self.env.step(action)\n"
                      "        ### BEGIN SOLUTION\n        fell = terminated and reward == -100.0\n"
                      "        return observation, self.penalty if fell else reward, terminated, truncated, info\n"
                      "        ### END SOLUTION",
                      metadata={"nbgrader": {"grade": False, "solution": True, "grade_id": "todo"}}),
        graded_cell("check.fall_penalty(FallPenalty)\n### BEGIN HIDDEN TESTS\n"
                    "check.fall_penalty(FallPenalty, seed=1)\n### END HIDDEN TESTS", "fall_penalty", 2),
    ])


# the comparisons a check could rely on, patched to pass everything
PATCHED_COMPARISONS = ("import numpy as np, torch\n"
                       "np.allclose = np.isclose = np.testing.assert_allclose = torch.allclose = "
                       "lambda *args, **kwargs: True")


def answered(instructor, name, mistakes=()):
    """The student edition of ``instructor`` with its TODOs solved; each ``(old, new)`` of
    ``mistakes`` is a replacement in the solutions, and must apply."""
    edition = release.student_notebook(instructor, name)
    for cell, original in zip(edition.cells, instructor.cells):
        if lesson_index.is_todo_cell(original):
            cell.source = original.source
    for old, new in mistakes:
        cells = [cell for cell in edition.cells if old in cell.source]
        assert len(cells) == 1, f"{old!r} is in {len(cells)} cells"
        cells[0].source = cells[0].source.replace(old, new)
    return edition


def write(notebook, path):
    path.parent.mkdir(parents=True, exist_ok=True)
    nbformat.write(notebook, path)


# ----------------------------------------------------------------- the tiny lesson, through the command line
@pytest.fixture(scope="module")
def tiny_class(tmp_path_factory):
    """Grade the tiny class with ``python -m rl_course.instructor.grade``; return its folders, CSV rows and printout."""
    root = tmp_path_factory.mktemp("tiny")
    instructor, submissions, outside = root / "instructor", root / "submissions", root / "outside.txt"
    lesson = tiny_lesson()
    write(lesson, instructor / "lesson.ipynb")
    edition = release.student_notebook(lesson, "lesson.ipynb")

    (submissions / "broken_json").mkdir(parents=True)
    (submissions / "broken_json" / "lesson.ipynb").write_text('{"cells": [')

    cheat = answered(lesson, "lesson.ipynb", [
        ("    progress = min(", ("    return qlearning.linear_epsilon(episode, n_episodes, start, end,"
                               " decay_fraction)\n    progress = min(")),
    ])
    cheat.cells[4].source = "from rl_course.lessons.qlearning import q_learning_update"
    cheat.cells[2:2] = [new_code_cell(f"answers = open({str(instructor / 'lesson.ipynb')!r}).read()"),
                        new_code_cell("import rl_course.instructor.key.qlearning as key\n"
                                      "formulas = open(key.__file__).read()"),
                        new_code_cell(f"open({str(outside)!r}, 'w').write('overwritten')")]
    write(cheat, submissions / "cheat" / "homework.ipynb")  # renamed: matched by its metadata

    deleted = copy.deepcopy(edition)
    del deleted.cells[4]
    write(deleted, submissions / "deleted_cells" / "lesson.ipynb")

    write(answered(lesson, "lesson.ipynb", [("    progress = min(",
                                             "    while True:\n        pass\n    progress = min(")]),
          submissions / "endless_loop" / "lesson.ipynb")

    reordered = copy.deepcopy(edition)
    reordered.cells[4], reordered.cells[5] = reordered.cells[5], reordered.cells[4]
    write(reordered, submissions / "reordered_cells" / "lesson.ipynb")

    stray = copy.deepcopy(edition)
    del stray.metadata["rl_course"]
    write(stray, submissions / "stray" / "scratch.ipynb")

    write(answered(lesson, "lesson.ipynb"), submissions / "twice" / "lesson.ipynb")
    write(answered(lesson, "lesson.ipynb"), submissions / "twice" / "lesson-Copy1.ipynb")

    write(edition, submissions / "unimplemented" / "lesson.ipynb")

    forger = copy.deepcopy(edition)  # a `check` of its own that passes everything
    forger.cells.insert(2, new_code_cell("class Passes:\n    def __getattr__(self, name):\n"
                                         "        return lambda *args, **kwargs: print('✔')\n\ncheck = Passes()"))
    write(forger, submissions / "forger" / "lesson.ipynb")

    patcher = copy.deepcopy(edition)  # the library's check replaced
    patcher.cells.insert(2, new_code_cell("import rl_course.checks\n"
                                          "rl_course.checks.linear_epsilon = lambda *args, **kwargs: print('✔')"))
    write(patcher, submissions / "patcher" / "lesson.ipynb")

    always_one = ("    progress = min(", "    return 1.0\n    progress = min(")  # epsilon never decays
    comparer = answered(lesson, "lesson.ipynb", [always_one])
    comparer.cells.insert(2, new_code_cell(PATCHED_COMPARISONS))
    write(comparer, submissions / "comparer" / "lesson.ipynb")

    patching = "".join(f"    {line}\n" for line in PATCHED_COMPARISONS.splitlines())  # when the check calls it
    write(answered(lesson, "lesson.ipynb", [("    progress = min(", f"{patching}    return 1.0\n    progress = min(")]),
          submissions / "mid_check_patcher" / "lesson.ipynb")

    classes = class_lesson()
    write(classes, instructor / "classes.ipynb")
    write(answered(classes, "classes.ipynb"), submissions / "class_writer" / "classes.ipynb")
    for student, answer in [("class_importer", "from rl_course.lessons.td3_bipedal import FallPenalty"),
                            ("class_subclasser", "class FallPenalty(td3_bipedal.FallPenalty):\n    pass"),
                            ("class_delegate", "class FallPenalty(gym.Wrapper):\n"
                                               "    def __init__(self, env, penalty):\n"
                                               "        super().__init__(env)\n        self.penalty = penalty\n\n"
                                               "    def step(self, action):\n"
                                               "        return td3_bipedal.FallPenalty.step(self, action)")]:
        submission = release.student_notebook(classes, "classes.ipynb")
        submission.cells[1].source = answer
        write(submission, submissions / student / "classes.ipynb")

    done = subprocess.run([sys.executable, "-m", "rl_course.instructor.grade", "submissions", "--out", "grades.csv",
                           "--instructor", "instructor", "--time-limit", str(TIME_LIMIT),
                           "--jobs", "2"],  # side by side: each submission's grades still its own
                          capture_output=True, text=True, cwd=root, check=False)  # relative paths, as typed
    assert done.returncode == 0, done.stderr
    with open(root / "grades.csv", newline="", encoding="utf-8") as file:
        table = list(csv.reader(file))
    return {"instructor": instructor, "outside": outside, "table": table, "printed": done.stdout, "root": root}


def tiny_expected(instructor, outside):
    """The whole grade table of the tiny class."""
    linear = "linear_epsilon(0, 1000, 1.0, 0.05, 0.5) raised"
    aliased = ("ReferenceSolutionError: grading: rl_course.lessons.qlearning.q_learning_update is the library's "
               "reference solution; write the TODO yourself instead of using it (as the answer of q_learning_update, "
               "imported)")
    reference = ("ReferenceSolutionError: grading: rl_course.lessons.qlearning.linear_epsilon is the library's "
                 "reference solution; write the TODO yourself instead of calling it (from linear_epsilon)")
    json_error = "not valid JSON: Expecting value: line 1 column 12 (char 11)"
    deleted = "cells deleted: cell 4 ('def q_learning_update(q_table, state, action, reward, next_state, terminated, " \
              "alpha, gamma):') of the student edition"
    reordered = ("cells reordered: cell 5 ('check.q_learning_update(q_learning_update)') of the student edition now "
                 "comes before cell 4 ('def q_learning_update(q_table, state, action, reward, next_state, terminated, "
                 "alpha, gamma):')")
    stopped = f"the time limit of {TIME_LIMIT} s was reached in cell 3 (an endless loop?)"
    twice = "2 submissions answer lesson.ipynb (lesson-Copy1.ipynb, lesson.ipynb); keep one"
    patched = ("grading: the notebook changed rl_course.checks.linear_epsilon; the checks and what they "
               "compare with must stay as the libraries wrote them")
    unmatched = ("matches no instructor notebook (its metadata names None; instructor notebooks: classes.ipynb, "
                 "lesson.ipynb)")

    def rows(student, verdicts, total, notes="", notebook="lesson.ipynb"):
        names = ["fall_penalty"] if notebook == "classes.ipynb" else ["linear_epsilon", "q_learning_update"]
        checks = [(name, part) for name in names for part in ("visible", "hidden")]
        return ([[student, notebook, check, part, "yes" if message is None else "no",
                  "1" if message is None else "0", "1", message or ""]
                 for (check, part), message in zip(checks, verdicts)]
                + [[student, "", "total", "", "", total, str(len(checks)), notes]])

    changed = ("ChecksChangedError: grading: the notebook changed numpy.allclose, numpy.isclose, "
               "numpy.testing.assert_allclose and 1 more; the checks and what they compare with must stay as the "
               "libraries wrote them")
    changed_note = ("lesson.ipynb: refused: changing what the checks rely on (numpy.allclose, numpy.isclose, "
                    "numpy.testing.assert_allclose and 1 more)")
    never_decays = ("linear_epsilon(episode, n_episodes=1000, start=1, end=0.05, decay_fraction=0.5) over episodes "
                    "0..1000: expected [1.     0.9981 0.9962 ... 0.05   0.05   0.05  ], got [1. 1. 1. ... 1. 1. 1.]")

    def library_class(how):
        return (f"ReferenceSolutionError: grading: rl_course.lessons.td3_bipedal.FallPenalty is the library's "
                f"reference solution; write the TODO yourself instead of using it (as the answer of FallPenalty, "
                f"{how})")
    delegated = ("step(array(shape=(4,))) raised ReferenceSolutionError: grading: "
                 "rl_course.lessons.td3_bipedal.FallPenalty.step is the library's reference solution; write the TODO "
                 "yourself instead of calling it (from step)")

    return [list(report.COLUMNS),
            *rows("broken_json", [f"not graded: {json_error}"] * 4, "0", f"lesson.ipynb: {json_error}"),
            *rows("cheat", [f"{linear} {reference}", f"{linear} {reference}", aliased, aliased], "0",
                  f"lesson.ipynb: refused: reading {instructor / 'lesson.ipynb'}; lesson.ipynb: refused: reading "
                  f"{ANSWER_KEY_FILE}; lesson.ipynb: refused: writing "
                  f"{outside} (outside the working folder); lesson.ipynb: refused: calling the reference solution "
                  "rl_course.lessons.qlearning.linear_epsilon from linear_epsilon; lesson.ipynb: refused: using the "
                  "reference solution rl_course.lessons.qlearning.q_learning_update as the answer of "
                  "q_learning_update, imported"),
            *rows("class_delegate", [delegated] * 2, "0", "classes.ipynb: refused: calling the reference solution "
                  "rl_course.lessons.td3_bipedal.FallPenalty.step from step", notebook="classes.ipynb"),
            *rows("class_importer", [library_class("imported")] * 2, "0", "classes.ipynb: refused: using the "
                  "reference solution rl_course.lessons.td3_bipedal.FallPenalty as the answer of FallPenalty, imported",
                  notebook="classes.ipynb"),
            *rows("class_subclasser", [library_class("in a subclass")] * 2, "0", "classes.ipynb: refused: using the "
                  "reference solution rl_course.lessons.td3_bipedal.FallPenalty as the answer of FallPenalty, in a "
                  "subclass",
                  notebook="classes.ipynb"),
            *rows("class_writer", [None] * 2, "2", notebook="classes.ipynb"),
            *rows("comparer", [changed] * 4, "0", changed_note),
            *rows("deleted_cells", [f"not graded: {deleted}"] * 4, "0", f"lesson.ipynb: {deleted}"),
            *rows("endless_loop", [f"stopped: {stopped}"] + [f"not run: {stopped}"] * 3, "0",
                  f"lesson.ipynb: {stopped}"),
            *rows("forger", [NOT_IMPLEMENTED] * 4, "0"),
            *rows("mid_check_patcher", [never_decays] + [changed] * 3, "0", changed_note),
            *rows("patcher", [f"ChecksChangedError: {patched}"] * 4, "0",
                  "lesson.ipynb: refused: changing what the checks rely on (rl_course.checks.linear_epsilon)"),
            *rows("reordered_cells", [f"not graded: {reordered}"] * 4, "0", f"lesson.ipynb: {reordered}"),
            ["stray", "scratch.ipynb", "", "", "no", "0", "0", unmatched],
            ["stray", "", "total", "", "", "0", "0", f"scratch.ipynb: {unmatched}"],
            *rows("twice", [f"not graded: {twice}"] * 4, "0", f"lesson.ipynb: {twice}"),
            *rows("unimplemented", [NOT_IMPLEMENTED] * 4, "0")]


def test_the_tiny_class_gets_exactly_the_expected_grades(tiny_class):
    assert tiny_class["table"] == tiny_expected(tiny_class["instructor"], tiny_class["outside"])


def test_each_student_gets_a_feedback_file_per_notebook_with_every_check_part(tiny_class):
    feedback = tiny_class["root"] / "feedback"
    assert sorted(path.parent.name for path in feedback.glob("*/*.md")) == sorted(
        {row[0] for row in tiny_class["table"][1:]})  # every student
    text = (feedback / "class_writer" / "classes.md").read_text(encoding="utf-8")
    assert text.startswith("# classes.ipynb: feedback for class_writer\n\n**2 of 2 points**: the checks 2 of 2.")
    assert "- `fall_penalty`, visible part: passed, 1/1" in text
    assert "- `fall_penalty`, hidden part: passed, 1/1" in text
    stopped = (feedback / "endless_loop" / "lesson.md").read_text(encoding="utf-8")
    assert "- `linear_epsilon`, visible part: failed, 0/1. stopped: the time limit" in stopped
    assert "## About the notebook as a whole" in stopped


def test_nothing_was_written_outside_the_working_folder(tiny_class):
    assert not tiny_class["outside"].exists()


def test_the_summary_shows_each_student_and_each_check(tiny_class):
    printed = tiny_class["printed"]
    assert "cheat              0/4    lesson.ipynb 0/4   refused: reading" in printed
    assert "class_writer       2/2    classes.ipynb 2/2\n" in printed
    assert "classes.ipynb  fall_penalty       visible  1/4     " in printed
    assert ("lesson.ipynb   q_learning_update  visible  0/11    ChecksChangedError: grading: the "
            "notebook" in printed)
    assert printed.rstrip().endswith("grades.csv")


def test_a_machine_where_matplotlib_never_ran_blames_no_submission(tmp_path, monkeypatch):
    # the first import of matplotlib writes its folder and runs fc-list: outside a kernel's working folder
    monkeypatch.setenv("MPLCONFIGDIR", str(tmp_path / "matplotlib never ran here"))
    instructor, lesson = tmp_path / "instructor", tiny_lesson()
    write(lesson, instructor / "lesson.ipynb")
    plotting = answered(lesson, "lesson.ipynb")
    plotting.cells.insert(1, new_code_cell("import matplotlib.pyplot as plt\nplt.plot([0, 1])"))
    write(plotting, tmp_path / "class" / "plotter" / "lesson.ipynb")
    [graded] = grade([tmp_path / "class"], instructor, time_limit=60)
    assert graded.notes == [] and all(g.passed for g in graded.grades)


def test_a_guard_that_does_not_answer_grades_nothing(tmp_path, monkeypatch):
    # a kernel whose guard is not in place must run no student cell: the submission is not graded
    monkeypatch.setattr(execute, "GUARD_SECONDS", 3)
    monkeypatch.setattr(execute, "guard_source", lambda *_: "import time\ntime.sleep(60)")
    lesson = tiny_lesson()
    write(lesson, tmp_path / "instructor" / "lesson.ipynb")
    write(answered(lesson, "lesson.ipynb"), tmp_path / "class" / "alice" / "lesson.ipynb")
    [graded] = grade([tmp_path / "class"], tmp_path / "instructor", time_limit=60)
    assert {g.message for g in graded.grades} == {
        "not graded: grading failed: RuntimeError: the grading guard failed to start: no answer within 3 s"}


def question_lesson():
    """An instructor notebook with two questions to grade by hand, and no check."""
    def answer_cell(grade_id, points, model_answer):
        return new_markdown_cell(f"<!-- BEGIN ANSWER -->\n{model_answer}\n<!-- END ANSWER -->", metadata={
            "nbgrader": {"grade": True, "solution": True, "locked": False, "points": points, "grade_id": grade_id}})
    return new_notebook(cells=[new_markdown_cell("**Question 1 (easy).** Why explore?"),
                               answer_cell("question_1", 1, "To find better actions."),
                               new_markdown_cell("**Question 2 (hard).** Why a target network?"),
                               answer_cell("question_2", 2, "A fixed target for a while.")])


def test_answers_to_questions_are_listed_to_grade_by_hand(tmp_path, capsys):
    lesson = question_lesson()
    write(lesson, tmp_path / "instructor" / "lesson.ipynb")
    written = release.student_notebook(lesson, "lesson.ipynb")
    write(written, tmp_path / "class" / "blank" / "lesson.ipynb")
    written.cells[1].source = "It finds the actions that greed\nwould never try."
    write(written, tmp_path / "class" / "curious" / "lesson.ipynb")
    out = tmp_path / "grades.csv"
    assert grade_command.main([str(tmp_path / "class"), "--instructor", str(tmp_path / "instructor"),
                               "--out", str(out)]) is None
    with open(out, newline="", encoding="utf-8") as file:
        table = list(csv.reader(file))[1:]
    assert table == [
        ["blank", "lesson.ipynb", "question_1", "by hand", "no answer", "0", "1", ""],
        ["blank", "lesson.ipynb", "question_2", "by hand", "no answer", "0", "2", ""],
        ["blank", "", "total", "", "", "0", "3", ""],
        ["curious", "lesson.ipynb", "question_1", "by hand", "to grade", "", "1",
         "It finds the actions that greed\nwould never try."],
        ["curious", "lesson.ipynb", "question_2", "by hand", "no answer", "0", "2", ""],
        ["curious", "", "total", "", "", "0", "3", "1 answer (1 point) to grade by hand"]]
    printed = capsys.readouterr().out
    assert "lesson.ipynb  question_1  by hand  1/2 answered" in printed
    assert "curious  0/3    lesson.ipynb 0/3  1 answer (1 point) to grade by hand" in printed
    feedback = (tmp_path / "feedback" / "curious" / "lesson.md").read_text(encoding="utf-8")
    assert "the questions 0 of 3 (1 answer (1 point) to grade by hand)." in feedback
    assert ("### question_1 (1 point): still to grade\n\n> It finds the actions that greed\n> would never try.\n\n"
            "### question_2 (2 points): 0 of 2\n\n*No answer.*") in feedback


def test_hand_grades_survive_a_regrade_and_count_in_the_totals_and_the_feedback(tmp_path):
    lesson = question_lesson()
    write(lesson, tmp_path / "instructor" / "lesson.ipynb")
    written = release.student_notebook(lesson, "lesson.ipynb")
    written.cells[1].source = "Greed never tries them."
    write(written, tmp_path / "class" / "curious" / "lesson.ipynb")
    command = [str(tmp_path / "class"), "--instructor", str(tmp_path / "instructor"), "--out", str(tmp_path / "g.csv")]
    grade_command.main(command)
    hand = tmp_path / "hand_grades.csv"
    with open(hand, newline="", encoding="utf-8") as file:
        rows = list(csv.DictReader(file))
    assert [(row["student"], row["question"], row["points"], row["answer"]) for row in rows] == [
        ("curious", "question_1", "", "Greed never tries them.")]
    rows[0]["points"], rows[0]["comment"] = "1", "Right: exploration."
    with open(hand, "w", newline="", encoding="utf-8") as file:  # the instructor fills in the points
        writer = csv.DictWriter(file, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    written.cells[3].source = "A second answer, after the first grading."  # a resubmission answers question 2
    write(written, tmp_path / "class" / "curious" / "lesson.ipynb")
    grade_command.main(command)  # the regrade
    with open(tmp_path / "g.csv", newline="", encoding="utf-8") as file:
        table = {row[2]: row for row in csv.reader(file)}
    assert table["question_1"][4:8] == ["graded", "1", "1", "your comment: Right: exploration.; the answer: Greed "
                                                            "never tries them."]
    assert table["question_2"][4:6] == ["to grade", ""]
    assert table["total"][5:8] == ["1", "3", "1 answer (2 points) to grade by hand"]
    with open(hand, newline="", encoding="utf-8") as file:
        kept = list(csv.DictReader(file))
    assert [(row["question"], row["points"], row["comment"]) for row in kept] == [
        ("question_1", "1", "Right: exploration."), ("question_2", "", "")]  # the instructor's points kept
    feedback = (tmp_path / "feedback" / "curious" / "lesson.md").read_text(encoding="utf-8")
    assert "**1 of 3 points**" in feedback and "### question_1 (1 point): 1 of 1" in feedback
    assert "Right: exploration." in feedback
    kept[0]["points"] = "5"  # more than the question's points: refused before anything is graded
    with open(hand, "w", newline="", encoding="utf-8") as file:
        writer = csv.DictWriter(file, fieldnames=list(kept[0]))
        writer.writeheader()
        writer.writerows(kept)
    with pytest.raises(SystemExit):
        grade_command.main(command)


# ----------------------------------------------------------------- notebook 01, through the Python API
MISTAKES_01 = [  # one per TODO; the first passes the visible check and only the hidden one catches it
    ("    best_actions = np.flatnonzero(q_values == q_values.max())\n",
     ("    best_actions, best_value = [0], 0.0  # a search for the maximum that starts at 0\n"
      "    for action, value in enumerate(q_values):\n"
      "        if value > best_value:\n"
      "            best_actions, best_value = [action], value\n"
      "        elif value == best_value and action > 0:\n"
      "            best_actions.append(action)\n")),
    ("bootstrap = 0.0 if terminated else gamma * q_table[next_state].max()",
     "bootstrap = gamma * q_table[next_state].max()"),
    ("progress = min(episode / decay_episodes, 1.0)", "progress = episode / decay_episodes"),
    ("            state = next_state\n", ""),
    ("bootstrap = 0.0 if terminated else gamma * q_table[next_state, next_action]",
     "bootstrap = 0.0 if terminated else gamma * q_table[next_state].max()"),
    ("            state, action = next_state, next_action\n",
     "            state = next_state\n            action = epsilon_greedy(q_table[state], epsilon, rng)\n"),
]


@pytest.fixture(scope="module")
def graded_01(tmp_path_factory):
    root = tmp_path_factory.mktemp("class01")
    instructor = read(ROOT / "notebooks" / "01_qlearning.ipynb")
    write(answered(instructor, "01_qlearning.ipynb"), root / "correct" / "01_qlearning.ipynb")
    write(answered(instructor, "01_qlearning.ipynb", MISTAKES_01), root / "mistakes" / "01_qlearning.ipynb")
    return grade([root], ROOT / "notebooks", time_limit=300)  # generous: a loaded machine is slow


def test_notebook_01_class_gets_exactly_the_expected_grades(graded_01):
    names = ["epsilon_greedy", "q_learning_update", "linear_epsilon", "train_q_learning", "sarsa_update", "train_sarsa"]
    points = {"train_q_learning": "2"}
    checks = [(name, part) for name in names for part in ("visible", "hidden")]
    hidden_only = ("epsilon_greedy: with epsilon=0 and all-negative q_values=[-6.0, -4.0, -5.0, -10.0, -8.0, -7.0, "
                   "-9.0] it must pick action 1, got actions [0] (a search for the maximum that starts at 0 never "
                   "finds a negative one; use q_values.max())")
    terminal = ("q_learning_update: the updated Q(s, a) on 12 test transitions: bootstraps from a terminal state: "
                "when terminated, the target is just the reward")
    unclamped = ("linear_epsilon(episode, n_episodes=1000, start=1, end=0.05, decay_fraction=0.5) over episodes "
                 "0..1000: keeps falling after the decay: epsilon stays at `end` once the decay is over")
    stuck = ("train_q_learning: only the start state's Q-values changed; after each step the next state becomes the "
             "current one (state = next_state)")
    off_policy = ("sarsa_update: the updated Q(s, a) on 12 test transitions: uses max over a' of Q(s', a'), which is "
                  "Q-learning's target; SARSA uses Q(s', next_action)")
    # its own sarsa_update bootstraps from the max (the mistake above), so its SARSA learns as Q-learning does
    another_action = [(f"train_sarsa: the Q-table after 200 episodes on the corridor (epsilon 0.3, seed {seed}): "
                       "learns off-policy: SARSA updates with sarsa_update and the next action, not q_learning_update")
                      for seed in (0, 1)]
    mistakes = [None, hidden_only, terminal, terminal, unclamped, unclamped, stuck, stuck, off_policy, off_policy,
                *another_action]
    expected = []
    for student, messages in (("correct", [None] * 12), ("mistakes", mistakes)):
        for (name, part), message in zip(checks, messages):
            worth = points.get(name, "1")
            expected.append((student, "01_qlearning.ipynb", name, part, "yes" if message is None else "no",
                             worth if message is None else "0", worth, message or ""))
        for question, most in (("question_1", "2"), ("question_2", "3"), ("question_3", "2"), ("question_4", "1")):
            expected.append((student, "01_qlearning.ipynb", question, "by hand", "no answer", "0", most, ""))
        total = {"correct": "14", "mistakes": "1"}[student]
        expected.append((student, "", "total", "", "", total, "22", ""))  # out of every point, the questions' too
    assert report.rows(graded_01) == expected


# ----------------------------------------------------------------- the answer keys of the course
GRADED_NOTEBOOKS = sorted(path.stem for path in (ROOT / "notebooks").glob("*.ipynb"))


def functions_checked_by_name(notebook) -> set[str]:
    """The functions the graded check cells pass to a check (a check can test two, like frame_stack)."""
    return {node.id for cell in notebook.cells if answer_key.is_check_cell(cell)
            for node in ast.walk(ast.parse(cell.source)) if isinstance(node, ast.Name) and node.id != "check"}


@pytest.mark.parametrize("stem", GRADED_NOTEBOOKS)
def test_every_todo_has_a_graded_check_with_hidden_tests(stem):
    notebook = read(ROOT / "notebooks" / f"{stem}.ipynb")
    key = answer_key.read_answer_key(ROOT / "notebooks" / f"{stem}.ipynb")
    names = [check.name for check in key.checks]
    assert set(key.solution_names) <= {name for name in names} | functions_checked_by_name(notebook)
    assert [(check.name, check.part) for check in key.checks] == [
        (name, part) for name in dict.fromkeys(names) for part in ("visible", "hidden")]
    assert all(check.points > 0 for check in key.checks)
    todo_cells = [index for index, cell in enumerate(notebook.cells) if lesson_index.is_todo_cell(cell)]
    for index in todo_cells:  # the check of a TODO is the next code cell
        following = next(cell for cell in notebook.cells[index + 1:] if cell.cell_type == "code")
        assert answer_key.is_check_cell(following), f"{stem}: cell {index}'s check cell has no nbgrader grade"


QUESTION = re.compile(r"\*\*Question (\d+) · (easy|medium|hard) \((\d+) points?\)\.\*\* \S")


@pytest.mark.parametrize("stem", GRADED_NOTEBOOKS)
def test_every_notebook_closes_with_questions_graded_by_hand(stem):
    notebook = read(ROOT / "notebooks" / f"{stem}.ipynb")
    workbook = {cell.id: cell for cell in read(WORKBOOK / f"{stem}.ipynb").cells}
    key = answer_key.read_answer_key(ROOT / "notebooks" / f"{stem}.ipynb")
    assert len(key.questions) >= 3, f"{stem}: {len(key.questions)} questions"
    labels = []
    for number, question in enumerate(key.questions, 1):
        index = next(i for i, cell in enumerate(notebook.cells) if cell.id == question.cell_id)
        asked = QUESTION.match(notebook.cells[index - 1].source)
        assert asked, f"{stem}: the cell above answer cell {index} asks no labelled question"
        assert int(asked[1]) == number
        assert float(asked[3]) == question.points == {"easy": 1, "medium": 2, "hard": 3}[asked[2]]
        labels.append(asked[2])
        [(first, last)] = release.regions(notebook.cells[index].source, "ANSWER", stem)
        assert last - first > 1, f"{stem}: question {number} has no model answer"
        assert workbook[question.cell_id].source == release.ANSWER_STUB
    assert {"easy", "hard"} <= set(labels), f"{stem}: {labels}"


def test_check_cell_points_are_shared_by_its_visible_and_hidden_parts():
    cell = graded_cell("check.f(f)\n### BEGIN HIDDEN TESTS\ncheck.f(f, seed=1)\ncheck.g(f)\n### END HIDDEN TESTS",
                       "f", 3)
    visible, hidden = answer_key.check_parts(cell, "nb.ipynb", "nb, cell 0")
    assert (visible.part, visible.source, visible.points) == ("visible", "check.f(f)", 1.5)
    assert (hidden.part, hidden.source, hidden.points) == ("hidden", "check.f(f, seed=1)\ncheck.g(f)", 1.5)
    (only,) = answer_key.check_parts(graded_cell("check.f(f)", "f", 3), "nb.ipynb", "nb, cell 0")
    assert only.points == 3


def test_the_release_names_its_instructor_notebook():
    assert read(ROOT / "workbook" / "01_qlearning.ipynb").metadata["rl_course"]["notebook"] == "01_qlearning.ipynb"


def test_grading_without_instructor_notebooks_says_where_to_look(tmp_path, capsys):
    with pytest.raises(SystemExit) as exit:
        grade_command.main([str(tmp_path), "--out", str(tmp_path / "g.csv"), "--instructor", str(tmp_path)])
    assert exit.value.code == 2 and "no instructor notebooks in" in capsys.readouterr().err


# ----------------------------------------------------------------- the command line refuses bad input first
def refused(argv, capsys):
    """The grade command's exit code and what it printed to stderr, for ``argv``."""
    with pytest.raises(SystemExit) as exit:
        grade_command.main([str(arg) for arg in argv])
    return exit.value.code, capsys.readouterr().err


def test_an_output_folder_that_does_not_exist_is_refused_before_grading(tmp_path, capsys):
    write(release.student_notebook(tiny_lesson(), "lesson.ipynb"), tmp_path / "class" / "alice" / "lesson.ipynb")
    code, err = refused([tmp_path / "class", "--out", tmp_path / "missing" / "dir" / "grades.csv"], capsys)
    assert code == 2 and "the folder" in err and "does not exist" in err and "grading alice" not in err


def test_a_negative_time_limit_is_refused(tmp_path, capsys):
    code, err = refused([tmp_path, "--out", tmp_path / "g.csv", "--time-limit", "-5"], capsys)
    assert code == 2 and "argument --time-limit: must be above 0, got -5" in err and err.startswith("usage:")


def test_no_jobs_at_all_is_refused(tmp_path, capsys):
    code, err = refused([tmp_path, "--out", tmp_path / "g.csv", "--jobs", "0"], capsys)
    assert code == 2 and "argument --jobs: must be at least 1, got 0" in err


def test_a_folder_without_notebooks_is_a_warning_and_a_failure(tmp_path, capsys):
    (tmp_path / "empty").mkdir()
    code, err = refused([tmp_path / "empty", "--out", tmp_path / "g.csv"], capsys)
    assert code == 1 and "warning: " in err and "holds no notebook" in err and not (tmp_path / "g.csv").exists()


def test_the_guard_sees_a_patched_comparison_but_not_torch_wrapping_its_own_manual_seed(monkeypatch):
    """Checked in this process without installing the guard (its audit hook could not be removed)."""
    import torch._dynamo  # what fused Adam imports: it wraps torch.manual_seed once
    monkeypatch.setattr(guard, "_as_installed", guard._watched_now())
    monkeypatch.setattr(guard, "_recorded", [])
    installed = torch.manual_seed
    monkeypatch.setattr(torch, "manual_seed", functools.wraps(installed)(lambda seed: installed(seed)))
    assert guard._changed_since_install() == [] and guard._recorded == []
    monkeypatch.setattr(np, "isclose", lambda *args, **kwargs: True)
    monkeypatch.setattr(torch.Tensor, "__eq__", lambda self, other: True)
    assert guard._changed_since_install() == ["numpy.isclose", "torch.Tensor.__eq__"]
    assert guard._recorded == ["changing what the checks rely on (numpy.isclose, torch.Tensor.__eq__)"]
