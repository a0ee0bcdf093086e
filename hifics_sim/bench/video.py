"""Episode clips: the wrist view with each round's predicted mask, then the grasp seen by the overview camera.

Clips are animated GIFs (PIL): MP4 would need an ffmpeg binary, which headless machines often lack.
"""

from __future__ import annotations

import io

import cv2
import mujoco
import numpy as np
from PIL import Image

from hifics_sim.env import HiFiCSGraspEnv
from hifics_sim.figures import hstack_images, label, outline_mask, text_panel, tint_mask
from hifics_sim.rendering import CameraRenderer
from hifics_sim.robot import OVERVIEW_CAMERA

PANEL_SIZE = (320, 240)  # width, height of each of the two panels
FPS = 10
PHYSICS_STEPS_PER_FRAME = 50  # 0.1 s of simulated time at the 2 ms timestep: real time at FPS


class EpisodeVideo:
    """Collects the frames of one episode of ``env``; use as a context manager around the episode.

    Inside the ``with`` block the env's grasp executor calls back every ``PHYSICS_STEPS_PER_FRAME``
    physics steps, and each callback renders the overview camera.
    """

    def __init__(self, env: HiFiCSGraspEnv) -> None:
        self._env = env
        self._renderer = CameraRenderer(env.world.model, *PANEL_SIZE)
        self._frames: list[np.ndarray] = []
        self._wrist = np.zeros((PANEL_SIZE[1], PANEL_SIZE[0], 3), dtype=np.uint8)
        self._caption = ""
        self._saved_callback: tuple | None = None

    def __enter__(self) -> EpisodeVideo:
        executor = self._env.executor
        self._saved_callback = (executor.frame_callback, executor.frame_every)
        executor.frame_callback = self._on_physics_frame
        executor.frame_every = PHYSICS_STEPS_PER_FRAME
        return self

    def __exit__(self, *exc: object) -> None:
        executor = self._env.executor
        executor.frame_callback, executor.frame_every = self._saved_callback
        self._renderer.close()

    def on_step(self, obs: dict, info: dict, action: dict, next_obs: dict, next_info: dict) -> None:
        """As a ``hifics_sim.rollout.Recorder``: a grounding round's second of wrist view (the top view's IoU)."""
        if obs["phase"] == 0:
            top_iou = float(np.ravel(next_info["iou"][-1])[0])
            self.grounding_round(obs, action["mask"], info["target_mask"], top_iou)

    def grounding_round(self, obs: dict, mask: np.ndarray, target_mask: np.ndarray, iou: float) -> None:
        """One second of the wrist view: the predicted mask tinted, the true target outlined in green."""
        rgb = obs["rgb"] if obs["rgb"].ndim == 3 else obs["rgb"][0]
        mask = mask if mask.ndim == 2 else mask[0]
        target_mask = target_mask if target_mask.ndim == 2 else target_mask[0]
        image = outline_mask(tint_mask(rgb, mask), target_mask, color=(0, 255, 0))
        image = cv2.resize(image, PANEL_SIZE, interpolation=cv2.INTER_AREA)
        self._wrist = label(image, f"round {obs['round']}: IoU {iou:.2f}", scale=0.5)
        self._caption = f'"{obs["query"]}"'
        overview = self._overview(self._env.world.data, "grounding")
        self._frames.extend([self._compose(overview)] * FPS)

    def finish(self, info: dict) -> bytes:
        """The clip as GIF bytes, ending on a one-second card with the episode's scores."""
        if info["target_present"]:
            outcome = f"SA {info['sa']:.0f}  GA {info['ga']:.0f}"
        else:  # scored apart: was the empty mask given?
            outcome = f"absent target: {'empty mask' if info['no_target_correct'] else 'a mask, wrongly'}"
        outcome += f"  ({info['failure']})" if info["failure"] else ""
        self._caption = f"{info['target_category']}, level {info['level']}, seed {info['seed']}: {outcome}"
        last = self._overview(self._env.world.data, "result")
        self._frames.extend([self._compose(last)] * FPS)
        # One palette for the whole clip (from a sample of its frames): per-frame palettes flicker.
        sample = np.concatenate(self._frames[:: max(1, len(self._frames) // 8)], axis=0)
        palette = Image.fromarray(sample).quantize(colors=192, method=Image.Quantize.MEDIANCUT)
        images = [Image.fromarray(f).quantize(palette=palette, dither=Image.Dither.NONE) for f in self._frames]
        buffer = io.BytesIO()
        images[0].save(buffer, format="GIF", save_all=True, append_images=images[1:], duration=1000 // FPS, loop=0)
        return buffer.getvalue()

    def _on_physics_frame(self, data: mujoco.MjData, phase: str) -> None:
        self._frames.append(self._compose(self._overview(data, phase)))

    def _overview(self, data: mujoco.MjData, phase: str) -> np.ndarray:
        image = self._renderer.render(data, OVERVIEW_CAMERA, depth=False, segmentation=False).rgb
        return label(image, phase, scale=0.5)

    def _compose(self, overview: np.ndarray) -> np.ndarray:
        top = hstack_images([self._wrist, overview])
        return np.concatenate([top, text_panel([self._caption], top.shape[1], scale=0.45)], axis=0)
