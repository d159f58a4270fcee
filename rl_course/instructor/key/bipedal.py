"""Answers of notebook 06's checks: the evaluation policy's action."""

from __future__ import annotations

import torch

from rl_course.checks.bipedal import policy_inputs


def deterministic_policy(seed: int) -> dict:
    """mu(s) of the actor on the check's observation: no noise."""
    actor, observation = policy_inputs(seed)
    with torch.no_grad():
        return {"mu": actor(torch.as_tensor(observation).unsqueeze(0))[0].numpy()}
