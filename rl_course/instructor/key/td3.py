"""Answers of notebook 05's checks: the clipped double-Q target, exploration, the TD3 update,
the grass penalty and the critic's step."""

from __future__ import annotations

import copy

import numpy as np
import torch
import torch.nn.functional as F

from rl_course import noise
from rl_course.checks.td3 import (
    HIGH,
    LOW,
    UPDATE_SETTINGS,
    ScriptedCar,
    TimeLimitedCar,
    acting_inputs,
    clipped_target_inputs,
    critic_step_inputs,
    exploration_inputs,
    grass_script,
    networks_for,
    one_update,
    switched_agent,
)
from rl_course.instructor.key.dqn import CURRENT_OBSERVATIONS, masking_mistakes
from rl_course.lessons import td3_carracing


def clipped_double_q_target(seed: int) -> dict:
    batch, critic1, critic2, next_actions, gamma = clipped_target_inputs(seed)
    with torch.no_grad():
        q1, q2 = critic1(batch.next_observations, next_actions), critic2(batch.next_observations, next_actions)
        now = torch.min(critic1(batch.observations, next_actions), critic2(batch.observations, next_actions))
        stored = torch.min(critic1(batch.next_observations, batch.actions),
                           critic2(batch.next_observations, batch.actions))
    bootstrap = lambda next_q: batch.rewards + gamma * (1 - batch.terminated) * next_q
    mistakes = {
        "takes the max of the two critics; TD3 takes the min, against overestimation": bootstrap(torch.max(q1, q2)),
        "averages the two critics; take the min": bootstrap((q1 + q2) / 2),
        "uses target critic 1 only; the target is the min of both": bootstrap(q1),
        "uses target critic 2 only; the target is the min of both": bootstrap(q2),
        CURRENT_OBSERVATIONS: bootstrap(now),
        "uses the stored actions a; the critics value the next actions a' (next_actions) in s'": bootstrap(stored),
        **masking_mistakes(batch, torch.min(q1, q2), gamma)}
    expected = td3_carracing.clipped_double_q_target(batch, critic1, critic2, next_actions, gamma)
    return {"expected": expected.numpy(), "mistakes": {message: wrong.numpy() for message, wrong in mistakes.items()}}


def exploration_action(seed: int) -> dict:
    actor, observation = exploration_inputs(seed)
    draws = range(200)
    with torch.no_grad():
        mu = actor(torch.as_tensor(observation).unsqueeze(0))[0].numpy()
    noisy = np.array([mu + noise.GaussianNoise(3, 0.8, seed + draw).sample() for draw in draws])
    return {"expected": np.array([td3_carracing.exploration_action(actor, observation,
                                                                   noise.GaussianNoise(3, 0.8, seed + draw), LOW, HIGH)
                                  for draw in draws]),
            "mistakes": {
                "adds no noise; exploring means mu(s) + noise.sample()": np.tile(mu, (200, 1)),
                "actions leave [low, high]; clip mu(s) + noise to the action bounds, after adding the noise "
                "(mu(s) is within them already)": noisy,
                "clips to [-1, 1]; clip to the bounds low and high (gas and brake are in [0, 1])":
                    np.clip(noisy, -1, 1)}}


def td3_update(seed: int) -> dict:
    """Per setting of the switches: every network's parameters after each of the reference agent's first updates."""
    answers = {}
    for setting, switches, policy_delay, steps in UPDATE_SETTINGS:
        reference = switched_agent(td3_carracing.TD3Agent, seed, switches, policy_delay)
        answers[setting] = {step: one_update(reference, step) for step in range(1, steps + 1)}
    return answers


def decide_agent_actions(seed: int) -> dict:
    """The reference agent's actions on the check's observations, evaluating and exploring, and each mistake's."""
    reference, observations = acting_inputs(td3_carracing.TD3Agent, seed)
    decided = {False: [], True: []}
    for observation in observations:
        for exploring in (False, True):
            decided[exploring].append(reference.decide_agent_actions(observation, exploring))
    agent, _ = acting_inputs(td3_carracing.TD3Agent, seed)  # a fresh noise generator for the mistakes' noise
    low, high = agent.env.action_space.low, agent.env.action_space.high
    draws = np.array([agent.noise.sample() for _ in range(2 * len(observations))])
    with torch.no_grad():
        mu, target_mu = (network(torch.as_tensor(observations)).numpy() for network in (agent.actor_net,
                                                                                        agent.target_actor_net))
    return {"evaluating": np.array(decided[False]), "exploring": np.array(decided[True]), "evaluating_mistakes": {
        "explores with exploring=False too; evaluation takes the actor's action mu(s), without noise":
            np.clip(mu + draws[0::2], low, high),
        "the branches are swapped: explore when exploring is True, take mu(s) when it is False":
            np.clip(mu + draws[:len(observations)], low, high),
        "acts with the target actor; the agent acts with self.actor_net": target_mu,
    }, "exploring_mistakes": {
        "does not explore; with exploring=True return exploration_action(self.actor_net, observation, self.noise, ...)":
            mu,
        "explores with the target actor; the agent acts with self.actor_net":
            np.clip(target_mu + draws[:len(observations)], low, high),
        "clips to [-1, 1]; clip to the environment's bounds, self.env.action_space.low and .high":
            np.clip(mu + draws[:len(observations)], -1, 1),
        "adds noise that was not clipped to the environment's bounds; use your exploration_action":
            mu + draws[:len(observations)],
    }}


def grass_penalty(seed: int) -> dict:
    """The rewards and truncation flags of the reference wrapper on the scripted drive."""
    script = grass_script(seed)
    reference = td3_carracing.GrassPenalty(TimeLimitedCar(ScriptedCar(script), max_episode_steps=100), penalty=0.5,
                                           patience=3)
    reference.reset(seed=seed)
    steps = [reference.step(reference.action_space.sample()) for _ in range(len(script) - 1)]
    return {"rewards": [step[1] for step in steps], "truncated": [step[3] for step in steps]}


def _flat(network) -> np.ndarray:
    return torch.cat([p.detach().flatten() for p in network.parameters()]).numpy()


def _right_step_on(seed: int, wrong_loss) -> np.ndarray:
    """The critic's weights after a right step (zero_grad, backward, step) on a wrong loss ``wrong_loss(critic)``."""
    critic, optimizer, _, _ = critic_step_inputs(seed)
    optimizer.zero_grad()
    wrong_loss(critic).backward()
    optimizer.step()
    return _flat(critic)


def critic_step(seed: int) -> dict:
    critic, optimizer, batch, targets = critic_step_inputs(seed)
    untouched = _flat(networks_for(seed)[1][0])
    loss = td3_carracing.critic_step(critic, optimizer, batch, targets)
    stale = copy.deepcopy(critic)
    with torch.no_grad():
        for parameter in stale.parameters():
            parameter.sub_(0.1)  # what the stale gradient of ones would have added
    return {"expected": _flat(critic), "loss": loss, "mistakes": {
        "the weights did not change; call optimizer.step() after loss.backward(), and optimizer.zero_grad() before "
        "loss.backward(), not between the two": untouched,
        "the old gradients were added in; call optimizer.zero_grad() before loss.backward()": _flat(stale),
        "uses the Huber loss; TD3's critics minimise the squared TD error, F.mse_loss": _right_step_on(
            seed, lambda wrong: F.smooth_l1_loss(wrong(batch.observations, batch.actions), targets)),
        "sums the squared errors; take their mean (F.mse_loss), so that the step does not grow with the batch":
            _right_step_on(seed, lambda wrong: F.mse_loss(wrong(batch.observations, batch.actions), targets,
                                                          reduction="sum")),
        "fits Q(s', a) on the next observations; the critic learns Q on the observations the actions were taken in":
            _right_step_on(seed, lambda wrong: F.mse_loss(wrong(batch.next_observations, batch.actions), targets)),
    }}
