"""A TD3 entry's ablations and pilots: each variant is the entry's own run with a few switches changed.

The entry's ``"ablations"`` block lists the studies, each a few variants and
their switches (``{"twin Q": {"TD3": {}, "single Q": {"twin_q": false}}}``),
the budget (``steps``, ``eval_every``, ``eval_episodes``) and the ``file`` the
curves go to. The switches are those of notebook 05's ``make_agent``:
``twin_q`` and ``target_smoothing`` (the agent's), ``policy_delay``,
``noise_sigma`` and ``saturation_penalty`` (hyperparameters) and
``custom_reward`` (``false``: train on the task's own reward, without the
entry's ``train_env_kwargs``). Variants with the same switches, every study's
default among them, are one run. :func:`load_ablations` reads the shipped runs'
curves; ``python -m rl_course.pretrained ablate NAME`` trains them
(``rl_course.instructor.ablations``), ``seeds`` of each (the block's
``seeds``). Next to its curves each run keeps :func:`diagnose`'s measurements, the quantity each trick
acts on, taken at the run's end.

The entry's ``"pilots"`` block has the same shape and compares candidate recipes instead of tricks:
short runs of the entry's recipe with a change or two (``n_step``, ``shift``, ``batch_size``, the
exploration schedule), chosen between before a long run is spent on one. Its ``recipe`` (settings over
the entry's) keeps the recipe it started from when the entry's changes after it; its runs keep their
exploration schedule (``"constant_noise": false``) and end with a test on ``test_episodes`` tracks from
``test_seed``, on the task's own reward, its mean kept as ``test_return`` (and a car's mean speed and
brake as ``test_speed`` and ``test_brake``): ``python -m rl_course.pretrained ablate NAME --block pilots``.

The entry's ``"decline"`` block has the pilots' shape, run longer: the entry's recipe against changes
that could each stop a long run's late decline (the learning rates' decay ``lr_end_fraction``, the
critics' ``critic_layer_norm`` and ``critic_weight_decay``, the targets' rate ``tau``, the actor's
``saturation_penalty``), each tested on
tracks of its own: ``python -m rl_course.pretrained ablate NAME --block decline``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from rl_course import pretrained
from rl_course.evaluation import estimated_and_true_values
from rl_course.frame_buffers import FrameReplayBuffer
from rl_course.lessons.ddpg import deterministic_policy

AGENT_SWITCHES = ("twin_q", "target_smoothing")
HYPERPARAMETER_SWITCHES = ("policy_delay", "noise_sigma", "saturation_penalty", "n_step", "shift", "batch_size",
                           "noise_sigma_end", "noise_decay_from", "noise_decay_until", "tau", "lr_end_fraction",
                           "critic_layer_norm", "critic_weight_decay")
BLOCKS = ("ablations", "pilots", "decline")
SWITCHES = (*AGENT_SWITCHES, *HYPERPARAMETER_SWITCHES, "custom_reward")
# what each run keeps: its evaluations, its training episodes (the lab's TensorBoard curve: the training
# reward, with exploration noise) and critic 1's loss, logged every 100 steps: an actor step for a policy delay
# of 1, 2 or 4, so the critic's error where the actor climbs it
LOGGED = ("eval_return", "episode_return", "critic_loss1")
# what diagnose measures at a run's end, each the quantity one trick acts on
DIAGNOSTICS = ("estimated_value", "true_value", "roughness", "steering_spread", "useful_fraction")
# what a block with test_episodes keeps besides: its test's mean return (on CarRacing the car's speed and brake too)
TESTED = "test_return"
TESTED_SPEED = "test_speed"
TESTED_BRAKE = "test_brake"
SWEEP = np.linspace(-1.0, 1.0, 21)  # the steering values along which roughness looks at the critic
PROBED_STATES = 256  # memory states roughness averages over


def run_name(switches: dict) -> str:
    """The run's name in the curves file: ``"default"``, or its switches, ``"twin_q=False"``."""
    return ",".join(f"{key}={value}" for key, value in sorted(switches.items())) or "default"


def runs_of(studies: dict, known: tuple[str, ...] = SWITCHES) -> dict[str, dict]:
    """The distinct runs of the studies, by :func:`run_name`; switches not ``known`` are refused."""
    runs = {}
    for study, variants in studies.items():
        for variant, switches in variants.items():
            unknown = sorted(set(switches) - set(known))
            if unknown:
                raise pretrained.EntryError(f"ablation {study!r} / {variant!r}: unknown switches {unknown}; "
                                 f"the switches are {', '.join(known)}")
            runs[run_name(switches)] = switches
    return runs


def gathered(agent, warmup_steps: int) -> tuple[np.ndarray, np.ndarray]:
    """The actions and rewards of the transitions the policy gathered after the warm-up, still in memory.

    Returns ``(actions, rewards)``, ``(n, action_dim)`` and ``(n,)``, oldest first.
    """
    memory = agent.replay_buffer
    if isinstance(memory, FrameReplayBuffer):  # a slot per frame; an episode's first frame holds no transition
        written, next_slot = memory.frames_written, memory.frames_written % memory.capacity
    else:
        written, next_slot = agent.total_time_step, memory.position
    slots = np.roll(np.arange(memory.capacity), -next_slot) if written >= memory.capacity else np.arange(written)
    if isinstance(memory, FrameReplayBuffer):
        slots = slots[memory.has_transition[slots]]
    overwritten = agent.total_time_step - len(slots)
    slots = slots[max(0, warmup_steps - overwritten):]
    return memory.actions[slots], memory.rewards[slots]


def roughness(agent, observations: torch.Tensor) -> float:
    """How sharply critic 1's value changes along the steering: the mean absolute second difference of
    Q(s, a) as the first action dimension sweeps :data:`SWEEP`, the others at mu(s). A smooth critic
    scores near 0, one with narrow peaks and dips high (target smoothing acts on it).

    ``observations``: ``(n, *obs_shape)`` states to probe.
    """
    with torch.no_grad():
        actions = agent.actor_net(observations)
        values = []
        for steering in SWEEP:
            swept = actions.clone()
            swept[:, 0] = float(steering)
            values.append(agent.critic_net1(observations, swept))
        values = torch.stack(values, dim=1)  # (n, len(SWEEP))
    return float((values[:, 2:] - 2 * values[:, 1:-1] + values[:, :-2]).abs().mean())


def diagnose(agent, env, seeds, warmup_steps: int) -> dict[str, float]:
    """What each trick acts on, measured on a trained agent (the names of :data:`DIAGNOSTICS`).

    - ``estimated_value`` and ``true_value``: critic 1's Q(s, mu(s)) and the discounted return the
      greedy policy then earns, on the reward the critic learnt (``env``, the training environment),
      each averaged over the start states of ``seeds``; their difference is the critic's overestimation
      (twin Q acts on it). The episode's time limit cuts the true return, by the same small share for
      every variant.
    - ``roughness``: :func:`roughness` on memory states (target smoothing).
    - ``steering_spread``: the standard deviation of the steering (the first action dimension) the
      memory holds from after the warm-up: how widely the exploration covered the actions.
    - ``useful_fraction``: the share of those transitions with a positive reward (on CarRacing, a new
      tile within the action repeat's frames): what the budget bought that teaches (the reward).
    The random generators of training are not touched; the probed states come from a fixed generator.
    """
    def estimate(observation):
        with torch.no_grad():
            state = agent.on_device(observation).unsqueeze(0)
            return agent.critic_net1(state, agent.actor_net(state)).item()
    estimated, true = estimated_and_true_values(estimate, deterministic_policy(agent.actor_net), env, seeds,
                                                agent.gamma)
    batch = agent.replay_buffer.sample(PROBED_STATES, np.random.default_rng(0))
    actions, rewards = gathered(agent, warmup_steps)
    return {"estimated_value": float(estimated.mean()), "true_value": float(true.mean()),
            "roughness": roughness(agent, batch.observations),
            "steering_spread": float(actions[:, 0].std()), "useful_fraction": float(np.mean(rewards > 0))}


@dataclass(frozen=True)
class Variant:
    """One variant's runs, one per seed: ``curves[metric][k]`` is seed k's ``(steps, values)`` of a metric of
    :data:`LOGGED`, ``measured[name][k]`` its :func:`diagnose` figure (and its test's, :data:`TESTED`,
    :data:`TESTED_SPEED` and :data:`TESTED_BRAKE`),
    ``seconds[k]`` what its training and evaluations took."""

    seeds: tuple[int, ...]
    curves: dict[str, list[tuple[np.ndarray, np.ndarray]]]
    measured: dict[str, np.ndarray]
    seconds: np.ndarray


def load_ablations(name: str, block_name: str = "ablations") -> dict[tuple[str, str], Variant]:
    """The shipped runs of entry ``name``'s block (one of :data:`BLOCKS`): ``(study, variant) ->``
    its :class:`Variant`."""
    block = pretrained.entry_of(name)[block_name]
    with np.load(pretrained.shipped_file(block["file"], block["command"])) as data:
        seeds, names = tuple(data["seeds"].tolist()), data["diagnostic_names"].tolist()
        runs = {run: Variant(seeds,
                             {metric: [(data[f"{metric}_steps_{r}_{k}"], data[f"{metric}_{r}_{k}"])
                                       for k in range(len(seeds))] for metric in LOGGED
                              if f"{metric}_0_0" in data},  # a PPO entry's pilots log no critic loss
                             {diagnostic: data["diagnostics"][r, :, d] for d, diagnostic in enumerate(names)},
                             data["seconds"][r])
                for r, run in enumerate(data["runs"].tolist())}
    return {(study, variant): runs[run_name(switches)]
            for study, variants in block["studies"].items() for variant, switches in variants.items()}
