"""Agents: the loop runs, checkpoints resume the run exactly, weights load back into the right network."""

import shutil

import gymnasium as gym
import numpy as np
import pytest
import torch
import torch.nn.functional as F

from rl_course import ddpg, dqn, pretrained, schedules, td3
from rl_course.agents import DQNBaseAgent, TD3BaseAgent
from rl_course.buffers import ReplayBuffer
from rl_course.files import CheckpointMismatchError
from rl_course.lessons.dqn_cartpole import hard_update, soft_update
from rl_course.network_blocks import mlp
from rl_course.networks import Actor, Critic
from rl_course.noise import GaussianNoise


class TinyDQN(DQNBaseAgent):
    """What notebook 02 writes, in brief: epsilon-greedy acting and one TD step."""

    def decide_agent_actions(self, observation, exploring):
        if exploring and self.rng.random() < self.epsilon_at(self.total_time_step):
            return int(self.rng.integers(2))
        return int(self.q_net(torch.as_tensor(observation)[None]).argmax())

    def update_behavior_network(self):
        batch = self.replay_buffer.sample(self.batch_size, self.rng)
        with torch.no_grad():
            target = (batch.rewards
                      + self.gamma * (1 - batch.terminated) * self.target_q_net(batch.next_observations).max(1).values)
        q = self.q_net(batch.observations).gather(1, batch.actions[:, None]).squeeze(1)
        loss = F.smooth_l1_loss(q, target)
        self.optimizer.zero_grad()
        loss.backward()
        self.optimizer.step()
        return {"loss": loss.item()}


def make_dqn(seed=0):
    torch.manual_seed(seed)
    env = gym.make("CartPole-v1")
    return TinyDQN(env, ReplayBuffer(5000, (4,)), mlp([4, 32, 2]), seed, epsilon_at=lambda step: 0.3,
                   batch_size=16, target_update_every=50)


def test_training_logs_episodes_and_losses():
    agent = make_dqn()
    metrics = agent.train(400, warmup_steps=100, progress=False)
    steps, returns = metrics.series("episode_return")
    assert steps[-1] == 400 and returns.sum() == 400  # every step is in exactly one episode (the last cut short)
    assert len(metrics.series("loss")[0]) == 3  # logged every 100 steps once learning started
    assert len(agent.replay_buffer) == 400 and agent.replay_buffer.truncated[399] == 1.0


def test_a_resumed_run_continues_exactly_like_the_uninterrupted_one(tmp_path):
    uninterrupted = make_dqn()
    snapshots = []
    save = uninterrupted.save_checkpoint

    def save_and_keep(path):
        save(path)
        snapshots.append(shutil.copy(path, tmp_path / f"snapshot{len(snapshots)}.pt"))
    uninterrupted.save_checkpoint = save_and_keep
    uninterrupted.train(700, warmup_steps=100, checkpoint_path=tmp_path / "run.pt", checkpoint_every=250,
                        progress=False)
    assert len(snapshots) >= 2

    resumed = make_dqn(seed=0)
    torch.manual_seed(123)  # whatever happened in between: the checkpoint restores every RNG
    np.random.seed(123)
    resumed.load_checkpoint(snapshots[0])
    assert 250 <= resumed.total_time_step < 700
    resumed.train(700, warmup_steps=100, progress=False)
    for name, network in uninterrupted.networks.items():
        for a, b in zip(network.state_dict().values(), resumed.networks[name].state_dict().values()):
            assert torch.equal(a, b), f"{name} differs after resuming"
    assert uninterrupted.metrics.history == resumed.metrics.history
    assert np.array_equal(uninterrupted.replay_buffer.observations, resumed.replay_buffer.observations)


def test_resume_continues_a_saved_run_and_says_so_and_otherwise_starts_a_new_one(tmp_path):
    checkpoint = tmp_path / "homework.pt"
    first = make_dqn()
    assert first.resume(checkpoint).startswith("a new run from step 0, checkpointed to")
    first.train(300, warmup_steps=100, checkpoint_path=checkpoint, checkpoint_every=150, progress=False)
    again = make_dqn()
    assert again.resume(checkpoint) == f"continuing the run from step 300 (delete {checkpoint} to start afresh)"
    assert again.total_time_step == 300
    assert make_dqn().resume(None).startswith("a new run from step 0; running the cell again starts another")


def test_a_checkpoint_counts_the_training_time_up_to_itself(tmp_path, monkeypatch):
    """Resumed from a checkpoint, a run's time must not lose the steps since its last evaluation."""
    agent, clock = make_dqn(), [0.0]
    step = agent.env.step

    def step_one_second(action):  # a clock that advances one second per environment step
        clock[0] += 1.0
        return step(action)
    agent.env.step = step_one_second
    monkeypatch.setattr("rl_course.agents.time.perf_counter", lambda: clock[0])
    counted = []  # (steps, seconds) as each checkpoint saw them
    monkeypatch.setattr(agent, "save_checkpoint",
                        lambda path: counted.append((agent.total_time_step, agent.train_seconds)))
    agent.train(300, warmup_steps=50, checkpoint_path=tmp_path / "run.pt", checkpoint_every=100, progress=False)
    assert len(counted) >= 3 and all(seconds == steps for steps, seconds in counted), counted


def test_a_snapshot_of_the_weights_is_saved_at_every_evaluation(tmp_path):
    agent = make_dqn()
    weights_at = {}
    evaluate = agent.evaluate

    def evaluate_and_remember(seeds, env):  # the weights the evaluation played
        weights_at[agent.total_time_step] = {k: v.clone() for k, v in agent.q_net.state_dict().items()}
        return evaluate(seeds, env)
    agent.evaluate = evaluate_and_remember
    agent.train(300, warmup_steps=50, eval_every=100, eval_seeds=[0], eval_env=gym.make("CartPole-v1"),
                snapshot_dir=tmp_path / "snapshots", snapshot_names=["q_net"], progress=False)
    assert (sorted(path.name for path in (tmp_path / "snapshots").iterdir())
            == ["step100.pt", "step200.pt", "step300.pt"])
    for step, weights in weights_at.items():
        saved = torch.load(tmp_path / "snapshots" / f"step{step}.pt", weights_only=True)["networks"]
        assert list(saved) == ["q_net"]
        for name, tensor in weights.items():
            assert torch.equal(saved["q_net"][name], tensor), f"step {step}: {name}"
    assert not torch.equal(weights_at[100]["0.weight"], weights_at[300]["0.weight"])  # it learned in between


def test_a_checkpoint_of_another_agent_is_refused(tmp_path):
    agent = make_dqn()
    agent.save_checkpoint(tmp_path / "dqn.pt")
    with pytest.raises(ValueError, match="checkpoint of 'TinyDQN'"):
        make_td3().load_checkpoint(tmp_path / "dqn.pt")


class TinyTD3(TD3BaseAgent):
    def decide_agent_actions(self, observation, exploring):
        action = self.actor_net(torch.as_tensor(observation)[None])[0].numpy()
        return np.clip(action + (self.noise.sample() if exploring else 0), -1, 1).astype(np.float32)

    def update_behavior_network(self):
        return {}


def make_td3(seed=0, hidden=(32, 32)):
    torch.manual_seed(seed)
    env = gym.make("Pendulum-v1")
    low, high = env.action_space.low, env.action_space.high
    return TinyTD3(env, ReplayBuffer(100, (3,), (1,), action_dtype=np.float32), Actor(3, low, high, hidden),
                   Critic(3, 1, hidden), Critic(3, 1, hidden), GaussianNoise(1, 0.1, seed), seed)


def test_actor_and_twin_critics_round_trip_each_into_its_own_network(tmp_path):
    """A saved actor must come back as the actor, critic 1 as critic 1: never one written over another."""
    original = make_td3(seed=1)
    original.save(tmp_path / "td3.pt", names=["actor_net", "critic_net1", "critic_net2"])
    loaded = make_td3(seed=2)
    loaded.load(tmp_path / "td3.pt")
    for name in ("actor_net", "critic_net1", "critic_net2"):
        for a, b in zip(original.networks[name].parameters(), loaded.networks[name].parameters()):
            assert torch.equal(a, b), name
    critic1, critic2 = (torch.cat([p.flatten() for p in loaded.networks[n].parameters()])
                        for n in ("critic_net1", "critic_net2"))
    assert not torch.equal(critic1, critic2)
    observation = torch.zeros(1, 3)
    assert torch.equal(loaded.actor_net(observation), original.actor_net(observation))


def test_weights_of_another_architecture_name_the_mismatched_keys(tmp_path):
    make_td3(hidden=(64, 64)).save(tmp_path / "big.pt", names=["actor_net"])
    with pytest.raises(ValueError, match=r"'actor_net'.*another architecture[\s\S]*size mismatch for body.0.weight"):
        make_td3().load(tmp_path / "big.pt")


def test_weights_for_a_network_the_agent_lacks_are_refused(tmp_path):
    make_dqn().save(tmp_path / "dqn.pt")
    with pytest.raises(KeyError, match="holds weights of"):
        make_td3().load(tmp_path / "dqn.pt")
    with pytest.raises(KeyError, match="no network named"):
        make_td3().save(tmp_path / "x.pt", names=["actor"])


def test_td3_targets_follow_only_every_policy_delay_steps():
    agent = make_td3()
    with torch.no_grad():
        for p in agent.actor_net.parameters():
            p.add_(1.0)
    before = [p.clone() for p in agent.target_actor_net.parameters()]
    agent.total_time_step = 1
    agent.update_target_network()
    assert all(torch.equal(a, b) for a, b in zip(before, agent.target_actor_net.parameters()))
    agent.total_time_step = 2
    agent.update_target_network()
    assert not any(torch.equal(a, b) for a, b in zip(before, agent.target_actor_net.parameters()))
    assert not any(p.requires_grad for p in agent.target_actor_net.parameters())


def test_td3_refuses_to_learn_less_often_than_every_step_while_its_policy_delay_counts_steps():
    agent = make_td3()
    with pytest.raises(ValueError, match="with update_every=2, policy_delay=2 would no longer mean"):
        agent.train(10, update_every=2, progress=False)
    assert agent.total_time_step == 0
    agent.policy_delay = 1  # no delay: learning every other step is then well defined
    agent.train(4, warmup_steps=2, update_every=2, progress=False)
    assert agent.total_time_step == 4


def test_soft_and_hard_updates():
    source, target = torch.nn.Linear(2, 2), torch.nn.Linear(2, 2)
    expected = 0.1 * source.weight + 0.9 * target.weight
    soft_update(target, source, 0.1)
    assert torch.allclose(target.weight, expected)
    hard_update(target, source)
    assert torch.equal(target.weight, source.weight)


def test_evaluation_is_deterministic_and_restores_training_mode():
    agent = make_dqn()
    first, second = agent.evaluate(range(5)), agent.evaluate(range(5))
    assert np.array_equal(first.returns, second.returns)
    assert agent.q_net.training


def test_evaluating_during_training_leaves_what_is_learned_unchanged():
    """Notebook 02's DQN rolls its die even at epsilon 0: evaluation must not take those numbers from training."""
    h = {**pretrained.entry_of("cartpole-dqn")["hyperparameters"], "hidden": [16], "batch_size": 16}
    weights = []
    for eval_every in (None, 150):  # build_dqn_agent seeds torch itself
        agent = dqn.build_dqn_agent(gym.make("CartPole-v1"), h, 600, seed=0)
        agent.train(600, warmup_steps=100, eval_every=eval_every, eval_seeds=range(2),
                    eval_env=gym.make("CartPole-v1"), progress=False)
        weights.append(agent.q_net.state_dict())
    for name, value in weights[0].items():
        assert torch.equal(value, weights[1][name]), f"{name} depends on how often the run evaluated"


def test_evaluating_during_training_needs_its_own_env():
    with pytest.raises(ValueError, match="eval_env"):
        make_dqn().train(10, eval_every=5, eval_seeds=[0])


def test_ddpg_learning_steps_leave_the_targets_to_the_soft_update():
    from rl_course import ddpg, pretrained
    env = gym.make("Pendulum-v1")
    agent = ddpg.build_ddpg_agent(env, pretrained.entry_of("pendulum-ddpg")["hyperparameters"], 1000, seed=0)
    agent.train(300, warmup_steps=300, progress=False)  # fill the buffer with random actions, no learning yet
    targets = {n: [p.clone() for p in agent.networks[n].parameters()] for n in ("target_actor", "target_critic")}
    actor_before = [p.clone() for p in agent.actor.parameters()]
    agent.update_behavior_network()
    for name, before in targets.items():
        assert all(torch.equal(a, b) for a, b in zip(before, agent.networks[name].parameters())), name
    assert not all(torch.equal(a, b) for a, b in zip(actor_before, agent.actor.parameters()))
    agent.update_target_network()
    assert not all(torch.equal(a, b) for a, b in zip(targets["target_actor"], agent.target_actor.parameters()))
    action = agent.decide_agent_actions(env.reset(seed=0)[0], exploring=True)
    assert action.shape == (1,) and action.dtype == np.float32 and -2 <= action[0] <= 2


def test_an_annealed_learning_rate_follows_the_step_and_polyak_moves_the_target_every_step():
    from rl_course.dqn import build_dqn_agent
    h = {"hidden": [8], "lr": 1e-3, "lr_end": 0.0, "batch_size": 8, "buffer_size": 500, "gamma": 0.99, "tau": 0.5,
         "epsilon_start": 1.0, "epsilon_end": 0.1, "decay_fraction": 0.5, "double": True, "max_grad_norm": 10.0}
    agent = build_dqn_agent(gym.make("CartPole-v1"), h, total_steps=200, seed=0)
    agent.train(100, warmup_steps=20, progress=False)
    assert agent.optimizer.param_groups[0]["lr"] == pytest.approx(1e-3 * (1 - 100 / 200))
    agent.update()
    for online, target in zip(agent.q_net.parameters(), agent.target_q_net.parameters()):
        assert not torch.equal(online, target)  # halfway after each step: never a copy
    without_a_rule = {k: v for k, v in h.items() if k != "tau"}
    for hyperparameters in (without_a_rule, {**h, "target_update_every": 100}):  # neither rule, or both
        with pytest.raises(ValueError, match="one rule"):
            build_dqn_agent(gym.make("CartPole-v1"), hyperparameters, total_steps=200, seed=0)
    with pytest.raises(ValueError, match="frame buffer only"):
        build_dqn_agent(gym.make("CartPole-v1"), {**h, "n_step": 3}, total_steps=200, seed=0)


def test_a_pixel_dqn_bootstraps_n_steps_ahead_with_gamma_to_the_n():
    from rl_course.dqn import build_dqn_agent
    from rl_course.envs import make_atari
    h = {"lr": 1e-4, "batch_size": 4, "buffer_size": 100, "gamma": 0.9, "target_update_every": 8, "n_step": 3,
         "adam_eps": 1.5e-4, "epsilon_start": 1.0, "epsilon_end": 0.1, "decay_fraction": 0.5, "double": True,
         "max_grad_norm": 10.0}
    agent = build_dqn_agent(make_atari("ALE/Pong-v5", stack_size=4), h, total_steps=100, seed=0)
    assert (agent.replay_buffer.n_step, agent.replay_buffer.gamma) == (3, 0.9)
    assert (agent.gamma, agent.n_step, agent.bootstrap_discount) == (0.9, 3, pytest.approx(0.9 ** 3))
    assert agent.optimizer.param_groups[0]["eps"] == 1.5e-4
    agent.train(100, warmup_steps=90, update_every=2, progress=False)  # a loss is logged every 100 steps
    assert len(agent.metrics.history["loss"]) == 1


@pytest.mark.parametrize("tau", [0.0, -0.1, 1.5])
def test_a_polyak_rate_outside_0_to_1_is_refused(tau):
    with pytest.raises(ValueError, match=r"in \(0, 1\]"):
        TinyDQN(gym.make("CartPole-v1"), ReplayBuffer(10, (4,)), mlp([4, 8, 2]), 0, epsilon_at=lambda step: 0.1,
                tau=tau)


def test_the_saturation_penalty_pulls_a_saturated_actor_back_where_the_critic_reaches_it():
    from rl_course.networks import tanh_saturation
    actor = make_td3().actor_net
    with torch.no_grad():
        actor.body[-1].bias.fill_(5.0)  # tanh(5) = 0.9999: the critic's gradient barely gets through
    observations = torch.randn(8, 3)
    penalty = tanh_saturation(actor, observations)
    assert torch.isclose(penalty, actor.raw(observations).pow(2).mean())
    penalty.backward()
    assert actor.body[-1].bias.grad.item() > 1.0  # a descent step lowers the raw output, off tanh's flat end


def test_a_negative_saturation_penalty_is_refused():
    env = gym.make("Pendulum-v1")
    low, high = env.action_space.low, env.action_space.high
    with pytest.raises(ValueError, match="saturation_penalty is a weight on the actor's loss, at least 0"):
        TinyTD3(env, ReplayBuffer(10, (3,), (1,), action_dtype=np.float32), Actor(3, low, high, (8,)),
                Critic(3, 1, (8,)), Critic(3, 1, (8,)), GaussianNoise(1, 0.1, 0), 0, saturation_penalty=-0.1)


def make_ou_ddpg(seed=0):
    """DDPG on Pendulum with Ornstein-Uhlenbeck noise, small enough to train in seconds."""
    hyperparameters = {**pretrained.entry_of("pendulum-ddpg")["hyperparameters"], "noise": "ou", "noise_sigma": 0.3,
                       "hidden": [16], "batch_size": 16, "buffer_size": 2000}
    return ddpg.build_ddpg_agent(gym.make("Pendulum-v1"), hyperparameters, 1000, seed)


def test_the_ou_noise_starts_every_training_episode_at_mu():
    agent = make_ou_ddpg()
    at_start = []
    reset = agent.noise.reset
    agent.noise.reset = lambda: (reset(), at_start.append((agent.total_time_step, agent.noise.state.copy())))
    agent.train(450, warmup_steps=50, progress=False)
    assert [step for step, _ in at_start] == [0, 200, 400]  # Pendulum's episodes are 200 steps
    assert all(np.array_equal(state, [0.0]) for _, state in at_start)


def test_a_ddpg_run_with_ou_noise_resumes_exactly(tmp_path, training_starts):
    uninterrupted = make_ou_ddpg()
    kept, save = [], uninterrupted.save_checkpoint
    uninterrupted.save_checkpoint = lambda path: (save(path),
                                                  kept.append(shutil.copy(path, tmp_path / f"{len(kept)}.pt")))
    uninterrupted.train(700, warmup_steps=50, checkpoint_path=tmp_path / "run.pt", checkpoint_every=250,
                        progress=False)
    resumed = make_ou_ddpg()
    resumed.load_checkpoint(kept[0])
    resumed.train(700, warmup_steps=50, progress=False)
    assert training_starts == [0, 400]
    for name, network in uninterrupted.networks.items():
        for a, b in zip(network.state_dict().values(), resumed.networks[name].state_dict().values()):
            assert torch.equal(a, b), f"{name} differs after resuming"
    assert uninterrupted.metrics.history == resumed.metrics.history


def test_the_ou_noise_state_is_in_the_checkpoint(tmp_path):
    agent = make_ou_ddpg()
    agent.noise.state = np.array([0.7])  # as in the middle of an episode
    agent.save_checkpoint(tmp_path / "run.pt")
    resumed = make_ou_ddpg()
    resumed.load_checkpoint(tmp_path / "run.pt")
    assert np.array_equal(resumed.noise.state, [0.7]) and np.array_equal(resumed.noise.sample(), agent.noise.sample())


def test_a_linear_schedule_holds_then_moves_then_holds():
    assert [schedules.linear(step, 100, 200, 0.1, 0.02) for step in (0, 100, 150, 200, 300)] == pytest.approx(
        [0.1, 0.1, 0.06, 0.02, 0.02])
    with pytest.raises(ValueError, match="ends after it starts"):
        schedules.linear(0, 200, 200, 0.1, 0.02)


def small_td3_hyperparameters(**changes):
    h = {**pretrained.entry_of("bipedal-td3")["hyperparameters"], "hidden": [16], "batch_size": 8, "buffer_size": 2000}
    return {**h, **changes}


def test_td3_noise_decays_over_the_last_part_of_the_run_episode_by_episode():
    h = small_td3_hyperparameters(noise_sigma=0.1, noise_sigma_end=0.02, noise_decay_from=0.5)
    agent = td3.build_td3_agent(gym.make("Pendulum-v1"), h, 1000, seed=0)  # Pendulum: 200 steps an episode
    sigmas = []
    set_sigma = agent.noise.set_sigma
    agent.noise.set_sigma = lambda sigma: (set_sigma(sigma), sigmas.append((agent.total_time_step, sigma)))
    agent.train(1000, warmup_steps=100, progress=False)
    assert [step for step, _ in sigmas] == [0, 200, 400, 600, 800]  # each episode played, as it starts
    assert [sigma for _, sigma in sigmas] == pytest.approx([0.1, 0.1, 0.1, 0.084, 0.052])
    agent.train(1200, warmup_steps=100, progress=False)  # the next one starts with the next call, at the end's sigma
    assert sigmas[5:] == [(1000, pytest.approx(0.02))]
    with pytest.raises(ValueError, match="needs both noise_sigma_end and noise_decay_from"):
        td3.build_td3_agent(gym.make("Pendulum-v1"), small_td3_hyperparameters(noise_sigma_end=0.02), 1000, seed=0)


def test_td3_learning_rates_fall_from_the_warm_up_s_end_to_their_share_each_from_its_own_start():
    h = small_td3_hyperparameters(lr_actor=1e-3, lr_critic=4e-3, warmup_steps=100, lr_end_fraction=0.25)
    agent = td3.build_td3_agent(gym.make("Pendulum-v1"), h, 500, seed=0)
    rates = lambda: [agent.optimizers[name].param_groups[0]["lr"] for name in ("actor_opt", "critic_opt1",
                                                                               "critic_opt2")]
    agent.train(300, warmup_steps=100, progress=False)  # halfway from step 100 to 500
    assert rates() == pytest.approx([1e-3 * 0.625, 4e-3 * 0.625, 4e-3 * 0.625], rel=1e-2)
    agent.train(500, warmup_steps=100, progress=False)
    assert rates() == pytest.approx([0.25e-3, 1e-3, 1e-3], rel=1e-2)
    constant = td3.build_td3_agent(gym.make("Pendulum-v1"), small_td3_hyperparameters(), 500, seed=0)
    assert constant.lr_at is None
    with pytest.raises(ValueError, match=r"lr_end_fraction is the share .* between 0 and 1; got 1\.5"):
        td3.build_td3_agent(gym.make("Pendulum-v1"), small_td3_hyperparameters(lr_end_fraction=1.5), 500, seed=0)


def test_td3_critics_can_be_layer_normalised_and_decayed_and_a_checkpoint_keeps_the_decay(tmp_path):
    entry = pretrained.entry_of("carracing-td3")
    h = {**entry["hyperparameters"], "buffer_size": 500, "hidden": [8], "critic_layer_norm": True,
         "critic_weight_decay": 0.01}
    agent = td3.build_td3_agent(pretrained.make_env(entry), h, 1000, seed=0)
    for critic in (agent.critic_net1, agent.critic_net2, agent.target_critic_net1):
        assert [type(layer).__name__ for layer in critic.body] == ["Linear", "LayerNorm", "ReLU", "Linear"]
    assert isinstance(agent.critic_opt1, torch.optim.AdamW) and agent.critic_opt1.defaults["weight_decay"] == 0.01
    assert type(agent.actor_opt) is torch.optim.Adam
    agent.save_checkpoint(tmp_path / "run.pt")
    plain = td3.build_td3_agent(pretrained.make_env(entry), {**h, "critic_weight_decay": 0.0}, 1000, seed=0)
    assert type(plain.critic_opt1) is torch.optim.Adam
    with pytest.raises(CheckpointMismatchError, match="critic_weight_decay"):
        plain.load_checkpoint(tmp_path / "run.pt")
    with pytest.raises(ValueError, match="normalised critics the pixel networks'"):
        td3.build_td3_agent(gym.make("Pendulum-v1"), small_td3_hyperparameters(critic_layer_norm=True), 500, seed=0)


def test_a_hard_sync_that_is_no_multiple_of_the_learning_step_is_refused():
    agent = make_dqn()  # syncs every 50 steps
    with pytest.raises(ValueError, match=r"target_update_every=50 is not a multiple of update_every=3.*every 150"):
        agent.train(200, warmup_steps=50, update_every=3, progress=False)
    agent.train(200, warmup_steps=50, update_every=5, progress=False)


def test_a_checkpoint_of_other_hyperparameters_is_refused_naming_each(tmp_path):
    agent = make_dqn()
    agent.train(150, warmup_steps=100, progress=False)
    agent.save_checkpoint(tmp_path / "run.pt")
    changed = make_dqn()
    changed.gamma, changed.batch_size = 0.9, 32  # as a registry edited between two sessions would build it
    with pytest.raises(ValueError, match=r"other hyperparameters: gamma 0\.99 there, 0\.9 here; batch_size 16 there, "
                                         r"32 here"):
        changed.load_checkpoint(tmp_path / "run.pt")
    assert changed.total_time_step == 0


def test_losses_are_logged_as_their_mean_over_each_interval_whatever_the_learning_frequency(monkeypatch):
    agent = make_dqn()
    losses = iter(range(1, 1000))
    monkeypatch.setattr(agent, "update_behavior_network", lambda: {"loss": float(next(losses))})
    agent.target_update_every = 300
    agent.train(700, warmup_steps=100, update_every=3, progress=False)  # learning steps at 102, 105, ...
    steps, logged = agent.metrics.series("loss")
    assert list(steps) == [200, 300, 400, 500, 600, 700]  # every interval, not only where 100 and 3 meet
    # the steps 102..198 are the first 33 learning steps, losses 1..33: their mean is 17
    assert logged[0] == 17.0 and logged[1] == np.mean(range(34, 68))  # 201..300: 34 learning steps


def test_the_ablation_switches_are_the_constructors_and_the_policy_delay_has_one_name(tmp_path):
    h = {**pretrained.entry_of("bipedal-td3")["hyperparameters"], "buffer_size": 100}
    agent = td3.build_td3_agent(gym.make("Pendulum-v1"), h, 100, seed=0, switches={"twin_q": False})
    assert (agent.twin_q, agent.target_smoothing, agent.policy_delay) == (False, True, h["policy_delay"])
    assert not hasattr(agent, "update_freq")  # one name for the policy delay
    agent.save_checkpoint(tmp_path / "single.pt")
    twin = td3.build_td3_agent(gym.make("Pendulum-v1"), h, 100, seed=0)
    with pytest.raises(ValueError, match="twin_q False there, True here"):  # a resume keeps its ablation
        twin.load_checkpoint(tmp_path / "single.pt")


def test_in_a_notebook_a_run_draws_its_evaluations_as_they_arrive_in_one_figure(monkeypatch):
    import IPython.display

    from rl_course import plotting
    shown = []

    class Handle:  # what IPython's display(..., display_id=True) returns: the output to update in place
        def update(self, figure):
            shown.append(("update", len(figure.axes[0].lines[0].get_xdata())))

    monkeypatch.setattr(plotting, "in_notebook", lambda: True)
    monkeypatch.setattr(IPython.display, "display",
                        lambda figure, display_id: shown.append(("display", len(figure.axes[0].lines[0].get_xdata())))
                        or Handle())
    make_dqn().train(300, warmup_steps=100, eval_every=100, eval_seeds=[0], eval_env=gym.make("CartPole-v1"))
    assert shown == [("display", 1), ("update", 2), ("update", 3)]  # one figure, shown at the first evaluation
    monkeypatch.setattr(plotting, "in_notebook", lambda: False)
    shown.clear()
    make_dqn().train(200, warmup_steps=100, eval_every=100, eval_seeds=[0], eval_env=gym.make("CartPole-v1"))
    assert shown == []  # a script or a log file gets the progress bar alone
