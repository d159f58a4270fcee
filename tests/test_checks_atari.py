"""The notebook-03 checks: frame stacks against gymnasium's on Pong, and the Nature network's layers."""

import numpy as np
import pytest
import torch
from torch import nn

from rl_course import buffers, check, frames
from rl_course.networks import NatureCNN

pytestmark = pytest.mark.usefixtures("edition")  # each test runs with the answer key and without


def test_frame_stack_accepts_the_solution(capsys):
    check.frame_stack(frames.initial_frame_stack, frames.next_frame_stack)
    assert capsys.readouterr().out.startswith("✔ frame_stack")


def newest_first(stack, frame):
    return torch.cat([frame[None, None], stack[:, :-1]], dim=1)


def keeps_oldest(stack, frame):
    return torch.cat([stack[:, :-1], frame[None, None]], dim=1)


def in_place(stack, frame):
    stack[:, :-1] = stack[:, 1:].clone()
    stack[:, -1] = frame
    return stack


def wrong_dimension(stack, frame):
    return torch.cat([stack[:, 1:], frame[None, None]], dim=2)


@pytest.mark.parametrize("mistake, phrase", [
    (newest_first, "the newest frame is put first"),
    (keeps_oldest, "overwrites the newest"),
    (in_place, "changed the previous stack in place"),
    (wrong_dimension, r"wrong_dimension\(tensor\(shape=\(1, 4, 84, 84\), dtype=torch.uint8\), .* raised RuntimeError"),
])
def test_frame_stack_names_the_mistake(mistake, phrase):
    with pytest.raises(AssertionError, match=phrase):
        check.frame_stack(frames.initial_frame_stack, mistake)


def test_a_wrong_initial_stack_is_caught():
    with pytest.raises(AssertionError, match=r"shape \(1, 4, 84, 84\)"):
        check.frame_stack(lambda frame, k: torch.stack(k * [frame]), frames.next_frame_stack)
    with pytest.raises(AssertionError, match="holds the reset frame"):
        check.frame_stack(lambda frame, k: torch.zeros(1, k, 84, 84, dtype=torch.uint8), frames.next_frame_stack)


def test_nature_cnn_accepts_the_library_network_and_another_correct_one(capsys):
    check.nature_cnn(NatureCNN)
    check.nature_cnn(Variant)
    assert capsys.readouterr().out.count("✔ NatureCNN") == 2


class Variant(nn.Module):
    """The Nature network with switches for the classic mistakes."""

    def __init__(self, n_actions, stride2=2, scale=True, relu=True, hidden=512):
        super().__init__()
        act = nn.ReLU if relu else nn.Identity
        self.features = nn.Sequential(nn.Conv2d(4, 32, 8, 4), act(), nn.Conv2d(32, 64, 4, stride2), act(),
                                      nn.Conv2d(64, 64, 3, 1), act(), nn.Flatten())
        size = 64 * (7 if stride2 == 2 else 4) ** 2
        self.head = nn.Sequential(nn.Linear(size, hidden), act(), nn.Linear(hidden, n_actions))
        self.scale = scale

    def forward(self, frames):
        x = frames.float() / 255 if self.scale else frames.float()
        return self.head(self.features(x))


@pytest.mark.parametrize("switch, phrase", [
    (dict(stride2=3), "layer 'features.2' \\(Conv2d\\) outputs \\(64, 6, 6\\), expected \\(64, 9, 9\\)"),
    (dict(scale=False), r"scaled to \[0, 1\] inside the network"),
    (dict(relu=False), "the network is linear"),
    (dict(hidden=256), "layer 'head.0' \\(Linear\\) outputs \\(256,\\), expected \\(512,\\)"),
])
def test_nature_cnn_names_the_wrong_layer(switch, phrase):
    with pytest.raises(AssertionError, match=phrase):
        check.nature_cnn(lambda n: Variant(n, **switch))


def test_stack_window_accepts_the_solution(capsys):
    check.stack_window(buffers.stack_window)
    assert capsys.readouterr().out.startswith("✔ stack_window: 58 stored Pong transitions")


@pytest.mark.parametrize("mistake, phrase", [
    (lambda newest, start, k: newest[:, None] + np.arange(-k, 1), "reaches into the previous episode"),
    (lambda newest, start, k: np.minimum(newest[:, None] + np.arange(-k, 1), start[:, None]), "clamps with np.minimum"),
    (lambda newest, start, k: buffers.stack_window(newest, start, k)[:, ::-1], "newest first"),
    (lambda newest, start, k: buffers.stack_window(newest + 1, start, k), "one frame late"),
    (lambda newest, start, k: buffers.stack_window(newest, start, k)[:, 1:], r"shape \(batch, k \+ 1\)"),
    (lambda newest, start, k: buffers.stack_window(newest, start, k).tolist(), r"got list"),
    (lambda newest, start, k: buffers.stack_window(newest, start + 1, k), "expected"),
])
def test_stack_window_names_the_mistake(mistake, phrase):
    with pytest.raises(AssertionError, match=phrase):
        check.stack_window(mistake)
