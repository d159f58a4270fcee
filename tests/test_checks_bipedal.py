"""The notebook-06 checks: each accepts the solution and names each typical mistake."""

import copy

import gymnasium as gym
import numpy as np
import pytest
import torch

from rl_course import check, envs, td3
from rl_course.lessons import ddpg, td3_bipedal, td3_carracing
from rl_course.networks import Actor, Critic

pytestmark = pytest.mark.usefixtures("edition")  # each test runs with the answer key and without


def test_the_solutions_pass(capsys):
    check.vector_networks(td3_bipedal.vector_networks)
    check.deterministic_policy(ddpg.deterministic_policy)
    check.fall_penalty(td3_bipedal.FallPenalty)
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
    return (Actor(obs_dim, 10 * low, 10 * high, hidden), Critic(obs_dim, len(low), hidden),
            Critic(obs_dim, len(low), hidden))


def swapped_bounds(obs_dim, low, high, hidden):
    return Actor(obs_dim, high, low, hidden), Critic(obs_dim, len(low), hidden), Critic(obs_dim, len(low), hidden)


def critics_of_the_joined_row(obs_dim, low, high, hidden):  # the critic joins state and action itself
    return (Actor(obs_dim, low, high, hidden), Critic(obs_dim + len(low), len(low), hidden),
            Critic(obs_dim + len(low), len(low), hidden))


def seeded_alike(obs_dim, low, high, hidden):
    actor = Actor(obs_dim, low, high, hidden)
    torch.manual_seed(0)
    critic1 = Critic(obs_dim, len(low), hidden)
    torch.manual_seed(0)  # "for reproducibility": the second critic starts as a copy of the first
    return actor, critic1, Critic(obs_dim, len(low), hidden)


# the mistakes the vector_networks check catches, and the phrase of its message
@pytest.mark.parametrize("mistake, phrase", [
    (one_critic, "are one network"),
    (copied_critic, "identical weights"),
    (default_sizes, r"critic1's hidden layers are \[256, 256\]"),
    (unbounded_actor, r"the actor's bounds are low=\[-10.0, -10.0, -10.0, -10.0\]"),
    (lambda obs_dim, low, high, hidden: Actor(obs_dim, low, high, hidden), r"the tuple \(actor, critic1, critic2\)"),
    (swapped_bounds, r"the actor's bounds are low=\[1.0, 1.0, 1.0, 1.0\]"),
    (critics_of_the_joined_row, r"critic1\(states, actions\)"),
    (seeded_alike, "identical weights"),
])
def test_network_mistakes_are_named(mistake, phrase):
    with pytest.raises(AssertionError, match=phrase):
        check.vector_networks(mistake)


def noisy(actor):
    rng = np.random.default_rng(0)
    return lambda observation: ddpg.deterministic_policy(actor)(observation) + rng.normal(0, 0.1, 4).astype(np.float32)


def with_gradient(actor):
    return lambda observation: actor(torch.as_tensor(observation).unsqueeze(0))[0].detach().numpy()


def before_the_squash(actor):
    return lambda observation: actor.raw(torch.as_tensor(observation).unsqueeze(0))[0].detach().numpy()


# the mistakes the deterministic_policy check catches, and the phrase of its message
@pytest.mark.parametrize("mistake, phrase", [
    (noisy, "not the actor's mu"),
    (lambda actor: (lambda observation: actor(torch.as_tensor(observation).unsqueeze(0))), "NumPy array of shape"),
    (lambda actor: actor, r"raised"),
    (with_gradient, r"torch.no_grad\(\)"),
    (before_the_squash, "not the actor's mu"),
    (lambda actor: (lambda observation: ddpg.deterministic_policy(actor)(observation)[None]), "NumPy array of shape"),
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


class FallPenaltyWith(gym.Wrapper):
    """The fall penalty with switches for its classic mistakes."""

    def __init__(self, env, penalty, fell=lambda reward, terminated, truncated: terminated and reward == -100.0,
                 adds=False, flags=lambda terminated, truncated: (terminated, truncated)):
        super().__init__(env)
        self.penalty, self.fell, self.adds, self.flags = penalty, fell, adds, flags

    def step(self, action):
        observation, reward, terminated, truncated, info = self.env.step(action)
        if self.fell(reward, terminated, truncated):
            reward = reward + self.penalty if self.adds else self.penalty
        return observation, reward, *self.flags(terminated, truncated), info


def fall_penalty_with(**switches):
    return lambda env, penalty: FallPenaltyWith(env, penalty, **switches)


# the mistakes the fall_penalty check catches, and the phrase of its message
@pytest.mark.parametrize("mistake, phrase", [
    (EveryMinus100, "check terminated too"),
    (EveryTermination, "penalise only the fall"),
    (lambda env, penalty: gym.Wrapper(env), "still gives -100"),
    (lambda env, penalty: env, "a gymnasium Wrapper"),
    (fall_penalty_with(fell=lambda reward, terminated, truncated: terminated and reward < 0), "penalise only the fall"),
    (fall_penalty_with(fell=lambda reward, terminated, truncated: truncated and reward == -100.0), "still gives -100"),
    (fall_penalty_with(adds=True), "expected"),
    (fall_penalty_with(flags=lambda terminated, truncated: (truncated, terminated)), "keep terminated and truncated"),
    (lambda env, penalty: FallPenaltyWith(env, -10.0), "expected"),
])
def test_fall_penalty_mistakes_are_named(mistake, phrase):
    with pytest.raises(AssertionError, match=phrase):
        check.fall_penalty(mistake)


HYPERPARAMETERS = {"hidden": [16], "lr_actor": 1e-3, "lr_critic": 1e-3, "batch_size": 8, "buffer_size": 100,
                   "gamma": 0.98, "tau": 0.005, "noise_sigma": 0.1, "target_noise": 0.2, "noise_clip": 0.5,
                   "policy_delay": 2}


def test_the_round_trip_catches_a_save_of_the_wrong_network(capsys):
    agent = td3.build_td3_agent(gym.make("BipedalWalker-v3"), HYPERPARAMETERS, 1000, seed=0)
    check.saved_agent_round_trip(agent)
    assert capsys.readouterr().out.startswith("✔ saved agent: 6 networks")

    class CriticOverActor(td3_carracing.TD3Agent):
        def save(self, path, names=None):
            actor = self.networks["actor_net"]
            self.networks["actor_net"] = self.networks["target_actor_net"]  # saves the wrong network's weights
            try:
                super().save(path, names)
            finally:
                self.networks["actor_net"] = actor

    wrong = td3.build_td3_agent(gym.make("BipedalWalker-v3"), HYPERPARAMETERS, 1000, seed=0)
    wrong.__class__ = CriticOverActor
    with torch.no_grad():
        next(wrong.target_actor_net.parameters()).add_(1.0)
    with pytest.raises(AssertionError, match=r"actor_net.body.0.weight did not load back"):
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
