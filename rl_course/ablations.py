"""A TD3 entry's ablations: each variant is the entry's own run with one switch changed.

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
(``rl_course.instructor.ablations``).
"""

from __future__ import annotations

import numpy as np

from rl_course import pretrained

AGENT_SWITCHES = ("twin_q", "target_smoothing")
HYPERPARAMETER_SWITCHES = ("policy_delay", "noise_sigma", "saturation_penalty")
SWITCHES = (*AGENT_SWITCHES, *HYPERPARAMETER_SWITCHES, "custom_reward")
# what each run keeps: its evaluations, and its training episodes (the lab's TensorBoard curve: the training
# reward, with exploration noise)
LOGGED = ("eval_return", "episode_return")


def run_name(switches: dict) -> str:
    """The run's name in the curves file: ``"default"``, or its switches, ``"twin_q=False"``."""
    return ",".join(f"{key}={value}" for key, value in sorted(switches.items())) or "default"


def runs_of(studies: dict) -> dict[str, dict]:
    """The distinct runs of the studies, by :func:`run_name`; unknown switches are refused."""
    runs = {}
    for study, variants in studies.items():
        for variant, switches in variants.items():
            unknown = sorted(set(switches) - set(SWITCHES))
            if unknown:
                raise ValueError(f"ablation {study!r} / {variant!r}: unknown switches {unknown}; "
                                 f"the switches are {', '.join(SWITCHES)}")
            runs[run_name(switches)] = switches
    return runs


def load_ablations(name: str) -> dict[tuple[str, str], dict[str, tuple[np.ndarray, np.ndarray]]]:
    """The shipped runs: ``(study, variant) -> {metric: (steps, values)}``, the metrics of :data:`LOGGED`."""
    block = pretrained.entry_of(name)["ablations"]
    with np.load(pretrained.shipped_file(block["file"], block["command"])) as data:
        runs = {run: {metric: (data[f"{metric}_steps_{index}"], data[f"{metric}_{index}"]) for metric in LOGGED}
                for index, run in enumerate(data["runs"].tolist())}
    return {(study, variant): runs[run_name(switches)]
            for study, variants in block["studies"].items() for variant, switches in variants.items()}
