"""Play: the agent test of notebooks 05 and 06, the weights file handed in with the notebook played on the
demo-day tracks by ``python -m rl_course.graded_agent`` in a process of its own, as a student can play it."""

from __future__ import annotations

import json
import subprocess
import sys
import time

from rl_course.graded_agent import AgentTest
from rl_course.instructor.grade.collect import Submission
from rl_course.instructor.grade.demo_day import Games, actor_parameters


def games_time_limit(test: AgentTest, seeds: tuple[int, ...]) -> float:
    """The games' own time: ``test.seconds_per_game`` each, several times a game's own on a loaded core."""
    return test.seconds_per_game * len(seeds)


def play_submitted(test: AgentTest, submission: Submission, seeds: tuple[int, ...],
                   time_limit: float | None = None) -> Games:
    """The games of the weights file ``test.weights_file`` handed in with the notebook (whatever suffix the
    platform added to its name), on ``seeds``; a file that is missing, twice there, a link out of the hand-in,
    cannot be played, or plays past ``time_limit`` seconds (default :func:`games_time_limit`) is not played,
    and ``problem`` says why."""
    found = submission.handed_in_file(test.weights_file)
    if found is None:
        return Games(submission.student, problem=f"no {test.weights_file} handed in with the notebook: its last "
                     "section saves your agent's actor there; hand it in with the notebook")
    if isinstance(found, list):
        return Games(submission.student, problem=f"{len(found)} files could be your {test.weights_file} "
                     f"({', '.join(f.name for f in found)}): hand in one")
    if not found.inside:
        return Games(submission.student, problem=f"{found.name} is a link to a file outside your hand-in: not "
                     "followed; hand in the file itself")
    limit = time_limit or games_time_limit(test, seeds)
    command = [sys.executable, "-m", "rl_course.graded_agent", test.notebook, str(found.path.resolve()), "--json",
               "--seeds", *map(str, seeds)]
    started = time.perf_counter()
    try:
        played = subprocess.run(command, capture_output=True, text=True, timeout=limit)
    except subprocess.TimeoutExpired:
        return Games(submission.student, problem=f"{test.weights_file}: its {len(seeds)} games ran past their time "
                     f"limit of {limit:g} s")
    if played.returncode != 0:
        lines = played.stderr.strip().splitlines() or [f"exit status {played.returncode}"]
        return Games(submission.student, problem=f"{test.weights_file} cannot be played: "
                     f"{lines[-1].removeprefix('error: ')}")
    result = json.loads(played.stdout.strip().splitlines()[-1])
    return Games(submission.student, tuple(result["seeds"]), tuple(result["returns"]),
                 parameters=actor_parameters(found.path, test), seconds=time.perf_counter() - started)
