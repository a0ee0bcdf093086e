"""What an episode asks: the ladder of each view, worded in a phrasing, for a present or an absent target.

**Phrasing.** ``phrasing`` picks the vocabulary of the request frames and attribute words
(``scenes.language``): ``"seen"``, the one training exports are written in, or ``"novel"``: frames
and synonyms no exported training or validation query uses. The scene of a seed is the same
either way; only the words differ.

**Position frame.** Position words are in the robot's frame by default (``position_frame="robot"``):
left and right as a person standing behind the robot sees the table (+y is left), front nearest
the robot base, and every view is asked the same ladder. In the top view left is image-left and
front image-bottom; from the other views the same word lands elsewhere in the image (the grounder
gets each view's ``camera_pose``). With ``position_frame="camera"`` they name the sides of each
view's own image (``scenes.attributes.camera_frame_xy``: left = image-left, front = image-bottom),
so each view has its own ladder, minimal for that view.

**Absent targets.** ``target="absent"`` asks for an object that is not in the scene
(``scenes.absent``: a present object with its colour, size or name changed so that the words match
nothing), on the same scene as the seed's present-target episode: the ladder is that one query,
the same in every view and frame (it says no position), and the target masks are empty.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from assets import ObjectAsset
from hifics_sim.rendering import CameraFrame
from hifics_sim.spaces import QUERY_CHARSET, QUERY_MAX_LENGTH
from scenes import Query, Scene, query_ladder
from scenes.absent import absent_query
from scenes.ladder import camera_frame_ladder

TARGETS = ("present", "absent")  # whether the query's object is in the scene


def episode_ladders(
    scene: Scene,
    frames: Sequence[CameraFrame],
    catalog: Sequence[ObjectAsset],
    phrasing: str,
    target: str,
    position_frame: str,
) -> list[list[Query]]:
    """One ladder per view of ``frames`` (module docstring); ``catalog`` names the absent objects.

    Raises:
        RuntimeError: a query falls outside the observation space's charset or length.
    """
    if target == "absent":
        ladders = [[absent_query(scene, catalog, phrasing)]] * len(frames)
    elif position_frame == "camera":
        ladders = [camera_frame_ladder(scene, frame.camera_pose, phrasing) for frame in frames]
    else:
        ladder = list(scene.ladder or []) if phrasing == "seen" else query_ladder(scene, phrasing=phrasing)
        ladders = [ladder] * len(frames)
    for query in (q for ladder in ladders for q in ladder):
        if any(ch not in QUERY_CHARSET for ch in query.text) or len(query.text) > QUERY_MAX_LENGTH:
            raise RuntimeError(f"query text {query.text!r} falls outside the observation space's charset")
    return ladders


def target_masks(masks: np.ndarray, target: str) -> np.ndarray:
    """The masks an episode's queries refer to: the target's, or none at all for an absent target."""
    return np.zeros_like(masks) if target == "absent" else masks
