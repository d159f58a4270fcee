"""Grade student submissions with the visible and the hidden checks.

    python -m rl_course.instructor.grade submissions/ --out grades.csv

Each submitted notebook is matched to its instructor notebook (the answer
key), checked for deleted or reordered cells, and run in a fresh kernel in a
temporary copy, with the quick budget and a time limit. Its check cells are
replaced by the instructor's, hidden tests included, and every check part
gets a verdict and the message of its failure. A submission that cannot be
graded (not JSON, cells deleted, ...) gets its reason instead; it never stops
the grading of the others. ``jobs`` submissions run at once, each in its own
kernel (one per core by default).

A notebook with an agent test (05, 06) has one more graded part: the weights file handed in beside
it, played on the test's games (``agent_games``).

What a submission may not do while it runs (write outside its working folder,
read the answer key, call the library's reference solution in place of its
own code) is refused by ``rl_course.instructor.grade.guard``: a tripwire, not a sandbox.
"""

from __future__ import annotations

import os
import shutil
import tempfile
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path

from rl_course.instructor.grade.agent_games import play_submitted
from rl_course.instructor.grade.answer_key import AnswerKey, instructor_notebooks, read_answer_key
from rl_course.instructor.grade.execute import prepare_user_caches, run_steps
from rl_course.instructor.grade.submission import (
    NotGradable,
    Submission,
    check_cells_kept,
    find_submissions,
    matching_name,
    read_json,
    read_notebook,
    steps_to_run,
)
from rl_course.instructor.release import ANSWER_STUB

DEFAULT_TIME_LIMIT = 300  # seconds per notebook: several times the slowest quick-budget run up to its last check
DEFAULT_JOBS = os.cpu_count() or 1  # a kernel's run is one process: one per core keeps every core busy


@dataclass(frozen=True)
class Grade:
    """One student's result on one check part."""

    student: str
    notebook: str
    check: str
    part: str  # "visible" or "hidden"; "played" for the agent test
    passed: bool
    points: float
    max_points: float
    message: str  # why it failed ("" when it passed)


@dataclass(frozen=True)
class Answer:
    """One student's answer to a question, for the instructor to grade by hand."""

    question: str  # the answer cell's grade_id
    max_points: float
    text: str  # what the student wrote; "" when the cell still holds the workbook's placeholder or is gone


@dataclass
class GradedNotebook:
    """All grades of one student on one notebook, the answers to grade by hand, and the problems of the
    notebook as a whole. ``points`` and ``max_points`` count the checks only."""

    student: str
    notebook: str  # the instructor notebook's name, or the submitted file's when none matches
    grades: list[Grade] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)
    answers: list[Answer] = field(default_factory=list)

    @property
    def points(self) -> float:
        return sum(grade.points for grade in self.grades)

    @property
    def max_points(self) -> float:
        return sum(grade.max_points for grade in self.grades)


AGENT_TEST = "agent_test"  # the check name of the agent test's row


def not_graded(student: str, key: AnswerKey, reason: str) -> GradedNotebook:
    """Every check of ``key``, and its agent test, failed for ``reason``."""
    grades = [Grade(student, key.name, check.name, check.part, False, 0.0, check.points, f"not graded: {reason}")
              for check in key.checks]
    if key.agent_test:
        grades.append(Grade(student, key.name, AGENT_TEST, "played", False, 0.0, key.agent_test.points,
                            f"not graded: {reason}"))
    return GradedNotebook(student, key.name, grades, [reason])


def agent_test_grade(submission: Submission, key: AnswerKey, time_limit: float) -> Grade:
    """The agent test's row: the weights file beside the submitted notebook, played."""
    test = key.agent_test
    points, message = play_submitted(test, submission.path.parent, time_limit)
    return Grade(submission.student, key.name, AGENT_TEST, "played", points == test.points, points, test.points,
                 message)


def written_answers(raw: dict, key: AnswerKey) -> list[Answer]:
    """The submission's answer to each of ``key``'s questions, found by cell id."""
    sources = {cell.get("id"): cell.get("source", "") for cell in raw["cells"] if cell.get("cell_type") == "markdown"}
    answers = []
    for question in key.questions:
        source = sources.get(question.cell_id, "")
        text = "".join(source) if isinstance(source, list) else str(source)
        answers.append(Answer(question.name, question.points, "" if text.strip() == ANSWER_STUB else text.strip()))
    return answers


def grade_one(submission: Submission, key: AnswerKey, raw: dict, denied_reads: list[Path],
              time_limit: float) -> GradedNotebook:
    """Run one matched submission, grade each of its checks and its agent test, and collect its answers to the
    questions."""
    graded = (run_checks(submission, key, raw, denied_reads, time_limit) if key.checks
              else GradedNotebook(submission.student, key.name))
    if key.agent_test and not any(grade.check == AGENT_TEST for grade in graded.grades):  # not_graded has its row
        graded.grades.append(agent_test_grade(submission, key, time_limit))
    graded.answers = written_answers(raw, key)
    return graded


def run_checks(submission: Submission, key: AnswerKey, raw: dict, denied_reads: list[Path],
               time_limit: float) -> GradedNotebook:
    """Run one matched submission and grade each of its checks."""
    try:
        check_cells_kept(raw, key)
        steps = steps_to_run(read_notebook(raw), key)
    except NotGradable as reason:
        return not_graded(submission.student, key, str(reason))
    with tempfile.TemporaryDirectory(prefix="rl_course_grade_") as folder:
        work_folder = Path(folder) / submission.student
        work_folder.mkdir()
        shutil.copyfile(submission.path, work_folder / key.name)
        try:
            outcome = run_steps(steps, work_folder, denied_reads, key.solution_names, time_limit)
        except Exception as error:  # whatever goes wrong with one submission must not stop the others
            return not_graded(submission.student, key, f"grading failed: {type(error).__name__}: {error}")
    grades = []
    for check in key.checks:
        passed, message = outcome.verdicts.get(check, (False, "not run"))
        grades.append(Grade(submission.student, key.name, check.name, check.part, passed,
                            check.points if passed else 0.0, check.points, message))
    return GradedNotebook(submission.student, key.name, grades, outcome.notes)


def match(submissions: list[Submission], names: list[str]):
    """Group the submissions by (student, instructor notebook name); also return those that match none.

    A group holds ``(submission, its JSON or None, why it cannot be read or None)``.
    """
    groups: dict[tuple[str, str], list[tuple[Submission, dict | None, str | None]]] = {}
    unmatched = []
    for submission in submissions:
        raw, unreadable = None, None
        try:
            raw = read_json(submission)
        except NotGradable as reason:
            unreadable = str(reason)
        try:
            name = matching_name(submission.path, raw, names)
        except NotGradable as reason:
            unmatched.append(GradedNotebook(submission.student, submission.path.name, [], [unreadable or str(reason)]))
            continue
        groups.setdefault((submission.student, name), []).append((submission, raw, unreadable))
    return groups, unmatched


def grade(paths: list[Path], instructor: Path, time_limit: float = DEFAULT_TIME_LIMIT,
          progress=lambda message: None, jobs: int = DEFAULT_JOBS) -> list[GradedNotebook]:
    """Grade every notebook found under ``paths`` against the answer keys in ``instructor``.

    Args:
        paths: notebooks, or folders searched for them; a notebook's folder names its student.
        instructor: the folder of the instructor notebooks (the answer keys).
        time_limit: seconds each submission may run, its checks included.
        progress: told, in words, which submission starts running.
        jobs: how many submissions run at once, each in its own kernel.
    """
    notebooks = instructor_notebooks(instructor)
    submissions = find_submissions(paths)
    groups, graded = match(submissions, list(notebooks))
    denied_reads = [*notebooks.values(), *(submission.path.resolve() for submission in submissions)]
    keys: dict[str, AnswerKey | str] = {}  # an answer key, or why its notebook cannot be read
    runs = []  # (submission, its answer key, its JSON): the submissions that run in a kernel
    for (student, name), candidates in groups.items():
        if name not in keys:
            try:
                keys[name] = read_answer_key(notebooks[name])
            except Exception as error:  # a broken answer key fails its own submissions, not the others
                keys[name] = f"the instructor notebook {name} cannot be read: {type(error).__name__}: {error}"
        key = keys[name]
        submission, raw, unreadable = candidates[0]
        if isinstance(key, str):
            graded.append(GradedNotebook(student, name, [], [key]))
        elif len(candidates) > 1:
            files = ", ".join(candidate.path.name for candidate, _, _ in candidates)
            graded.append(not_graded(student, key, f"{len(candidates)} submissions answer {name} ({files}); keep one"))
        elif unreadable:
            graded.append(not_graded(student, key, unreadable))
        elif not key.checks and not key.questions and not key.agent_test:
            reason = f"{name} has no graded cells (cells with nbgrader metadata 'grade': true) to grade"
            graded.append(GradedNotebook(student, name, [], [reason]))
        else:
            runs.append((submission, key, raw))

    def run(submission: Submission, key: AnswerKey, raw: dict) -> GradedNotebook:
        progress(f"grading {submission.student}/{submission.path.name}")
        try:
            return grade_one(submission, key, raw, denied_reads, time_limit)
        except Exception as error:  # a defect of the grader's shows in this row, and the class is still graded
            return not_graded(submission.student, key, f"grading failed: {type(error).__name__}: {error}")

    if runs:
        prepare_user_caches()
    with ThreadPoolExecutor(max_workers=jobs) as pool:  # threads wait; the kernels do the work
        graded += pool.map(lambda job: run(*job), runs)
    return sorted(graded, key=lambda g: (g.student, g.notebook))
