"""Checks for notebook 05: TD3's three tricks (Fujimoto et al. 2018) and its exploration.

The target-policy-smoothing noise is random, so its check tests properties
(bounded by the clip, fresh per sample, clipped to the action bounds, of the
right spread) instead of exact values; everything else is compared exactly
with the reference solution's values (``answer``).
"""

from __future__ import annotations

import functools

import gymnasium as gym
import numpy as np
import torch

from rl_course import noise
from rl_course.buffers import ReplayBuffer
from rl_course.checks._core import close, expect, passed, run_student, tensors_close
from rl_course.checks._key import answer
from rl_course.checks.dqn import check_batch_unchanged, copy_of, make_batch
from rl_course.networks import Actor, Critic

LOW, HIGH = np.array([-1.0, 0.0, 0.0]), np.array([1.0, 1.0, 1.0])  # CarRacing: steer, gas, brake


def networks_for(seed: int, obs_dim: int = 4):
    torch.manual_seed(seed)
    actor = Actor(obs_dim, LOW, HIGH, hidden=(16,))
    critics = [Critic(obs_dim, len(LOW), hidden=(16,)) for _ in range(2)]
    return actor, critics


def smoothed_target_action(student, seed: int = 0) -> None:
    """Check ``smoothed_target_action(target_actor, next_observations, target_noise, noise_clip)``."""
    name = "smoothed_target_action"
    actor, _ = networks_for(seed)
    observations = torch.randn(4096, 4, generator=torch.Generator().manual_seed(seed))
    mu = actor(observations).detach()
    torch.manual_seed(seed)
    actions = run_student(student, actor, observations, 0.2, 0.5)
    if not isinstance(actions, torch.Tensor) or actions.shape != mu.shape:
        shape = tuple(actions.shape) if isinstance(actions, torch.Tensor) else type(actions).__name__
        raise AssertionError(f"{name}: return the actions, shape {tuple(mu.shape)}, got {shape}")
    actions = actions.detach()
    low, high = torch.as_tensor(LOW, dtype=torch.float32), torch.as_tensor(HIGH, dtype=torch.float32)
    if tensors_close(actions, mu):
        raise AssertionError(f"{name}: no noise was added; the target action is mu'(s') plus clipped Gaussian noise")
    if (actions < low - 1e-6).any() or (actions > high + 1e-6).any():
        raise AssertionError(f"{name}: actions leave the action bounds; clip mu'(s') + noise to [low, high] "
                             "(gas and brake are in [0, 1], steering in [-1, 1])")
    wide = run_student(student, actor, observations, 5.0, 0.5).detach()
    if ((wide - mu).abs() > 0.5 + 1e-5).any():
        raise AssertionError(f"{name}: with target_noise 5 the action moved by up to {(wide - mu).abs().max():.2f}; "
                             "clip the noise itself to [-noise_clip, noise_clip] before adding it")
    interior = ((mu - low > 0.5) & (high - mu > 0.5))[:, 0]  # steering far from its bounds: the noise is visible
    noise_drawn = (actions - mu)[interior, 0]
    if len(noise_drawn) > 100 and torch.unique(noise_drawn.round(decimals=5)).numel() < len(noise_drawn) // 2:
        raise AssertionError(f"{name}: the same noise is added to many samples; draw one noise value per sample "
                             "and action dimension (torch.randn_like(action))")
    inside = ((actions - low > 1e-6) & (high - actions > 1e-6))[:, :2].all(dim=1)  # steering and gas not clipped
    steering_noise, gas_noise = (actions - mu)[inside, 0], (actions - mu)[inside, 1]
    if len(steering_noise) > 100 and ((steering_noise - gas_noise).abs() < 1e-5).float().mean() > 0.5:
        raise AssertionError(f"{name}: the same noise in every action dimension of a sample; draw one noise value "
                             "per sample and action dimension (torch.randn_like(action))")
    spread = float(noise_drawn.std()) if len(noise_drawn) > 100 else 0.19
    if not 0.15 < spread < 0.24:
        raise AssertionError(f"{name}: the noise has standard deviation {spread:.3f}; with target_noise 0.2 (clipped "
                             "at 0.5) it should be about 0.19: multiply a standard normal by target_noise")
    passed(name, "mu'(s') plus clipped Gaussian noise, fresh per sample, within the action bounds")


def clipped_target_inputs(seed: int) -> tuple:
    """A batch of 16, two target critics that are each the smaller on some transitions, a' and gamma."""
    actor, (critic1, critic2) = networks_for(seed)
    batch = make_batch(seed, 16, obs_dim=4)
    batch = type(batch)(**{**vars(batch), "actions": actor(batch.observations).detach()})
    next_actions = actor(batch.next_observations).detach()
    with torch.no_grad():  # centre critic 2 on critic 1, so that each is the smaller one on some transitions
        offset = critic1(batch.next_observations, next_actions) - critic2(batch.next_observations, next_actions)
        critic2.body[-1].bias += offset.median()
    return batch, critic1, critic2, next_actions, 0.9


def clipped_double_q_target(student, seed: int = 0) -> None:
    """Check ``clipped_double_q_target(batch, target_critic1, target_critic2, next_actions, gamma)``."""
    name = "clipped_double_q_target"
    key = answer("td3.clipped_double_q_target", seed=seed)
    batch, *rest = clipped_target_inputs(seed)
    before = copy_of(batch)
    targets = run_student(student, batch, *rest)
    check_batch_unchanged(name, batch, before)
    if not isinstance(targets, torch.Tensor) or targets.shape != (16,):
        raise AssertionError(f"{name}: return one target per transition, shape (16,)")
    if targets.requires_grad:
        raise AssertionError(f"{name}: the target carries a gradient; compute it under torch.no_grad()")
    expect(targets.numpy(), key["expected"], what=name, atol=1e-6, mistakes=key["mistakes"])
    passed(name, "r + gamma (1 - terminated) min(Q1', Q2')(s', a'), without gradient")


def exploration_inputs(seed: int) -> tuple:
    """An actor for CarRacing's bounds and one observation ``(4,)`` (the noise of draw i is seeded seed + i)."""
    actor, _ = networks_for(seed)
    return actor, np.random.default_rng(seed).normal(size=4).astype(np.float32)


def exploration_action(student, seed: int = 0) -> None:
    """Check ``exploration_action(actor, observation, noise, low, high) -> (action_dim,)`` float32."""
    name = "exploration_action"
    actor, observation = exploration_inputs(seed)
    key = answer("td3.exploration_action", seed=seed)
    actions, with_gradient = [], noted_gradients(actor)
    for draw in range(200):
        action = run_student(student, actor, observation, noise.GaussianNoise(3, 0.8, seed + draw), LOW, HIGH)
        if not isinstance(action, np.ndarray) or action.shape != (3,):
            raise AssertionError(f"{name}: return a NumPy array of shape (action_dim,) = (3,), got "
                                 f"{getattr(action, 'shape', type(action).__name__)}")
        actions.append(action)
    actions = np.array(actions)
    expect(actions, key["expected"], what=name, atol=1e-5, mistakes=key["mistakes"])
    if any(with_gradient):
        raise AssertionError(f"{name}: run the actor under torch.no_grad(): acting needs no gradient, and building "
                             "one at every step is slow")
    if actions.dtype != np.float32:
        raise AssertionError(f"{name}: return float32 (the environment's action dtype), got {actions.dtype}")
    passed(name, "mu(s) + noise, clipped to the action bounds")


def noted_gradients(*networks: torch.nn.Module) -> list[bool]:
    """A list that notes, at each forward pass of one of ``networks``, whether it ran with gradients enabled."""
    noted = []
    for network in networks:
        network.register_forward_hook(lambda module, args, out: noted.append(torch.is_grad_enabled()))
    return noted


@functools.cache
def random_transitions(seed: int) -> tuple:
    """300 transitions of random actions on Pendulum, ``(observation, action, reward, next_observation,
    terminated, truncated)`` each: rolled out once, for the several agents a TD3 check builds."""
    env = gym.make("Pendulum-v1")
    observation, _ = env.reset(seed=seed)
    env.action_space.seed(seed)
    transitions = []
    for _ in range(300):
        action = env.action_space.sample()
        next_observation, reward, terminated, truncated, _ = env.step(action)
        transitions.append((observation, action, reward, next_observation, terminated, truncated))
        observation = env.reset()[0] if terminated or truncated else next_observation
    return tuple(transitions)


def small_agent(agent_class, seed: int, policy_delay: int = 2, switches: dict | None = None):
    """A small TD3 agent on Pendulum with a replay buffer of random transitions, its ablation ``switches`` set."""
    env = gym.make("Pendulum-v1")
    torch.manual_seed(seed)
    actor = Actor(3, env.action_space.low, env.action_space.high, hidden=(16,))
    critics = [Critic(3, 1, hidden=(16,)) for _ in range(2)]
    buffer = ReplayBuffer(500, (3,), (1,), action_dtype=np.float32)
    for transition in random_transitions(seed):
        buffer.add(*transition)
    # none of the hyperparameters at TD3BaseAgent's default, so that a value written into the update shows
    agent = agent_class(env, buffer, actor, *critics, noise.GaussianNoise(1, 0.1, seed), seed, batch_size=32,
                        policy_delay=policy_delay, lr_actor=1e-2, lr_critic=1e-2, saturation_penalty=0.5, gamma=0.9,
                        target_noise=0.3, noise_clip=0.4, **(switches or {}))
    # each target apart from its online network from the first update on: a target computed with the wrong
    # one of the two then differs at once, in every setting (copies would drift apart only by tau a step)
    generator = torch.Generator().manual_seed(seed + 1)
    with torch.no_grad():
        for name in ("target_actor_net", "target_critic_net1", "target_critic_net2"):
            for parameter in agent.networks[name].parameters():
                parameter.add_(0.3 * torch.randn(parameter.shape, generator=generator))
    return agent


def parameters_of(agent) -> dict[str, np.ndarray]:
    return {name: torch.cat([p.detach().flatten() for p in network.parameters()]).numpy().copy()
            for name, network in agent.networks.items()}


def one_update(agent, step: int) -> dict[str, np.ndarray]:
    agent.total_time_step = step
    torch.manual_seed(step)
    agent.update()
    return parameters_of(agent)


# The settings a TD3 agent is checked in: (what, the agent's switches, small_agent's policy delay, the updates
# compared). The ablations turn one trick off at a time, so each branch of each switch has to be right on its
# own. Two updates show a wrong target (Adam's first step only sees the gradient's sign); three, a delay of 3.
UPDATE_SETTINGS = [("TD3", {}, 2, 4), ("twin_q = False", {"twin_q": False}, 2, 2),
                   ("target_smoothing = False", {"target_smoothing": False}, 2, 2), ("policy_delay = 3", {}, 3, 3)]


def switched_agent(agent_class, seed: int, switches: dict, policy_delay: int):
    """``small_agent`` built with the switches, as the ablations of notebook 05 build theirs."""
    return small_agent(agent_class, seed, policy_delay, switches)


def td3_update(agent_class, seed: int = 0) -> None:
    """Check a ``TD3BaseAgent`` subclass's learning step against the reference TD3 agent, step by step, in
    every setting of ``UPDATE_SETTINGS``; and its ``decide_agent_actions``.

    Same networks, same batches, same smoothing noise: after each update (with
    and without the delayed actor step) every network must equal the reference
    agent's.
    """
    name = "TD3Agent.update_behavior_network"
    decide_agent_actions(agent_class, seed)
    key = answer("td3.td3_update", seed=seed)
    for setting, switches, policy_delay, _ in UPDATE_SETTINGS:
        student = run_student(switched_agent, agent_class, seed, switches, policy_delay)
        where = name if setting == "TD3" else f"{name} with {setting}"
        _check_updates(where, student, key[setting], setting, twin_q=switches.get("twin_q", True))
    passed(name, "both critics every step on the clipped double-Q target, the actor and targets every 2nd step")


def _check_updates(name: str, student, expected: dict, setting: str, twin_q: bool) -> None:
    """Run the student's agent through the updates of ``expected`` (step -> every network's parameters)."""
    before = parameters_of(student)
    for step in expected:
        got = run_student(one_update, student, step)
        for network in ("critic_net1", "critic_net2") if twin_q else ("critic_net1",):
            if close(got[network], before[network]):
                raise AssertionError(f"{name}: {network} did not change at step {step}; update both critics every step")
        if not twin_q and not close(got["critic_net2"], before["critic_net2"]):
            raise AssertionError(f"{name}: critic_net2 changed at step {step}; with twin_q = False only critic 1 "
                                 "learns: a critic_step for critic 2 only if self.twin_q")
        delayed = step % student.policy_delay == 0
        if not delayed and not close(got["actor_net"], before["actor_net"]):
            raise AssertionError(f"{name}: the actor changed at step {step}, with policy_delay {student.policy_delay}; "
                                 "update it only when self.total_time_step % self.policy_delay == 0 (the delayed "
                                 "policy update)")
        if delayed and close(got["actor_net"], before["actor_net"]):
            raise AssertionError(f"{name}: the actor did not change at step {step}, a multiple of policy_delay")
        if delayed and close(got["target_actor_net"], before["target_actor_net"]):
            raise AssertionError(f"{name}: the target networks did not move at step {step}; keep "
                                 "TD3BaseAgent.update_target_network (soft updates every policy_delay steps)")
        online = [network for network in got if not network.startswith("target_")]
        if all(close(got[network], expected[step][network], atol=1e-6) for network in online) and not all(
                close(got[network], expected[step][network], atol=1e-6) for network in got):
            raise AssertionError(f"{name}: after step {step} every online network is TD3's but the target networks "
                                 "moved otherwise: TD3BaseAgent.update already calls update_target_network after "
                                 "your update_behavior_network; do not move the targets yourself")
        for network in got:
            if not close(got[network], expected[step][network], atol=1e-6):
                raise AssertionError(f"{name}: after step {step}, {network} differs from TD3's; "
                                     + _hint(network, setting) + RANDOM_DRAWS)
        before = got


# the reference makes the same random draws in the same order; a solution that draws otherwise learns from other data
RANDOM_DRAWS = ("; if that is what yours does, look at its random draws, which the check replays in TD3's order: one "
                "batch per update, self.replay_buffer.sample(self.batch_size, self.rng), and then the target noise, "
                "drawn once inside smoothed_target_action")


def _hint(network: str, setting: str) -> str:
    if "actor" in network:
        return ("the actor climbs critic 1: minimise -critic_net1(s, actor_net(s)).mean() (not critic 2, and mind "
                "the sign) plus self.saturation_penalty * tanh_saturation(actor_net, s), with actor_opt")
    if setting == "twin_q = False":
        return ("with twin_q = False the target uses target critic 1 in place of the second one, "
                "clipped_double_q_target(batch, target_critic_net1, target_critic_net1, ...)")
    if setting == "target_smoothing = False":
        return ("with target_smoothing = False the next actions are the target actor's, target_actor_net(s'), "
                "without noise")
    return ("the critics learn from the clipped double-Q target with smoothed target actions "
            "(smoothed_target_action, then clipped_double_q_target), by the squared TD error")


def acting_inputs(agent_class, seed: int) -> tuple:
    """A small agent whose target actor differs from its actor, with wide exploration noise, and 20 observations.

    The noise often pushes mu(s) past Pendulum's bounds [-2, 2], and past
    [-1, 1] more often still, so that the clipping shows.
    """
    agent = small_agent(agent_class, seed)
    torch.manual_seed(seed + 1)
    agent.target_actor_net.load_state_dict(Actor(3, agent.env.action_space.low, agent.env.action_space.high,
                                                 hidden=(16,)).state_dict())
    agent.noise = noise.GaussianNoise(1, 1.5, seed)
    return agent, np.random.default_rng(seed).normal(size=(20, 3)).astype(np.float32)


def decide_agent_actions(agent_class, seed: int = 0) -> None:
    """Check ``decide_agent_actions(observation, exploring)``: mu(s) when evaluating, exploration_action when
    exploring, on 20 observations, each decided once each way (evaluating first)."""
    name = "TD3Agent.decide_agent_actions"
    agent, observations = run_student(acting_inputs, agent_class, seed)
    key = answer("td3.decide_agent_actions", seed=seed)
    with_gradient = noted_gradients(agent.actor_net, agent.target_actor_net)
    decided = {False: [], True: []}
    for observation in observations:
        for exploring in (False, True):
            action = run_student(agent.decide_agent_actions, observation, exploring)
            if not isinstance(action, np.ndarray) or action.shape != (1,):
                raise AssertionError(f"{name}: with exploring={exploring} return a NumPy array of shape (action_dim,) "
                                     f"= (1,), got {getattr(action, 'shape', type(action).__name__)}")
            decided[exploring].append(action)
    expect(decided[False], key["evaluating"], atol=1e-6, mistakes=key["evaluating_mistakes"],
           what=f"{name}: the actions with exploring=False")
    expect(decided[True], key["exploring"], atol=1e-6, mistakes=key["exploring_mistakes"],
           what=f"{name}: the actions with exploring=True")
    if any(with_gradient):
        raise AssertionError(f"{name}: run the actor under torch.no_grad(): acting needs no gradient, and building "
                             "one at every step is slow")


class ScriptedCar(gym.Env):
    """A stand-in for CarRacing: rewards 1.0 per frame and wheels on or off the track by a script."""

    observation_space = gym.spaces.Box(0, 255, (96, 96, 3), dtype=np.uint8)
    action_space = gym.spaces.Box(np.array([-1, 0, 0], dtype=np.float32), np.ones(3, dtype=np.float32))

    def __init__(self, wheels_on_track: list[int]):
        self.script = wheels_on_track
        self.car = type("Car", (), {})()
        self.car.wheels = [type("Wheel", (), {"tiles": set()})() for _ in range(4)]

    def _place(self) -> None:
        on = self.script[min(self.t, len(self.script) - 1)]
        for i, wheel in enumerate(self.car.wheels):
            wheel.tiles = {"tile"} if i < on else set()

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.t = 0
        self._place()
        return np.zeros((96, 96, 3), dtype=np.uint8), {}

    def step(self, action):
        self.t += 1
        self._place()
        return np.zeros((96, 96, 3), dtype=np.uint8), 1.0, False, False, {}


class TimeLimitedCar(gym.wrappers.TimeLimit):
    """The scripted car under a time limit, as ``gym.make`` wraps CarRacing: the car is at ``env.unwrapped.car``."""

    def __getattr__(self, name):
        raise AttributeError(f"the wrapped environment has no attribute {name!r}; reach the car through "
                             "self.env.unwrapped.car: CarRacing comes wrapped (a time limit, and more)")


def grass_script(seed: int) -> list[int]:
    """Wheels on the track after each frame of the scripted drive."""
    if seed:  # another drive: the same kinds of frames in another order
        return [4, 4] + [int(on) for on in np.random.default_rng(seed).choice([0, 0, 0, 1, 4], size=8)]
    return [4, 4, 1, 0, 0, 4, 0, 0, 0, 0]


def grass_penalty(student, seed: int = 0) -> None:
    """Check the wrapper ``GrassPenalty(env, penalty, patience)`` on a scripted car."""
    name = "GrassPenalty"
    script = grass_script(seed)
    env = run_student(student, TimeLimitedCar(ScriptedCar(script), max_episode_steps=100), penalty=0.5, patience=3)
    if not isinstance(env, gym.Wrapper):
        raise AssertionError(f"{name}: make it a gymnasium Wrapper around env")
    env.reset(seed=seed)
    steps = [run_student(env.step, env.action_space.sample()) for _ in range(len(script) - 1)]
    rewards, truncated = [step[1] for step in steps], [step[3] for step in steps]
    key = answer("td3.grass_penalty", seed=seed)
    expected_rewards, expected_truncated = key["rewards"], key["truncated"]
    if 1 in script[1:-1] and rewards[script.index(1, 1) - 1] != 1.0:
        raise AssertionError(f"{name}: a car with one wheel on the track is not on the grass; penalise only when "
                             "all four wheels have no tiles")
    if rewards != expected_rewards:
        raise AssertionError(f"{name}: rewards {rewards} on the scripted frames, expected {expected_rewards}: "
                             "reward - penalty on each frame with all wheels on the grass")
    if truncated != expected_truncated:
        if any(cut and not due for cut, due in zip(truncated, expected_truncated)):
            raise AssertionError(f"{name}: the episode was cut after frames on the grass that were not in a row; "
                                 "reset the count when a wheel touches the track")
        raise AssertionError(f"{name}: after patience = 3 frames in a row on the grass the step must be "
                             f"truncated; got truncated {truncated}, expected {expected_truncated}")
    env = run_student(student, TimeLimitedCar(ScriptedCar([4, 0, 0, 0]), max_episode_steps=2), penalty=0.5, patience=3)
    for _ in range(2):  # two frames on the grass, cut by the time limit; then a new episode counts from 0 again
        env.reset(seed=seed)
        cut = [run_student(env.step, env.action_space.sample())[3] for _ in range(2)]
        if cut[0]:
            raise AssertionError(f"{name}: reset must reset the count of frames on the grass")
        if not cut[1]:
            raise AssertionError(f"{name}: keep the environment's own truncation (here its time limit): return "
                                 "truncated or frames_on_grass >= patience")
    passed(name, "a penalty per frame with all wheels on the grass, cut after patience frames in a row")


def critic_step_inputs(seed: int) -> tuple:
    """A critic with a stale gradient of ones (a forgotten zero_grad would add it in), its SGD, a batch, targets."""
    _, (critic, _) = networks_for(seed)
    batch = make_batch(seed, 16, obs_dim=4)
    batch = type(batch)(**{**vars(batch), "actions": torch.rand(16, 3, generator=torch.Generator().manual_seed(seed))})
    targets = torch.randn(16, generator=torch.Generator().manual_seed(seed + 1))
    for parameter in critic.parameters():
        parameter.grad = torch.ones_like(parameter)
    return critic, torch.optim.SGD(critic.parameters(), lr=0.1), batch, targets


def critic_step(student, seed: int = 0) -> None:
    """Check ``critic_step(critic, optimizer, batch, targets) -> loss``: one step on the squared TD error."""
    name = "critic_step"
    critic, optimizer, batch, targets = critic_step_inputs(seed)
    key = answer("td3.critic_step", seed=seed)
    loss = run_student(student, critic, optimizer, batch, targets)
    after = torch.cat([p.detach().flatten() for p in critic.parameters()]).numpy()
    expect(after, key["expected"], what=f"{name}: the weights after one step", atol=1e-6, mistakes=key["mistakes"])
    if not isinstance(loss, float):
        raise AssertionError(f"{name}: return the loss as a Python float (loss.item()), got {type(loss).__name__}")
    expect(loss, key["loss"], what=f"{name}'s returned loss", atol=1e-6)
    passed(name, "zero_grad, backward and step on the mean squared TD error")
