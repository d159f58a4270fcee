"""The notebook-03 checks: frame stacks against gymnasium's on Pong, and the Nature network's layers."""

import functools

import numpy as np
import pytest
import torch
from torch import nn

from rl_course import check
from rl_course.lessons import dqn_pong
from rl_course.lessons.dqn_pong import NatureCNN

pytestmark = pytest.mark.usefixtures("edition")  # each test runs with the answer key and without


def test_frame_stack_accepts_the_solution(capsys):
    check.frame_stack(dqn_pong.initial_frame_stack, dqn_pong.next_frame_stack)
    assert capsys.readouterr().out.startswith("✔ frame_stack")


def test_frame_stack_accepts_another_correct_step(capsys):
    def rolled(stack, frame):  # roll the oldest frame round to the end, then overwrite it, on a copy
        new = stack.roll(-1, dims=1)
        new[:, -1] = frame
        return new
    check.frame_stack(dqn_pong.initial_frame_stack, rolled)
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


def drops_the_second_oldest(stack, frame):
    return torch.cat([stack[:, :1], stack[:, 2:], frame[None, None]], dim=1)


def rolls_the_wrong_way(stack, frame):
    rolled = stack.roll(1, dims=1).clone()  # the newest frame wraps round to the front instead of the oldest
    rolled[:, -1] = frame
    return rolled


def forgets_the_new_frame(stack, frame):
    return stack.clone()


def one_frame_repeated(stack, frame):
    return frame.reshape(1, 1, *frame.shape).repeat(1, stack.shape[1], 1, 1)


# the mistakes the frame_stack check catches in next_frame_stack, and the phrase of its message
@pytest.mark.parametrize("mistake, phrase", [
    (newest_first, "the newest frame is put first"),
    (one_frame_repeated, "one frame repeated"),
    (keeps_oldest, "overwrites the newest"),
    (in_place, "changed the previous stack in place"),
    (wrong_dimension, r"wrong_dimension\(tensor\(shape=\(1, 4, 84, 84\), dtype=torch.uint8\), .* raised RuntimeError"),
    (drops_the_second_oldest, "after step 4 the stack differs"),
    (rolls_the_wrong_way, "after step 2 the stack differs"),
    (forgets_the_new_frame, "the stack is the previous one"),
])
def test_frame_stack_names_the_mistake(mistake, phrase):
    with pytest.raises(AssertionError, match=phrase):
        check.frame_stack(dqn_pong.initial_frame_stack, mistake)


def zero_padded(frame, k):
    return torch.cat([torch.zeros(1, k - 1, 84, 84, dtype=torch.uint8), frame[None, None]], dim=1)


# the mistakes the frame_stack check catches in initial_frame_stack, and the phrase of its message
@pytest.mark.parametrize("mistake, phrase", [
    (lambda frame, k: torch.stack(k * [frame]), r"shape \(1, 4, 84, 84\)"),
    (lambda frame, k: torch.zeros(1, k, 84, 84, dtype=torch.uint8), "holds the reset frame"),
    (zero_padded, "holds the reset frame"),
    (lambda frame, k: torch.stack(k * [frame], dim=-1).unsqueeze(0), r"shape \(1, 4, 84, 84\)"),
])
def test_a_wrong_initial_stack_is_caught(mistake, phrase):
    with pytest.raises(AssertionError, match=phrase):
        check.frame_stack(mistake, dqn_pong.next_frame_stack)


def test_nature_cnn_accepts_the_library_network_and_another_correct_one(capsys):
    check.nature_cnn(NatureCNN)
    check.nature_cnn(Variant)
    check.nature_cnn(lambda n_actions: Variant(n_actions, activation=functools.partial(nn.ReLU, inplace=True)))
    assert capsys.readouterr().out.count("✔ NatureCNN") == 3


class Variant(nn.Module):
    """The Nature network with switches for the classic mistakes; ``without_relu`` lists the layers that lack one."""

    def __init__(self, n_actions, stride2=2, scale=True, without_relu=(), activation=nn.ReLU, relu_on_q=False,
                 hidden=512):
        super().__init__()
        after = lambda layer: nn.Identity() if layer in without_relu else activation()
        self.features = nn.Sequential(nn.Conv2d(4, 32, 8, 4), after("conv1"), nn.Conv2d(32, 64, 4, stride2),
                                      after("conv2"), nn.Conv2d(64, 64, 3, 1), after("conv3"), nn.Flatten())
        size = 64 * (7 if stride2 == 2 else 4) ** 2
        self.head = nn.Sequential(nn.Linear(size, hidden), after("fc1"), nn.Linear(hidden, n_actions),
                                  nn.ReLU() if relu_on_q else nn.Identity())
        self.scale = scale

    def forward(self, frames):
        x = frames.float() / 255 if self.scale else frames.float()
        return self.head(self.features(x))


# the mistakes the nature_cnn check catches (as switches of ``Variant``), and the phrase of its message
@pytest.mark.parametrize("switch, phrase", [
    (dict(stride2=3), "layer 'features.2' \\(Conv2d\\) outputs \\(64, 6, 6\\), expected \\(64, 9, 9\\)"),
    (dict(scale=False), r"scaled to \[0, 1\] inside the network"),
    (dict(without_relu=("conv1", "conv2", "conv3", "fc1")), r"layer 'features.0' \(Conv2d\) is not followed by a ReLU"),
    (dict(without_relu=("conv1",)), r"layer 'features.0' \(Conv2d\) is not followed by a ReLU"),
    (dict(without_relu=("conv2",)), r"layer 'features.2' \(Conv2d\) is not followed by a ReLU"),
    (dict(without_relu=("conv3",)), r"layer 'features.4' \(Conv2d\) is not followed by a ReLU"),
    (dict(without_relu=("fc1",)), r"layer 'head.0' \(Linear\) is not followed by a ReLU"),
    (dict(activation=nn.Tanh), r"layer 'features.0' \(Conv2d\) is not followed by a ReLU"),
    (dict(relu_on_q=True), "no ReLU \\(or anything else\\) after it"),
    (dict(hidden=256), "layer 'head.0' \\(Linear\\) outputs \\(256,\\), expected \\(512,\\)"),
])
def test_nature_cnn_names_the_wrong_layer(switch, phrase):
    with pytest.raises(AssertionError, match=phrase):
        check.nature_cnn(lambda n: Variant(n, **switch))


def test_stack_window_accepts_the_solution(capsys):
    check.stack_window(dqn_pong.stack_window)
    assert capsys.readouterr().out.startswith("✔ stack_window: 58 stored Pong transitions")


# the mistakes the stack_window check catches, and the phrase of its message
@pytest.mark.parametrize("mistake, phrase", [
    (lambda newest, start, k: newest[:, None] + np.arange(-k, 1), "reaches into the previous episode"),
    (lambda newest, start, k: np.minimum(newest[:, None] + np.arange(-k, 1), start[:, None]), "clamps with np.minimum"),
    (lambda newest, start, k: dqn_pong.stack_window(newest, start, k)[:, ::-1], "newest first"),
    (lambda newest, start, k: dqn_pong.stack_window(newest + 1, start, k), "one frame late"),
    (lambda newest, start, k: dqn_pong.stack_window(newest - 1, start, k), "one frame early"),
    (lambda newest, start, k: np.maximum(newest[:, None] + np.arange(-k, 0), start[:, None]),
     r"shape \(batch, k \+ 1\)"),
    (lambda newest, start, k: dqn_pong.stack_window(newest, start, k)[:, 1:], r"shape \(batch, k \+ 1\)"),
    (lambda newest, start, k: dqn_pong.stack_window(newest, start, k).tolist(), r"got list"),
    (lambda newest, start, k: dqn_pong.stack_window(newest, start + 1, k), "expected"),
])
def test_stack_window_names_the_mistake(mistake, phrase):
    with pytest.raises(AssertionError, match=phrase):
        check.stack_window(mistake)
