"""The notebook-06 checks: each accepts the solution and names each typical mistake."""

import copy

import gymnasium as gym
import numpy as np
import pytest
import torch

from rl_course import check, envs, td3
from rl_course.networks import Actor, Critic

pytestmark = pytest.mark.usefixtures("edition")  # each test runs with the answer key and without


def test_the_solutions_pass(capsys):
    check.vector_networks(td3.vector_networks)
    check.deterministic_policy(td3.deterministic_policy)
    check.fall_penalty(envs.FallPenalty)
    assert [line[:2] for line in capsys.readouterr().out.splitlines()] == ["✔ "] * 3


def one_critic(obs_dim, low, high, hidden):
    critic = Critic(obs_dim, len(low), hidden)
    return Actor(obs_dim, low, high, hidden), critic, critic


def copied_critic(obs_dim, low, high, hidden):
    critic = Critic(obs_dim, len(low), hidden)
    return Actor(obs_dim, low, high, hidden), critic, copy.deepcopy(critic)


def default_sizes(obs_dim, low, high, hidden):
    return Actor(obs_dim, low, high), Critic(obs_dim, len(low), (256, 256)), Critic(obs_dim, len(low), (256, 256))


def unbounded_actor(obs_dim, low, high, hidden):
    return Actor(obs_dim, 10 * low, 10 * high, hidden), Critic(obs_dim, len(low), hidden), Critic(obs_dim, len(low), hidden)


@pytest.mark.parametrize("mistake, phrase", [
    (one_critic, "are one network"),
    (copied_critic, "identical weights"),
    (default_sizes, r"critic1's hidden layers are \[256, 256\]"),
    (unbounded_actor, r"in \[-1, 1\]"),
    (lambda obs_dim, low, high, hidden: Actor(obs_dim, low, high, hidden), r"the tuple \(actor, critic1, critic2\)"),
])
def test_network_mistakes_are_named(mistake, phrase):
    with pytest.raises(AssertionError, match=phrase):
        check.vector_networks(mistake)


def noisy(actor):
    rng = np.random.default_rng(0)
    return lambda observation: td3.deterministic_policy(actor)(observation) + rng.normal(0, 0.1, 4).astype(np.float32)


@pytest.mark.parametrize("mistake, phrase", [
    (noisy, "not the actor's mu"),
    (lambda actor: (lambda observation: actor(torch.as_tensor(observation).unsqueeze(0))), "NumPy array of shape"),
    (lambda actor: actor, r"raised"),
])
def test_policy_mistakes_are_named(mistake, phrase):
    with pytest.raises(AssertionError, match=phrase):
        check.deterministic_policy(mistake)


class EveryMinus100(gym.Wrapper):
    def __init__(self, env, penalty):
        super().__init__(env)
        self.penalty = penalty

    def step(self, action):
        observation, reward, terminated, truncated, info = self.env.step(action)
        return observation, self.penalty if reward == -100 else reward, terminated, truncated, info


class EveryTermination(envs.FailurePenalty):
    pass


def test_fall_penalty_mistakes_are_named():
    with pytest.raises(AssertionError, match="check terminated too"):
        check.fall_penalty(EveryMinus100)
    with pytest.raises(AssertionError, match="penalise only the fall"):
        check.fall_penalty(EveryTermination)
    with pytest.raises(AssertionError, match="still gives -100"):
        check.fall_penalty(lambda env, penalty: gym.Wrapper(env))
    with pytest.raises(AssertionError, match="a gymnasium Wrapper"):
        check.fall_penalty(lambda env, penalty: env)


HYPERPARAMETERS = {"hidden": [16], "lr_actor": 1e-3, "lr_critic": 1e-3, "batch_size": 8, "buffer_size": 100,
                   "gamma": 0.98, "tau": 0.005, "noise_sigma": 0.1, "target_noise": 0.2, "noise_clip": 0.5,
                   "update_freq": 2}


def test_the_round_trip_catches_a_save_of_the_wrong_network(capsys):
    agent = td3.build_td3_agent(gym.make("BipedalWalker-v3"), HYPERPARAMETERS, seed=0)
    check.saved_agent_round_trip(agent)
    assert capsys.readouterr().out.startswith("✔ saved agent: 6 networks")

    class CriticOverActor(td3.TD3Agent):
        def save(self, path, names=None):
            actor = self.networks["actor_net"]
            self.networks["actor_net"] = self.networks["target_actor_net"]  # saves the wrong network's weights
            try:
                super().save(path, names)
            finally:
                self.networks["actor_net"] = actor

    wrong = td3.build_td3_agent(gym.make("BipedalWalker-v3"), HYPERPARAMETERS, seed=0)
    wrong.__class__ = CriticOverActor
    with torch.no_grad():
        next(wrong.target_actor_net.parameters()).add_(1.0)
    with pytest.raises(AssertionError, match="actor_net.body.0.weight did not load back"):
        check.saved_agent_round_trip(wrong)


def test_the_full_runs_train_on_their_fall_penalty_and_evaluate_on_the_task_reward():
    from rl_course import pretrained
    for name, penalty in (("bipedal-td3", -10.0), ("bipedal-td3-fall100", -100.0)):
        entry = pretrained.entry_of(name)
        rewards = {}
        for role, kwargs in (("train", entry.get("train_env_kwargs", {})), ("eval", {})):
            env = pretrained.make_env(entry, **kwargs)
            env.reset(seed=0)
            while True:  # full torque on every joint: the walker falls within a few hundred steps
                _, reward, terminated, truncated, _ = env.step(np.ones(4, dtype=np.float32))
                if terminated or truncated:
                    rewards[role] = reward
                    break
        assert rewards == {"train": penalty, "eval": -100.0}, name
