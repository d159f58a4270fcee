"""Checks for notebook 06: TD3's networks for vector observations, the evaluation policy without
noise, the fall-penalty wrapper, and an agent that saves and loads back exactly."""

from __future__ import annotations

import tempfile
from pathlib import Path
from typing import ClassVar

import gymnasium as gym
import numpy as np
import torch
from torch import nn

from rl_course.checks._core import close, equal, passed, run_student, tensors_equal
from rl_course.checks._key import answer
from rl_course.checks.td3 import noted_gradients
from rl_course.devices import default_device
from rl_course.networks import Actor, Critic

OBS_DIM, LOW, HIGH = 24, -np.ones(4, dtype=np.float32), np.ones(4, dtype=np.float32)  # BipedalWalker


def _hidden_sizes(network: nn.Module) -> list[int]:
    return [m.out_features for m in network.modules() if isinstance(m, nn.Linear)][:-1]


def vector_networks(student, seed: int = 0) -> None:
    """Check ``vector_networks(obs_dim, action_low, action_high, hidden) -> (actor, critic1, critic2)``."""
    name = "vector_networks"
    torch.manual_seed(seed)
    networks = run_student(student, OBS_DIM, LOW, HIGH, (400, 300))
    if not isinstance(networks, tuple) or len(networks) != 3:
        raise AssertionError(f"{name}: return the tuple (actor, critic1, critic2)")
    actor, critic1, critic2 = networks
    if not isinstance(actor, Actor) or not all(isinstance(c, Critic) for c in (critic1, critic2)):
        raise AssertionError(f"{name}: build the actor with rl_course.networks.Actor and the critics with Critic")
    for label, network in (("actor", actor), ("critic1", critic1), ("critic2", critic2)):
        if _hidden_sizes(network) != [400, 300]:
            raise AssertionError(f"{name}: the {label}'s hidden layers are {_hidden_sizes(network)}; pass hidden "
                                 "through, (400, 300) as in Fujimoto et al. (2018)")
    if critic1 is critic2:
        raise AssertionError(f"{name}: critic1 and critic2 are one network; TD3 needs two, built separately")
    if all(tensors_equal(a, b) for a, b in zip(critic1.parameters(), critic2.parameters())):
        raise AssertionError(f"{name}: the critics start with identical weights (a copy?); initialise each on its "
                             "own, so their errors differ and the min of the two can cancel overestimation")
    bounds = actor.action_low.tolist(), actor.action_high.tolist()
    if bounds != (LOW.tolist(), HIGH.tolist()):
        raise AssertionError(f"{name}: the actor's bounds are low={bounds[0]}, high={bounds[1]}; give it the "
                             "action bounds, Actor(obs_dim, action_low, action_high, hidden), low first")
    states = torch.randn(64, OBS_DIM, generator=torch.Generator().manual_seed(seed))
    actions = run_student(actor, states)
    for label, critic in (("critic1", critic1), ("critic2", critic2)):
        try:
            critic(states, actions)
        except ValueError as error:  # the critic's own message says which input has the wrong width
            raise AssertionError(f"{name}: {label}(states, actions) raised ValueError: {error}; build "
                                 "Critic(obs_dim, action_dim, hidden), it joins state and action itself") from error
    passed(name, "an actor and two separately initialised critics, 400-300 each")


def policy_inputs(seed: int) -> tuple:
    """A small actor for the walker's bounds and one observation ``(24,)``."""
    torch.manual_seed(seed)
    actor = Actor(OBS_DIM, LOW, HIGH, hidden=(32,))
    return actor, np.random.default_rng(seed).normal(size=OBS_DIM).astype(np.float32)


def deterministic_policy(student, seed: int = 0) -> None:
    """Check ``deterministic_policy(actor) -> policy(observation) -> action``: no noise, no gradient."""
    name = "deterministic_policy"
    actor, observation = policy_inputs(seed)
    key = answer("bipedal.deterministic_policy", seed=seed)
    actor = actor.to(default_device())  # where the agents keep it (a GPU where there is one), as notebooks 05, 06 do
    policy = run_student(student, actor)
    with_gradient = noted_gradients(actor)
    if not callable(policy):
        raise AssertionError(f"{name}: return a function observation -> action")
    action = run_student(policy, observation)
    if not isinstance(action, np.ndarray) or action.shape != (4,):
        raise AssertionError(f"{name}: the policy must return a NumPy array of shape (4,), one action, got "
                             f"{getattr(action, 'shape', type(action).__name__)}; drop the batch dimension with [0] "
                             "and convert with .numpy()")
    if not close(action, key["mu"], atol=1e-5):
        raise AssertionError(f"{name}: the action is not the actor's mu(s); evaluation runs the policy itself, "
                             "without exploration noise")
    if not equal(action, run_student(policy, observation)):
        raise AssertionError(f"{name}: two calls on the same observation gave different actions; no noise here")
    if any(with_gradient):
        raise AssertionError(f"{name}: run the actor under torch.no_grad(): evaluation needs no gradient, and "
                             "building one at every step is slow")
    passed(name, "mu(s) as a NumPy action, the same every call")


class _ScriptedWalker(gym.Env):
    """Rewards and endings scripted like BipedalWalker's: a step, a fall (-100), a finish, a time limit."""

    observation_space = gym.spaces.Box(-1, 1, (1,), dtype=np.float32)
    action_space = gym.spaces.Box(-1, 1, (4,), dtype=np.float32)
    SCRIPT: ClassVar[list[tuple[float, bool, bool]]] = [(0.3, False, False), (-100.0, True, False), (1.5, True, False),
                                                        (-0.4, True, False), (-0.2, False, True), (-100.0, False, True)]
    # a step, a fall, two finishes (the second cost more torque than it gained), a time limit, and a -100 that the
    # time limit cut

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.t = 0
        return np.zeros(1, dtype=np.float32), {}

    def step(self, action):
        reward, terminated, truncated = self.SCRIPT[self.t % len(self.SCRIPT)]
        self.t += 1
        return np.zeros(1, dtype=np.float32), reward, terminated, truncated, {}


def fall_penalty(student, seed: int = 0) -> None:
    """Check the wrapper ``FallPenalty(env, penalty)`` on scripted steps: only a terminating -100 changes."""
    name = "FallPenalty"
    penalty = -5.0 - seed  # the hidden test's penalty differs from the visible one's
    env = run_student(student, _ScriptedWalker(), penalty)
    if not isinstance(env, gym.Wrapper):
        raise AssertionError(f"{name}: make it a gymnasium Wrapper around env")
    env.reset(seed=seed)
    steps = [run_student(env.step, env.action_space.sample()) for _ in _ScriptedWalker.SCRIPT]
    rewards = [step[1] for step in steps]
    expected = [0.3, penalty, 1.5, -0.4, -0.2, -100.0]
    if rewards[1] == -100.0:
        raise AssertionError(f"{name}: the fall still gives -100; replace the reward of a terminating -100 step "
                             "by the penalty")
    if rewards[2:4] != [1.5, -0.4]:
        raise AssertionError(f"{name}: reaching the far end also terminates, with an ordinary reward (here 1.5, then "
                             "-0.4); penalise only the fall (reward exactly -100)")
    if rewards[5] != -100.0:
        raise AssertionError(f"{name}: a -100 that does not terminate is no fall; check terminated too")
    if [step[2:4] for step in steps] != [(terminated, truncated)
                                         for _, terminated, truncated in _ScriptedWalker.SCRIPT]:
        raise AssertionError(f"{name}: keep terminated and truncated as the environment returns them, in that order")
    if rewards != expected:
        raise AssertionError(f"{name}: rewards {rewards} on the scripted steps, expected {expected}")
    passed(name, "the fall's -100 becomes the penalty; other rewards, the finish and time limits unchanged")


def saved_agent_round_trip(agent) -> None:
    """Save ``agent`` (every network), load into a copy, and compare each network's weights one by one.

    The seeds' TD3 lab lost a run to a save that wrote the critic's weights
    under the actor's name; comparing each network with its own reloaded
    self catches that and any other mix-up.
    """
    name = "saved agent"
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "agent.pt"
        agent.save(path)
        saved = {n: {k: v.clone() for k, v in m.state_dict().items()} for n, m in agent.networks.items()}
        with torch.no_grad():
            for network in agent.networks.values():
                for parameter in network.parameters():
                    parameter.add_(1.0)  # scramble, so that loading has to restore every weight
        agent.load(path)
    for network_name, network in agent.networks.items():
        for key, value in network.state_dict().items():
            if not tensors_equal(value, saved[network_name][key]):
                raise AssertionError(f"{name}: {network_name}.{key} did not load back as saved")
    passed(name, f"{len(saved)} networks ({', '.join(saved)}) load back bit for bit, each from its own entry")

