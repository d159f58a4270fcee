"""The full-budget ablations of a TD3 entry: one run per distinct variant, resumable, shipped as curves."""

import json

import numpy as np
import pytest

from rl_course import ablations, pretrained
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
    entry["ablations"] = {"studies": STUDIES, "steps": 200, "eval_every": 100, "eval_episodes": 1,
                          "file": "tiny-ablations.npz", "command": "python -m rl_course.pretrained ablate tiny",
                          "wall_time_s": None, "hardware": None}
    registry = tmp_path / "registry.json"
    registry.write_text(json.dumps({"tiny": entry}))
    monkeypatch.setattr(pretrained, "FOLDER", tmp_path)
    monkeypatch.setattr(pretrained, "REGISTRY", registry)
    return entry


def test_each_distinct_variant_trains_once_and_a_default_is_the_entry_s_own_run(tiny, tmp_path):
    with pytest.raises(FileNotFoundError, match=r"reproduce it with `python -m rl_course.pretrained ablate tiny`"):
        ablations.load_ablations("tiny")
    block = instructor_ablations.ablate("tiny", tmp_path / "runs", jobs=2)
    assert sorted(path.name for path in (tmp_path / "runs").iterdir()) == [
        "tiny-ablation-default.pt", "tiny-ablation-policy_delay=1.pt", "tiny-ablation-twin_q=False.pt"]
    assert block["wall_time_s"] > 0 and block["hardware"].endswith("2 run(s) at a time")
    assert pretrained.entry_of("tiny")["ablations"] == block  # written back to the registry

    runs = ablations.load_ablations("tiny")
    assert set(runs) == {(study, variant) for study, variants in STUDIES.items() for variant in variants}
    assert all(set(series) == set(ablations.LOGGED) for series in runs.values())
    steps, default = runs["twin Q", "TD3"]["eval_return"]
    np.testing.assert_array_equal(steps, [100, 200])
    np.testing.assert_array_equal(runs["policy delay", "d=2"]["eval_return"][1], default)  # one run, both defaults
    assert not np.array_equal(runs["twin Q", "single Q"]["eval_return"][1], default)  # a switch changes the run
    assert not np.array_equal(runs["policy delay", "d=1"]["eval_return"][1], default)
    # the default variant is the entry's own run, as notebook 05 takes it from its section 7
    own = training._train_deep("tiny", tiny, training.DEEP_BUILDERS["td3"], tmp_path / "own")
    np.testing.assert_allclose(own["curves"][0], default, rtol=1e-6)
    np.testing.assert_allclose(own["episode_returns"], runs["twin Q", "TD3"]["episode_return"][1], rtol=1e-6)

    instructor_ablations.ablate("tiny", tmp_path / "runs", jobs=1)  # finished runs are read back, not trained again
    for key, series in ablations.load_ablations("tiny").items():
        for metric, (metric_steps, values) in series.items():
            np.testing.assert_array_equal(metric_steps, runs[key][metric][0])
            np.testing.assert_array_equal(values, runs[key][metric][1])


def test_an_interrupted_run_resumes_where_it_stopped(tiny, tmp_path, training_starts):
    whole, stopped = json.loads(json.dumps(tiny)), json.loads(json.dumps(tiny))
    whole["ablations"]["steps"] = 400
    stopped["ablations"]["steps"] = 200  # a first session that ends at step 200 (an episode's end), then a second
    uninterrupted = instructor_ablations.train_run(whole, {"twin_q": False}, tmp_path / "a.pt")
    instructor_ablations.train_run(stopped, {"twin_q": False}, tmp_path / "b.pt")
    resumed = instructor_ablations.train_run(whole, {"twin_q": False}, tmp_path / "b.pt")
    assert training_starts == [0, 0, 200]  # the second session went on from the checkpoint
    for metric in ablations.LOGGED:
        for one_piece, two_pieces in zip(uninterrupted[0][metric], resumed[0][metric]):
            np.testing.assert_array_equal(one_piece, two_pieces)


def test_an_unknown_switch_is_named_with_the_known_ones():
    with pytest.raises(ValueError, match=r"'twin Q' / 'single': unknown switches \['twinq'\]; the switches are twin_q"):
        ablations.runs_of({"twin Q": {"single": {"twinq": False}}})


def test_every_registry_ablation_block_names_known_switches_and_loads_or_says_how_to_make_it():
    blocks = {name: entry["ablations"] for name, entry in pretrained.registry().items() if "ablations" in entry}
    assert "carracing-td3" in blocks
    for name, block in blocks.items():
        assert block["command"] == f"python -m rl_course.pretrained ablate {name}"
        ablations.runs_of(block["studies"])
        if block["wall_time_s"] is None:  # defined, not run yet: a clear error, no stale file
            with pytest.raises(FileNotFoundError, match=f"reproduce it with `{block['command']}`"):
                ablations.load_ablations(name)
            continue
        assert block["wall_time_s"] > 0 and block["hardware"]
        for series in ablations.load_ablations(name).values():
            steps, returns = series["eval_return"]
            assert steps[-1] == block["steps"] and (steps % block["eval_every"] == 0).all()
            assert returns.shape == steps.shape and series["episode_return"][0][-1] <= block["steps"]
