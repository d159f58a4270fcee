"""rl_course.ppo: PPO through the agents' one machinery, on CartPoles and on whole seeded CarRacing episodes."""

import gymnasium as gym
import numpy as np
import pytest
import torch

from rl_course import pretrained
from rl_course.ablations import load_ablations
from rl_course.distributions import BoundedBeta, CategoricalActions
from rl_course.envs import make_carracing
from rl_course.evaluation import DRIVE_FIGURES, drive_statistics, evaluate
from rl_course.files import CheckpointMismatchError
from rl_course.instructor import ablations as ablations_tool
from rl_course.instructor import training
from rl_course.ppo import ACTOR_CRITIC, PPO, EpisodicPPO, build_ppo_agent, carracing_envs, cartpole_envs

SHORT = {"max_brake": 0.2, "max_episode_steps": 4 * 6}  # six agent steps an episode


def small_ppo(seed=0, **settings):
    return EpisodicPPO(carracing_envs(2, **SHORT), seed, first_track=500, **{"epochs": 2, "minibatches": 2,
                                                                               "hidden": (32,), **settings})


class Run:  # what a rollout tells the training run, without one
    def count_steps(self, steps):
        pass

    def end_episode(self, episode_return, episode_length):
        self.__dict__.setdefault("episodes", []).append((episode_return, episode_length))


def test_a_rollout_is_one_whole_episode_per_environment_end_to_end():
    ppo, run = small_ppo(), Run()
    rollout = ppo.collect(run)
    assert rollout.observations.shape == (12, 1, 4, 64, 64) and rollout.draws.shape == (12, 1, 3)
    ended = (rollout.terminated + rollout.truncated)[:, 0]
    assert ended.tolist() == [0] * 5 + [1] + [0] * 5 + [1]  # each episode's last step, and no other
    torch.testing.assert_close(rollout.next_values[:5], rollout.values[1:6])  # V(s') is the next row's V(s)
    assert ppo.total_time_step == 12 and [length for _, length in run.episodes] == [6, 6]
    assert ((rollout.draws > 0) & (rollout.draws < 1)).all()  # the Beta's own draws, in the unit box


def test_the_next_rollout_drives_new_tracks_and_the_same_seed_the_same_ones():
    first = small_ppo()
    one = first.collect(Run()).observations
    torch.rand(5)  # whatever else draws from torch's global generator, the agent's draws are its own
    torch.testing.assert_close(small_ppo().collect(Run()).observations, one)
    first = small_ppo()
    first.collect(Run())
    first.rollouts += 1  # as advance counts them
    assert not torch.equal(first.collect(Run()).observations[0], one[0])  # rollout 1's tracks are others


def run(ppo, steps, tmp_path, name):
    return ppo.train(steps, eval_every=12, eval_seeds=[7], eval_env=make_carracing(**SHORT),
                     checkpoint_path=tmp_path / f"{name}.pt", checkpoint_every=1,
                     snapshot_dir=tmp_path / f"{name}-snapshots", progress=False)


def test_a_run_evaluates_snapshots_and_resumes_exactly_from_its_checkpoint(tmp_path):
    straight = small_ppo()
    metrics = run(straight, 36, tmp_path, "straight")
    steps, returns = metrics.series("eval_return")
    assert steps.tolist() == [12, 24, 36] and metrics.series("eval_episodes")[1].tolist() == [1, 1, 1]
    assert sorted(p.name for p in (tmp_path / "straight-snapshots").iterdir()) == ["step12.pt", "step24.pt",
                                                                                 "step36.pt"]
    assert len(metrics.series("clip_fraction")[0]) == 3 and straight.train_seconds > 0 < straight.eval_seconds
    stopped = small_ppo()
    run(stopped, 24, tmp_path, "stopped")
    resumed = small_ppo()
    resumed.load_checkpoint(tmp_path / "stopped.pt")
    run(resumed, 36, tmp_path, "stopped")
    for mine, theirs in zip(resumed.actor_critic.state_dict().values(), straight.actor_critic.state_dict().values()):
        torch.testing.assert_close(mine, theirs, rtol=0, atol=0)
    assert resumed.metrics.history["episode_return"] == straight.metrics.history["episode_return"]
    assert resumed.metrics.series("eval_return")[1].tolist() == returns.tolist()


def tiny_ppo_entry():
    return {"env_id": "CarRacing-v3", "env_maker": "carracing", "algorithm": "ppo", "weights": "tiny.pt",
            "env_kwargs": {"action_repeat": 4, "stack_size": 4, **SHORT}, "network_class": "PixelActorCritic",
            "policy_network": ACTOR_CRITIC, "network": {"action_low": [-1.0, 0.0, 0.0],
                                                          "action_high": [1.0, 1.0, 0.2], "stack_size": 4,
                                                          "hidden": 32},
            "hyperparameters": {"n_envs": 2, "epochs": 2, "minibatches": 2, "hidden": [32]},
            "steps": 36, "eval_every": 12, "eval_episodes": 1, "eval_seed": 7, "keep": "best", "finalists": 2,
            "validation_seeds": [8, 9], "seeds": [0], "command": "python -m rl_course.pretrained train tiny"}


def test_a_ppo_entry_trains_resumes_and_ships_the_finalist_its_validation_chose(tmp_path, monkeypatch):
    monkeypatch.setattr(pretrained, "FOLDER", tmp_path)
    entry = dict(tiny_ppo_entry(), final_weights="tiny-final.pt")
    training._train_ppo("tiny", dict(entry, steps=24), tmp_path / "run")  # a first session, stopped
    arrays = training._train_ppo("tiny", entry, tmp_path / "run")
    assert arrays["eval_steps"].tolist() == [12, 24, 36]
    best_two = [int(step) for _, step in sorted(zip(-arrays["curves"][0], arrays["eval_steps"]))[:2]]
    assert list(arrays["finalist_steps"]) == best_two and int(arrays["shipped_step"]) in best_two
    shipped = int(arrays["shipped_step"])
    snapshot = tmp_path / "run" / "tiny-seed0-snapshots" / f"step{shipped}.pt"
    assert (tmp_path / "tiny.pt").read_bytes() == snapshot.read_bytes()
    assert (tmp_path / "tiny-final.pt").read_bytes() == (snapshot.parent / "step36.pt").read_bytes()
    run = pretrained.Pretrained("tiny", entry, arrays)
    replayed = evaluate(run.make_env(), run.policy(), [entry["eval_seed"]])  # the shipped policy's greedy drive
    assert replayed.mean == pytest.approx(arrays["curves"][0][arrays["eval_steps"] == shipped][0], abs=1e-4)
    assert arrays["clip_fraction"].shape == arrays["update_steps"].shape == (3,)
    with pytest.raises(pretrained.EntryError, match="tiny: a PPO entry ships its best evaluation"):
        training._train_ppo("tiny", dict(entry, keep="final"), tmp_path / "run")


def test_the_value_learns_on_clipped_then_scaled_rewards_and_bad_settings_are_refused():
    rewards = torch.tensor([[-100.0], [3.5], [-0.1]])
    clipped = EpisodicPPO(carracing_envs(1, **SHORT), 0, first_track=0, reward_clip=1.0, reward_scale=0.1)
    torch.testing.assert_close(clipped.clipped_scaled_rewards(rewards), torch.tensor([[-0.1], [0.1], [-0.01]]))
    torch.testing.assert_close(small_ppo().clipped_scaled_rewards(rewards), rewards)  # neither: the task's rewards
    with pytest.raises(ValueError, match=r"reward_scale and reward_clip are positive; got 0\.0 and None"):
        EpisodicPPO(carracing_envs(1, **SHORT), 0, first_track=0, reward_scale=0.0)


def test_an_annealed_learning_rate_falls_linearly_to_zero_over_the_run_however_train_is_called(tmp_path):
    ppo = small_ppo(epochs=1, minibatches=1, lr=3e-4, anneal_lr_over=36)
    run(ppo, 36, tmp_path, "annealed")
    assert ppo.optimizer.param_groups[0]["lr"] == pytest.approx(3e-4 * (1 - 24 / 36))  # the last update's
    in_two = small_ppo(epochs=1, minibatches=1, lr=3e-4, anneal_lr_over=36)
    in_two.train(12, progress=False)
    in_two.train(36, progress=False)  # a second call continues the run, on the same schedule
    for mine, theirs in zip(in_two.actor_critic.parameters(), ppo.actor_critic.parameters()):
        torch.testing.assert_close(mine, theirs, rtol=0, atol=0)
    assert small_ppo().lr_at is None  # constant without it
    entry = dict(tiny_ppo_entry(), hyperparameters={**tiny_ppo_entry()["hyperparameters"], "anneal_lr": True})
    assert build_ppo_agent(entry, 0).anneal_lr_over == entry["steps"]  # an entry anneals over its steps


def test_drive_statistics_measure_what_a_return_hides():
    env = make_carracing(**SHORT)
    rows = drive_statistics(lambda observation: np.array([0.0, 1.0, 0.0], dtype=np.float32), env, [3, 4])
    assert rows.shape == (2, len(DRIVE_FIGURES))
    replayed = evaluate(env, lambda observation: np.array([0.0, 1.0, 0.0], dtype=np.float32), [3, 4])
    np.testing.assert_allclose(rows[:, 0], replayed.returns)  # the task's return, as evaluate sums it
    assert (rows[:, 1] > 0).all() and (rows[:, 2] == 0).all() and ((rows[:, 3] > 0) & (rows[:, 3] < 1)).all()
    braking = drive_statistics(lambda observation: np.array([0.0, 0.0, 0.9], dtype=np.float32), env, [3])
    assert braking[0, 2] == pytest.approx(0.2)  # the brake as the wheels got it: under the cap


def test_a_ppo_entry_s_pilots_train_their_switches_and_test_on_tracks_of_their_own(tmp_path, monkeypatch):
    monkeypatch.setattr(pretrained, "FOLDER", tmp_path)
    entry = dict(tiny_ppo_entry(), pilots={
        "studies": {"reward": {"base": {}, "clipped": {"reward_clip": 1.0}},
                    "length": {"base": {}, "longer": {"max_episode_steps": 4 * 8}}},
        "steps": 24, "eval_every": 12, "eval_episodes": 1, "test_episodes": 2, "test_seed": 40, "seeds": [0],
        "recipe": {"lr": 1e-3}, "file": "tiny-pilots.npz", "command": "python -m rl_course.pretrained ablate tiny"})
    monkeypatch.setattr(pretrained, "registry", lambda: {"tiny": entry})
    monkeypatch.setattr(training, "update_entry", lambda name, change: change(entry) or entry)
    block = ablations_tool.ablate("tiny", tmp_path / "runs", block_name="pilots")
    assert block["hardware"].endswith("1 run(s) at a time")
    pilots = load_ablations("tiny", "pilots")
    assert set(pilots) == {("reward", "base"), ("reward", "clipped"), ("length", "base"), ("length", "longer")}
    assert pilots["reward", "base"] is pilots["length", "base"]  # one run
    base, longer = pilots["reward", "base"], pilots["length", "longer"]
    assert base.curves["eval_return"][0][0].tolist() == [12, 24] and "critic_loss1" not in base.curves
    assert set(base.measured) == {f"test_{figure}" for figure in DRIVE_FIGURES}
    assert longer.curves["episode_return"][0][0].tolist()[0] == 8  # its training episodes are 8 agent steps
    assert base.curves["episode_return"][0][0].tolist()[0] == 6
    with pytest.raises(pretrained.EntryError, match=r"unknown switches \['twin_q'\]"):
        entry["pilots"]["studies"]["reward"]["clipped"] = {"twin_q": False}
        ablations_tool.ablate("tiny", tmp_path / "runs", block_name="pilots")


def test_a_bounded_beta_stays_in_its_box_and_drives_greedily_by_its_mean():
    low, high = torch.tensor([-1.0, 0.0]), torch.tensor([1.0, 0.2])
    beta = BoundedBeta(torch.tensor([[1.01, 3.0]]), torch.tensor([[4.0, 3.0]]), low, high)
    samples = torch.stack([beta.sample() for _ in range(200)])
    assert ((samples >= low) & (samples <= high)).all()
    torch.testing.assert_close(beta.mode, torch.tensor([[-1.0 + 2 * 0.01 / 3.01, 0.1]]))  # near the bound
    torch.testing.assert_close(beta.mean, torch.tensor([[-1.0 + 2 * 1.01 / 5.01, 0.1]]))
    torch.testing.assert_close(beta.greedy, beta.mean)
    categorical = CategoricalActions(probs=torch.tensor([[0.2, 0.5, 0.3]]))
    assert categorical.greedy.tolist() == [1]
    width = high - low  # the density of the stretched Beta integrates the unit one over the box
    unit = torch.distributions.Beta(torch.tensor([1.01, 3.0]), torch.tensor([4.0, 3.0]))
    torch.testing.assert_close(beta.log_prob(torch.tensor([[0.0, 0.05]])),
                               (unit.log_prob(torch.tensor([0.5, 0.25])) - torch.log(width)).sum().reshape(1))


# ------------------------------------------------------------- the defects a review found, each with its test
def test_a_resumed_run_with_a_changed_setting_is_refused_and_the_agent_left_as_it_was(tmp_path):
    run(small_ppo(), 12, tmp_path, "saved")
    other = small_ppo(clip=0.3)
    before = {name: value.clone() for name, value in other.actor_critic.state_dict().items()}
    with pytest.raises(CheckpointMismatchError, match=r"clip 0\.2 there, 0\.3 here"):
        other.load_checkpoint(tmp_path / "saved.pt")
    for name, value in other.actor_critic.state_dict().items():
        torch.testing.assert_close(value, before[name], rtol=0, atol=0)
    assert other.total_time_step == 0 and other.rollouts == 0


def test_normalising_a_minibatch_of_one_sample_or_none_keeps_every_weight_finite():
    ppo = PPO(cartpole_envs(1), 0, steps_per_rollout=1, minibatches=3)  # one sample, and two empty minibatches
    ppo.train(3, progress=False)
    assert all(torch.isfinite(parameter).all() for parameter in ppo.actor_critic.parameters())
    assert np.isfinite(ppo.metrics.series("policy_loss")[1]).all()


def test_episodic_ppo_takes_no_rollout_length_and_plays_a_list_of_environments():
    with pytest.raises(TypeError, match="steps_per_rollout"):
        EpisodicPPO(carracing_envs(1, **SHORT), 0, first_track=0, steps_per_rollout=128)
    with pytest.raises(ValueError, match="a list of environments"):
        EpisodicPPO(gym.vector.SyncVectorEnv([lambda: make_carracing(**SHORT)]), 0, first_track=0)
    fresh = small_ppo()  # a fresh agent's whole state is defined: it checkpoints and plays
    assert fresh.resumable_state()["counters"] == {"total_time_step": 0, "episode": 0, "train_seconds": 0.0,
                                                   "eval_seconds": 0.0, "rollouts": 0}
    assert fresh.greedy_policy()(make_carracing(**SHORT).reset(seed=1)[0]).shape == (3,)


def test_a_flat_beta_s_mode_is_its_centre_not_zero_over_zero():
    network = pixel_network()
    with torch.no_grad():
        for parameter in network.policy_head[-1].parameters():
            parameter.fill_(0.0)
        network.policy_head[-1].bias.fill_(-200.0)  # softplus underflows to 0: alpha = beta = 1 exactly
    distribution = network.policy(torch.zeros(1, 4, 64, 64, dtype=torch.uint8))
    assert (distribution.unit.concentration1 == 1).all()
    torch.testing.assert_close(distribution.mode, torch.tensor([[0.0, 0.5, 0.1]]))


def pixel_network():
    from rl_course.networks import PixelActorCritic
    return PixelActorCritic(np.array([-1.0, 0.0, 0.0]), np.array([1.0, 1.0, 0.2]), hidden=16)


def test_a_rollout_scores_the_draws_it_stored_not_actions_stretched_and_read_back():
    ppo = small_ppo()
    rollout = ppo.collect(Run())
    distribution = ppo.actor_critic.policy(rollout.observations[:, 0])
    with torch.no_grad():
        torch.testing.assert_close(distribution.draw_log_prob(rollout.draws[:, 0]), rollout.log_probs[:, 0])
    alpha, beta = torch.full((1000, 1), 2.0), torch.full((1000, 1), 3.0)
    beta = BoundedBeta(alpha, beta, torch.tensor([-1.0]), torch.tensor([0.2]))
    draws = torch.rand(1000, 1, generator=torch.Generator().manual_seed(0))
    read_back = (beta.action_of(draws) - beta.low) / beta.width  # float32's rounding: not always the draw itself
    assert (read_back != draws).any()
    torch.testing.assert_close(beta.draw_log_prob(draws), (beta.unit.log_prob(draws) - torch.log(beta.width)).sum(-1),
                               rtol=0, atol=0)


def test_the_cross_entropy_method_plays_no_seed_twice(monkeypatch):
    from rl_course import policy_search
    played = []
    monkeypatch.setattr(policy_search, "episode_return", lambda env, policy, seed: played.append(seed) or 0.0)
    policy_search.cross_entropy_method(gym.make("CartPole-v1"), iterations=1_001, population=10, elite_fraction=0.2,
                                       seed=0)
    assert len(played) == len(set(played)) == 1_001 * 11  # members and means, past 10,000 / population iterations


def test_building_and_training_an_agent_leaves_torch_s_global_generator_as_it_was():
    from rl_course.policy_search import reinforce
    torch.manual_seed(123)
    state = torch.get_rng_state()
    ppo = PPO(cartpole_envs(2), 0, steps_per_rollout=4)
    ppo.train(8, progress=False)
    small_ppo()
    reinforce(gym.make("CartPole-v1"), episodes=1, seed=0)
    assert torch.equal(torch.get_rng_state(), state)


def test_the_package_requires_a_torch_that_loads_weights_safely_and_a_gymnasium_with_autoreset_modes():
    import tomllib
    from pathlib import Path

    from packaging.requirements import Requirement
    pyproject = tomllib.loads((Path(__file__).resolve().parents[1] / "pyproject.toml").read_text())
    required = {Requirement(text).name: Requirement(text).specifier for text in pyproject["project"]["dependencies"]}
    assert "2.5.1" not in required["torch"] and "2.6.0" in required["torch"]
    assert "1.0.0" not in required["gymnasium"] and "1.1.0" in required["gymnasium"]
