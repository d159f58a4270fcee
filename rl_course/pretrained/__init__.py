"""Weights trained by full-budget runs, shipped with the course, and how to reproduce them.

``registry.json`` lists each entry: the environment, the hyperparameters and
budget of the run, the command that reproduces it, and the wall time and
hardware it took. Beside it, ``NAME.npz`` holds the policy (a Q-table or
policy weights only) and ``curves``, the per-episode returns of the run's
seeds ``(n_seeds, n_episodes)``, for the notebook's learning curve.

    python -m rl_course.pretrained list
    python -m rl_course.pretrained evaluate NAME --episodes N [--seed S]
    python -m rl_course.pretrained train NAME
"""

from __future__ import annotations

import json
import platform
import time
from dataclasses import dataclass
from pathlib import Path

import gymnasium as gym
import numpy as np

from rl_course import tabular
from rl_course.checkpoints import atomic_write
from rl_course.evaluation import Evaluation, evaluate

FOLDER = Path(__file__).resolve().parent
REGISTRY = FOLDER / "registry.json"
DEFAULT_EVALUATION_SEED = 10_000  # episode i of an evaluation is reset with seed S + i; far from training seeds


@dataclass(frozen=True)
class Pretrained:
    """One registry entry with its arrays loaded."""

    name: str
    entry: dict
    arrays: dict

    def make_env(self, **kwargs) -> gym.Env:
        return gym.make(self.entry["env_id"], **self.entry.get("env_kwargs", {}), **kwargs)

    def policy(self):
        """``observation -> action`` for evaluation: greedy on the shipped Q-table."""
        return tabular.greedy_policy(self.arrays["q_table"])

    @property
    def curves(self) -> np.ndarray:
        return self.arrays["curves"]


def registry() -> dict:
    return json.loads(REGISTRY.read_text())


def entry_of(name: str) -> dict:
    entries = registry()
    if name not in entries:
        raise KeyError(f"no pretrained entry {name!r}; known: {', '.join(sorted(entries))}")
    return entries[name]


def load(name: str) -> Pretrained:
    entry = entry_of(name)
    path = FOLDER / entry["file"]
    if not path.exists():
        raise FileNotFoundError(f"{path.name} is missing; reproduce it with `{entry['command']}`")
    with np.load(path) as data:
        arrays = {key: data[key] for key in data.files}
    return Pretrained(name, entry, arrays)


def evaluate_pretrained(name: str, episodes: int, seed: int = DEFAULT_EVALUATION_SEED) -> Evaluation:
    """Evaluate entry ``name`` on ``episodes`` episodes, episode ``i`` reset with seed ``seed + i``."""
    pretrained = load(name)
    return evaluate(pretrained.make_env(), pretrained.policy(), range(seed, seed + episodes))


def hardware() -> str:
    """A one-line description of this machine's CPU, for the registry."""
    model = platform.processor() or platform.machine()
    cpuinfo = Path("/proc/cpuinfo")
    if cpuinfo.exists():
        for line in cpuinfo.read_text().splitlines():
            if line.startswith("model name"):
                model = line.split(":", 1)[1].strip()
                break
    return f"{model}, 1 core used (tabular Q-learning is single-threaded Python)"


def train(name: str) -> dict:
    """Rerun entry ``name``'s full-budget training and rewrite its file and registry entry."""
    entry = entry_of(name)
    if entry["algorithm"] != "q_learning":
        raise ValueError(f"{name}: no trainer for algorithm {entry['algorithm']!r}")
    env = gym.make(entry["env_id"], **entry.get("env_kwargs", {}))
    h, episodes = entry["hyperparameters"], entry["episodes"]
    epsilon_at = lambda episode: tabular.linear_epsilon(episode, episodes, h["epsilon_start"], h["epsilon_end"],
                                                        h["decay_fraction"])
    start = time.perf_counter()
    runs = [tabular.train_q_learning(env, episodes, h["alpha"], h["gamma"], epsilon_at, seed)
            for seed in entry["seeds"]]
    entry["wall_time_s"] = round(time.perf_counter() - start, 1)
    entry["hardware"] = hardware()
    arrays = {"q_table": runs[0][0], "curves": np.stack([returns for _, returns in runs]).astype(np.float32)}
    def write_arrays(path):
        with open(path, "wb") as file:  # a file object, so numpy does not append ".npz" to the name
            np.savez_compressed(file, **arrays)

    atomic_write(FOLDER / entry["file"], write_arrays)
    entries = registry()
    entries[name] = entry
    atomic_write(REGISTRY, lambda path: path.write_text(json.dumps(entries, indent=2) + "\n"))
    return entry
