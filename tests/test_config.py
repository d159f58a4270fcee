"""Typed hyperparameters: every registry entry's are valid, and a wrong name is refused by name."""

import gymnasium as gym
import pytest

from rl_course import ddpg, dqn, pretrained, td3
from rl_course.ablations import BLOCKS, HYPERPARAMETER_SWITCHES
from rl_course.config import DDPGConfig, DQNConfig, TD3Config

CONFIGS = {"dqn": DQNConfig, "ddpg": DDPGConfig, "td3": TD3Config}


@pytest.mark.parametrize("name", [name for name, entry in pretrained.registry().items()
                                  if entry["algorithm"] in CONFIGS])
def test_every_entry_every_ablation_and_every_pilot_builds_a_config(name):
    entry = pretrained.entry_of(name)
    config = CONFIGS[entry["algorithm"]].from_hyperparameters(entry["hyperparameters"])
    assert config.hidden == tuple(entry["hyperparameters"].get("hidden", config.hidden))
    for block in BLOCKS:
        for variants in entry.get(block, {}).get("studies", {}).values():
            for switches in variants.values():
                changed = {**entry["hyperparameters"],
                           **{key: value for key, value in switches.items() if key in HYPERPARAMETER_SWITCHES}}
                CONFIGS[entry["algorithm"]].from_hyperparameters({key: value for key, value in changed.items()
                                                                  if value is not None})


def test_a_misspelt_hyperparameter_is_refused_with_the_known_names():
    h = {**pretrained.entry_of("cartpole-dqn")["hyperparameters"], "n_steps": 3}
    with pytest.raises(ValueError, match=r"DQN has no hyperparameter 'n_steps'; the known ones are: .*n_step,"):
        dqn.build_dqn_agent(gym.make("CartPole-v1"), h, 1000, seed=0)


def test_a_missing_hyperparameter_is_named():
    h = dict(pretrained.entry_of("pendulum-ddpg")["hyperparameters"])
    del h["tau"]
    with pytest.raises(ValueError, match=r"DDPG needs the hyperparameter\(s\) 'tau'"):
        ddpg.build_ddpg_agent(gym.make("Pendulum-v1"), h, 1000, seed=0)


def test_each_rule_is_checked_where_the_config_is_built():
    h = dict(pretrained.entry_of("pong-dqn")["hyperparameters"])
    with pytest.raises(ValueError, match="one rule"):
        DQNConfig.from_hyperparameters({**h, "tau": 0.01})
    with pytest.raises(ValueError, match="'gaussian' or 'ou'"):
        DDPGConfig.from_hyperparameters({**pretrained.entry_of("pendulum-ddpg")["hyperparameters"], "noise": "OU"})
    bipedal = pretrained.entry_of("bipedal-td3")["hyperparameters"]
    with pytest.raises(ValueError, match="needs both"):
        TD3Config.from_hyperparameters({**bipedal, "noise_sigma_end": 0})
    with pytest.raises(ValueError, match=r"0 <= noise_decay_from < noise_decay_until <= 1; got 0\.5 and 0\.4"):
        TD3Config.from_hyperparameters({**bipedal, "noise_sigma_end": 0, "noise_decay_from": 0.5,
                                        "noise_decay_until": 0.4})
    with pytest.raises(ValueError, match="n-step samples and random shifts are the frame buffer's"):
        td3.build_td3_agent(gym.make("Pendulum-v1"), {**bipedal, "hidden": [8], "n_step": 3}, 1000, seed=0)


def test_a_builder_takes_the_config_itself():
    config = TD3Config.from_hyperparameters({**pretrained.entry_of("bipedal-td3")["hyperparameters"], "hidden": [8]})
    agent = td3.build_td3_agent(gym.make("Pendulum-v1"), config, 1000, seed=0)
    assert agent.policy_delay == config.policy_delay and agent.batch_size == config.batch_size


def test_an_early_noise_decay_ends_where_it_is_told_and_n_step_discounts_the_bootstrap():
    h = {**pretrained.entry_of("carracing-td3")["hyperparameters"], "noise_sigma": 0.3, "noise_sigma_end": 0.1,
         "noise_decay_from": 0.0, "noise_decay_until": 0.5}
    sigma = td3.exploration_schedule(h, 1000)
    assert [round(sigma(step), 6) for step in (0, 250, 500, 1000)] == [0.3, 0.2, 0.1, 0.1]
    agent = td3.build_td3_agent(pretrained.make_env(pretrained.entry_of("carracing-td3")),
                                {**h, "buffer_size": 1000, "n_step": 3, "shift": 4}, 1000, seed=0)
    assert agent.replay_buffer.n_step == 3 and agent.replay_buffer.shift == 4
    assert agent.bootstrap_discount == pytest.approx(0.99 ** 3)
