"""Grading survives any file: each kind of malformed submission gets a row per check with zero points
and a one-line reason, a link out of the submissions folder is not followed, and the rest of the class
is graded."""

import json
import os

import nbformat
import pytest

from rl_course.instructor.grade import grade
from tests.test_grade import answered, tiny_lesson, write

NAME = "lesson.ipynb"


def notebook_json(**changes) -> bytes:
    """A notebook's JSON with ``changes`` to its top level."""
    return json.dumps({"cells": [], "metadata": {}, "nbformat": 4, "nbformat_minor": 5, **changes}).encode()


MALFORMED = {  # student: (the file's bytes, the reason its rows give)
    "cells_of_numbers": (notebook_json(cells=[1]), "not a notebook: cell 0 is a int, not a cell object"),
    "source_a_number": (notebook_json(cells=[{"cell_type": "code", "source": 3, "metadata": {}}]),
                        "not a notebook: cell 0's source is neither text nor a list of lines"),
    "id_a_list": (notebook_json(cells=[{"cell_type": "code", "source": "", "id": ["a"]}]),
                  "not a notebook: cell 0 has no cell_type, or an id that is not text"),
    "metadata_a_list": (notebook_json(metadata=[]), "not a notebook: its metadata is not an object"),
    "a_list": (b"[1, 2]", "not a notebook: the JSON is a list, not an object with a list of cells"),
    "nbformat_3": (json.dumps({"nbformat": 3, "worksheets": [{"cells": []}], "metadata": {}}).encode(),
                   "not a notebook: nbformat 3, where the course's notebooks are nbformat 4: open it in JupyterLab "
                   "and save it again"),
    "utf16": ('{"cells": []}'.encode("utf-16"), "not valid JSON: the file is not UTF-8 text"),
    "binary": (bytes(range(256)) * 4, "not valid JSON: the file is not UTF-8 text"),
    "empty": (b"", "the file is empty"),
}


@pytest.fixture(scope="module")
def graded_class(tmp_path_factory):
    root = tmp_path_factory.mktemp("malformed")
    instructor, submissions = root / "instructor", root / "submissions"
    lesson = tiny_lesson()
    write(lesson, instructor / NAME)
    write(answered(lesson, NAME), submissions / "good" / NAME)
    for student, (data, _) in MALFORMED.items():
        (submissions / student).mkdir(parents=True)
        (submissions / student / NAME).write_bytes(data)
    (submissions / "folder" / NAME).mkdir(parents=True)  # a folder named like the notebook
    secret = root / "secret.ipynb"  # outside the submissions: the link must not lead the grader there
    nbformat.write(answered(lesson, NAME), secret)
    (submissions / "link_out").mkdir()
    os.symlink(secret, submissions / "link_out" / NAME)
    (submissions / "broken_link").mkdir()
    os.symlink(submissions / "broken_link" / "gone.ipynb", submissions / "broken_link" / NAME)
    (submissions / "with_bom").mkdir()
    (submissions / "with_bom" / NAME).write_bytes(b"\xef\xbb\xbf" + nbformat.writes(answered(lesson, NAME)).encode())
    graded = grade([submissions], instructor, time_limit=60, jobs=2)
    return {g.student: g for g in graded}, secret


def test_each_malformed_file_gets_zero_on_every_check_with_its_reason(graded_class):
    graded, secret = graded_class
    reasons = {student: reason for student, (_, reason) in MALFORMED.items()}
    reasons["folder"] = "a folder, not a notebook file"
    reasons["link_out"] = f"a link to {secret.resolve()}, outside its student's hand-in: not followed"
    reasons["broken_link"] = "cannot be read: No such file or directory"
    for student, reason in reasons.items():
        notebook = graded[student]
        assert notebook.notes == [reason], (student, notebook.notes)
        assert len(notebook.grades) == 4 and notebook.points == 0 and notebook.max_points == 4, student
        assert all(g.message == f"not graded: {reason}" and "\n" not in g.message for g in notebook.grades)


def test_the_rest_of_the_class_is_graded(graded_class):
    graded, _ = graded_class
    assert graded["good"].points == graded["good"].max_points == 4
    assert graded["with_bom"].points == 4  # a byte-order mark is no reason to fail a student
