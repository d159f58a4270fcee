"""Grading a real class: a class of 40 downloaded from each learning platform as it comes, with a roster, a
deadline, hand grades and one regrade, gets the rows an instructor expects.

The notebook graded holds questions only, so that no kernel runs and a class of 40 grades in a moment; what a
kernel does with a submission is tests/test_grade.py's."""

import csv
import os
import zipfile
from datetime import datetime, timedelta

import pytest

from rl_course.instructor import release
from rl_course.instructor.grade import __main__ as grade_command
from rl_course.instructor.grade.collect import (
    CollectError,
    HandedIn,
    Submission,
    collect,
    read_deadline,
    read_roster,
    student_key,
)
from tests.test_grade import question_lesson, write

DEADLINE = datetime(2027, 1, 15, 23, 59)
FIRSTS = ["Ada", "Ben", "Chloe", "Dev", "Eva", "Finn", "Gia", "Hugo"]
LASTS = ["Lopez", "Moreau", "Nakamura", "Okafor", "Petrov"]
CLASS = [(first, last) for last in LASTS for first in FIRSTS]  # 40 students
LATE = {3, 17, 30}  # these hand in a day after the deadline
LESSON = question_lesson()  # one notebook: its cells' ids are the instructor's and the editions'


def notebook_bytes(tmp_path, answer):
    edition = release.student_notebook(LESSON, "lesson.ipynb")
    edition.cells[1].source = answer
    path = tmp_path / "edition.ipynb"
    write(edition, path)
    return path.read_bytes()


def when(index):
    return DEADLINE + (timedelta(days=1) if index in LATE else -timedelta(hours=index + 1))


def canvas(tmp_path):
    """Canvas: one flat zip, lastnamefirstname_[late_]userid_submissionid_file; a resubmission adds -1."""
    archive = tmp_path / "submissions.zip"
    with zipfile.ZipFile(archive, "w") as download:
        for index, (first, last) in enumerate(CLASS):
            name = f"{last}{first}".lower()
            late = "late_" if index in LATE else ""
            file = "lesson-1.ipynb" if index % 4 == 0 else "lesson.ipynb"
            member = zipfile.ZipInfo(f"{name}_{late}{1000 + index}_{5000 + index}_{file}",
                                     when(index).timetuple()[:6])
            download.writestr(member, notebook_bytes(tmp_path, f"Answer of {first}."))
        download.writestr(zipfile.ZipInfo("outsiderzed_999_9999_lesson.ipynb", DEADLINE.timetuple()[:6]),
                          notebook_bytes(tmp_path, "From someone not listed."))
    roster = [f"{last}{first}".lower() for first, last in CLASS]
    return archive, roster


def moodle(tmp_path):
    """Moodle: a zip of one folder per submission, 'Full Name_id_assignsubmission_file_'."""
    archive = tmp_path / "moodle.zip"
    with zipfile.ZipFile(archive, "w") as download:
        for index, (first, last) in enumerate(CLASS):
            member = zipfile.ZipInfo(f"{first} {last}_{300 + index}_assignsubmission_file_/lesson.ipynb",
                                     when(index).timetuple()[:6])
            download.writestr(member, notebook_bytes(tmp_path, f"Answer of {first}."))
        download.writestr(zipfile.ZipInfo("Zed Outsider_999_assignsubmission_file_/lesson.ipynb",
                                          DEADLINE.timetuple()[:6]), notebook_bytes(tmp_path, "Not listed."))
    return archive, [f"{first} {last}" for first, last in CLASS]


def blackboard(tmp_path):
    """Blackboard: a flat folder, 'Assignment_user_attempt_time_file', a receipt per attempt; two attempts of one."""
    folder = tmp_path / "blackboard"
    folder.mkdir()
    for index, (first, last) in enumerate(CLASS):
        user = f"{first[0]}{last}".lower()
        attempts = [when(index)] if index != 5 else [when(index) - timedelta(hours=9), when(index)]
        for attempt, at in enumerate(attempts):
            stamp = at.strftime("%Y-%m-%d-%H-%M-%S")
            (folder / f"Lab 7_{user}_attempt_{stamp}_lesson.ipynb").write_bytes(
                notebook_bytes(tmp_path, f"Answer of {first}, attempt {attempt}."))
            (folder / f"Lab 7_{user}_attempt_{stamp}.txt").write_text(f"Name: {first} {last} ({user})\n")
    (folder / "Lab 7_zoutsider_attempt_2027-01-10-10-00-00_lesson.ipynb").write_bytes(
        notebook_bytes(tmp_path, "Not listed."))
    return folder, [f"{first[0]}{last}".lower() for first, last in CLASS]


def folders(tmp_path):
    """The course's own layout, each student's folder holding the workbook folder they worked in."""
    folder = tmp_path / "folders"
    for index, (first, last) in enumerate(CLASS):
        path = folder / f"{first.lower()}_{last.lower()}" / "workbook" / "lesson.ipynb"
        path.parent.mkdir(parents=True)
        path.write_bytes(notebook_bytes(tmp_path, f"Answer of {first}."))
        stamp = when(index).timestamp()
        os.utime(path, (stamp, stamp))
    extra = folder / "zed_outsider" / "lesson.ipynb"
    extra.parent.mkdir()
    extra.write_bytes(notebook_bytes(tmp_path, "Not listed."))
    return folder, [f"{first.lower()}_{last.lower()}" for first, last in CLASS]


@pytest.mark.parametrize("layout", [canvas, moodle, blackboard, folders], ids=lambda layout: layout.__name__)
def test_a_class_of_40_from_each_platform_with_a_roster_a_deadline_hand_grades_and_a_regrade(tmp_path, layout):
    write(LESSON, tmp_path / "instructor" / "lesson.ipynb")
    download, roster = layout(tmp_path)
    absent = "Nobody Here"  # listed, handed nothing in
    with open(tmp_path / "students.csv", "w", newline="", encoding="utf-8") as file:
        csv.writer(file).writerows([["student", "email"], *[[name, ""] for name in [*roster, absent]]])
    out = tmp_path / "out" / "grades.csv"
    out.parent.mkdir()
    command = [str(download), "--instructor", str(tmp_path / "instructor"), "--out", str(out),
               "--roster", str(tmp_path / "students.csv"), "--deadline", DEADLINE.isoformat()]
    grade_command.main(command)
    rows = read_rows(out)
    students = {row[0] for row in rows}
    assert students == {*roster, absent, next(s for s in students if "outsider" in student_key(s))}
    for index, name in enumerate(roster):
        first = CLASS[index][0]
        answer = rows_of(rows, name, "question_1")
        assert answer[4] == "to grade" and answer[7].startswith(f"Answer of {first}"), (name, answer)
        if layout is blackboard and index == 5:
            assert answer[7] == f"Answer of {first}, attempt 1."  # the last attempt's
        late = rows_of(rows, name, "late")
        assert (late is not None) == (index in LATE), (name, late)
        if index in LATE:
            assert late[7].endswith("24.0 h after the deadline"), late
    assert rows_of(rows, absent, "question_1")[4:6] == ["no answer", "0"]
    assert rows_of(rows, absent, "total")[5:8] == ["0", "3", "lesson.ipynb: not handed in"]
    outsider = next(s for s in students if "outsider" in student_key(s))
    assert "not on the roster" in rows_of(rows, outsider, "total")[7]

    hand = out.parent / "hand_grades.csv"  # the instructor grades the answers by hand, then grades again
    with open(hand, newline="", encoding="utf-8") as file:
        graded = list(csv.DictReader(file))
    assert len(graded) == len(roster) + 1
    for row in graded:
        row["points"] = "1"
    with open(hand, "w", newline="", encoding="utf-8") as file:
        writer = csv.DictWriter(file, fieldnames=list(graded[0]))
        writer.writeheader()
        writer.writerows(graded)
    grade_command.main(command)
    rows = read_rows(out)
    assert all(rows_of(rows, name, "total")[5:7] == ["1", "3"] for name in roster)
    assert rows_of(rows, roster[0], "question_1")[4:6] == ["graded", "1"]
    feedback = (out.parent / "feedback" / roster[0] / "lesson.md").read_text(encoding="utf-8")
    assert "**1 of 3 points**" in feedback


def read_rows(path):
    with open(path, newline="", encoding="utf-8") as file:
        return list(csv.reader(file))[1:]


def rows_of(rows, student, check):
    return next((row for row in rows if row[0] == student and row[2] == check), None)


def test_a_names_pattern_reads_any_platform_and_one_without_a_student_group_is_refused(tmp_path):
    folder = tmp_path / "lms"
    folder.mkdir()
    (folder / "S001--lesson.ipynb").write_text("{}")
    (folder / "S002--lesson (1).ipynb").write_text("{}")
    found = collect([folder], tmp_path / "unpacked", names=r"(?P<student>S\d+)--(?P<file>.+)").submissions
    assert [(s.student, s.name) for s in found] == [("S001", "lesson.ipynb"), ("S002", "lesson (1).ipynb")]
    with pytest.raises(CollectError, match=r"no group \(\?P<student>"):
        collect([folder], tmp_path / "unpacked", names=r"S\d+--.+")
    with pytest.raises(CollectError, match="not a regular expression"):
        collect([folder], tmp_path / "unpacked", names=r"(?P<student>")


def test_files_no_layout_names_are_reported_not_dropped(tmp_path):
    folder = tmp_path / "mixed"
    folder.mkdir()
    (folder / "lesson.ipynb").write_text("{}")  # flat, in no platform's naming
    collected = collect([folder], tmp_path / "unpacked")
    assert collected.submissions == [] and collected.unnamed == [folder / "lesson.ipynb"]


def test_an_archive_whose_member_leaves_its_folder_is_refused(tmp_path):
    archive = tmp_path / "evil.zip"
    with zipfile.ZipFile(archive, "w") as download:
        download.writestr("../outside.ipynb", "{}")
    with pytest.raises(CollectError, match="would land outside"):
        collect([archive], tmp_path / "unpacked")
    (tmp_path / "broken.zip").write_bytes(b"not a zip")
    with pytest.raises(CollectError, match="not a zip archive"):
        collect([tmp_path / "broken.zip"], tmp_path / "unpacked")


def test_a_weights_file_is_found_by_its_role_whatever_suffix_the_platform_added(tmp_path):
    def submission(*names):
        files = tuple(HandedIn("ada", name, tmp_path / name, True, DEADLINE) for name in names)
        return Submission("ada", tmp_path / "05.ipynb", files=files)
    assert submission("td3_carracing_actor-1.pt").handed_in_file("td3_carracing_actor.pt").name == (
        "td3_carracing_actor-1.pt")
    assert submission("td3_carracing_actor (2).pt").handed_in_file("td3_carracing_actor.pt") is not None
    assert submission("other.pt").handed_in_file("td3_carracing_actor.pt") is None
    both = submission("td3_carracing_actor-1.pt", "td3_carracing_actor-2.pt").handed_in_file("td3_carracing_actor.pt")
    assert isinstance(both, list) and len(both) == 2


def test_a_roster_and_a_deadline_are_read_or_refused_with_what_to_fix(tmp_path):
    path = tmp_path / "roster.csv"
    path.write_text("name\nada\n", encoding="utf-8")
    with pytest.raises(CollectError, match="a column 'student' and one row per student"):
        read_roster(path)
    path.write_text("student\nJane Doe\njane_doe\n", encoding="utf-8")
    with pytest.raises(CollectError, match="one student twice"):
        read_roster(path)
    path.write_text("student\nada\n\nben\n", encoding="utf-8")
    assert read_roster(path) == ["ada", "ben"]
    assert read_deadline("2027-01-15T23:59") == DEADLINE
    with pytest.raises(CollectError, match="give a date and time"):
        read_deadline("next friday")


def test_a_submission_made_from_another_release_is_told_so(tmp_path):
    edition = release.student_notebook(LESSON, "lesson.ipynb")
    write(edition, tmp_path / "class" / "ada" / "lesson.ipynb")
    edited = release.student_notebook(LESSON, "lesson.ipynb")  # the instructor changes a question's points
    edited.cells[3].metadata["nbgrader"]["points"] = 3
    write(edited, tmp_path / "instructor" / "lesson.ipynb")
    out = tmp_path / "grades.csv"
    grade_command.main([str(tmp_path / "class"), "--instructor", str(tmp_path / "instructor"), "--out", str(out)])
    total = rows_of(read_rows(out), "ada", "total")
    assert "made from another release of lesson.ipynb" in total[7]
    write(LESSON, tmp_path / "instructor" / "lesson.ipynb")  # the release it was made from: nothing to say
    grade_command.main([str(tmp_path / "class"), "--instructor", str(tmp_path / "instructor"), "--out", str(out)])
    assert "release" not in rows_of(read_rows(out), "ada", "total")[7]
