import csv
import importlib.util

import pytest

from rl_course.metrics import MetricsLog


def test_metrics_are_kept_in_memory_and_written_to_csv(tmp_path):
    log = MetricsLog(tmp_path)
    log.log(10, episode_return=1.5, loss=0.25)
    log.log(20, episode_return=2.5)
    steps, values = log.series("episode_return")
    assert steps.tolist() == [10, 20] and values.tolist() == [1.5, 2.5]
    rows = list(csv.reader((tmp_path / "metrics.csv").open()))
    assert rows == [["step", "name", "value"], ["10", "episode_return", "1.5"], ["10", "loss", "0.25"],
                    ["20", "episode_return", "2.5"]]  # written at once: a crash loses nothing logged
    log.close()
    MetricsLog(tmp_path).log(30, loss=1.0)  # appending continues the same file, one header
    assert sum(row[0] == "step" for row in csv.reader((tmp_path / "metrics.csv").open())) == 1


def test_an_unknown_metric_names_the_known_ones():
    log = MetricsLog()
    log.log(1, loss=0.0)
    with pytest.raises(KeyError, match=r"no metric 'reward' logged; have \['loss'\]"):
        log.series("reward")


def test_tensorboard_is_written_when_asked_or_the_missing_package_is_named(tmp_path):
    if importlib.util.find_spec("tensorboard") is None:
        with pytest.raises(ImportError, match="pip install tensorboard"):
            MetricsLog(tmp_path, tensorboard=True)
    else:
        log = MetricsLog(tmp_path, tensorboard=True)
        log.log(1, loss=0.5)
        log.close()
        assert any(p.name.startswith("events.out.tfevents") for p in tmp_path.iterdir())
    with pytest.raises(ValueError, match="needs a folder"):
        MetricsLog(None, tensorboard=True)
