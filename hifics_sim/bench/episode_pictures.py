"""An episode's pictures for the report's episode browser, drawn by the worker that ran it.

Per grounding round, the views side by side, each with the true target outlined (green) and the
predicted mask tinted (blue); the grasp drawn on the top view (yellow when it held, red when not);
the overview camera after the lift. Small JPEGs under ``report/episodes/`` (``episode_stem`` names
them), so that a run's report stays light: ``episode_files.SAVE_EPISODES`` says which episodes get them.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import cv2
import mujoco
import numpy as np

from hifics_sim.bench.episode_files import PICTURES_FOLDER
from hifics_sim.bench.language import is_absent
from hifics_sim.figures import label, outline_mask, tint_mask
from hifics_sim.rendering import CameraRenderer
from hifics_sim.robot import OVERVIEW_CAMERA


@dataclass(frozen=True)
class PictureSizes:
    """How large an episode's pictures are drawn: one view in a round's picture, the grasp and lift pictures
    (width, height), the JPEG quality."""

    view: tuple[int, int]
    scene: tuple[int, int]
    quality: int


# Five views make a round's picture five times as wide: smaller, so that the paper protocol's report stays
# light (its 1350 episodes at the one-view sizes: 75 MB of pictures).
PICTURE_SIZES = {1: PictureSizes((240, 180), (320, 240), 80), 5: PictureSizes((160, 120), (256, 192), 75)}


def pictured_rounds(rounds: int, top_correct_round: int | None, views: int) -> list[int]:
    """The rounds whose views get a picture: every round with one view; with five, the minimal query's, the
    one that grounded the top view and the last (the card lists every round's IoUs either way)."""
    if views == 1:
        return list(range(rounds))
    return sorted({0, rounds - 1} | ({top_correct_round} if top_correct_round is not None else set()))


FINGER_LENGTH_M = 0.05  # drawn from the TCP back along the approach: about the Panda's finger length
HELD, NOT_HELD = (255, 220, 0), (255, 60, 60)


def _view(images: np.ndarray, view: int, views: int) -> np.ndarray:
    """One view of an observation entry, which has a leading view axis only with several views."""
    return images if views == 1 else images[view]


def _jpeg(image: np.ndarray, quality: int) -> bytes:
    ok, encoded = cv2.imencode(".jpg", cv2.cvtColor(image, cv2.COLOR_RGB2BGR), [cv2.IMWRITE_JPEG_QUALITY, quality])
    if not ok:
        raise RuntimeError("OpenCV could not encode an episode picture as JPEG")
    return encoded.tobytes()


def project(points: np.ndarray, intrinsics: np.ndarray, camera_pose: np.ndarray) -> np.ndarray:
    """Pixel coordinates (N, 2) of world points (N, 3) in a camera (OpenCV axes, world-from-camera pose);
    points behind the camera come back as NaN."""
    rotation, origin = camera_pose[:3, :3], camera_pose[:3, 3]
    in_camera = (points - origin) @ rotation
    pixels = in_camera @ intrinsics.T
    with np.errstate(divide="ignore", invalid="ignore"):
        uv = pixels[:, :2] / pixels[:, 2:3]
    uv[in_camera[:, 2] <= 1e-6] = np.nan
    return uv


def draw_grasp(image: np.ndarray, grasp: np.ndarray, intrinsics: np.ndarray, camera_pose: np.ndarray, held: bool):
    """A copy of ``image`` with the grasp (TCP xyz, quaternion wxyz, width: the env's action) drawn as the
    gripper's outline seen by the camera: two fingers, the palm and the approach; a note when there was none."""
    out = np.ascontiguousarray(image.copy())
    if not np.any(grasp[3:7]):
        return label(out, "no grasp proposed", origin=(8, out.shape[0] - 12), scale=0.5)
    axes = np.empty(9)
    mujoco.mju_quat2Mat(axes, np.asarray(grasp[3:7], dtype=float) / np.linalg.norm(grasp[3:7]))
    axes = axes.reshape(3, 3)
    closing, approach = axes[:, 1], axes[:, 2]
    tcp, half = np.asarray(grasp[:3], dtype=float), max(float(grasp[7]), 0.01) / 2
    tips = [tcp + half * closing, tcp - half * closing]
    bases = [tip - FINGER_LENGTH_M * approach for tip in tips]
    palm = tcp - FINGER_LENGTH_M * approach
    wrist = palm - FINGER_LENGTH_M * approach
    uv = project(np.array([*tips, *bases, palm, wrist]), intrinsics, camera_pose)
    if np.isnan(uv).any():
        return label(out, "grasp out of view", origin=(8, out.shape[0] - 12), scale=0.5)
    p = [tuple(int(round(c)) for c in point) for point in uv]
    color = HELD if held else NOT_HELD
    for a, b in ((0, 2), (1, 3), (2, 3), (4, 5)):
        cv2.line(out, p[a], p[b], color, 3, cv2.LINE_AA)
    for tip in p[:2]:  # seen from above, a top-down grasp's fingers fall on its closing line: mark their ends
        cv2.circle(out, tip, 6, color, 2, cv2.LINE_AA)
    cv2.circle(out, tuple(int(round(c)) for c in project(tcp[None], intrinsics, camera_pose)[0]), 5, color, -1)
    return out


class EpisodePictures:
    """Collects what an episode's pictures need as it runs; ``files`` draws and encodes them once its
    outcome is known (nothing is drawn for an episode whose pictures are not kept)."""

    def __init__(self, views: int) -> None:
        self.views = views
        self._rounds: list[tuple[dict[str, Any], np.ndarray, np.ndarray, list[float]]] = []
        self._grasp: tuple[dict[str, Any], np.ndarray] | None = None

    def on_step(self, obs: dict[str, Any], info: dict[str, Any], action: dict, next_obs: dict, next_info: dict) -> None:
        """As a ``hifics_sim.rollout.Recorder``: a grounding round, or the grasp."""
        if obs["phase"] == 0:
            self.grounding_round(obs, action["mask"], info["target_mask"], next_info["iou"][-1])
        else:
            self.grasp(obs, action["grasp"])

    def grounding_round(self, obs: dict[str, Any], mask: np.ndarray, target_mask: np.ndarray, ious) -> None:
        """A round's observation, the predicted and the true masks and the IoU of each view."""
        self._rounds.append((obs, mask, target_mask, list(ious) if self.views > 1 else [ious]))

    def grasp(self, obs: dict[str, Any], grasp: np.ndarray) -> None:
        """The grasp phase's observation and the grasp the agent executed."""
        self._grasp = (obs, np.asarray(grasp, dtype=float))

    def files(self, stem: str, record: dict[str, Any], overview: CameraRenderer, data: mujoco.MjData):
        """``{path under the run's folder: JPEG bytes}``: ``<stem>_r<k>.jpg`` per pictured round
        (``pictured_rounds``), ``<stem>_grasp.jpg`` and ``<stem>_lift.jpg`` (``overview``, made at this
        episode's ``PICTURE_SIZES[views].scene``, renders the scene in ``data`` as the episode left it)."""
        files = {}
        sizes = PICTURE_SIZES[self.views]
        correct = record["correct_round"]
        top_correct = correct[0] if isinstance(correct, list) else correct
        for index in pictured_rounds(len(self._rounds), top_correct, self.views):
            obs, mask, target_mask, ious = self._rounds[index]
            panels = []
            for view, iou in enumerate(ious):
                rgb, predicted, target = (_view(a, view, self.views) for a in (obs["rgb"], mask, target_mask))
                image = outline_mask(tint_mask(rgb, predicted), target)
                image = cv2.resize(image, sizes.view, interpolation=cv2.INTER_AREA)
                panels.append(label(image, f"IoU {iou:.2f}", origin=(6, 18), scale=0.45))
            files[f"{PICTURES_FOLDER}/{stem}_r{index}.jpg"] = _jpeg(np.concatenate(panels, axis=1), sizes.quality)
        if self._grasp is not None:
            obs, grasp = self._grasp
            rgb, intrinsics, pose = (_view(obs[key], 0, self.views) for key in ("rgb", "intrinsics", "camera_pose"))
            # Drawn at full size, where the intrinsics hold, then scaled down.
            image = draw_grasp(rgb, grasp, intrinsics, pose, record["ga"] == 100)
            image = cv2.resize(image, sizes.scene, interpolation=cv2.INTER_AREA)
            files[f"{PICTURES_FOLDER}/{stem}_grasp.jpg"] = _jpeg(image, sizes.quality)
        lift = overview.render(data, OVERVIEW_CAMERA, depth=False, segmentation=False).rgb
        if is_absent(record):
            right, grasped = record["no_target_correct"], record["false_grasp"]
            caption = "absent target: " + (
                "no grasp (right)" if right else "a false grasp" if grasped else "no grasp sent"
            )
        else:
            caption = f"after the grasp: GA {record['ga']:.0f}"
        files[f"{PICTURES_FOLDER}/{stem}_lift.jpg"] = _jpeg(label(lift, caption, scale=0.5), sizes.quality)
        return files
