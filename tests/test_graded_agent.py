"""The lab's agent test of notebooks 05 and 06: the weights file a student hands in, played and graded.

The grader plays the file beside the submitted notebook: the shipped weights earn full marks, an untrained
actor none, a missing or unplayable file none with its reason, in the grades and the feedback files."""

import csv
import importlib
import re
from datetime import datetime

import numpy as np
import pytest
import torch
from nbformat.v4 import new_markdown_cell, new_notebook

from rl_course import graded_agent, pretrained
from rl_course.evaluation import Evaluation
from rl_course.instructor import release
from rl_course.instructor.grade import __main__ as grade_command
from rl_course.instructor.grade.agent_games import play_submitted
from rl_course.instructor.grade.collect import HandedIn, Submission
from tests.test_grade import write

BIPEDAL = graded_agent.agent_test("06_td3_bipedal")
CARRACING = graded_agent.agent_test("05_td3_carracing")


def untrained_actor(test, path, seed=1):
    """An actor of the test's network, as initialised, saved as a notebook saves one."""
    entry = pretrained.entry_of(test.entry)
    torch.manual_seed(seed)
    network_class = getattr(importlib.import_module(pretrained.NETWORKS[entry["network_class"]]),
                            entry["network_class"])
    torch.save({"agent": "TD3Agent", "networks": {"actor_net": network_class(**entry["network"]).state_dict()}}, path)
    return path


def test_points_grow_with_the_mean_up_to_full_marks():
    assert [BIPEDAL.points_for(mean) for mean in (-118.5, 0, 150, 299.9, 300, 325)] == [0, 0, 2.5, 5.0, 5, 5]
    assert BIPEDAL.points_for(299.0) == 4.98


def test_every_notebook_with_an_agent_test_plays_its_shipped_entry_on_the_recorded_test_seeds():
    for test in graded_agent.AGENT_TESTS.values():
        assert tuple(pretrained.recorded_test(test.entry).seeds) == test.seeds
        assert (release.DEFAULT_SOURCE / f"{test.notebook}.ipynb").is_file()


def test_a_notebook_without_an_agent_test_is_named_with_those_that_have_one():
    with pytest.raises(graded_agent.AgentTestError, match="05_td3_carracing, 06_td3_bipedal"):
        graded_agent.agent_test("04_ddpg")


def test_the_lab_report_lists_each_game_in_frames_then_the_average_and_the_points():
    games = Evaluation(CARRACING.seeds, np.linspace(250, 450, 10), np.full(10, 250))
    lines = graded_agent.lab_report(CARRACING, games).splitlines()
    assert lines[:3] == ["Episode: 1", "\t\tLength: 1000", "\t\t\t\tTotal reward: 250.00"]
    assert lines[-2:] == ["average score: 350.00", "points: 5 of 5"]
    assert len(lines) == 3 * 10 + 2


@pytest.mark.parametrize("content, reason", [
    (b"", "is not a readable weights file (it is empty); save it again with the notebook's last section"),
    (None, "does not hold the actor of 06_td3_bipedal's agent (Actor,"),
])
def test_a_file_that_cannot_be_played_is_named_in_one_line(tmp_path, content, reason):
    path = tmp_path / BIPEDAL.weights_file
    if content is None:
        untrained_actor(CARRACING, path)  # the other notebook's actor
    else:
        path.write_bytes(content)
    with pytest.raises(graded_agent.AgentTestError, match=re.escape(reason)) as error:
        graded_agent.play(BIPEDAL, path)
    assert "\n" not in str(error.value)


def test_a_notebook_saves_the_actor_that_the_test_then_drives(tmp_path):
    entry = pretrained.entry_of("bipedal-td3")

    class Saved:  # what save_policy asks of an agent: Agent.save
        def save(self, path, names):
            assert names == ["actor_net"]
            torch.save({"agent": "TD3Agent", "networks": {"actor_net": walker.state_dict()}}, path)

    walker = pretrained.load("bipedal-td3").network()
    path = graded_agent.save_policy(Saved(), BIPEDAL, tmp_path)
    assert path == tmp_path / "td3_bipedal_actor.pt"
    games = graded_agent.play(BIPEDAL, path, episodes=1, max_steps=30)
    assert games.lengths.tolist() == [30]
    report = graded_agent.lab_report(BIPEDAL, games)
    assert report.endswith("(1 of the test's 10 games: no points are counted)")
    assert entry["policy_network"] == "actor_net"


# ------------------------------------------------------------- the grader, on a class of notebook 06
def lesson_06():
    """An instructor notebook named as notebook 06, with one question and no check: no kernel runs, and the class's
    grades differ only by the weights each student hands in."""
    return new_notebook(cells=[new_markdown_cell("# 06, in short"), new_markdown_cell(
        "<!-- BEGIN ANSWER -->\nWalk.\n<!-- END ANSWER -->", metadata={"nbgrader": {
            "grade": True, "solution": True, "locked": False, "points": 1, "grade_id": "question_1"}})])


def hand_in(folder):
    """The files in ``folder`` handed in by one student, as the grader's collect stage gives them."""
    files = tuple(HandedIn(folder.name, path.name, path, True, datetime.now()) for path in folder.iterdir())
    return Submission(folder.name, folder / "notebook.ipynb", files=files)


@pytest.fixture(scope="module")
def walker_class(tmp_path_factory):
    root = tmp_path_factory.mktemp("walkers")
    lesson = lesson_06()
    write(lesson, root / "instructor" / "06_td3_bipedal.ipynb")
    edition = release.student_notebook(lesson, "06_td3_bipedal.ipynb")
    for student in ("shipped", "missing"):  # one kernel each: the other files are played without one, below
        write(edition, root / "submissions" / student / "06_td3_bipedal.ipynb")
    folder = root / "submissions"
    (folder / "shipped" / BIPEDAL.weights_file).write_bytes((pretrained.FOLDER / "bipedal-td3.pt").read_bytes())
    grade_command.main([str(folder), "--out", str(root / "grades.csv"), "--instructor", str(root / "instructor"),
                        "--jobs", "2"])
    with open(root / "grades.csv", newline="", encoding="utf-8") as file:
        table = list(csv.reader(file))
    return {"root": root, "rows": {(row[0], row[2]): row for row in table[1:]}}


def test_the_shipped_walker_earns_full_marks_and_a_missing_file_none_with_its_reason(walker_class):
    rows = walker_class["rows"]
    shipped = rows["shipped", "agent_test"]
    assert shipped[3:7] == ["played", "yes", "5", "5"]
    assert shipped[7].startswith("mean 325.") and shipped[7].endswith("5 of 5 points, full marks at a mean of 300")
    assert rows["missing", "agent_test"][3:8] == [
        "played", "no", "0", "5", "no td3_bipedal_actor.pt handed in with the notebook: its last section saves your "
        "agent's actor there; hand it in with the notebook"]
    assert rows["shipped", "total"][5:7] == ["5", "6"] and rows["missing", "total"][5:7] == ["0", "6"]  # + a question


def test_an_untrained_walker_earns_no_points_and_a_garbled_file_none_with_its_reason(tmp_path):
    (tmp_path / "untrained").mkdir()
    untrained_actor(BIPEDAL, tmp_path / "untrained" / BIPEDAL.weights_file)
    points, message = play_submitted(BIPEDAL, hand_in(tmp_path / "untrained"), 300)
    assert points == 0 and message.startswith("mean -11") and "0 of 5 points" in message, message
    (tmp_path / "garbled").mkdir()
    (tmp_path / "garbled" / BIPEDAL.weights_file).write_bytes(b"not a torch file")
    points, message = play_submitted(BIPEDAL, hand_in(tmp_path / "garbled"), 300)
    assert points == 0 and message.startswith("td3_bipedal_actor.pt cannot be played: ") and "garbled" in message


def test_the_feedback_file_shows_the_games_played(walker_class):
    text = (walker_class["root"] / "feedback" / "shipped" / "06_td3_bipedal.md").read_text(encoding="utf-8")
    assert "the checks and the agent test 5 of 5" in text
    assert "- `agent_test`, played: passed, 5/5. mean 325." in text


@pytest.mark.shipped
def test_the_shipped_car_earns_full_marks_and_an_untrained_one_none(tmp_path):
    (tmp_path / "shipped").mkdir()
    (tmp_path / "shipped" / CARRACING.weights_file).write_bytes((pretrained.FOLDER / "carracing-td3.pt").read_bytes())
    (tmp_path / "untrained").mkdir()
    untrained_actor(CARRACING, tmp_path / "untrained" / CARRACING.weights_file)
    assert play_submitted(CARRACING, hand_in(tmp_path / "shipped"), 600)[0] == 5
    points, message = play_submitted(CARRACING, hand_in(tmp_path / "untrained"), 600)
    assert points == 0 and message.startswith("mean -"), message
