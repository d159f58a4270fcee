"""The shipped weights still solve their tasks, on this machine, whatever its processor.

A notebook prints each shipped run's test as it was recorded, and asserts nothing about it: another
processor rounds the network's sums otherwise and plays other games from the same seeds. Whether
the weights are still good is this file's question, asked on many games, of a mean, with a margin
below what the record shows, so that it holds on any processor and fails on weights that no longer
solve the task.
"""

import pytest
import torch

from rl_course import pretrained, tabular
from rl_course.evaluation import evaluate

# minutes of games: `.ci/run` plays them in its second pass, on other math kernels; `pytest -m shipped` alone
pytestmark = pytest.mark.shipped

# entry: (episodes, the lowest mean that still solves the task), each well below the record's mean
DEEP_ENTRIES = {
    "cartpole-dqn": (20, 475.0),  # the task's own bar; recorded: 500 on all 20
    "pendulum-ddpg": (20, -200.0),  # swung up and held; recorded: -119.4 ± 82.4
    "pong-dqn": (5, 15.0),  # games won by a wide margin; recorded: 20.4, all won
    "bipedal-td3": (10, 250.0),  # a fall costs about 100 of a walk's 325: two falls in ten still pass
    "carracing-td3": (10, 400.0),  # recorded: 685.5 ± 183.6, a mean's standard error of 58
    "carracing-ppo": (10, 600.0),  # recorded: 831.5 ± 68.1, a mean's standard error of 21.5
    "carracing-dqn": (10, 400.0),  # recorded: 665.7 ± 239.8, a mean's standard error of 76
}


@pytest.mark.parametrize("name", DEEP_ENTRIES)
def test_the_shipped_network_still_solves_its_task(name):
    episodes, lowest = DEEP_ENTRIES[name]
    torch.set_num_threads(1)
    result = pretrained.evaluate_pretrained(name, episodes, seed=pretrained.DEFAULT_EVALUATION_SEED)
    assert result.mean >= lowest, (f"{name}: a mean of {result.mean:.1f} on {episodes} test episodes, below "
                                   f"{lowest}; retrain it with `{pretrained.entry_of(name)['command']}`")


@pytest.mark.parametrize("name", ["frozenlake-4x4-q", "frozenlake-8x8-q"])
def test_the_shipped_q_table_is_close_to_the_optimum(name):
    run = pretrained.load(name)
    lake, seeds = run.make_env(), range(10_000, 11_000)
    optimal_q = tabular.value_iteration(lake, run.entry["hyperparameters"]["gamma"])
    optimal = evaluate(lake, tabular.greedy_policy(optimal_q), seeds)
    learned = evaluate(lake, run.policy(), seeds)
    assert optimal.mean - learned.mean <= 0.05, (f"{name}: {optimal.mean - learned.mean:.3f} below the optimum; "
                                                 f"retrain it with `{run.entry['command']}`")


def test_the_flat_ground_walker_fails_on_hardcore_terrain():
    """What notebook 06 shows: the walker learnt its course, not walking in general."""
    walker = pretrained.load("bipedal-td3")
    hard = evaluate(walker.make_env(hardcore=True), walker.policy(), range(10_000, 10_005))
    assert hard.mean < 100, f"a mean of {hard.mean:.1f} on hardcore terrain: notebook 06's section on it is wrong"
