"""Training an entry's ablations (TD3), pilots (TD3, PPO) or decline pilots (TD3) at their budget, a few seeds
each, resumable, side by side.

    python -m rl_course.pretrained ablate carracing-td3 [--block pilots|decline] [--jobs 2]
        [--checkpoint-dir runs/pretrained]

Each run (a variant and a seed) checkpoints into ``checkpoint_dir``: the same command resumes the
unfinished runs and reads the finished ones back. ``jobs`` runs train side by side, each in its own
process on the entry's torch threads. The runs go seed by seed, so that an interrupted block has
every variant's first seeds. The studies, switches and measurements are :mod:`rl_course.ablations`'.
"""

from __future__ import annotations

import multiprocessing
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path

import numpy as np
import torch

from rl_course import ablations, pretrained, td3
from rl_course.instructor import training


def train_run(entry: dict, block_name: str, switches: dict, seed: int,
              checkpoint: Path) -> tuple[dict, dict, float]:
    """One variant, one seed: its series ``metric -> (steps, values)`` of :data:`ablations.LOGGED`, its
    :func:`ablations.diagnose` measurements (and its test's mean, where the block has one), and its seconds."""
    budget = entry[block_name]
    # a block keeps the recipe it measured (its "recipe": settings over the entry's), however the entry's changes later
    h = {**entry["hyperparameters"], **budget.get("recipe", {})}
    if budget.get("constant_noise", True):
        # the ablations' noise study compares levels, and a decay would start at the warm-up's end of so short a run
        h = {key: value for key, value in h.items() if key not in ("noise_sigma_end", "noise_decay_from")}
    h.update({key: switches[key] for key in ablations.HYPERPARAMETER_SWITCHES if key in switches})
    h = {key: value for key, value in h.items() if value is not None}  # a switch to None takes the setting out
    reward_kwargs = entry.get("train_env_kwargs", {}) if switches.get("custom_reward", True) else {}
    agent = td3.build_td3_agent(pretrained.make_env(entry, **reward_kwargs), h, budget["steps"], seed,
                                switches={key: switches.get(key, True) for key in ablations.AGENT_SWITCHES})
    if checkpoint.exists():
        agent.load_checkpoint(checkpoint)
    eval_seed = entry.get("eval_seed", pretrained.DEFAULT_EVALUATION_SEED)
    eval_seeds = range(eval_seed, eval_seed + budget["eval_episodes"])
    metrics = agent.train(budget["steps"], warmup_steps=h["warmup_steps"], update_every=h["update_every"],
                          eval_every=budget["eval_every"], eval_seeds=eval_seeds, eval_env=pretrained.make_env(entry),
                          checkpoint_path=checkpoint, checkpoint_every=entry["checkpoint_every"], progress=False)
    measured = ablations.diagnose(agent, agent.env, eval_seeds, h["warmup_steps"])
    seconds = agent.train_seconds + agent.eval_seconds
    if "test_episodes" in budget:  # on tracks apart from the evaluations', on the task's own reward
        test_seeds, test_env = range(budget["test_seed"], budget["test_seed"] + budget["test_episodes"]), \
            pretrained.make_env(entry)
        started = time.perf_counter()
        if entry.get("env_maker") == "carracing":  # a car's drives say besides how fast it went
            from rl_course.evaluation import drive_statistics
            drives = drive_statistics(agent.greedy_policy(), test_env, test_seeds)
            measured[ablations.TESTED], measured[ablations.TESTED_SPEED], measured[ablations.TESTED_BRAKE] = \
                map(float, drives[:, :3].mean(axis=0))
        else:
            measured[ablations.TESTED] = agent.evaluate(test_seeds, test_env).mean
        seconds += time.perf_counter() - started
    return {metric: metrics.series(metric) for metric in ablations.LOGGED}, measured, seconds


PPO_ENV_SWITCHES = ("max_episode_steps",)  # a PPO pilot's switches of its training tracks; the others are settings
PPO_LOGGED = ("eval_return", "episode_return")


def train_ppo_run(entry: dict, block_name: str, switches: dict, seed: int,
                  checkpoint: Path) -> tuple[dict, dict, float]:
    """One PPO pilot, one seed: its series ``eval_return`` and ``episode_return``, its test's
    :data:`rl_course.evaluation.DRIVE_FIGURES` averaged over the block's test tracks, and its seconds."""
    from rl_course.evaluation import DRIVE_FIGURES, drive_statistics
    from rl_course.ppo import build_ppo_agent  # notebook 07's, which the TD3 blocks need not load
    budget = entry[block_name]
    h = {**entry["hyperparameters"], **budget.get("recipe", {}),
         **{key: value for key, value in switches.items() if key not in PPO_ENV_SWITCHES}}
    train_env = {**entry.get("train_env_kwargs", {}), **{key: switches[key] for key in PPO_ENV_SWITCHES
                                                         if key in switches}}
    agent = build_ppo_agent(dict(entry, hyperparameters=h, train_env_kwargs=train_env), seed)
    if checkpoint.exists():
        agent.load_checkpoint(checkpoint)
    eval_env, eval_seed = pretrained.make_env(entry), entry["eval_seed"]
    metrics = agent.train(budget["steps"], eval_every=budget["eval_every"], eval_env=eval_env,
                          eval_seeds=range(eval_seed, eval_seed + budget["eval_episodes"]), checkpoint_path=checkpoint,
                          checkpoint_every=1, progress=False)
    started = time.perf_counter()  # the test, on tracks apart from the evaluations', with the task's own length
    drives = drive_statistics(agent.greedy_policy(), eval_env, range(budget["test_seed"],
                                                               budget["test_seed"] + budget["test_episodes"]))
    seconds = agent.train_seconds + agent.eval_seconds + time.perf_counter() - started
    measured = {f"test_{figure}": float(value) for figure, value in zip(DRIVE_FIGURES, drives.mean(axis=0))}
    return {metric: metrics.series(metric) for metric in PPO_LOGGED}, measured, seconds


def ablate(name: str, checkpoint_dir: str | Path, jobs: int = 1, block_name: str = "ablations") -> dict:
    """Train entry ``name``'s ablations (or another of :data:`ablations.BLOCKS`), write their curves and
    measurements file, and the block's wall time and hardware. A TD3 entry has both blocks; a PPO entry
    has pilots, whose switches are its settings and ``max_episode_steps`` (its training's tracks)."""
    entry = pretrained.entry_of(name)
    if block_name not in ablations.BLOCKS:
        raise ValueError(f"the blocks of runs are {', '.join(ablations.BLOCKS)}; got {block_name!r}")
    ppo = entry["algorithm"] == "ppo" and block_name == "pilots"
    if not (entry["algorithm"] == "td3" or ppo) or block_name not in entry:
        raise pretrained.EntryError(f"{name}: {block_name} need a td3 entry (or, for pilots, a ppo entry) with an "
                                    f"{block_name!r} block")
    if jobs < 1:
        raise ValueError(f"jobs is how many runs train at once, at least 1; got {jobs}")
    block = entry[block_name]
    known = (*entry["hyperparameters"], *PPO_ENV_SWITCHES, "reward_clip") if ppo else ablations.SWITCHES
    runs = ablations.runs_of(block["studies"], known)
    seeds = block.get("seeds", entry["seeds"][:1])
    finished = train_runs(name, entry, block_name, runs, seeds, Path(checkpoint_dir), jobs,
                          train_ppo_run if ppo else train_run)
    # (a PPO run evaluates after whole rollouts, whose lengths differ from run to run)
    if not ppo and len({tuple(series["eval_return"][0]) for series, *_ in finished.values()}) > 1:
        raise pretrained.EntryError(f"{name}: the runs in {checkpoint_dir} evaluated at different steps; "
                         "were some checkpointed under another budget? Move them away and rerun")
    measured = tuple(next(iter(finished.values()))[1])  # every run of a block measures the same figures
    arrays = {"runs": np.array(list(runs)), "seeds": np.array(seeds), "diagnostic_names": np.array(measured),
              "seconds": np.array([[finished[run, seed][2] for seed in seeds] for run in runs]),
              "diagnostics": np.array([[[finished[run, seed][1][d] for d in measured] for seed in seeds]
                                       for run in runs])}
    for r, run in enumerate(runs):  # the series differ in length (episodes): one pair of arrays each
        for k, seed in enumerate(seeds):
            for metric, (steps, values) in finished[run, seed][0].items():
                arrays[f"{metric}_steps_{r}_{k}"], arrays[f"{metric}_{r}_{k}"] = steps, values.astype(np.float32)
    training.write_arrays(pretrained.FOLDER / block["file"], arrays)
    written = training.update_entry(name, lambda fresh: fresh[block_name].update(
        wall_time_s=round(float(arrays["seconds"].sum()), 1),
        hardware=f"{training.hardware()}, {min(jobs, len(runs) * len(seeds))} run(s) at a time"))
    return written[block_name]


def train_runs(name: str, entry: dict, block_name: str, runs: dict[str, dict], seeds: list[int],
               checkpoint_dir: Path, jobs: int, trainer=train_run) -> dict:
    """``(run, seed) -> (series, measured, seconds)`` of ``trainer`` (:func:`train_run` or
    :func:`train_ppo_run`), ``jobs`` runs at a time, a line printed as each ends."""
    checkpoint_dir.mkdir(parents=True, exist_ok=True)
    threads = entry.get("torch_threads", 1)
    torch.set_num_threads(threads)  # what the hardware line reports: each run's threads
    finished = {}
    # spawned, not forked: each process starts its own torch, on the entry's threads as its own run
    with ProcessPoolExecutor(jobs, mp_context=multiprocessing.get_context("spawn"),
                             initializer=torch.set_num_threads, initargs=(threads,)) as pool:
        futures = {pool.submit(trainer, entry, block_name, switches, seed,
                               checkpoint_dir / f"{name}-{block_name}-{run}-seed{seed}.pt"): (run, seed)
                   for seed in seeds for run, switches in runs.items()}
        for future in as_completed(futures):  # the full budget's runs end minutes apart
            run, seed = futures[future]
            finished[run, seed] = series, measured, seconds = future.result()
            figures = ", ".join(f"{key} {value:.3g}" for key, value in measured.items())
            print(f"{name} {run} seed {seed}: evaluations {np.round(series['eval_return'][1], 1).tolist()}; "
                  f"{figures}; {seconds:.0f} s", flush=True)
    return finished
