"""Where the networks live: one choice of device for the whole course."""

from __future__ import annotations

import os

import torch

DEVICE_VARIABLE = "RL_COURSE_DEVICE"


def default_device() -> torch.device:
    """The device agents, networks and replay batches use unless given one.

    ``$RL_COURSE_DEVICE`` if set (``"cpu"``, ``"cuda"``, ``"cuda:1"``), else the GPU when
    torch sees one, else the CPU. The code is the same on either: only where the tensors live changes.
    """
    chosen = os.environ.get(DEVICE_VARIABLE)
    if chosen:
        try:
            device = torch.device(chosen)
        except RuntimeError:
            raise ValueError(f"{DEVICE_VARIABLE}={chosen!r} is not a torch device; use cpu, cuda or cuda:N") from None
        if device.type == "cuda" and not torch.cuda.is_available():
            raise ValueError(f"{DEVICE_VARIABLE}={chosen!r} asks for a GPU, but torch sees none; unset it or use cpu")
        return device
    return torch.device("cuda" if torch.cuda.is_available() else "cpu")


def describe(device: torch.device) -> str:
    """The device in words for a run's registry entry: ``"no GPU"`` or the GPU's name."""
    if device.type != "cuda":
        return "no GPU"
    return f"GPU {torch.cuda.get_device_name(device)}"
