"""Weights trained by full-budget runs, shipped with the course, and how to reproduce them.

``registry.json`` lists each entry: the environment, the hyperparameters and
budget of the run, the command that reproduces it, and the wall time and
hardware it took. Beside it, ``NAME.npz`` holds the run's learning curves of
all its seeds (and, for tabular entries, the Q-table), and ``NAME.pt`` the
policy weights of deep entries (the Q-network only, no optimiser or buffer).

    python -m rl_course.pretrained list
    python -m rl_course.pretrained evaluate NAME --episodes N [--seed S]
    python -m rl_course.pretrained train NAME
"""

from __future__ import annotations

import json
import os
import platform
import time
from dataclasses import dataclass
from pathlib import Path

import gymnasium as gym
import numpy as np
import torch

from rl_course import ddpg, dqn, tabular
from rl_course.checkpoints import atomic_write
from rl_course.evaluation import Evaluation, evaluate
from rl_course.networks import Actor, QNetwork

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
        """``observation -> action`` for evaluation: greedy on the shipped Q-table or Q-network."""
        if self.entry["algorithm"] == "q_learning":
            return tabular.greedy_policy(self.arrays["q_table"])
        if self.entry["algorithm"] == "ddpg":
            actor = self._network(Actor, "actor")

            def deterministic(observation):
                with torch.no_grad():
                    return actor(torch.as_tensor(observation, dtype=torch.float32).unsqueeze(0))[0].numpy()
            return deterministic
        q_net = self.q_network()

        def greedy(observation):
            with torch.no_grad():
                return int(q_net(torch.as_tensor(observation).unsqueeze(0)).argmax(dim=1).item())
        return greedy

    def q_network(self) -> torch.nn.Module:
        """The shipped Q-network of a DQN entry, in evaluation mode."""
        return self._network(QNetwork, "q_net")

    def _network(self, cls, name: str) -> torch.nn.Module:
        network = cls(**self.entry["network"])
        saved = torch.load(FOLDER / self.entry["weights"], map_location="cpu", weights_only=True)
        try:
            network.load_state_dict(saved["networks"][name])
        except RuntimeError as error:  # torch names the missing, unexpected and mis-sized keys
            raise ValueError(f"{self.name}: {self.entry['weights']} does not fit the registry's network "
                             f"{self.entry['network']}:\n{error}") from None
        return network.eval()

    @property
    def curves(self) -> np.ndarray:
        """Tabular: per-episode returns ``(n_seeds, n_episodes)``; DQN: evaluation returns ``(n_seeds, n_evals)``."""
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
    """A one-line description of this machine's CPU and torch threads, for the registry."""
    model = platform.processor() or platform.machine()
    cpuinfo = Path("/proc/cpuinfo")
    if cpuinfo.exists():
        for line in cpuinfo.read_text().splitlines():
            if line.startswith("model name"):
                model = line.split(":", 1)[1].strip()
                break
    return f"{model}, {os.cpu_count()} cores, torch on {torch.get_num_threads()} thread(s), no GPU"


def _train_q_learning(entry: dict) -> dict:
    env = gym.make(entry["env_id"], **entry.get("env_kwargs", {}))
    h, episodes = entry["hyperparameters"], entry["episodes"]
    epsilon_at = lambda episode: tabular.linear_epsilon(episode, episodes, h["epsilon_start"], h["epsilon_end"],
                                                        h["decay_fraction"])
    runs = [tabular.train_q_learning(env, episodes, h["alpha"], h["gamma"], epsilon_at, seed)
            for seed in entry["seeds"]]
    return {"q_table": runs[0][0], "curves": np.stack([returns for _, returns in runs]).astype(np.float32)}


def _train_deep(entry: dict, build, policy_networks: list[str]) -> dict:
    """Train every seed; ship the first seed's policy network (the seed is fixed in advance, not picked)."""
    h, steps = entry["hyperparameters"], entry["steps"]
    curves, seconds = [], []
    for seed in entry["seeds"]:
        env, eval_env = (gym.make(entry["env_id"], **entry.get("env_kwargs", {})) for _ in range(2))
        agent = build(env, h, steps, seed)
        metrics = agent.train(steps, warmup_steps=h["warmup_steps"], update_every=h["update_every"],
                              eval_every=entry["eval_every"], eval_seeds=range(10_000, 10_000 + entry["eval_episodes"]),
                              eval_env=eval_env, progress=False)
        eval_steps, returns = metrics.series("eval_return")
        curves.append(returns)
        seconds.append(agent.train_seconds)
        if seed == entry["seeds"][0]:
            agent.save(FOLDER / entry["weights"], names=policy_networks)
    return {"curves": np.stack(curves).astype(np.float32), "eval_steps": eval_steps,
            "train_seconds": np.array(seconds)}


TRAINERS = {
    "q_learning": _train_q_learning,
    "dqn": lambda entry: _train_deep(entry, dqn.build_dqn_agent, ["q_net"]),
    "ddpg": lambda entry: _train_deep(entry, lambda env, h, steps, seed: ddpg.build_ddpg_agent(env, h, seed), ["actor"]),
}


def train(name: str) -> dict:
    """Rerun entry ``name``'s full-budget training and rewrite its files and registry entry."""
    entry = entry_of(name)
    if entry["algorithm"] not in TRAINERS:
        raise ValueError(f"{name}: no trainer for algorithm {entry['algorithm']!r}")
    # one torch thread: faster for these small networks, and the same reductions, so the same weights, every time
    torch.set_num_threads(1)
    start = time.perf_counter()
    arrays = TRAINERS[entry["algorithm"]](entry)
    entry["wall_time_s"] = round(time.perf_counter() - start, 1)
    entry["hardware"] = hardware()

    def write_arrays(path):
        with open(path, "wb") as file:  # a file object, so numpy does not append ".npz" to the name
            np.savez_compressed(file, **arrays)

    atomic_write(FOLDER / entry["file"], write_arrays)
    entries = registry()
    entries[name] = entry
    atomic_write(REGISTRY, lambda path: path.write_text(json.dumps(entries, indent=2) + "\n"))
    return entry
