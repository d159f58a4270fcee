"""Answers of notebook 05's checks: the clipped double-Q target, exploration, the TD3 update,
the grass penalty and the critic's step."""

from __future__ import annotations

import copy

import numpy as np
import torch

from rl_course import envs, noise, td3
from rl_course.checks.key.dqn import masking_mistakes
from rl_course.checks.td3 import (HIGH, LOW, ScriptedCar, clipped_target_inputs, critic_step_inputs,
                                  exploration_inputs, grass_script, networks_for, one_update, small_agent)


def clipped_double_q_target(seed: int) -> dict:
    batch, critic1, critic2, next_actions, gamma = clipped_target_inputs(seed)
    with torch.no_grad():
        q1, q2 = critic1(batch.next_observations, next_actions), critic2(batch.next_observations, next_actions)
    bootstrap = lambda next_q: batch.rewards + gamma * (1 - batch.terminated) * next_q
    mistakes = {
        "takes the max of the two critics; TD3 takes the min, against overestimation": bootstrap(torch.max(q1, q2)),
        "averages the two critics; take the min": bootstrap((q1 + q2) / 2),
        "uses target critic 1 only; the target is the min of both": bootstrap(q1),
        "uses target critic 2 only; the target is the min of both": bootstrap(q2),
        **masking_mistakes(batch, torch.min(q1, q2), gamma)}
    expected = td3.clipped_double_q_target(batch, critic1, critic2, next_actions, gamma)
    return {"expected": expected.numpy(), "mistakes": {message: wrong.numpy() for message, wrong in mistakes.items()}}


def exploration_action(seed: int) -> dict:
    actor, observation = exploration_inputs(seed)
    draws = range(200)
    with torch.no_grad():
        mu = actor(torch.as_tensor(observation).unsqueeze(0))[0].numpy()
    return {"expected": np.array([td3.exploration_action(actor, observation, noise.GaussianNoise(3, 0.8, seed + draw),
                                                         LOW, HIGH) for draw in draws]),
            "mistakes": {
                "adds no noise; exploring means mu(s) + noise.sample()": np.tile(mu, (200, 1)),
                "clips before adding the noise; add, then clip": np.array([
                    np.clip(mu, LOW, HIGH) + noise.GaussianNoise(3, 0.8, seed + draw).sample() for draw in draws])}}


def td3_update(seed: int) -> dict:
    """Every network's parameters after each of the reference agent's first four updates."""
    reference = small_agent(td3.TD3Agent, seed)
    return {step: one_update(reference, step) for step in (1, 2, 3, 4)}


def grass_penalty(seed: int) -> dict:
    """The rewards and truncation flags of the reference wrapper on the scripted drive."""
    script = grass_script(seed)
    reference = envs.GrassPenalty(ScriptedCar(script), penalty=0.5, patience=3)
    reference.reset(seed=seed)
    steps = [reference.step(reference.action_space.sample()) for _ in range(len(script) - 1)]
    return {"rewards": [step[1] for step in steps], "truncated": [step[3] for step in steps]}


def critic_step(seed: int) -> dict:
    critic, optimizer, batch, targets = critic_step_inputs(seed)
    flat = lambda network: torch.cat([p.detach().flatten() for p in network.parameters()]).numpy()
    untouched = flat(networks_for(seed)[1][0])
    loss = td3.critic_step(critic, optimizer, batch, targets)
    stale = copy.deepcopy(critic)
    with torch.no_grad():
        for parameter in stale.parameters():
            parameter.sub_(0.1)  # what the stale gradient of ones would have added
    return {"expected": flat(critic), "loss": loss, "mistakes": {
        "the weights did not change; call optimizer.step() after loss.backward()": untouched,
        "the old gradients were added in; call optimizer.zero_grad() before loss.backward()": flat(stale)}}
