"""Environment wrappers, evaluation, plotting, video, atomic writes, shipped weights."""

import io
import json
import subprocess
import sys
from itertools import pairwise

import gymnasium as gym
import numpy as np
import PIL.Image
import pytest
import torch
from gymnasium.utils.env_checker import check_env

from rl_course import plotting, pretrained, tabular
from rl_course.envs import (
    BrakeLimit,
    CarRacingPreprocessing,
    DiscretizeObservation,
    make_atari,
    make_carracing,
    noop_starts,
)
from rl_course.evaluation import evaluate
from rl_course.files import atomic_write
from rl_course.instructor import training
from rl_course.metrics import MetricsLog
from rl_course.networks import QNetwork
from rl_course.pretrained import __main__ as pretrained_command
from rl_course.video import encode_animated_png, encode_mp4, record_episode, show_episode
from tests.conftest import ROOT

CARTPOLE_EDGES = [[0.0], [-1.0, 1.0], [-0.1, 0.0, 0.1], [0.0]]


@pytest.mark.filterwarnings("ignore:.*different from the unwrapped version")  # checking the wrapper is the point
def test_discretize_passes_gymnasiums_checker_and_bins_correctly():
    env = DiscretizeObservation(gym.make("CartPole-v1").unwrapped, CARTPOLE_EDGES)
    check_env(env, skip_render_check=True)
    assert env.observation_space.n == 2 * 3 * 4 * 2
    # x=0.5 -> bin 1 of 2, x_dot=-2 -> 0 of 3, theta=0.05 -> 2 of 4, theta_dot=-1 -> 0 of 2
    assert env.observation(np.array([0.5, -2.0, 0.05, -1.0])) == np.ravel_multi_index((1, 0, 2, 0), (2, 3, 4, 2))


@pytest.mark.filterwarnings("ignore:.*different from the unwrapped version")
def test_carracing_preprocessing_passes_the_checker_and_crops_the_dashboard():
    env = CarRacingPreprocessing(gym.make("CarRacing-v3").unwrapped, action_repeat=3)
    check_env(env, skip_render_check=True)
    frame, _ = env.reset(seed=0)
    assert frame.shape == (64, 64) and frame.dtype == np.uint8
    rgb = np.zeros((96, 96, 3), dtype=np.uint8)
    rgb[-12:] = 255  # a white dashboard disappears
    assert env.frame(rgb).max() == 0


def test_carracing_preprocessing_rejects_other_frames_and_repeats():
    with pytest.raises(ValueError, match=r"CarRacing's \(96, 96, 3\) frames"):
        CarRacingPreprocessing(gym.make("CartPole-v1"))
    with pytest.raises(ValueError, match="action_repeat must be at least 1"):
        CarRacingPreprocessing(gym.make("CarRacing-v3"), action_repeat=0)
    with pytest.raises(ValueError, match="frame_size is the side of the square frame, 16 to 96 pixels; got 128"):
        CarRacingPreprocessing(gym.make("CarRacing-v3"), frame_size=128)


def test_carracing_for_dqn_has_five_discrete_actions_on_the_nature_cnn_s_frames():
    env = make_carracing(continuous=False, frame_size=84)
    assert env.action_space == gym.spaces.Discrete(5) and env.reset(seed=0)[0].shape == (4, 84, 84)
    assert env.step(3)[0].shape == (4, 84, 84)  # gas
    with pytest.raises(ValueError, match="drop max_brake with continuous=False"):
        make_carracing(continuous=False, max_brake=0.2)


def test_the_brake_limit_narrows_the_action_space_and_caps_the_brake():
    env = make_carracing(max_brake=0.2)  # the frame stack sees the narrowed box
    assert np.allclose(env.action_space.low, [-1, 0, 0]) and np.allclose(env.action_space.high, [1, 1, 0.2])
    limit = BrakeLimit(gym.make("CarRacing-v3"), max_brake=0.2)
    assert np.allclose(limit.action(np.array([-1.5, 0.5, 0.9], dtype=np.float32)), [-1, 0.5, 0.2])
    with pytest.raises(ValueError, match=r"max_brake must be in \(0, 1.0\]"):
        BrakeLimit(gym.make("CarRacing-v3"), max_brake=0.0)


def test_atari_preprocessing_gives_84x84_grayscale_stacks():
    env = make_atari("ALE/Pong-v5", stack_size=4)
    observation, _ = env.reset(seed=0)
    assert observation.shape == (4, 84, 84) and observation.dtype == np.uint8
    assert make_atari("ALE/Pong-v5").observation_space.shape == (84, 84)


def test_noop_starts_count_the_no_ops_that_atari_preprocessing_draws():
    env, seeds = make_atari("ALE/Pong-v5", stack_size=4), [10_000, 10_001, 10_002, 10_000]
    counts = noop_starts(env, seeds)
    raw = gym.make("ALE/Pong-v5", frameskip=1)
    drawn = []
    for seed in seeds:  # the wrapper's own draw: after the emulator's seeded reset, from its generator
        raw.reset(seed=seed)
        drawn.append(int(raw.unwrapped.np_random.integers(1, 31)))
    assert counts == drawn and counts[0] == counts[3]
    assert "step" not in vars(env.unwrapped), "noop_starts must leave the emulator as it was"
    with pytest.raises(ValueError, match="make_atari"):
        noop_starts(gym.make("CartPole-v1"), [0])


def test_pong_s_validation_games_are_all_different_and_none_is_a_test_game():
    entry = pretrained.entry_of("pong-dqn")
    env = pretrained.make_env(entry)
    validation = noop_starts(env, entry["validation_seeds"])
    test = noop_starts(env, range(pretrained.DEFAULT_EVALUATION_SEED, pretrained.DEFAULT_EVALUATION_SEED + 10))
    assert len(set(validation)) == len(validation) == 30 - len(set(test)), "every start the test does not play, once"
    assert not set(validation) & set(test)


@pytest.mark.parametrize("edges, message", [
    ([[0.0]] * 3, "one list of bin edges per observation dimension"),
    ([[0.0], [1.0, 0.0], [0.0], [0.0]], "dimension 1 must be a non-empty increasing list"),
])
def test_discretize_rejects_bad_edges(edges, message):
    with pytest.raises(ValueError, match=message):
        DiscretizeObservation(gym.make("CartPole-v1"), edges)


def test_discretize_needs_a_box():
    with pytest.raises(ValueError, match="1-D Box"):
        DiscretizeObservation(gym.make("FrozenLake-v1"), [[0.0]])


def test_evaluate_is_deterministic_for_fixed_seeds():
    env = gym.make("FrozenLake-v1", map_name="4x4")
    policy = tabular.greedy_policy(tabular.value_iteration(env, 0.99))
    first, second = evaluate(env, policy, range(100)), evaluate(env, policy, range(100))
    assert np.array_equal(first.returns, second.returns) and first.summary() == second.summary()
    assert set(np.unique(first.returns)) <= {0.0, 1.0} and (first.lengths >= 1).all()
    assert "mean" in first.table(max_rows=3) and "97 more episodes" in first.table(max_rows=3)


def test_evaluate_needs_seeds():
    with pytest.raises(ValueError, match="at least one seed"):
        evaluate(gym.make("FrozenLake-v1"), lambda s: 0, [])


def test_smooth_is_a_moving_average():
    assert np.allclose(plotting.smooth(np.array([[0, 2, 4, 6]]), 2), [[1, 3, 5]])
    with pytest.raises(ValueError, match="window"):
        plotting.smooth(np.ones(3), 5)


def test_figures_are_returned_not_shown():
    runs = np.random.default_rng(0).random((3, 50))
    figures = [plotting.plot_learning_curves({"a": runs, "b": runs[0]}, window=10),
               plotting.plot_ablation_grid({(r, c): {"x": runs} for r in (1, 2) for c in (3,)}, (1, 2), (3,),
                                           row_name="r", col_name="c", window=5),
               plotting.plot_q_table(np.random.default_rng(1).random((16, 4)),
                                     gym.make("FrozenLake-v1").unwrapped.desc)]
    assert [len(f.axes) for f in figures] == [1, 2, 2]  # the Q-table has a colour bar
    import matplotlib.pyplot as plt
    assert plt.get_fignums() == []  # nothing left open for Jupyter to show twice


def test_q_table_plot_checks_its_grid():
    with pytest.raises(ValueError, match="16 states but the grid has 8x8"):
        plotting.plot_q_table(np.zeros((16, 4)), gym.make("FrozenLake-v1", map_name="8x8").unwrapped.desc)


def test_an_episode_is_shown_as_an_animated_png_with_every_frame_kept():
    env = gym.make("FrozenLake-v1", render_mode="rgb_array")
    frames = record_episode(env, lambda s: 1, seed=0)
    assert frames[0].shape == (256, 256, 3) and len(frames) >= 2
    shown = show_episode(env, lambda s: 1, seed=0, fps=4, width=200)
    assert shown.format == "png" and shown.width == 200 and len(shown.data) < 100_000
    with PIL.Image.open(io.BytesIO(shown.data)) as animation:
        assert animation.is_animated and animation.info["loop"] == 0
        played, duration = [], 0.0
        for index in range(animation.n_frames):
            animation.seek(index)
            played.append(np.asarray(animation.convert("RGB")))
            duration += animation.info["duration"]
    # FrozenLake's few colours fit the palette: the frames come back within a unit of rounding, a
    # repeated frame (the agent against a wall) as one frame shown for longer
    changes = [frames[0]] + [frame for before, frame in pairwise(frames) if not np.array_equal(before, frame)]
    assert len(played) == len(changes)
    assert all(np.abs(a.astype(int) - b).max() <= 1 for a, b in zip(played, changes))
    assert duration == pytest.approx(len(frames) * 250)


def test_fewer_frames_and_pixels_make_a_smaller_animation_or_an_mp4_for_a_trusted_notebook():
    env = gym.make("CartPole-v1", render_mode="rgb_array")
    full = show_episode(env, lambda s: 1, seed=0)
    small = show_episode(env, lambda s: 1, seed=0, every=2, downscale=2)
    with PIL.Image.open(io.BytesIO(small.data)) as animation:
        assert animation.size == (300, 200) and animation.n_frames < len(record_episode(env, lambda s: 1, seed=0))
    assert len(small.data) < len(full.data) / 2
    video = show_episode(env, lambda s: 1, seed=0, as_mp4=True)
    assert "<video" in video.data and "data:video/mp4;base64," in video.data
    assert encode_mp4(record_episode(env, lambda s: 1, seed=0), fps=4)[4:8] == b"ftyp"
    with pytest.raises(ValueError, match="at least one frame"):
        encode_animated_png([])


def test_video_needs_rgb_frames():
    with pytest.raises(ValueError, match="render_mode='rgb_array'"):
        record_episode(gym.make("FrozenLake-v1"), lambda s: 0, seed=0)


def test_atomic_write_leaves_the_old_file_when_writing_fails(tmp_path):
    target = tmp_path / "weights.npz"
    target.write_text("old")

    def crash(path):
        path.write_text("half")
        raise OSError("disk full")
    with pytest.raises(OSError):
        atomic_write(target, crash)
    assert target.read_text() == "old" and list(tmp_path.iterdir()) == [target]
    atomic_write(target, lambda path: path.write_text("new"))
    assert target.read_text() == "new"


def test_every_registry_entry_loads_and_says_how_it_was_made():
    for name, entry in pretrained.registry().items():
        assert entry["command"] == f"python -m rl_course.pretrained train {name}"
        if entry["wall_time_s"] is None:  # defined, its full run not finished yet: a clear error, no stale files
            with pytest.raises(FileNotFoundError, match=f"reproduce it with `{entry['command']}`"):
                pretrained.load(name)
            continue
        shipped = pretrained.load(name)
        if entry["algorithm"] == "q_learning":
            assert shipped.curves.shape == (len(entry["seeds"]), entry["episodes"])
        else:  # one point per evaluation, every eval_every steps up to the last (a resumed run may start later)
            eval_steps = shipped.arrays["eval_steps"]
            assert shipped.curves.shape == (len(entry["seeds"]), len(eval_steps))
            if entry["algorithm"] == "ppo":  # at the first whole rollout past each multiple, and at the run's end
                assert (np.diff(eval_steps // entry["eval_every"]) == 1).all() and eval_steps[-1] >= entry["steps"]
            else:
                assert (eval_steps % entry["eval_every"] == 0).all() and eval_steps[-1] == entry["steps"]
        assert entry["wall_time_s"] > 0 and entry["hardware"]
        env = shipped.make_env()
        assert env.action_space.contains(shipped.policy()(env.reset(seed=0)[0]))


def test_a_shipped_q_network_of_another_shape_is_refused(monkeypatch):
    entry = dict(pretrained.entry_of("cartpole-dqn"), network={"obs_dim": 4, "n_actions": 2, "hidden": [64]})
    monkeypatch.setattr(pretrained, "entry_of", lambda name: entry)
    with pytest.raises(ValueError, match=r"does not fit the registry's network[\s\S]*size mismatch"):
        pretrained.load("cartpole-dqn").policy()


def test_evaluate_command_prints_a_table_and_a_json_last_line():
    done = subprocess.run([sys.executable, "-m", "rl_course.pretrained", "evaluate", "frozenlake-4x4-q",
                           "--episodes", "20", "--seed", "5"], capture_output=True, text=True, cwd=ROOT)
    assert done.returncode == 0, done.stderr
    result = json.loads(done.stdout.strip().splitlines()[-1])
    assert set(result) == {"name", "episodes", "mean", "std", "min", "max"} and result["episodes"] == 20
    direct = pretrained.evaluate_pretrained("frozenlake-4x4-q", 20, seed=5)
    assert result["mean"] == round(direct.mean, 4)


def test_evaluate_command_uses_the_entry_s_torch_threads_as_its_training_did(capsys, monkeypatch):
    # the thread count changes the rounding of the networks' sums, which can decide whether a walker falls
    from rl_course.pretrained.__main__ import main
    before = torch.get_num_threads()
    entries = pretrained.registry()
    entries["pendulum-ddpg"]["torch_threads"] = 2  # as pong-dqn's: a run trained on two threads
    monkeypatch.setattr(pretrained, "registry", lambda: entries)
    try:
        for name, threads in (("cartpole-dqn", 1), ("pendulum-ddpg", 2)):
            torch.set_num_threads(3)
            main(["evaluate", name, "--episodes", "1"])
            assert torch.get_num_threads() == threads, name
            assert json.loads(capsys.readouterr().out.strip().splitlines()[-1])["episodes"] == 1
    finally:
        torch.set_num_threads(before)


def test_unknown_entry_is_a_clear_error():
    done = subprocess.run([sys.executable, "-m", "rl_course.pretrained", "evaluate", "pong"],
                          capture_output=True, text=True, cwd=ROOT)
    assert done.returncode == 2 and "no pretrained entry 'pong'; known:" in done.stderr


@pytest.mark.filterwarnings("ignore:.*different from the unwrapped version")
def test_reward_wrappers_pass_the_checker_and_penalise_only_termination():
    from rl_course.envs import CartPoleShapedReward, FailurePenalty
    for wrapper in (FailurePenalty, CartPoleShapedReward):
        check_env(wrapper(gym.make("CartPole-v1").unwrapped), skip_render_check=True)
    for wrapper in (FailurePenalty, CartPoleShapedReward):
        env = wrapper(gym.make("CartPole-v1", max_episode_steps=5))
        env.reset(seed=0)
        rewards = [env.step(0)[1] for _ in range(5)]  # truncated at step 5, still upright: no penalty
        assert min(rewards) >= 0
        env.reset(seed=0)
        while True:
            _, reward, terminated, _, _ = env.step(0)  # pushing left topples the pole
            if terminated:
                assert reward == -1.0
                break
    shaped = CartPoleShapedReward(gym.make("CartPole-v1"))
    shaped.reset(seed=0)
    assert 0.8 < shaped.step(1)[1] <= 1.0  # near the centre, nearly upright


def tiny_td3_entry():
    entry = json.loads(json.dumps(pretrained.entry_of("bipedal-td3")))  # a deep copy
    del entry["env_maker"], entry["train_env_kwargs"]
    entry.update(env_id="Pendulum-v1", steps=400, eval_every=100, eval_episodes=1, checkpoint_every=200,
                 weights="tiny.pt", file="tiny.npz",
                 network={"obs_dim": 3, "action_low": [-2.0], "action_high": [2.0], "hidden": [8]})
    entry["hyperparameters"].update(hidden=[8], buffer_size=1000, warmup_steps=50, batch_size=16)
    return entry


def test_an_entry_with_final_weights_ships_its_last_evaluation_s_weights_beside_the_chosen_ones(tmp_path, monkeypatch):
    monkeypatch.setattr(pretrained, "FOLDER", tmp_path)
    entry = dict(tiny_td3_entry(), steps=300, final_weights="tiny-final.pt")
    arrays = training._train_deep("tiny", entry, training.DEEP_BUILDERS["td3"], tmp_path / "run")
    snapshots = tmp_path / "run" / "tiny-seed0-snapshots"
    assert (tmp_path / "tiny-final.pt").read_bytes() == (snapshots / "step300.pt").read_bytes()
    run = pretrained.Pretrained("tiny", entry, arrays)
    last = evaluate(run.make_env(), run.final_policy(), [entry["eval_seed"]])
    assert last.mean == pytest.approx(arrays["curves"][0, -1], abs=1e-4)  # the last evaluation, played again
    chosen = pretrained.Pretrained("tiny", {k: v for k, v in entry.items() if k != "final_weights"}, arrays)
    with pytest.raises(KeyError, match="tiny ships only its chosen weights"):
        chosen.final_policy()


def test_a_long_run_resumes_from_its_checkpoint_and_ships_its_best_evaluation(tmp_path, monkeypatch, training_starts):
    monkeypatch.setattr(pretrained, "FOLDER", tmp_path)
    entry = tiny_td3_entry()
    uninterrupted = training._train_deep("tiny", entry, training.DEEP_BUILDERS["td3"], tmp_path / "a")

    stopped = dict(entry, steps=200)  # a first session that ends at step 200, then a second one
    training._train_deep("tiny", stopped, training.DEEP_BUILDERS["td3"], tmp_path / "b")
    resumed = training._train_deep("tiny", entry, training.DEEP_BUILDERS["td3"], tmp_path / "b")
    assert training_starts == [0, 0, 200]  # the second session went on from the checkpoint
    for key in ("curves", "eval_steps", "episode_steps", "episode_returns"):
        np.testing.assert_array_equal(resumed[key], uninterrupted[key])
    best = int(np.argmax(uninterrupted["curves"][0]))
    assert resumed["shipped_step"] == uninterrupted["eval_steps"][best]
    shipped = pretrained.Pretrained("tiny", entry, resumed)
    episode = evaluate(shipped.make_env(), shipped.policy(), [entry["eval_seed"]])
    assert episode.mean == pytest.approx(uninterrupted["curves"][0, best], abs=1e-4)  # the best one was kept


def screened_run(tmp_path, means_and_episodes):
    """A run's evaluation log, one ``(mean, episodes)`` per 100 steps, and a folder for its snapshots."""
    metrics = MetricsLog()
    for i, (mean, episodes) in enumerate(means_and_episodes, start=1):
        metrics.log(100 * i, eval_return=mean, eval_episodes=episodes)
    snapshots = tmp_path / "snapshots"
    snapshots.mkdir()
    return metrics, snapshots


def test_the_best_evaluations_are_ranked_among_those_on_as_many_episodes(tmp_path):
    """A run resumed with a larger evaluation chooses afresh: a lucky 2-game mean must not beat it."""
    metrics, _ = screened_run(tmp_path, [(90, 2), (100, 2), (40, 20), (60, 20), (60, 20), (50, 20)])
    assert training.best_evaluations(metrics, 20, 3) == [400, 500, 600]  # a tie: the earlier first
    assert training.best_evaluations(metrics, 2, 5) == [200, 100]


def test_finalists_meet_again_on_the_validation_games_and_the_best_there_is_shipped(tmp_path):
    """The screening's best is a lucky untrained network; the validation games find the trained one."""
    entry = dict(pretrained.entry_of("cartpole-dqn"), keep="best", eval_episodes=1)
    trained = torch.load(pretrained.FOLDER / entry["weights"], weights_only=True)
    torch.manual_seed(0)  # an untrained network that balances the pole for 11 to 14 steps of these games
    untrained = {"networks": {"q_net": QNetwork(**entry["network"]).state_dict()}}
    metrics, snapshots = screened_run(tmp_path, [(10, 1), (480, 1), (450, 1)])
    for step, weights in ((100, untrained), (200, untrained), (300, trained)):
        torch.save(weights, snapshots / f"step{step}.pt")
    env = pretrained.make_env(entry)

    assert training.choose_snapshot("tiny", entry, metrics, snapshots, env) == {"shipped_step": 200}
    finals = dict(entry, finalists=2, validation_seeds=[7, 8, 9])
    choice = training.choose_snapshot("tiny", finals, metrics, snapshots, env)
    assert choice["shipped_step"] == 300 and choice["finalist_steps"] == [200, 300]
    assert (choice["finalist_validation"][0] < 100 < choice["finalist_validation"][1]
            and choice["validation_seconds"] > 0)

    tested = training.finalists_on_test("tiny", finals, choice, snapshots, env)["finalist_test"]
    assert tested.shape == (2,) and tested[0] < 100 < tested[1]  # the test's games tell them apart as well
    assert training.finalists_on_test("tiny", entry, {"shipped_step": 200}, snapshots, env) == {}

    (snapshots / "step300.pt").unlink()
    with pytest.raises(FileNotFoundError, match=r"steps \[300\] are not in .*remove its checkpoint"):
        training.choose_snapshot("tiny", finals, metrics, snapshots, env)


def test_finalists_without_validation_games_are_refused_before_training(tmp_path):
    for broken in ({"finalists": 3}, {"validation_seeds": [1, 2]},
                   {"keep": "final", "finalists": 3, "validation_seeds": [1]}):
        entry = dict(tiny_td3_entry(), **broken)
        with pytest.raises(ValueError, match='"finalists" and "validation_seeds" go together'):
            training._train_deep("tiny", entry, training.DEEP_BUILDERS["td3"], tmp_path)


@pytest.mark.parametrize("argv, message", [
    (["evaluate", "cartpole-dqn", "--seed", "-5"], "argument --seed: must be 0 or more, got -5"),
    (["evaluate", "cartpole-dqn", "--episodes", "0"], "argument --episodes: must be at least 1, got 0"),
    (["ablate", "cartpole-dqn", "--jobs", "0"], "argument --jobs: must be at least 1, got 0"),
])
def test_a_bad_number_is_refused_with_its_subcommands_usage(argv, message, capsys):
    with pytest.raises(SystemExit) as exit:
        pretrained_command.main(argv)
    err = capsys.readouterr().err
    assert exit.value.code == 2 and message in err
    assert err.startswith(f"usage: python -m rl_course.pretrained {argv[0]} ")


def test_ablating_an_entry_without_ablations_is_one_line(capsys):
    with pytest.raises(SystemExit) as exit:
        pretrained_command.main(["ablate", "cartpole-dqn"])
    err = capsys.readouterr().err
    assert exit.value.code == 2 and err == ("error: cartpole-dqn: ablations need a td3 entry (or, for pilots, a ppo "
                                            "entry) with an 'ablations' block\n")


def test_show_tells_how_an_entry_was_made_and_refuses_an_unknown_one(capsys):
    pretrained_command.main(["show", "pong-dqn"])
    shown = capsys.readouterr().out
    entry = pretrained.entry_of("pong-dqn")
    assert shown.startswith("pong-dqn: dqn on ALE/Pong-v5, for notebooks/03_dqn_pong.ipynb")
    for fact in (entry["budget"], entry["command"], entry["hardware"], "3.5 h", "replayed on 21 validation games"):
        assert fact in shown, fact
    with pytest.raises(SystemExit):
        pretrained_command.main(["show", "pong"])
    assert "no pretrained entry 'pong'" in capsys.readouterr().err


def test_a_recorded_test_is_read_from_the_record_and_replayed_beside_it(tmp_path, monkeypatch):
    registry = tmp_path / "registry.json"
    registry.write_text(json.dumps({"cartpole-dqn": pretrained.entry_of("cartpole-dqn")}))
    entries = json.loads(registry.read_text())
    del entries["cartpole-dqn"]["test"]
    registry.write_text(json.dumps(entries))
    monkeypatch.setattr(pretrained, "REGISTRY", registry)
    with pytest.raises(KeyError, match="evaluate cartpole-dqn --record"):
        pretrained.recorded_test("cartpole-dqn")
    training.record_test("cartpole-dqn", episodes=2, seed=10_000)
    record = pretrained.recorded_test("cartpole-dqn")
    assert record.seeds == (10_000, 10_001) and len(record.returns) == 2
    entries = json.loads(registry.read_text())
    entries["cartpole-dqn"]["test"]["returns"][1] -= 1  # as if recorded on a machine that played otherwise
    registry.write_text(json.dumps(entries))
    assert pretrained.recorded_test("cartpole-dqn").returns[1] == record.returns[1] - 1  # the record, not a replay
    replayed = pretrained.replayed_test("cartpole-dqn", episodes=2).splitlines()
    assert replayed[1].split() == ["10000", "500.00", "500.00", "500", "500"]
    assert replayed[2].split() == ["10001", "499.00", "500.00", "500", "500"]
    assert replayed[-1].startswith("1 of 2 games as recorded on " + entries["cartpole-dqn"]["test"]["hardware"])
    with pytest.raises(ValueError, match="episodes must be 1 to 2"):
        pretrained.replayed_test("cartpole-dqn", episodes=3)



def test_the_pretrained_command_answers_a_users_mistake_in_one_line_and_a_codes_with_its_traceback(capsys,
                                                                                                monkeypatch):
    with pytest.raises(SystemExit) as stopped:
        pretrained_command.main(["evaluate", "no-such-entry"])
    assert stopped.value.code == 2
    assert capsys.readouterr().err.strip().splitlines() == [
        "error: no pretrained entry 'no-such-entry'; known: " + ", ".join(sorted(pretrained.registry()))]

    def broken(name):  # a defect of the code, not the user's: a KeyError deep inside, without arguments
        raise KeyError
    monkeypatch.setattr(pretrained, "provenance", broken)
    with pytest.raises(KeyError):
        pretrained_command.main(["show", "cartpole-dqn"])
