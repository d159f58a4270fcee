"""rl_course.episodic_ppo: PPO on whole seeded episodes, the scheme a long CarRacing run resumes by."""

import numpy as np
import pytest
import torch

from rl_course import pretrained
from rl_course.ablations import load_ablations
from rl_course.car_racing import DRIVE_FIGURES, drive_statistics
from rl_course.envs import make_carracing
from rl_course.episodic_ppo import POLICY_NETWORK, EpisodicPPO, carracing_envs
from rl_course.evaluation import evaluate
from rl_course.instructor import ablations as ablations_tool
from rl_course.instructor import training
from rl_course.policy_gradients import BoundedBeta, greedy_action

SHORT = {"max_brake": 0.2, "max_episode_steps": 4 * 6}  # six agent steps an episode


def small_ppo(seed=0):
    return EpisodicPPO(carracing_envs(2, **SHORT), seed, first_track=500, epochs=2, minibatches=2, hidden=(32,))


def test_a_rollout_is_one_whole_episode_per_environment_end_to_end():
    ppo = small_ppo()
    rollout = ppo.collect()
    assert rollout.observations.shape == (12, 1, 4, 64, 64) and rollout.actions.shape == (12, 1, 3)
    ended = (rollout.terminated + rollout.truncated)[:, 0]
    assert ended.tolist() == [0] * 5 + [1] + [0] * 5 + [1]  # each episode's last step, and no other
    torch.testing.assert_close(rollout.next_values[:5], rollout.values[1:6])  # V(s') is the next row's V(s)
    assert ppo.total_steps == 12 and ppo.metrics.series("episode_return")[0].tolist() == [6, 12]
    low, high = ppo.envs.single_action_space.low, ppo.envs.single_action_space.high
    assert (rollout.actions.numpy() >= low).all() and (rollout.actions.numpy() <= high).all()


def test_the_next_rollout_drives_new_tracks_and_the_same_seed_the_same_ones():
    first = small_ppo()
    one = first.collect().observations
    torch.testing.assert_close(small_ppo().collect().observations, one)  # (its seed sets torch's generator)
    first = small_ppo()
    first.collect()
    assert not torch.equal(first.collect().observations[0], one[0])  # rollout 1's tracks are others


def run(ppo, steps, tmp_path, name):
    return ppo.run(steps, eval_every=12, eval_seeds=[7], eval_env=make_carracing(**SHORT),
                   checkpoint_path=tmp_path / f"{name}.pt", snapshot_dir=tmp_path / f"{name}-snapshots")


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
    resumed = small_ppo(seed=7)  # whatever it was built with, the checkpoint decides
    resumed.load_checkpoint(tmp_path / "stopped.pt")
    run(resumed, 36, tmp_path, "stopped")
    for mine, theirs in zip(resumed.networks.state_dict().values(), straight.networks.state_dict().values()):
        torch.testing.assert_close(mine, theirs, rtol=0, atol=0)
    assert resumed.metrics.history["episode_return"] == straight.metrics.history["episode_return"]
    assert resumed.metrics.series("eval_return")[1].tolist() == returns.tolist()


def tiny_ppo_entry():
    return {"env_id": "CarRacing-v3", "env_maker": "carracing", "algorithm": "ppo", "weights": "tiny.pt",
            "env_kwargs": {"action_repeat": 4, "stack_size": 4, **SHORT}, "network_class": "PixelActorCritic",
            "policy_network": POLICY_NETWORK, "network": {"action_low": [-1.0, 0.0, 0.0],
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
    torch.testing.assert_close(clipped.learnt_rewards(rewards), torch.tensor([[-0.1], [0.1], [-0.01]]))
    torch.testing.assert_close(small_ppo().learnt_rewards(rewards), rewards)  # neither: the task's rewards
    with pytest.raises(ValueError, match=r"reward_scale and reward_clip are positive; got 0\.0 and None"):
        EpisodicPPO(carracing_envs(1, **SHORT), 0, first_track=0, reward_scale=0.0)


def test_anneal_lr_lowers_the_learning_rate_linearly_to_zero_over_the_run(tmp_path):
    ppo = EpisodicPPO(carracing_envs(2, **SHORT), 0, first_track=500, epochs=1, minibatches=1, hidden=(32,),
                      lr=3e-4, anneal_lr=True)
    run(ppo, 36, tmp_path, "annealed")
    assert ppo.optimizer.param_groups[0]["lr"] == pytest.approx(3e-4 * (1 - 24 / 36))  # the last update's
    assert small_ppo().anneal_lr is False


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
    torch.testing.assert_close(greedy_action(beta), beta.mean)
    categorical = torch.distributions.Categorical(probs=torch.tensor([[0.2, 0.5, 0.3]]))
    assert greedy_action(categorical).tolist() == [1]
    width = high - low  # the density of the stretched Beta integrates the unit one over the box
    unit = torch.distributions.Beta(torch.tensor([1.01, 3.0]), torch.tensor([4.0, 3.0]))
    torch.testing.assert_close(beta.log_prob(torch.tensor([[0.0, 0.05]])),
                               (unit.log_prob(torch.tensor([0.5, 0.25])) - torch.log(width)).sum().reshape(1))
