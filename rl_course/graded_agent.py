"""The lab's agent test: a trained policy, saved to a named weights file, driven without noise on fixed seeds.

Notebooks 05 and 06 end with it, on the student's own agent; the grader plays the same games from the
file a student hands in beside the notebook, and awards the test's points by the mean score. Anyone can
play them, as the grader does:

    python -m rl_course.graded_agent 05_td3_carracing td3_carracing_actor.pt
"""

from __future__ import annotations

import argparse
import json
from dataclasses import dataclass
from itertools import pairwise
from pathlib import Path

import gymnasium as gym
import numpy as np
import torch

from rl_course import pretrained
from rl_course.evaluation import Evaluation, evaluate
from rl_course.files import DamagedFileError


@dataclass(frozen=True)
class AgentTest:
    """One notebook's test: whose network and environment, which file, which seeds, how many points."""

    notebook: str  # the notebook's file name without ".ipynb"
    entry: str  # the registry entry whose actor network and task (its own reward) the games use
    weights_file: str  # what the notebook saves, and the grader reads beside the submitted notebook
    seeds: tuple[int, ...]  # game i is reset with seeds[i]: the notebook's public test tracks or courses, for practice
    points: float
    full_marks_at: float  # the mean score that earns every point; below it, points in proportion, none at 0
    frames_per_step: int  # the game's frames in one agent step (its action repeat), for the lab's "Length"
    seconds_per_game: float  # the grader's time for one game: many times a whole game's own on a loaded core

    def describe(self) -> str:
        return (f"practice: the test's {len(self.seeds)} games here (seeds {self.seeds[0]:,} to {self.seeds[-1]:,}); "
                f"the grade: the grader plays your own {self.weights_file} on {len(self.seeds)} other games, chosen "
                f"when grading, without noise, on the task's own reward: {self.points:g} points at a mean of "
                f"{self.full_marks_at:g} or more, in proportion below, none at a mean of 0 or less (or the lab's "
                "baseline and rank in the class, where your instructor grades so)")

    def points_for(self, mean: float) -> float:
        return round(self.points * min(max(mean / self.full_marks_at, 0.0), 1.0), 2)


TEST_SEEDS = tuple(range(pretrained.DEFAULT_EVALUATION_SEED, pretrained.DEFAULT_EVALUATION_SEED + 10))
AGENT_TESTS = {test.notebook: test for test in (
    AgentTest("05_td3_carracing", "carracing-td3", "td3_carracing_actor.pt", TEST_SEEDS, 5, 300, 4, 30),
    AgentTest("06_td3_bipedal", "bipedal-td3", "td3_bipedal_actor.pt", TEST_SEEDS, 5, 300, 1, 15),
)}


class AgentTestError(ValueError):
    """A weights file the test cannot play (missing, damaged, another network); the message says what to do."""


def agent_test(notebook: str) -> AgentTest:
    if notebook not in AGENT_TESTS:
        raise AgentTestError(f"no agent test for {notebook!r}; the notebooks with one: {', '.join(AGENT_TESTS)}")
    return AGENT_TESTS[notebook]


def save_policy(agent, test: AgentTest, folder: str | Path = ".") -> Path:
    """Write ``agent``'s actor to ``folder / test.weights_file`` (atomically), the file to hand in."""
    path = Path(folder) / test.weights_file
    agent.save(path, names=[pretrained.entry_of(test.entry)["policy_network"]])
    return path


def policy(test: AgentTest, weights: str | Path):
    """``observation -> action``: the actor saved at ``weights``, without noise, as the test drives it."""
    entry = pretrained.entry_of(test.entry)
    again = f"save it again with the notebook's last section, which writes {test.weights_file}"
    try:  # policy_network reads the file once; its errors get the student's remedy instead of the instructor's
        network = pretrained.policy_network(test.entry, entry, Path(weights))
    except FileNotFoundError:
        raise AgentTestError(f"{weights}: no such weights file; the notebook's last section writes "
                             f"{test.weights_file}") from None
    except DamagedFileError as error:
        raise AgentTestError(str(error).split("; ")[0] + f"; {again}") from None
    except pretrained.EntryError:  # torch's own message lists every mis-sized key
        raise AgentTestError(f"{weights} does not hold the actor of {test.notebook}'s agent ({entry['network_class']}, "
                             f"{entry['network']}); {again}") from None
    if not all(torch.isfinite(value).all() for value in network.state_dict().values() if value.is_floating_point()):
        raise AgentTestError(f"{weights} holds NaN or infinite weights: the run that saved them diverged; save the "
                             "actor of a run whose evaluations were finite")
    space = pretrained.make_env(entry).action_space
    low, high = network.action_low.numpy(), network.action_high.numpy()
    if not (np.allclose(low, space.low) and np.allclose(high, space.high)):
        raise AgentTestError(f"{weights}: its actor squashes actions into {low.tolist()} .. {high.tolist()}, not the "
                             f"task's {space.low.tolist()} .. {space.high.tolist()}: build the actor from the "
                             "environment's action_space.low and .high")
    return pretrained.network_policy(entry, network)


def play(test: AgentTest, weights: str | Path, episodes: int | None = None,
         max_steps: int | None = None, seeds: tuple[int, ...] | None = None) -> Evaluation:
    """The test's games with the actor saved at ``weights``: the first ``episodes`` of them (default all),
    each cut at ``max_steps`` agent steps (default: the task's own time limit); ``seeds``, where given, the
    tracks played instead of the test's (the grader's demo-day tracks)."""
    driver = policy(test, weights)
    env = pretrained.make_env(pretrained.entry_of(test.entry))
    if max_steps is not None:
        env = gym.wrappers.TimeLimit(env, max_steps)
    return evaluate(env, driver, (test.seeds if seeds is None else tuple(seeds))[:episodes])


def lab_report(test: AgentTest, games: Evaluation) -> str:
    """The lab's report of the games: each one's length in frames and its return, the average score, and the
    points it would earn."""
    lines = []
    for game, (length, total) in enumerate(zip(games.lengths, games.returns), start=1):
        lines.append(f"Episode: {game}\n\t\tLength: {test.frames_per_step * length}\n\t\t\t\tTotal reward: {total:.2f}")
    lines.append(f"average score: {games.mean:.2f}")
    if len(games.seeds) == len(test.seeds):
        lines.append(f"points: {test.points_for(games.mean):g} of {test.points:g}")
    else:
        lines.append(f"({len(games.seeds)} of the test's {len(test.seeds)} games: no points are counted)")
    return "\n".join(lines)


def held(evaluations: list, baseline: float) -> list | None:
    """The first evaluation ``(step, minutes, mean)`` at ``baseline`` or above whose next one is too: where a run
    holds it, not where one lucky evaluation touched it."""
    return next((one for one, following in pairwise(evaluations)
                 if one[2] >= baseline and following[2] >= baseline), None)


def homework_report(test: AgentTest, lab_steps: int) -> str:
    """The registry's homework runs of ``test``'s agent (``bench homework``), one line a seed: its mean on the
    unseen games at the lab budget's ``lab_steps``, where it first reached the test's full marks, where it held
    them, or what it reached instead; then the machine that measured them."""
    record, baseline = pretrained.entry_of(test.entry)["homework"], test.full_marks_at
    lines = [f"{record['steps']:,} agent steps at most, evaluated every {record['every']:,} on 10 games no notebook "
             f"plays (seeds {record['tracks'][0]:,} to {record['tracks'][1]:,}); a run stopped once two "
             f"evaluations in a row held {baseline:g}"]
    for run in record["runs"]:
        evaluations = run["evaluations"]
        at_lab = next(mean for step, _, mean in evaluations if step == lab_steps)
        first = next((one for one in evaluations if one[2] >= baseline), None)
        kept = held(evaluations, baseline)
        best = max(evaluations, key=lambda one: one[2])
        line = f"seed {run['seed']}: at {lab_steps:,} steps {at_lab:6.1f}; "
        if first is None:
            line += f"{baseline:g} not reached, best {best[2]:.1f} at {best[0]:,} ({best[1]} min of training)"
        else:
            line += f"{baseline:g} first at {first[0]:,} steps ({first[1]} min of training); " + (
                f"held from {kept[0]:,} ({kept[1]} min)" if kept else
                f"not held: {evaluations[-1][2]:.1f} at {evaluations[-1][0]:,}")
        lines.append(line + f"; {run['wall_minutes']} min in all, evaluations included")
    return "\n".join([*lines, f"measured on {record['hardware']}"])


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(prog="python -m rl_course.graded_agent",
                                     description="Play a notebook's agent test from a weights file, as the grader.")
    parser.add_argument("notebook", choices=sorted(AGENT_TESTS), help="the notebook whose test to play")
    parser.add_argument("weights", help="the weights file the notebook saved")
    parser.add_argument("--seeds", type=int, nargs="+", default=None,
                        help="the tracks (or courses) to play instead of the test's: the grader's demo-day seeds")
    parser.add_argument("--json", action="store_true", help="end with one JSON line: mean, points, returns")
    args = parser.parse_args(argv)
    test = AGENT_TESTS[args.notebook]
    # one torch thread: the rounding the notebooks drive with, and one core for each game the grader plays
    torch.set_num_threads(1)
    try:
        games = play(test, args.weights, seeds=args.seeds)
    except AgentTestError as error:
        parser.exit(2, f"error: {error}\n")
    print(lab_report(test, games))
    if args.json:
        print(json.dumps({"mean": round(games.mean, 2), "points": test.points_for(games.mean),
                          "seeds": list(games.seeds), "returns": [round(float(r), 2) for r in games.returns]}))


if __name__ == "__main__":
    main()
