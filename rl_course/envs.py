"""Environment helpers: wrappers that turn one environment into what a lesson needs."""

from __future__ import annotations

from typing import Sequence

import gymnasium as gym
import numpy as np


class DiscretizeObservation(gym.ObservationWrapper, gym.utils.RecordConstructorArgs):
    """Map a continuous ``Box`` observation to one integer state, by binning each dimension.

    ``edges[i]`` are the inner bin edges of dimension ``i`` (values below the
    first edge fall in bin 0, above the last in bin ``len(edges[i])``), so
    dimension ``i`` has ``len(edges[i]) + 1`` bins and the wrapped environment
    has ``prod(len(e) + 1)`` states: the table grows exponentially with the
    number of dimensions, which is the point notebook 01 ends on.
    """

    def __init__(self, env: gym.Env, edges: Sequence[Sequence[float]]):
        gym.utils.RecordConstructorArgs.__init__(self, edges=edges)
        gym.ObservationWrapper.__init__(self, env)
        space = env.observation_space
        if not isinstance(space, gym.spaces.Box) or len(space.shape) != 1:
            raise ValueError(f"DiscretizeObservation needs a 1-D Box observation space, got {space}")
        if len(edges) != space.shape[0]:
            raise ValueError(f"give one list of bin edges per observation dimension: the space has "
                             f"{space.shape[0]} dimensions, got {len(edges)} lists")
        self.edges = [np.asarray(e, dtype=np.float64) for e in edges]
        for i, e in enumerate(self.edges):
            if e.ndim != 1 or len(e) == 0 or np.any(np.diff(e) <= 0):
                raise ValueError(f"bin edges of dimension {i} must be a non-empty increasing list, got {e}")
        self.bins_per_dimension = [len(e) + 1 for e in self.edges]
        self.observation_space = gym.spaces.Discrete(int(np.prod(self.bins_per_dimension)))

    def observation(self, observation: np.ndarray) -> int:
        indices = [int(np.searchsorted(e, x, side="right")) for e, x in zip(self.edges, observation)]
        return int(np.ravel_multi_index(indices, self.bins_per_dimension))
