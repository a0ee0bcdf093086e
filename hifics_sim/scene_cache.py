"""The one scene an env keeps for its next reset on the same scene (``HiFiCSGraspEnv(reuse_scenes=True)``).

Building a scene (sampling, settling, rendering) is most of a reset; grounders and grasp planners run
one after another on one scene pay for it once. What is kept is made read-only: an episode hands out
copies only, and a write into the kept arrays would change the next replay.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hifics_sim.rendering import CameraFrame
from hifics_sim.world import SavedScene
from scenes import Scene


@dataclass(frozen=True)
class SavedEpisodeScene:
    """What ``reset`` computed for ``key``: the scene, its views' frames and target masks (view, H, W),
    and the world's state."""

    key: tuple
    scene: Scene
    frames: tuple[CameraFrame, ...]
    target_masks: np.ndarray
    world: SavedScene


class SceneCache:
    """Holds at most one ``SavedEpisodeScene``."""

    def __init__(self) -> None:
        self._saved: SavedEpisodeScene | None = None

    @property
    def kept(self) -> SavedEpisodeScene | None:
        """The scene held, whatever its key (None: none)."""
        return self._saved

    def get(self, key: tuple) -> SavedEpisodeScene | None:
        """The kept scene if it was saved under ``key``, else None."""
        return self._saved if self._saved is not None and self._saved.key == key else None

    def keep(self, saved: SavedEpisodeScene) -> None:
        for array in (saved.target_masks, *(a for f in saved.frames for a in vars(f).values() if a is not None)):
            array.setflags(write=False)
        self._saved = saved

    def clear(self) -> None:
        self._saved = None
