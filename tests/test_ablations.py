"""The full-budget ablations of a TD3 entry: one run per distinct variant, resumable, shipped as curves."""

import json

import numpy as np
import pytest
import torch

from rl_course import ablations, pretrained, td3
from rl_course.instructor import ablations as instructor_ablations
from rl_course.instructor import training
from tests.test_tools import tiny_td3_entry

STUDIES = {"twin Q": {"TD3": {}, "single Q": {"twin_q": False}},
           "policy delay": {"d=1": {"policy_delay": 1}, "d=2": {}}}


@pytest.fixture
def tiny(tmp_path, monkeypatch):
    """A Pendulum entry of 200 steps with two studies, in a registry of its own under ``tmp_path``."""
    entry = tiny_td3_entry()
    entry.update(steps=200, eval_every=100)
    entry["ablations"] = {"studies": STUDIES, "seeds": [0, 1], "steps": 200, "eval_every": 100, "eval_episodes": 1,
                          "file": "tiny-ablations.npz", "command": "python -m rl_course.pretrained ablate tiny",
                          "wall_time_s": None, "hardware": None}
    registry = tmp_path / "registry.json"
    registry.write_text(json.dumps({"tiny": entry}))
    monkeypatch.setattr(pretrained, "FOLDER", tmp_path)
    monkeypatch.setattr(pretrained, "REGISTRY", registry)
    return entry


def test_each_distinct_variant_trains_once_per_seed_and_a_default_is_the_entry_s_own_run(tiny, tmp_path):
    with pytest.raises(FileNotFoundError, match=r"reproduce it with `python -m rl_course.pretrained ablate tiny`"):
        ablations.load_ablations("tiny")
    block = instructor_ablations.ablate("tiny", tmp_path / "runs", jobs=2)
    assert sorted(path.name for path in (tmp_path / "runs").iterdir()) == [
        f"tiny-ablations-{run}-seed{seed}.pt"
        for run in ("default", "policy_delay=1", "twin_q=False") for seed in (0, 1)]
    assert block["wall_time_s"] > 0 and block["hardware"].endswith("2 run(s) at a time")
    assert pretrained.entry_of("tiny")["ablations"] == block  # written back to the registry

    runs = ablations.load_ablations("tiny")
    assert set(runs) == {(study, variant) for study, variants in STUDIES.items() for variant in variants}
    for variant in runs.values():
        assert variant.seeds == (0, 1) and set(variant.curves) == set(ablations.LOGGED)
        assert all(len(per_seed) == 2 for per_seed in variant.curves.values())
        assert set(variant.measured) == set(ablations.DIAGNOSTICS)
        assert all(values.shape == (2,) and np.isfinite(values).all() for values in variant.measured.values())
    default = runs["twin Q", "TD3"]
    (steps, first), (_, second) = default.curves["eval_return"]
    np.testing.assert_array_equal(steps, [100, 200])
    assert not np.array_equal(first, second)  # two seeds, two runs
    for metric in ablations.LOGGED:  # one run, both defaults
        for (_, a), (_, b) in zip(runs["policy delay", "d=2"].curves[metric], default.curves[metric]):
            np.testing.assert_array_equal(a, b)
    assert not np.array_equal(runs["twin Q", "single Q"].curves["eval_return"][0][1], first)  # a switch changes it
    assert not np.array_equal(runs["policy delay", "d=1"].curves["eval_return"][0][1], first)
    # the default variant's first seed is the entry's own run, as notebook 05 takes it from its section 7
    own = training._train_deep("tiny", tiny, training.DEEP_BUILDERS["td3"], tmp_path / "own")
    np.testing.assert_allclose(own["curves"][0], first, rtol=1e-6)
    np.testing.assert_allclose(own["episode_returns"], default.curves["episode_return"][0][1], rtol=1e-6)

    instructor_ablations.ablate("tiny", tmp_path / "runs", jobs=1)  # finished runs are read back, not trained again
    for key, variant in ablations.load_ablations("tiny").items():
        for metric, per_seed in variant.curves.items():
            for (steps, values), (old_steps, old_values) in zip(per_seed, runs[key].curves[metric]):
                np.testing.assert_array_equal(steps, old_steps)
                np.testing.assert_array_equal(values, old_values)
        for diagnostic, values in variant.measured.items():  # measured again on the same weights and memory
            np.testing.assert_array_equal(values, runs[key].measured[diagnostic])


def test_the_gathered_transitions_leave_out_the_warm_up_and_keep_the_order(tiny):
    agent = td3.build_td3_agent(pretrained.make_env(tiny), tiny["hyperparameters"], 60, seed=0)
    agent.train(60, warmup_steps=20)
    actions, rewards = ablations.gathered(agent, warmup_steps=20)
    assert actions.shape == (40, 1) and rewards.shape == (40,)
    np.testing.assert_array_equal(rewards, agent.replay_buffer.rewards[20:60])


def test_a_critic_with_a_kink_along_the_steering_is_rougher_than_a_straight_one():
    class Critic(torch.nn.Module):
        def __init__(self, kink):
            super().__init__()
            self.kink = kink

        def forward(self, observations, actions):
            return actions[:, 0] + self.kink * (actions[:, 0] - 0.3).abs()

    class Agent:
        actor_net = staticmethod(lambda observations: torch.zeros(len(observations), 2))

    straight, kinked = Agent(), Agent()
    straight.critic_net1, kinked.critic_net1 = Critic(0.0), Critic(5.0)
    observations = torch.zeros(8, 3)
    assert ablations.roughness(straight, observations) == pytest.approx(0.0, abs=1e-6)
    # the kink bends the slope by 2 * 5 at one of the 19 inner points of the sweep, 0.1 apart
    assert ablations.roughness(kinked, observations) == pytest.approx(2 * 5 * 0.1 / 19, rel=1e-3)


def test_an_interrupted_run_resumes_where_it_stopped(tiny, tmp_path, training_starts):
    whole, stopped = json.loads(json.dumps(tiny)), json.loads(json.dumps(tiny))
    whole["ablations"]["steps"] = 400
    stopped["ablations"]["steps"] = 200  # a first session that ends at step 200 (an episode's end), then a second
    uninterrupted = instructor_ablations.train_run(whole, "ablations", {"twin_q": False}, 1, tmp_path / "a.pt")
    instructor_ablations.train_run(stopped, "ablations", {"twin_q": False}, 1, tmp_path / "b.pt")
    resumed = instructor_ablations.train_run(whole, "ablations", {"twin_q": False}, 1, tmp_path / "b.pt")
    assert training_starts == [0, 0, 200]  # the second session went on from the checkpoint
    for metric in ablations.LOGGED:
        for one_piece, two_pieces in zip(uninterrupted[0][metric], resumed[0][metric]):
            np.testing.assert_array_equal(one_piece, two_pieces)
    assert uninterrupted[1] == resumed[1]  # the same measurements at the end


def test_an_unknown_switch_is_named_with_the_known_ones():
    with pytest.raises(ValueError, match=r"'twin Q' / 'single': unknown switches \['twinq'\]; the switches are twin_q"):
        ablations.runs_of({"twin Q": {"single": {"twinq": False}}})


def test_every_registry_block_of_a_td3_entry_names_known_switches_and_loads_or_says_how_to_make_it():
    blocks = {(name, block_name): entry[block_name] for name, entry in pretrained.registry().items()
              if entry["algorithm"] == "td3" for block_name in ablations.BLOCKS if block_name in entry}
    assert {("carracing-td3", block_name) for block_name in ablations.BLOCKS} <= set(blocks)
    for (name, block_name), block in blocks.items():
        chosen = "" if block_name == "ablations" else f" --block {block_name}"
        assert block["command"].startswith(f"python -m rl_course.pretrained ablate {name}{chosen}")
        ablations.runs_of(block["studies"])
        if block.get("wall_time_s") is None:  # defined, not run yet: a clear error, no stale file
            with pytest.raises(FileNotFoundError, match=f"reproduce it with `{block['command']}`"):
                ablations.load_ablations(name, block_name)
            continue
        assert block["wall_time_s"] > 0 and block["hardware"]
        for variant in ablations.load_ablations(name, block_name).values():
            assert list(variant.seeds) == block["seeds"]
            for (steps, returns), (episode_steps, _) in zip(variant.curves["eval_return"],
                                                           variant.curves["episode_return"]):
                assert steps[-1] == block["steps"] and (steps % block["eval_every"] == 0).all()
                assert returns.shape == steps.shape and episode_steps[-1] <= block["steps"]


def test_pilots_keep_their_recipe_s_noise_schedule_change_the_recipe_and_end_with_a_test(tiny, tmp_path):
    measured_recipe = {"noise_sigma_end": 0.05, "noise_decay_from": 0.5}  # the block's, over the entry's since
    recipes = {"today": {}, "constant noise": {"noise_sigma_end": None, "noise_decay_from": None},
               "early decay": {"noise_decay_from": 0.0, "noise_decay_until": 0.5}, "batch 8": {"batch_size": 8}}
    tiny["pilots"] = {**tiny.pop("ablations"), "studies": {"recipe": recipes}, "constant_noise": False,
                      "test_episodes": 2, "test_seed": 500, "seeds": [0], "file": "tiny-pilots.npz", "steps": 400,
                      "recipe": measured_recipe}
    pretrained.REGISTRY.write_text(json.dumps({"tiny": tiny}))
    block = instructor_ablations.ablate("tiny", tmp_path / "runs", jobs=1, block_name="pilots")
    assert pretrained.entry_of("tiny")["pilots"] == block and block["wall_time_s"] > 0
    runs = ablations.load_ablations("tiny", "pilots")
    assert set(runs) == {("recipe", recipe) for recipe in recipes}
    for variant in runs.values():
        assert set(variant.measured) == {*ablations.DIAGNOSTICS, ablations.TESTED}
        assert np.isfinite(variant.measured[ablations.TESTED]).all()
    today = runs["recipe", "today"].curves["eval_return"][0][1]
    own_entry = {**tiny, "steps": 400, "hyperparameters": {**tiny["hyperparameters"], **measured_recipe}}
    own = training._train_deep("tiny", own_entry, training.DEEP_BUILDERS["td3"], tmp_path / "own")
    np.testing.assert_allclose(own["curves"][0], today, rtol=1e-6)  # the entry's own run, its decay included
    # the noise is set at each episode's start: the second episode (step 200) explores with 0.05 early, 0.1 today
    for recipe in ("early decay", "batch 8"):
        assert not np.array_equal(runs["recipe", recipe].curves["eval_return"][0][1], today), recipe
    refusal = r"tiny: ablations need a td3 entry \(or, for pilots, a ppo entry\) with an 'ablations' block"
    with pytest.raises(pretrained.EntryError, match=refusal):
        instructor_ablations.ablate("tiny", tmp_path / "runs")


def test_a_car_s_test_keeps_its_mean_speed_and_brake_beside_the_return(tmp_path, monkeypatch):
    entry = json.loads(json.dumps(pretrained.entry_of("carracing-td3")))  # a deep copy
    entry.update(steps=120, eval_every=60, eval_episodes=1, checkpoint_every=60)  # a critic loss logged at 100
    entry["env_kwargs"]["max_episode_steps"] = 80  # frames: 20 agent steps a track
    entry["hyperparameters"].update(hidden=[8], buffer_size=100, warmup_steps=20, batch_size=4)
    entry["decline"] = {"studies": {"late decline": {"today's recipe": {}}}, "constant_noise": False, "steps": 120,
                        "eval_every": 60, "eval_episodes": 1, "test_episodes": 1, "test_seed": 32_000, "seeds": [0],
                        "file": "tiny-decline.npz", "command": "python -m rl_course.pretrained ablate tiny"}
    registry = tmp_path / "registry.json"
    registry.write_text(json.dumps({"tiny": entry}))
    monkeypatch.setattr(pretrained, "FOLDER", tmp_path)
    monkeypatch.setattr(pretrained, "REGISTRY", registry)
    instructor_ablations.ablate("tiny", tmp_path / "runs", block_name="decline")
    measured = ablations.load_ablations("tiny", "decline")["late decline", "today's recipe"].measured
    assert {ablations.TESTED, ablations.TESTED_SPEED, ablations.TESTED_BRAKE} <= set(measured)
    assert measured[ablations.TESTED_SPEED][0] >= 0
    assert 0 <= measured[ablations.TESTED_BRAKE][0] <= entry["env_kwargs"]["max_brake"]
