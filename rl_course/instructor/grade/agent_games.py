"""The agent test of notebooks 05 and 06, graded: the weights file handed in beside the notebook, played on
the test's games by ``python -m rl_course.graded_agent`` in a process of its own, as a student can play it."""

from __future__ import annotations

import json
import subprocess
import sys

from rl_course.graded_agent import AgentTest
from rl_course.instructor.grade.collect import Submission


def play_submitted(test: AgentTest, submission: Submission, time_limit: float) -> tuple[float, str]:
    """``(points, message)`` of the weights file ``test.weights_file`` handed in with the notebook (whatever
    suffix the platform added to its name); a file that is missing, twice there, a link out of the hand-in,
    cannot be played, or plays past ``time_limit`` seconds scores no points, and the message says why."""
    found = submission.handed_in_file(test.weights_file)
    if found is None:
        return 0.0, (f"no {test.weights_file} handed in with the notebook: its last section saves your agent's "
                     "actor there; hand it in with the notebook")
    if isinstance(found, list):
        return 0.0, (f"{len(found)} files could be your {test.weights_file} ({', '.join(f.name for f in found)}): "
                     "hand in one")
    if not found.inside:
        return 0.0, f"{found.name} is a link to a file outside your hand-in: not followed; hand in the file itself"
    path = found.path
    command = [sys.executable, "-m", "rl_course.graded_agent", test.notebook, str(path.resolve()), "--json"]
    try:
        played = subprocess.run(command, capture_output=True, text=True, timeout=time_limit)
    except subprocess.TimeoutExpired:
        return 0.0, f"{test.weights_file}: its games ran past the time limit of {time_limit:g} s"
    if played.returncode != 0:
        lines = played.stderr.strip().splitlines() or [f"exit status {played.returncode}"]
        return 0.0, f"{test.weights_file} cannot be played: {lines[-1].removeprefix('error: ')}"
    result = json.loads(played.stdout.strip().splitlines()[-1])
    returns = ", ".join(f"{value:.1f}" for value in result["returns"])
    return result["points"], (
        f"mean {result['mean']:.1f} over {len(result['returns'])} games ({returns}); {result['points']:g} of "
        f"{test.points:g} points, full marks at a mean of {test.full_marks_at:g}")
