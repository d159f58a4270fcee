"""Grade student submissions with the visible and the hidden checks.

    python -m rl_course.instructor.grade submissions/ --out grades.csv
    python -m rl_course.instructor.grade canvas-download.zip --roster students.csv --deadline 2027-01-15T23:59 \
        --out grades.csv

A class passes through grading in one direction: collect (``collect``: a platform's download, a zip of it or
one folder per student -> one submission per student and notebook; the roster, the deadline) -> run
(``execute``: each notebook in its guarded kernel) -> play (``agent_games``) -> score (the checks' points, the
agent test's, the hand grades merged from their own file, ``hand_grades``) -> report (``report``: the grades
CSV, the feedback files).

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
from datetime import datetime, timedelta
from pathlib import Path

from rl_course.instructor.grade import demo_day
from rl_course.instructor.grade.agent_games import play_submitted
from rl_course.instructor.grade.answer_key import AnswerKey, instructor_notebooks, read_answer_key
from rl_course.instructor.grade.collect import Submission, collect, lateness, student_key
from rl_course.instructor.grade.execute import prepare_user_caches, run_steps
from rl_course.instructor.grade.submission import (
    NotGradable,
    check_cells_kept,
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


@dataclass
class Answer:
    """One student's answer to a question, graded by hand (``hand_grades``)."""

    question: str  # the answer cell's grade_id
    max_points: float
    text: str  # what the student wrote; "" when the cell still holds the workbook's placeholder or is gone
    points: float | None = None  # what the instructor gave it; None while it is still to grade
    comment: str = ""  # the instructor's comment, for the feedback file
    changed: bool = False  # the answer changed after its points were entered

    @property
    def earned(self) -> float:
        return self.points or 0.0


@dataclass
class GradedNotebook:
    """All grades of one student on one notebook, the answers graded by hand, and the problems of the notebook
    as a whole. ``points`` and ``max_points`` count every part: checks, agent test and questions (an answer still
    to grade counts 0 until it is graded)."""

    student: str
    notebook: str  # the instructor notebook's name, or the submitted file's when none matches
    grades: list[Grade] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)
    answers: list[Answer] = field(default_factory=list)
    handed_in: datetime | None = None  # when, by the platform or the file's time; None when not handed in
    late_by: timedelta | None = None  # how late against the deadline (0: late by the platform's mark only)
    games: demo_day.Games | None = None  # the agent test's games (notebooks 05, 06), scored once the class has played

    @property
    def points(self) -> float:
        return sum(grade.points for grade in self.grades) + sum(answer.earned for answer in self.answers)

    @property
    def max_points(self) -> float:
        return sum(grade.max_points for grade in self.grades) + sum(answer.max_points for answer in self.answers)

    @property
    def check_points(self) -> tuple[float, float]:
        """The points of the checks and the agent test (the parts the grader scores), earned and possible."""
        return sum(grade.points for grade in self.grades), sum(grade.max_points for grade in self.grades)


AGENT_TEST = "agent_test"  # the check name of the agent test's row


NOT_HANDED_IN = "not handed in"


def not_graded(student: str, key: AnswerKey, reason: str, answers: list[Answer] | None = None) -> GradedNotebook:
    """Every check of ``key``, and its agent test, failed for ``reason``; ``answers`` (default: none) kept."""
    grades = [Grade(student, key.name, check.name, check.part, False, 0.0, check.points, f"not graded: {reason}")
              for check in key.checks]
    if key.agent_test:
        grades.append(Grade(student, key.name, AGENT_TEST, "played", False, 0.0, key.agent_test.points,
                            f"not graded: {reason}"))
    return GradedNotebook(student, key.name, grades, [reason], answers or [])


def not_handed_in(student: str, key: AnswerKey) -> GradedNotebook:
    """A listed student's row for a notebook they did not hand in: every part 0, its questions unanswered."""
    return not_graded(student, key, NOT_HANDED_IN, [Answer(q.name, q.points, "") for q in key.questions])


@dataclass(frozen=True)
class DemoDay:
    """How the agent tests are played and scored (:mod:`~rl_course.instructor.grade.demo_day`)."""

    seeds: dict[str, tuple[int, ...]]  # the tracks each agent test plays, by notebook stem
    scheme: str = "linear"
    lab_weights: tuple[float, float] = (15.0, 35.0)  # the lab scheme's baseline and rank shares
    time_limit: float | None = None  # seconds for one file's games; default: the test's per game, times the games


def agent_test_grade(student: str, key: AnswerKey, games: demo_day.Games, points: float, demo: DemoDay) -> Grade:
    """The agent test's row: the games of the file handed in, their points by the scheme, and what to look at."""
    test = key.agent_test
    if games.problem and not games.returns:
        message = games.problem
    else:
        returns = ", ".join(f"{value:.1f}" for value in games.returns)
        message = (f"mean {games.mean:.1f} (standard error {games.standard_error:.1f}) over {len(games.returns)} "
                   f"demo-day tracks (seeds {', '.join(map(str, games.seeds))}): {returns}; {points:g} of "
                   f"{test.points:g} points by the {demo.scheme} scheme")
        message += "".join(f"; {note}" for note in filter(None, [games.problem, *games.flags]))
    return Grade(student, key.name, AGENT_TEST, "played", points == test.points, points, test.points, message)


def score_agent_tests(graded: list[GradedNotebook], keys: dict, demo: DemoDay) -> None:
    """With every game of the class played: the originality checks, the points by the scheme, the rows."""
    for name, key in keys.items():
        if isinstance(key, str) or not key.agent_test:
            continue
        notebooks = [notebook for notebook in graded if notebook.notebook == name and notebook.games is not None]
        games = [notebook.games for notebook in notebooks]
        demo_day.check_originality(games, key.agent_test)
        scored = demo_day.points(games, key.agent_test, demo.scheme, demo.lab_weights)
        for notebook in notebooks:
            notebook.grades.append(agent_test_grade(notebook.student, key, notebook.games,
                                                    scored[notebook.student], demo))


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
              time_limit: float, demo: DemoDay) -> GradedNotebook:
    """Run one matched submission, grade each of its checks, play its agent test (scored once the whole class has
    played: :func:`score_agent_tests`), and collect its answers to the questions."""
    graded = (run_checks(submission, key, raw, denied_reads, time_limit) if key.checks
              else GradedNotebook(submission.student, key.name))
    if key.agent_test and not any(grade.check == AGENT_TEST for grade in graded.grades):  # not_graded has its row
        graded.games = play_submitted(key.agent_test, submission, demo.seeds[key.agent_test.notebook], demo.time_limit)
    graded.answers = written_answers(raw, key)
    graded.notes += release_notes(raw, key)
    return graded


def release_notes(raw: dict, key: AnswerKey) -> list[str]:
    """What the grader says when a submission was made from another release of the notebook than the one it
    grades against (the release's edition stamp, ``lesson_index.edition_stamp``)."""
    made_from = ((raw.get("metadata") or {}).get("rl_course") or {}).get("edition")
    if made_from == key.edition:
        return []
    if made_from is None:
        return [f"carries no release stamp: it was not made from this release of {key.name} (edition "
                f"{key.edition}); its cells are matched to it by id"]
    return [f"made from another release of {key.name} (edition {made_from}) than the one graded against "
            f"({key.edition}): its cells are matched by id; where cells are missing, grade with --instructor "
            "set to the notebooks of the release the class worked from"]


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
            name = matching_name(Path(submission.name), raw, names)
        except NotGradable as reason:
            unmatched.append(GradedNotebook(submission.student, submission.name, [], [unreadable or str(reason)]))
            continue
        groups.setdefault((submission.student, name), []).append((submission, raw, unreadable))
    return groups, unmatched


def grade(paths: list[Path], instructor: Path, time_limit: float = DEFAULT_TIME_LIMIT,
          progress=lambda message: None, jobs: int = DEFAULT_JOBS, names: str | None = None,
          roster: list[str] | None = None, deadline: datetime | None = None,
          demo: DemoDay | None = None) -> list[GradedNotebook]:
    """Grade every notebook handed in under ``paths`` against the answer keys in ``instructor``.

    Args:
        paths: platform downloads (folders or their zips), folders of one folder per student, or notebooks.
        instructor: the folder of the instructor notebooks (the answer keys).
        time_limit: seconds each submission may run, its checks included.
        progress: told, in words, which submission starts running.
        jobs: how many submissions run at once, each in its own kernel.
        names: a regular expression whose group ``student`` names the student of each file
            (:mod:`~rl_course.instructor.grade.collect`); default: the platforms' layouts and one folder per student.
        roster: every student of the class: each gets a row for every notebook the class handed in (0, "not
            handed in", where theirs is missing), and a hand-in from no one listed is marked so.
        deadline: hand-ins after it are marked late, by how much (the platform's time, else the file's).
        demo: the agent tests' demo-day tracks and scheme (default: new random tracks, the linear scheme).
    """
    demo = demo or DemoDay(demo_day.demo_seeds(None, None))
    notebooks = instructor_notebooks(instructor)
    with tempfile.TemporaryDirectory(prefix="rl_course_collect_") as unpacked:
        collected = collect(paths, Path(unpacked), names)
        graded = _grade_collected(collected.submissions, notebooks, time_limit, progress, jobs, deadline, demo)
        graded += [GradedNotebook("(no student)", path.name, [], [
            f"{path.name}: no layout names its student; grade with --names REGEX, a regular expression whose group "
            "(?P<student>...) does"]) for path in collected.unnamed if path.suffix in (".ipynb", ".pt")]
    if roster is not None:
        graded = with_roster(graded, roster, notebooks)
    return sorted(graded, key=lambda g: (student_key(g.student), g.notebook))


def with_roster(graded: list[GradedNotebook], roster: list[str], notebooks: dict[str, Path]) -> list[GradedNotebook]:
    """Every listed student a row for each notebook the class handed in (named as the roster names them); the
    hand-ins of students not listed marked so."""
    listed = {student_key(name): name for name in roster}
    handed = {(student_key(notebook.student), notebook.notebook) for notebook in graded}
    for notebook in graded:
        if student_key(notebook.student) in listed:
            notebook.student = listed[student_key(notebook.student)]
        else:
            notebook.notes.append("not on the roster: a student missing from it, or a name spelt otherwise there")
    keys = {}
    for name in sorted({notebook.notebook for notebook in graded if notebook.notebook in notebooks}):
        keys[name] = read_answer_key(notebooks[name])
    for key_name, name in listed.items():
        graded += [not_handed_in(name, key) for notebook, key in keys.items() if (key_name, notebook) not in handed]
    return graded


def _grade_collected(submissions: list[Submission], notebooks: dict[str, Path], time_limit: float, progress,
                     jobs: int, deadline: datetime | None, demo: DemoDay) -> list[GradedNotebook]:
    groups, graded = match(submissions, list(notebooks))
    denied_reads = [*notebooks.values(), *(submission.path.resolve() for submission in submissions)]
    keys: dict[str, AnswerKey | str] = {}  # an answer key, or why its notebook cannot be read
    runs = []  # (submission, its answer key, its JSON): the submissions that run in a kernel
    when: dict[tuple[str, str], tuple] = {}  # (student, notebook) -> (handed in at, late by)
    for (student, name), candidates in groups.items():
        if name not in keys:
            try:
                keys[name] = read_answer_key(notebooks[name])
            except Exception as error:  # a broken answer key fails its own submissions, not the others
                keys[name] = f"the instructor notebook {name} cannot be read: {type(error).__name__}: {error}"
        key = keys[name]
        submission, raw, unreadable = candidates[0]
        if len(candidates) == 1:
            when[student, name] = submission.at, lateness(submission, deadline)
        if isinstance(key, str):
            graded.append(GradedNotebook(student, name, [], [key]))
        elif len(candidates) > 1:
            files = ", ".join(candidate.name for candidate, _, _ in candidates)
            graded.append(not_graded(student, key, f"{len(candidates)} submissions answer {name} ({files}); keep one"))
        elif unreadable:
            graded.append(not_graded(student, key, unreadable))
        elif not key.checks and not key.questions and not key.agent_test:
            reason = f"{name} has no graded cells (cells with nbgrader metadata 'grade': true) to grade"
            graded.append(GradedNotebook(student, name, [], [reason]))
        else:
            runs.append((submission, key, raw))

    def run(submission: Submission, key: AnswerKey, raw: dict) -> GradedNotebook:
        progress(f"grading {submission.student}/{submission.name}")
        try:
            return grade_one(submission, key, raw, denied_reads, time_limit, demo)
        except Exception as error:  # a defect of the grader's shows in this row, and the class is still graded
            return not_graded(submission.student, key, f"grading failed: {type(error).__name__}: {error}")

    if runs and any(key.checks for _, key, _ in runs):
        prepare_user_caches()
    with ThreadPoolExecutor(max_workers=jobs) as pool:  # threads wait; the kernels do the work
        graded += pool.map(lambda job: run(*job), runs)
    score_agent_tests(graded, keys, demo)
    for notebook in graded:
        notebook.handed_in, notebook.late_by = when.get((notebook.student, notebook.notebook), (None, None))
    return graded
