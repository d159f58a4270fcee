"""Gymnasium's CarRacing, drawn faster and to the same pixels.

Most of a CarRacing step is drawing its frame: gymnasium turns each corner of
about 400 grass patches and 300 road tiles with a ``pygame.math.Vector2`` in
Python, every frame, to find the few dozen the camera sees. Here the corners
of all of them are turned at once with NumPy, with pygame's own arithmetic
(the same IEEE operations on the same doubles, its exact quarter turns
included), and of the polygons gymnasium would draw only those that reach
the window are drawn, in its order: the frames are identical, pixel for
pixel (``tests/test_car_racing.py`` compares them on seeded episodes).

And an agent that repeats each action sees only the last frame of the
repeat: with ``draw_frames = False`` a step skips drawing (its observation is
the previous frame, marked stale), and ``draw_skipped_frame()`` draws it
afterwards, as the step would have, when an episode ends on such a step.
``CarRacingPreprocessing`` does both.
"""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
from gymnasium.envs.box2d import car_racing
from pygame import gfxdraw

ENV_ID = "rl_course/CarRacing-v3"
QUARTER_TURN = math.pi / 2
VECTOR_EPSILON = 1e-6  # pygame.math.Vector2's epsilon: angles this close to a quarter turn are turned exactly


def rotate(points: np.ndarray, angle: float) -> np.ndarray:
    """``points`` ``(..., 2)`` turned by ``angle`` radians, exactly as ``pygame.math.Vector2.rotate_rad`` turns each."""
    angle = math.fmod(angle, 2 * math.pi)
    if angle < 0:
        angle += 2 * math.pi
    x, y = points[..., 0], points[..., 1]
    if math.fmod(angle + VECTOR_EPSILON, QUARTER_TURN) < 2 * VECTOR_EPSILON:  # pygame's exact quarter turns
        quarter = int((angle + VECTOR_EPSILON) / QUARTER_TURN) % 4
        return np.stack([(x, -y, -x, y)[quarter], (y, x, -y, -x)[quarter]], axis=-1)
    sin, cos = math.sin(angle), math.cos(angle)
    return np.stack([cos * x - sin * y, sin * x + cos * y], axis=-1)


def grass_patches() -> np.ndarray:
    """The corners of the grass patches gymnasium's ``_render_road`` draws, in its order: ``(400, 4, 2)``."""
    size = car_racing.GRASS_DIM
    return np.array([[(size * x + size, size * y), (size * x, size * y), (size * x, size * y + size),
                      (size * x + size, size * y + size)]
                     for x in range(-20, 20, 2) for y in range(-20, 20, 2)], dtype=np.float64)


class CarRacing(car_racing.CarRacing):
    """``gymnasium.envs.box2d.car_racing.CarRacing`` with the road drawn at once, and frames that can be skipped."""

    GRASS = grass_patches()

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self.draw_frames = True  # False: steps skip drawing their frame until it is set back
        self.frame_is_stale = False  # the last step skipped drawing: self.state is the frame before it
        self._road_of, self._road_corners = None, np.empty((0, 4, 2))  # the road_poly list, and its corners
        self._skipped_reward = 0.0

    def _render(self, mode: str):
        if mode == "state_pixels" and not self.draw_frames and "t" in self.__dict__:
            self.frame_is_stale, self._skipped_reward = True, self.reward  # what the frame's dashboard would show
            return self.state
        self.frame_is_stale = False
        return super()._render(mode)

    def draw_skipped_frame(self) -> np.ndarray:
        """The frame the last step skipped, drawn now as that step would have drawn it."""
        reward, self.reward = self.reward, self._skipped_reward  # the step lowered it after drawing
        try:
            self.state = super()._render("state_pixels")
        finally:
            self.reward = reward
        self.frame_is_stale = False
        return self.state

    def _render_road(self, zoom, translation, angle):
        field = [(car_racing.PLAYFIELD, car_racing.PLAYFIELD), (car_racing.PLAYFIELD, -car_racing.PLAYFIELD),
                 (-car_racing.PLAYFIELD, -car_racing.PLAYFIELD), (-car_racing.PLAYFIELD, car_racing.PLAYFIELD)]
        self._draw_colored_polygon(self.surf, field, self.bg_color, zoom, translation, angle, clip=False)
        for corners, _ in self._visible(self.GRASS, zoom, translation, angle):
            gfxdraw.aapolygon(self.surf, corners, self.grass_color)
            gfxdraw.filled_polygon(self.surf, corners, self.grass_color)
        for corners, index in self._visible(self._road(), zoom, translation, angle):
            color = [int(c) for c in self.road_poly[index][1]]  # read now: a tile changes colour when driven over
            gfxdraw.aapolygon(self.surf, corners, color)
            gfxdraw.filled_polygon(self.surf, corners, color)

    def _road(self) -> np.ndarray:
        """The corners of the road's polygons ``(n, 4, 2)``, made again when a reset builds a new track."""
        if self._road_of is not self.road_poly or len(self._road_corners) != len(self.road_poly):
            self._road_of = self.road_poly
            self._road_corners = np.array([[(p[0], p[1]) for p in poly] for poly, _ in self.road_poly],
                                          dtype=np.float64).reshape(-1, 4, 2)
        return self._road_corners

    @staticmethod
    def _visible(polygons: np.ndarray, zoom, translation, angle) -> list[tuple[list, int]]:
        """``(corners on the screen, index)`` of each polygon that gymnasium's ``_draw_colored_polygon`` would
        draw (a corner inside the window widened by ``MAX_SHAPE_DIM``) and that can colour a pixel of it.

        Gymnasium's margin is wide (about 380 pixels) and draws many polygons wholly off the window; here
        a polygon whose bounding box misses the window (widened by 2 pixels, for the antialiased edge) is
        skipped, which changes no pixel.
        """
        turned = rotate(polygons, angle)
        x, y = turned[..., 0] * zoom + translation[0], turned[..., 1] * zoom + translation[1]
        width, height, margin = car_racing.WINDOW_W, car_racing.WINDOW_H, car_racing.MAX_SHAPE_DIM
        gymnasiums = ((-margin <= x) & (x <= width + margin) & (-margin <= y) & (y <= height + margin)).any(axis=1)
        touches = ((x.max(axis=1) >= -2) & (x.min(axis=1) <= width + 2)
                   & (y.max(axis=1) >= -2) & (y.min(axis=1) <= height + 2))
        indices = np.flatnonzero(gymnasiums & touches)
        return list(zip(np.stack([x, y], axis=-1)[indices].tolist(), indices.tolist()))


gym.register(ENV_ID, entry_point=CarRacing, max_episode_steps=1000, reward_threshold=900)
