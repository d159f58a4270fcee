"""Training the shipped runs: what ``python -m rl_course.pretrained train NAME`` runs, and what it writes.

Each registry entry (``rl_course.pretrained``) records its hyperparameters and budget; :func:`train`
reruns it, checkpointed and resumable, chooses the weights to ship, and rewrites the entry's
files and its wall time and hardware. The registry's names are read through ``rl_course.pretrained``,
so a test can point it at a registry of its own.
"""

from __future__ import annotations

import json
import os
import platform
import shutil
import time
from collections.abc import Callable
from pathlib import Path

import gymnasium as gym
import numpy as np
import torch

from rl_course import ddpg, dqn, pretrained, td3
from rl_course.devices import default_device, describe
from rl_course.evaluation import evaluate
from rl_course.files import atomic_write, locked
from rl_course.lessons import qlearning
from rl_course.metrics import MetricsLog


def hardware() -> str:
    """A one-line description of this machine's CPU, torch threads and the GPU a run trains on, for the registry."""
    model = platform.processor() or platform.machine()
    cpuinfo = Path("/proc/cpuinfo")
    if cpuinfo.exists():
        for line in cpuinfo.read_text().splitlines():
            if line.startswith("model name"):
                model = line.split(":", 1)[1].strip()
                break
    return (f"{model}, {os.cpu_count()} cores, torch on {torch.get_num_threads()} thread(s), "
            f"{describe(default_device())}")


def _train_q_learning(entry: dict) -> dict:
    env = gym.make(entry["env_id"], **entry.get("env_kwargs", {}))
    h, episodes = entry["hyperparameters"], entry["episodes"]
    epsilon_at = lambda episode: qlearning.linear_epsilon(episode, episodes, h["epsilon_start"], h["epsilon_end"],
                                                        h["decay_fraction"])
    runs = [qlearning.train_q_learning(env, episodes, h["alpha"], h["gamma"], epsilon_at, seed)
            for seed in entry["seeds"]]
    return {"q_table": runs[0][0], "curves": np.stack([returns for _, returns in runs]).astype(np.float32)}


def _train_deep(name: str, entry: dict, build, checkpoint_dir: Path | None) -> dict:
    """Train every seed; ship the first seed's policy network (the seed is fixed in advance, not picked).

    The shipped weights are the final ones, or with ``"keep": "best"`` those
    chosen by :func:`choose_snapshot` among the run's periodic evaluations (on
    seeds from ``eval_seed``, apart from the test's). With ``checkpoint_every``
    and a ``checkpoint_dir``, each seed's run is checkpointed there and a rerun
    resumes it where it stopped.
    """
    h, steps = entry["hyperparameters"], entry["steps"]
    eval_seed = entry.get("eval_seed", pretrained.DEFAULT_EVALUATION_SEED)
    keep_best = entry.get("keep", "final") == "best"
    if keep_best and checkpoint_dir is None:
        raise pretrained.EntryError(f"{name} ships its best evaluation: give a checkpoint_dir to keep its snapshots in "
                         "while training")
    if ("finalists" in entry) != ("validation_seeds" in entry) or ("finalists" in entry and not keep_best):
        raise pretrained.EntryError(f"{name}: \"finalists\" and \"validation_seeds\" go together, "
                                    "with \"keep\": \"best\"")
    arrays = {"curves": [], "train_seconds": [], "eval_seconds": []}
    for seed in entry["seeds"]:
        # training may use a custom reward (train_env_kwargs); evaluation always scores the task's own
        env, eval_env = pretrained.make_env(entry, **entry.get("train_env_kwargs", {})), pretrained.make_env(entry)
        agent = build(env, h, steps, seed)
        checkpoint = None
        if checkpoint_dir is not None and entry.get("checkpoint_every"):
            checkpoint = checkpoint_dir / f"{name}-seed{seed}.pt"
            if checkpoint.exists():
                agent.load_checkpoint(checkpoint)
                print(f"{name} seed {seed}: resumed from {checkpoint} at step {agent.total_time_step:,}", flush=True)
        shipped = seed == entry["seeds"][0]
        snapshots = checkpoint_dir / f"{name}-seed{seed}-snapshots" if shipped and keep_best else None
        metrics = agent.train(steps, warmup_steps=h["warmup_steps"], update_every=h["update_every"],
                              eval_every=entry["eval_every"],
                              eval_seeds=range(eval_seed, eval_seed + entry["eval_episodes"]),
                              eval_env=eval_env, checkpoint_path=checkpoint,
                              checkpoint_every=entry.get("checkpoint_every", 0),
                              snapshot_dir=snapshots, snapshot_names=[entry["policy_network"]],
                              progress=checkpoint is not None)
        eval_steps, returns = metrics.series("eval_return")
        arrays["curves"].append(returns)
        arrays["train_seconds"].append(agent.train_seconds)
        arrays["eval_seconds"].append(agent.eval_seconds)
        if shipped:  # the package gets the weights only when the run is complete
            if keep_best:
                choice = choose_snapshot(name, entry, metrics, snapshots, eval_env)
                ship_snapshot(snapshots / f"step{choice['shipped_step']}.pt", entry["weights"])
                arrays.update(choice, **finalists_on_test(name, entry, choice, snapshots, eval_env))
                if "final_weights" in entry:  # the last evaluation's weights too, to compare with the chosen ones
                    ship_snapshot(snapshots / f"step{int(eval_steps[-1])}.pt", entry["final_weights"])
            else:
                agent.save(pretrained.FOLDER / entry["weights"], names=[entry["policy_network"]])
            arrays["episode_steps"], arrays["episode_returns"] = metrics.series("episode_return")
    arrays = {key: np.asarray(value, dtype=np.float32 if key == "curves" else None) for key, value in arrays.items()}
    return {**arrays, "eval_steps": eval_steps}


def _train_ppo(name: str, entry: dict, checkpoint_dir: Path | None) -> dict:
    """Train a ``"ppo"`` entry's first seed, checkpointed after every rollout in ``checkpoint_dir`` (a rerun
    resumes it), and ship the weights :func:`choose_snapshot` chooses among its evaluations."""
    if checkpoint_dir is None or entry.get("keep") != "best":
        raise pretrained.EntryError(f"{name}: a PPO entry ships its best evaluation (\"keep\": \"best\"), chosen "
                                    "among the snapshots it keeps in a checkpoint_dir")
    from rl_course.ppo import build_ppo_agent  # notebook 07's, which the earlier entries need not load
    seed = entry["seeds"][0]
    agent = build_ppo_agent(entry, seed)
    checkpoint, snapshots = checkpoint_dir / f"{name}-seed{seed}.pt", checkpoint_dir / f"{name}-seed{seed}-snapshots"
    if checkpoint.exists():
        agent.load_checkpoint(checkpoint)
        print(f"{name} seed {seed}: resumed from {checkpoint} at step {agent.total_time_step:,}", flush=True)
    eval_env, eval_seed = pretrained.make_env(entry), entry["eval_seed"]
    metrics = agent.train(entry["steps"], eval_every=entry["eval_every"],
                          eval_seeds=range(eval_seed, eval_seed + entry["eval_episodes"]), eval_env=eval_env,
                          checkpoint_path=checkpoint, checkpoint_every=1, snapshot_dir=snapshots,
                          snapshot_names=[entry["policy_network"]])
    choice = choose_snapshot(name, entry, metrics, snapshots, eval_env)
    ship_snapshot(snapshots / f"step{choice['shipped_step']}.pt", entry["weights"])
    choice.update(finalists_on_test(name, entry, choice, snapshots, eval_env))
    eval_steps, returns = metrics.series("eval_return")
    if "final_weights" in entry:  # the last evaluation's weights too, to compare with the chosen ones
        ship_snapshot(snapshots / f"step{int(eval_steps[-1])}.pt", entry["final_weights"])
    arrays = {"curves": returns[None].astype(np.float32), "eval_steps": eval_steps,
              "train_seconds": np.array([agent.train_seconds]), "eval_seconds": np.array([agent.eval_seconds]),
              **choice}
    arrays["episode_steps"], arrays["episode_returns"] = metrics.series("episode_return")
    for figure in ("clip_fraction", "approx_kl", "entropy", "value_loss"):  # each update's, for the notebook's plots
        arrays["update_steps"], arrays[figure] = metrics.series(figure)
    return arrays


def ship_snapshot(snapshot: Path, file: str) -> None:
    """Copy a run's snapshot of weights into the package as ``file``, atomically."""
    atomic_write(pretrained.FOLDER / file, lambda path: shutil.copyfile(snapshot, path))


def best_evaluations(metrics: MetricsLog, episodes: int, count: int) -> list[int]:
    """The steps of the ``count`` best evaluations on ``episodes`` episodes, best first, the earlier of a tie first.

    Only evaluations on as many episodes compete: a run resumed with a larger
    evaluation (a stricter test) chooses among those, not against the luckier
    means of fewer games.
    """
    steps, returns = metrics.series("eval_return")
    _, sizes = metrics.series("eval_episodes")
    ranked = sorted((-mean, int(step)) for step, mean, size in zip(steps, returns, sizes) if size == episodes)
    return [step for _, step in ranked[:count]]


def choose_snapshot(name: str, entry: dict, metrics: MetricsLog, snapshots: Path, env: gym.Env) -> dict:
    """Which of a run's snapshots to ship: ``{"shipped_step": N}``, with the finalists' figures if any.

    Without ``"finalists"``, the best evaluation's. With ``"finalists": k``, the
    ``k`` best evaluations are each played again on the entry's
    ``validation_seeds``, and the best of them there is shipped: a choice on a
    few games flatters whichever weights were lucky on them, so the finalists
    meet again on more games, none of which the test plays.
    """
    finalists = best_evaluations(metrics, entry["eval_episodes"], entry.get("finalists", 1))
    missing = [step for step in finalists if not (snapshots / f"step{step}.pt").exists()]
    if missing:
        raise FileNotFoundError(f"{name}: the weights of the evaluations at steps {missing} are not in {snapshots}; "
                                f"a run writes them from its start: remove its checkpoint and train it again")
    if "validation_seeds" not in entry:
        return {"shipped_step": finalists[0]}
    started, means = time.perf_counter(), []
    for step in finalists:
        network = pretrained.policy_network(name, entry, snapshots / f"step{step}.pt")
        means.append(evaluate(env, pretrained.network_policy(entry, network), entry["validation_seeds"]).mean)
        print(f"{name}: finalist of step {step:,} scores {means[-1]:.2f} on {len(entry['validation_seeds'])} "
              f"validation games", flush=True)
    return {"shipped_step": finalists[int(np.argmax(means))],  # the first of a tie: the better screened
            "finalist_steps": finalists, "finalist_validation": np.asarray(means, dtype=np.float32),
            "validation_seconds": time.perf_counter() - started}


def finalists_on_test(name: str, entry: dict, choice: dict, snapshots: Path, env: gym.Env) -> dict:
    """Each finalist of ``choice`` (:func:`choose_snapshot`'s) played on the test's games, once the choice is
    made: ``{"finalist_test": means}`` beside ``finalist_validation``, to show how far the validation's
    mean predicts the test's for the chosen weights and the others. Reported only; nothing is chosen by it."""
    if "finalist_steps" not in choice:
        return {}
    seeds = range(pretrained.DEFAULT_EVALUATION_SEED, pretrained.DEFAULT_EVALUATION_SEED + TEST_GAMES)
    means = [evaluate(env, pretrained.network_policy(entry, pretrained.policy_network(
        name, entry, snapshots / f"step{step}.pt")), seeds).mean for step in choice["finalist_steps"]]
    return {"finalist_test": np.asarray(means, dtype=np.float32)}


DEEP_BUILDERS = {"dqn": dqn.build_dqn_agent, "ddpg": ddpg.build_ddpg_agent, "td3": td3.build_td3_agent}


def train(name: str, checkpoint_dir: str | Path | None = None) -> dict:
    """Rerun entry ``name``'s full-budget training and rewrite its files and registry entry.

    Entries with ``checkpoint_every`` (the long runs) checkpoint into ``checkpoint_dir``
    and resume from it: run the same command again after an interruption. It trains on the entry's
    ``torch_threads`` (default one: faster for the small networks), as the registry's hardware line records.
    """
    entry = pretrained.entry_of(name)
    if entry["algorithm"] not in ("q_learning", "ppo") and entry["algorithm"] not in DEEP_BUILDERS:
        raise pretrained.EntryError(f"{name}: no trainer for algorithm {entry['algorithm']!r}")
    # a run's thread count is part of it: a resumed run must round its sums as it did before
    torch.set_num_threads(entry.get("torch_threads", 1))
    start = time.perf_counter()
    if entry["algorithm"] == "q_learning":
        arrays = _train_q_learning(entry)
        wall_time = round(time.perf_counter() - start, 1)
    else:
        checkpoint_dir = Path(checkpoint_dir) if checkpoint_dir is not None else None
        if entry["algorithm"] == "ppo":
            arrays = _train_ppo(name, entry, checkpoint_dir)
        else:
            arrays = _train_deep(name, entry, DEEP_BUILDERS[entry["algorithm"]], checkpoint_dir)
        # a resumed run's time is the sum over its sessions, as its checkpoints counted it
        wall_time = round(float(arrays["train_seconds"].sum() + arrays["eval_seconds"].sum()
                                + arrays.get("validation_seconds", 0.0)), 1)
    write_arrays(pretrained.FOLDER / entry["file"], arrays)
    update_entry(name, lambda fresh: fresh.update(wall_time_s=wall_time, hardware=hardware()))
    if entry["algorithm"] == "q_learning":  # its notebook evaluates the table itself, in seconds
        return pretrained.entry_of(name)
    return record_test(name)


TEST_GAMES = 10


def record_test(name: str, episodes: int = TEST_GAMES, seed: int = pretrained.DEFAULT_EVALUATION_SEED) -> dict:
    """Play entry ``name``'s shipped weights on its test episodes and write them into its registry entry.

    A notebook then prints the whole test from the record at every budget, and plays its first games
    again beside it as this machine's games (:func:`rl_course.pretrained.replayed_test`).
    """
    torch.set_num_threads(pretrained.entry_of(name).get("torch_threads", 1))  # the rounding the record keeps
    result = pretrained.evaluate_pretrained(name, episodes, seed)
    record = {"seeds": list(result.seeds), "returns": [round(float(r), 4) for r in result.returns],
              "lengths": [int(n) for n in result.lengths], "hardware": hardware()}
    return update_entry(name, lambda fresh: fresh.update(test=record))


def write_arrays(path: Path, arrays: dict[str, np.ndarray]) -> None:
    """``arrays`` into the ``.npz`` file ``path``, compressed, atomically."""
    def write(temporary):
        with open(temporary, "wb") as file:  # a file object, so numpy does not append ".npz" to the name
            np.savez_compressed(file, **arrays)
    atomic_write(path, write)


def update_entry(name: str, change: Callable[[dict], None]) -> dict:
    """Apply ``change`` to entry ``name`` of ``registry.json`` as it is now, and write it back atomically.

    The registry is read, changed and written under a lock, so two runs that finish at once (a training
    and an ablation of one entry, or of two) both keep what they wrote. Returns the changed entry.
    """
    with locked(pretrained.REGISTRY):
        entries = pretrained.registry()
        change(entries[name])
        text = json.dumps(entries, indent=2, ensure_ascii=False) + "\n"  # the ablations' variants are named "σ=0.1"
        atomic_write(pretrained.REGISTRY, lambda path: path.write_text(text, encoding="utf-8"))
    return entries[name]
