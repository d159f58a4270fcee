"""The agent test of notebooks 05 and 06, graded: the weights file handed in beside the notebook, played on
the test's games by ``python -m rl_course.graded_agent`` in a process of its own, as a student can play it."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

from rl_course.graded_agent import AgentTest


def play_submitted(test: AgentTest, folder: Path, time_limit: float) -> tuple[float, str]:
    """``(points, message)`` of the file ``test.weights_file`` in ``folder``; a file that is missing,
    cannot be played, or plays past ``time_limit`` seconds scores no points, and the message says why."""
    path = folder / test.weights_file
    if not path.is_file():
        return 0.0, (f"no {test.weights_file} beside the notebook: its last section saves your agent's actor "
                          "there; hand it in with the notebook")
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
