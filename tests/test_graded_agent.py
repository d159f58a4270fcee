"""The lab's agent test of notebooks 05 and 06: the weights file a student hands in, played and graded.

The grader plays the file beside the submitted notebook: the shipped weights earn full marks, an untrained
actor none, a missing or unplayable file none with its reason, in the grades and the feedback files."""

import csv
import importlib
import os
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
from rl_course.instructor.grade import demo_day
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


def test_the_homework_report_says_where_each_run_reached_held_or_missed_the_baseline(monkeypatch):
    entry = {**pretrained.entry_of("bipedal-td3"), "homework": {
        "steps": 40_000, "every": 10_000, "tracks": [60_000, 60_009], "hardware": "a laptop", "runs": [
            {"seed": 0, "evaluations": [[10_000, 1.0, 50.0], [20_000, 2.0, 310.0], [30_000, 3.0, 320.0]],
             "wall_minutes": 3.5},
            {"seed": 1, "evaluations": [[10_000, 1.0, 40.0], [20_000, 2.0, 301.0], [30_000, 3.0, 200.0],
                                        [40_000, 4.0, 250.0]], "wall_minutes": 4.5},
            {"seed": 2, "evaluations": [[10_000, 1.0, 20.0], [20_000, 2.0, 120.0], [30_000, 3.0, 90.0],
                                        [40_000, 4.0, 80.0]], "wall_minutes": 4.5}]}}
    monkeypatch.setattr(graded_agent.pretrained, "entry_of", lambda name: entry)
    lines = graded_agent.homework_report(graded_agent.agent_test("06_td3_bipedal"), lab_steps=10_000).splitlines()
    assert lines[1] == ("seed 0: at 10,000 steps   50.0; 300 first at 20,000 steps (2.0 min of training); held from "
                        "20,000 (2.0 min); 3.5 min in all, evaluations included")
    assert "300 first at 20,000 steps (2.0 min of training); not held: 250.0 at 40,000" in lines[2]
    assert "300 not reached, best 120.0 at 20,000 (2.0 min of training)" in lines[3]
    assert lines[-1] == "measured on a laptop"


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


# ------------------------------------------------------------- the grader's demo day, on a class of notebook 06
DEMO_SEEDS = (31_000, 31_001, 31_002)  # the instructor's demo-day courses: none of the notebook's


def hand_in(folder):
    """The files in ``folder`` handed in by one student, as the grader's collect stage gives them."""
    files = tuple(HandedIn(folder.name, path.name, path, True, datetime.now()) for path in folder.iterdir())
    return Submission(folder.name, folder / "notebook.ipynb", files=files)


def perturbed(state, scale, seed):
    generator = torch.Generator().manual_seed(seed)
    return {name: value + scale * value.abs().mean() * torch.randn(value.shape, generator=generator)
            if value.is_floating_point() and not name.startswith("action_") else value for name, value in state.items()}


def lesson_06():
    """An instructor notebook named as notebook 06, with one question and no check: no kernel runs, and the class's
    grades differ only by the weights each student hands in."""
    return new_notebook(cells=[new_markdown_cell("# 06, in short"), new_markdown_cell(
        "<!-- BEGIN ANSWER -->\nWalk.\n<!-- END ANSWER -->", metadata={"nbgrader": {
            "grade": True, "solution": True, "locked": False, "points": 1, "grade_id": "question_1"}})])


def demo_class(root):
    """A class handing in: the course's walker, a fine-tuned copy of it, a link to another's file, NaN weights,
    an actor of other bounds, two identical files, three honest (untrained) agents, and no file."""
    lesson = lesson_06()
    write(lesson, root / "instructor" / "06_td3_bipedal.ipynb")
    edition = release.student_notebook(lesson, "06_td3_bipedal.ipynb")
    folder = root / "submissions"
    students = ["shipped", "finetuned", "linked", "nan", "bounds", "twin_a", "twin_b", "honest1", "honest2",
                "honest3", "missing"]
    for student in students:
        write(edition, folder / student / "06_td3_bipedal.ipynb")
    weights = BIPEDAL.weights_file
    shipped = torch.load(pretrained.FOLDER / "bipedal-td3.pt", weights_only=True)
    (folder / "shipped" / weights).write_bytes((pretrained.FOLDER / "bipedal-td3.pt").read_bytes())
    torch.save({"networks": {"actor_net": perturbed(shipped["networks"]["actor_net"], 0.02, 0)}},
               folder / "finetuned" / weights)
    for seed, student in enumerate(("honest1", "honest2", "honest3"), start=11):
        untrained_actor(BIPEDAL, folder / student / weights, seed=seed)
    os.symlink(folder / "honest1" / weights, folder / "linked" / weights)
    nan = torch.load(folder / "honest1" / weights, weights_only=True)
    nan["networks"]["actor_net"]["body.0.weight"][0, 0] = float("nan")
    torch.save(nan, folder / "nan" / weights)
    bounds = torch.load(folder / "honest2" / weights, weights_only=True)
    bounds["networks"]["actor_net"]["action_high"] = torch.full((4,), 2.0)
    torch.save(bounds, folder / "bounds" / weights)
    untrained_actor(BIPEDAL, folder / "twin_a" / weights, seed=5)
    (folder / "twin_b" / weights).write_bytes((folder / "twin_a" / weights).read_bytes())
    return folder


@pytest.fixture(scope="module")
def walker_class(tmp_path_factory):
    root = tmp_path_factory.mktemp("walkers")
    folder = demo_class(root)
    grade_command.main([str(folder), "--out", str(root / "grades.csv"), "--instructor", str(root / "instructor"),
                        "--jobs", "2", "--agent-seeds", "31000-31002"])
    with open(root / "grades.csv", newline="", encoding="utf-8") as file:
        table = list(csv.reader(file))
    return {"root": root, "rows": {(row[0], row[2]): row for row in table[1:]}}


def agent_row(walker_class, student):
    return walker_class["rows"][student, "agent_test"]


def test_a_class_s_own_agents_are_played_on_the_demo_day_tracks_and_the_others_score_nothing_with_a_reason(
        walker_class):
    for student in ("honest1", "honest2", "honest3"):
        row = agent_row(walker_class, student)
        assert row[3] == "played" and "over 3 demo-day tracks (seeds 31000, 31001, 31002)" in row[7], row
    reasons = {"shipped": "not your own agent: its actor is the course's shipped bipedal-td3.pt",
               "finetuned": "not your own agent: its actor is the course's shipped bipedal-td3.pt, or derived from it",
               "linked": "is a link to a file outside your hand-in: not followed",
               "nan": "holds NaN or infinite weights",
               "bounds": "its actor squashes actions into [-1.0, -1.0, -1.0, -1.0] .. [2.0, 2.0, 2.0, 2.0], not the "
                         "task's",
               "missing": "no td3_bipedal_actor.pt handed in with the notebook"}
    for student, reason in reasons.items():
        row = agent_row(walker_class, student)
        assert row[5] == "0" and reason in row[7], (student, row[7])
    assert "mean 3" in agent_row(walker_class, "shipped")[7]  # played all the same: the leaderboard shows it


def test_two_students_with_the_same_file_are_flagged_on_both_rows_not_zeroed(walker_class):
    for one, other in (("twin_a", "twin_b"), ("twin_b", "twin_a")):
        row = agent_row(walker_class, one)
        assert f"the same file as {other}'s: for the instructor to look at" in row[7]
        assert "not your own" not in row[7]


def test_the_leaderboard_ranks_the_class_s_own_agents_and_shows_every_game(walker_class):
    root = walker_class["root"]
    with open(root / "leaderboard-06_td3_bipedal.csv", newline="", encoding="utf-8") as file:
        rows = list(csv.DictReader(file))
    ranked = [row for row in rows if row["rank"]]
    assert {row["student"] for row in ranked} == {"honest1", "honest2", "honest3", "twin_a", "twin_b"}
    assert [float(row["mean"]) for row in ranked] == sorted((float(row["mean"]) for row in ranked), reverse=True)
    assert set(rows[0]) >= {"seed 31000", "seed 31001", "seed 31002", "standard_error", "points", "note"}
    page = (root / "leaderboard-06_td3_bipedal.html").read_text(encoding="utf-8")
    assert "data:image/png;base64," in page and "honest1" in page and "31000, 31001, 31002" in page
    text = (root / "feedback" / "shipped" / "06_td3_bipedal.md").read_text(encoding="utf-8")
    assert "seeds 31000, 31001, 31002" in text and "not your own agent" in text


def test_the_lab_scheme_gives_the_baseline_tiers_and_a_share_for_the_rank():
    games = [demo_day.Games(name, (1, 2), returns) for name, returns in
             (("a", (320.0, 330.0)), ("b", (150.0, 160.0)), ("c", (-50.0, -60.0)))]
    scored = demo_day.points(games, BIPEDAL, "lab", (15, 35))
    assert scored == {"a": 5.0, "b": pytest.approx(5 * (5 + 17.5) / 50, abs=0.01), "c": 0.0}
    assert demo_day.points(games, BIPEDAL, "linear", (15, 35)) == {"a": 5, "b": 2.58, "c": 0}
    assert demo_day.ranks([3.0, 5.0, 5.0, 1.0]) == [3, 1, 1, 4]


def test_demo_day_seeds_are_the_instructor_s_or_drawn_once_and_kept_never_the_notebooks(tmp_path):
    assert demo_day.parse_seeds("31000-31002") == (31000, 31001, 31002)
    assert demo_day.parse_seeds("5,17,23") == (5, 17, 23)
    (tmp_path / "seeds.txt").write_text("7 8 9\n")
    assert demo_day.parse_seeds(str(tmp_path / "seeds.txt")) == (7, 8, 9)
    drawn = demo_day.demo_seeds(None, tmp_path)
    assert demo_day.demo_seeds(None, tmp_path) == drawn  # a regrade plays the same tracks
    assert all(set(seeds).isdisjoint(BIPEDAL.seeds) and len(seeds) == 10 for seeds in drawn.values())
    with pytest.raises(demo_day.DemoDayError, match="public test tracks"):
        demo_day.demo_seeds("10000-10004", tmp_path)
    with pytest.raises(demo_day.DemoDayError, match="give a range"):
        demo_day.parse_seeds("soon")


def test_an_untrained_walker_earns_no_points_and_a_garbled_file_none_with_its_reason(tmp_path):
    (tmp_path / "untrained").mkdir()
    untrained_actor(BIPEDAL, tmp_path / "untrained" / BIPEDAL.weights_file)
    games = play_submitted(BIPEDAL, hand_in(tmp_path / "untrained"), DEMO_SEEDS)
    assert not games.problem and games.mean < 0 and BIPEDAL.points_for(games.mean) == 0
    (tmp_path / "garbled").mkdir()
    (tmp_path / "garbled" / BIPEDAL.weights_file).write_bytes(b"not a torch file")
    games = play_submitted(BIPEDAL, hand_in(tmp_path / "garbled"), DEMO_SEEDS)
    assert games.problem.startswith("td3_bipedal_actor.pt cannot be played: ") and "garbled" in games.problem


@pytest.mark.shipped
def test_the_shipped_car_is_not_a_student_s_own_and_an_untrained_one_plays(tmp_path):
    for student in ("shipped", "untrained"):
        (tmp_path / student).mkdir()
    (tmp_path / "shipped" / CARRACING.weights_file).write_bytes((pretrained.FOLDER / "carracing-td3.pt").read_bytes())
    untrained_actor(CARRACING, tmp_path / "untrained" / CARRACING.weights_file)
    games = [play_submitted(CARRACING, hand_in(tmp_path / student), DEMO_SEEDS[:2]) for student in ("shipped",
                                                                                                   "untrained")]
    demo_day.check_originality(games, CARRACING)
    assert games[0].problem.startswith("not your own agent") and games[0].mean > 300
    assert not games[1].problem and games[1].mean < 0
