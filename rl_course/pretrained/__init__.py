"""Weights trained by full-budget runs, shipped with the course, and how to reproduce them.

``registry.json`` lists each entry: the environment, the hyperparameters and
budget of the run, the command that reproduces it, and the wall time and
hardware it took. Beside it, ``NAME.npz`` holds the run's learning curves of
all its seeds (and, for tabular entries, the Q-table), and ``NAME.pt`` the
policy weights of deep entries (the Q-network only, no optimiser or buffer).

    python -m rl_course.pretrained list
    python -m rl_course.pretrained show NAME
    python -m rl_course.pretrained evaluate NAME --episodes N [--seed S]
    python -m rl_course.pretrained train NAME      # the instructor's: rl_course.instructor.training
"""

from __future__ import annotations

import importlib
import json
from dataclasses import dataclass
from pathlib import Path

import gymnasium as gym
import numpy as np
import torch

from rl_course import tabular
from rl_course.envs import make_atari, make_bipedal, make_carracing
from rl_course.evaluation import Evaluation, evaluate
from rl_course.files import DamagedFileError, read_torch_file

FOLDER = Path(__file__).resolve().parent
REGISTRY = FOLDER / "registry.json"
DEFAULT_EVALUATION_SEED = 10_000  # episode i of an evaluation is reset with seed S + i; far from training seeds


# a registry entry's network class -> the module that defines it, imported when an entry asks for it: an
# entry of notebook 02 loads none of the later notebooks' lessons
NETWORKS = {"QNetwork": "rl_course.networks", "NatureCNN": "rl_course.lessons.dqn_pong",
            "Actor": "rl_course.networks", "PixelActor": "rl_course.networks",
            "PixelActorCritic": "rl_course.networks"}


def make_env(entry: dict, **kwargs) -> gym.Env:
    """The environment of a registry entry: ``gym.make``, or a course maker (``"atari"``, ...) with its arguments.

    A training reward is named by its lesson's settings (``grass_penalty``: ``GrassPenalty``'s keyword
    arguments; ``fall_penalty``: ``FallPenalty``'s penalty) and composed here, where the lessons are loaded.
    """
    env_kwargs = {**entry.get("env_kwargs", {}), **kwargs}
    if entry.get("env_maker") == "atari":
        return make_atari(entry["env_id"], **env_kwargs)
    if entry.get("env_maker") == "carracing":
        grass_penalty = env_kwargs.pop("grass_penalty", None)
        if grass_penalty is not None:
            from rl_course.lessons.td3_carracing import GrassPenalty  # notebook 05's lesson, loaded where it is used
            env_kwargs["reward_wrapper"] = lambda env: GrassPenalty(env, **grass_penalty)
        return make_carracing(**env_kwargs)
    if entry.get("env_maker") == "bipedal":
        fall_penalty = env_kwargs.pop("fall_penalty", None)
        if fall_penalty is not None:
            from rl_course.lessons.td3_bipedal import FallPenalty  # notebook 06's lesson, loaded where it is used
            env_kwargs["reward_wrapper"] = lambda env: FallPenalty(env, fall_penalty)
        return make_bipedal(**env_kwargs)
    return gym.make(entry["env_id"], **env_kwargs)


@dataclass(frozen=True)
class Pretrained:
    """One registry entry with its arrays loaded."""

    name: str
    entry: dict
    arrays: dict

    def make_env(self, **kwargs) -> gym.Env:
        return make_env(self.entry, **kwargs)

    def policy(self):
        """``observation -> action`` for evaluation: greedy on the shipped Q-table or Q-network, or the actor."""
        if self.entry["algorithm"] == "q_learning":
            return tabular.greedy_policy(self.arrays["q_table"])
        return network_policy(self.entry, self.network())

    def network(self) -> torch.nn.Module:
        """The shipped policy network (Q-network or actor) of a deep entry, in evaluation mode."""
        return policy_network(self.name, self.entry, FOLDER / self.entry["weights"])

    def final_policy(self):
        """The policy of the run's last evaluation, where the entry ships it (``final_weights``) beside the
        chosen weights: what the run ended with, to compare with what it shipped."""
        if "final_weights" not in self.entry:
            raise KeyError(f"{self.name} ships only its chosen weights; an entry with \"final_weights\" ships the "
                           "last evaluation's too")
        return network_policy(self.entry, policy_network(self.name, self.entry, FOLDER / self.entry["final_weights"]))

    @property
    def curves(self) -> np.ndarray:
        """Tabular: per-episode returns ``(n_seeds, n_episodes)``; deep: evaluation returns ``(n_seeds, n_evals)``."""
        return self.arrays["curves"]


def policy_network(name: str, entry: dict, path: Path) -> torch.nn.Module:
    """The policy network of deep entry ``name`` with the weights saved at ``path``, in evaluation mode."""
    network_class = getattr(importlib.import_module(NETWORKS[entry["network_class"]]), entry["network_class"])
    network = network_class(**entry["network"])
    saved = read_torch_file(path, "cpu", "weights file", f"reproduce it with `{entry['command']}`")
    weights = saved.get("networks", {})
    if entry["policy_network"] not in weights:
        raise DamagedFileError(f"{path} holds no weights of {entry['policy_network']!r} (it has {sorted(weights)}); "
                               f"reproduce it with `{entry['command']}`")
    try:
        network.load_state_dict(weights[entry["policy_network"]])
    except RuntimeError as error:  # torch names the missing, unexpected and mis-sized keys
        raise EntryError(f"{name}: {path.name} does not fit the registry's network "
                         f"{entry['network']}:\n{error}") from None
    return network.eval()


def network_policy(entry: dict, network: torch.nn.Module):
    """``observation -> action``: the actor of a DDPG or TD3 entry, a PPO entry's policy driven greedily (the
    mean of its Beta, :attr:`rl_course.distributions.BoundedBeta.greedy`), greedy on a DQN entry's Q-network."""
    if entry["algorithm"] in ("ddpg", "td3"):
        from rl_course.lessons.ddpg import deterministic_policy  # notebook 04's lesson, for its entries and later ones
        return deterministic_policy(network)
    if entry["algorithm"] == "ppo":
        def greedy_drive(observation):
            with torch.no_grad():
                return network.policy(torch.as_tensor(observation).unsqueeze(0)).greedy[0].numpy()
        return greedy_drive

    def greedy(observation):
        with torch.no_grad():
            return int(network(torch.as_tensor(observation).unsqueeze(0)).argmax(dim=1).item())
    return greedy


class UnknownEntryError(KeyError):
    """No registry entry of that name; the message lists the known ones."""


class EntryError(ValueError):
    """A registry entry that is not written right, or cannot do what was asked of it; the message says what to
    change."""


def registry() -> dict:
    return json.loads(REGISTRY.read_text(encoding="utf-8"))


def entry_of(name: str) -> dict:
    entries = registry()
    if name not in entries:
        raise UnknownEntryError(f"no pretrained entry {name!r}; known: {', '.join(sorted(entries))}")
    return entries[name]


def load(name: str) -> Pretrained:
    entry = entry_of(name)
    with np.load(shipped_file(entry["file"], entry["command"])) as data:
        arrays = {key: data[key] for key in data.files}
    return Pretrained(name, entry, arrays)


def shipped_file(file: str, command: str) -> Path:
    """The path of a file shipped beside the registry; missing, an error names the command that writes it."""
    path = FOLDER / file
    if not path.exists():
        raise FileNotFoundError(f"{path.name} is missing; reproduce it with `{command}`")
    return path


def evaluate_pretrained(name: str, episodes: int, seed: int = DEFAULT_EVALUATION_SEED) -> Evaluation:
    """Evaluate entry ``name`` on ``episodes`` episodes, episode ``i`` reset with seed ``seed + i``."""
    pretrained = load(name)
    return evaluate(pretrained.make_env(), pretrained.policy(), range(seed, seed + episodes))


def recorded_test(name: str) -> Evaluation:
    """The test episodes recorded when entry ``name`` was shipped, on the hardware ``test_hardware`` names.

    The record is what a notebook prints and compares: driving a trained network is chaotic, and a
    processor (or math library) that rounds the network's sums otherwise plays other games from the
    same seeds. :func:`replayed_test` plays them on this machine.
    """
    entry = entry_of(name)
    if "test" not in entry:
        raise KeyError(f"{name} has no recorded test; record it with "
                       f"`python -m rl_course.pretrained evaluate {name} --record`")
    return Evaluation(tuple(entry["test"]["seeds"]), np.array(entry["test"]["returns"], dtype=float),
                      np.array(entry["test"]["lengths"], dtype=int))


def test_hardware(name: str) -> str:
    """The machine that recorded entry ``name``'s test."""
    return entry_of(name)["test"]["hardware"]


def replayed_test(name: str, episodes: int) -> str:
    """The first ``episodes`` games of entry ``name``'s recorded test, played again on this machine, beside
    the record: a table of seed, the recorded and this machine's return and length, and a closing line.

    The two may differ (see :func:`recorded_test`); the weights are checked by the course's tests, on many
    games, not by this replay.
    """
    record = recorded_test(name)
    if not 1 <= episodes <= len(record.seeds):
        raise ValueError(f"episodes must be 1 to {len(record.seeds)}, the recorded games; got {episodes}")
    run = load(name)
    here = evaluate(run.make_env(), run.policy(), record.seeds[:episodes])
    lines = [f"{'seed':>8}{'recorded':>11}{'here':>10}{'steps':>8}{'here':>7}"]
    lines += [f"{seed:>8}{record.returns[i]:>11.2f}{here.returns[i]:>10.2f}{record.lengths[i]:>8}{here.lengths[i]:>7}"
              for i, seed in enumerate(here.seeds)]
    same = sum(abs(here.returns[i] - record.returns[i]) < 1e-3 for i in range(episodes))
    lines.append(f"{same} of {episodes} games as recorded on {test_hardware(name)}; the others are this "
                 "machine's own (its rounding of the network's sums)")
    return "\n".join(lines)


def provenance(name: str) -> str:
    """How entry ``name``'s run was made, one line a fact: what a notebook's closing cell prints
    (``python -m rl_course.pretrained show NAME``)."""
    entry = entry_of(name)
    lines = [f"{name}: {entry['algorithm']} on {entry['env_id']}, for {entry['notebook']}",
             f"  budget     {entry['budget']}",
             f"  seeds      {entry['seeds']}",
             f"  command    {entry['command']}",
             f"  took       {duration(entry['wall_time_s'])}, evaluations included" if entry.get("wall_time_s")
             else "  took       - (not trained yet)",
             f"  on         {entry.get('hardware', '-')}"]
    if "lab_timing" in entry:
        timing = entry["lab_timing"]
        lines.append(f"  lab budget {timing['steps']:,} steps of training, the notebook in "
                     f"{duration(timing['seconds'])} on {timing['hardware']}")
    if "finalists" in entry:
        lines.append(f"  shipped    the best of its {entry['finalists']} best evaluations, replayed on "
                     f"{len(entry['validation_seeds'])} validation games")
    elif entry.get("keep") == "best":
        lines.append("  shipped    the weights of its best evaluation")
    if "final_weights" in entry:
        lines.append(f"  and        the weights of its last evaluation, {entry['final_weights']}")
    lines.append("  hyperparameters " + json.dumps(entry.get("hyperparameters", {}), ensure_ascii=False))
    return "\n".join(lines)


def origin(name: str) -> str:
    """Where entry ``name``'s run came from, in one line: a notebook's closing cell (the rest is
    :func:`provenance`, ``python -m rl_course.pretrained show NAME``)."""
    entry = entry_of(name)
    took = (f", trained in {duration(entry['wall_time_s'])} on {entry.get('hardware', '-')}"
            if entry.get("wall_time_s") else ", not trained yet")
    return f"the shipped {name}: {entry['budget']}{took}"


def duration(seconds: float) -> str:
    """``seconds`` as a person reads a run's length: "45 s", "12 min", "3.5 h"."""
    if seconds < 100:
        return f"{seconds:.0f} s"
    if seconds < 6000:
        return f"{seconds / 60:.0f} min"
    return f"{seconds / 3600:.1f} h"
