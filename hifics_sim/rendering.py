"""Headless camera rendering: RGB, planar depth, per-object segmentation, intrinsics and pose.

Camera convention (used everywhere in this project): ``camera_pose`` is the 4x4 world-from-camera
transform in the OpenCV convention — camera +x points right in the image, +y down, +z forward
along the optical axis. ``intrinsics`` K maps camera coordinates to pixels, ``(u, v, 1)^T ~ K p``,
with ``u`` the column, ``v`` the row and pixel centres at integer coordinates.
"""

from __future__ import annotations

import functools
import os
import sys
import warnings
from dataclasses import dataclass
from typing import Literal

import mujoco
import numpy as np

from hifics_sim.robot import OBJECT_BODY_PREFIX

EGL_PACKAGES = "libegl1 libegl-mesa0 libgl1-mesa-dri libopengl0"
# MuJoCo -> OpenCV camera axes: flip y (up -> down) and z (backward -> forward).
_MJ_TO_CV = np.diag([1.0, -1.0, -1.0])

Quality = Literal["fast", "high"]


def _load_triton_before_mesa() -> None:
    """Load triton's bundled LLVM before Mesa's llvmpipe loads its own.

    torch (imported later by a learned grounder) imports triton when it is installed; loading
    triton's LLVM into a process where llvmpipe's LLVM already lives crashes the process
    (segfault inside the import). The other order is safe. Costs ~0.15 s, once, where triton exists.
    """
    import importlib.util

    if "triton" not in sys.modules and importlib.util.find_spec("triton") is not None:
        try:
            import triton  # noqa: F401
        except Exception:  # a broken triton must not stop rendering; torch will report it
            pass


@dataclass(frozen=True)
class CameraFrame:
    """One camera's images and geometry. Arrays absent when not requested are None."""

    rgb: np.ndarray | None  # (H, W, 3) uint8
    depth: np.ndarray | None  # (H, W) float32 metres, planar z; 0 where nothing was hit
    segmentation: np.ndarray | None  # (H, W) int32 scene-object index, -1 for background/robot/table
    intrinsics: np.ndarray  # (3, 3) float64
    camera_pose: np.ndarray  # (4, 4) float64 world-from-camera, OpenCV axes


def camera_intrinsics(width: int, height: int, fovy_deg: float) -> np.ndarray:
    """Pinhole K of a MuJoCo camera (square pixels, principal point at the image centre)."""
    fy = 0.5 * height / np.tan(np.deg2rad(fovy_deg) / 2.0)
    return np.array([[fy, 0.0, (width - 1) / 2.0], [0.0, fy, (height - 1) / 2.0], [0.0, 0.0, 1.0]])


def camera_pose(data: mujoco.MjData, camera_id: int) -> np.ndarray:
    pose = np.eye(4)
    pose[:3, :3] = data.cam_xmat[camera_id].reshape(3, 3) @ _MJ_TO_CV
    pose[:3, 3] = data.cam_xpos[camera_id]
    return pose


def geom_object_index(model: mujoco.MjModel) -> np.ndarray:
    """For every geom, the index of the scene object it belongs to (body ``obj{i:02d}``), else -1."""
    body_object = np.full(model.nbody, -1, dtype=np.int32)
    for body_id in range(model.nbody):
        name = model.body(body_id).name
        if name.startswith(OBJECT_BODY_PREFIX) and name[len(OBJECT_BODY_PREFIX) :].isdigit():
            body_object[body_id] = int(name[len(OBJECT_BODY_PREFIX) :])
    return body_object[model.geom_bodyid]


class CameraRenderer:
    """Renders named cameras of one model; reuses a single GL context for every modality.

    ``quality="fast"`` (default) turns off shadows, reflections and multisampling — ~10x faster on
    a software (llvmpipe) renderer; ``"high"`` turns them on for figures. ``fuse_passes`` (default on):
    depth and segmentation come from one pass (``_depth_and_segmentation``), the same images as two.
    """

    def __init__(self, model: mujoco.MjModel, width: int, height: int, quality: Quality = "fast") -> None:
        if quality not in ("fast", "high"):
            raise ValueError(f"quality must be 'fast' or 'high', got {quality!r}")
        if width > model.vis.global_.offwidth or height > model.vis.global_.offheight:
            raise ValueError(
                f"image {width}x{height} exceeds the model's offscreen buffer "
                f"{model.vis.global_.offwidth}x{model.vis.global_.offheight}; build the scene with a larger camera size"
            )
        self.model = model
        self.width = width
        self.height = height
        model.vis.quality.offsamples = 4 if quality == "high" else 0
        _load_triton_before_mesa()
        try:
            self._renderer = mujoco.Renderer(model, height=height, width=width)
        except Exception as error:  # mujoco raises several types when no GL context can be made
            from assets import _gl

            if _gl.MUJOCO_IMPORTED_FIRST:
                raise RuntimeError(
                    f"Could not create an OpenGL context: {error}. mujoco was imported before hifics_sim could "
                    "select headless EGL; `import hifics_sim` before mujoco, or `export MUJOCO_GL=egl`."
                ) from error
            raise RuntimeError(
                f"Could not create a headless OpenGL context (MUJOCO_GL={os.environ.get('MUJOCO_GL')}): {error}. "
                f"On Debian/Ubuntu install the EGL stack: `apt-get install {EGL_PACKAGES}`, or set MUJOCO_GL=osmesa."
            ) from error
        flags = self._renderer.scene.flags
        self.shadows = quality == "high"
        flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = quality == "high"
        self._option = mujoco.MjvOption()
        # Visual geoms live in groups 0-2; collision hulls (group 3) and sites stay hidden.
        self._option.geomgroup[:] = [1, 1, 1, 0, 0, 0]
        self._option.sitegroup[:] = [0, 0, 0, 0, 0, 0]
        self.set_geom_objects(geom_object_index(model))
        # Depth and segmentation from one pass (``_depth_and_segmentation``) where the Renderer exposes
        # the context it reads from; the separate passes otherwise, or once the first check fails.
        self.fuse_passes = all(hasattr(self._renderer, name) for name in ("_mjr_context", "_gl_context"))
        self._fusion_checked = False

    @property
    def shadows(self) -> bool:
        return bool(self._renderer.scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW])

    @shadows.setter
    def shadows(self, on: bool) -> None:
        self._renderer.scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = bool(on)

    def set_geom_objects(self, geom_object: np.ndarray) -> None:
        """Per geom, the scene-object index that segmentation reports (-1: not an object)."""
        geom_object = np.asarray(geom_object, dtype=np.int32)
        if geom_object.shape != (self.model.ngeom,):
            raise ValueError(f"geom_object must have shape ({self.model.ngeom},), got {geom_object.shape}")
        self._segmentation_table = np.append(geom_object, np.int32(-1))

    def intrinsics(self, camera: str) -> np.ndarray:
        return camera_intrinsics(self.width, self.height, float(self.model.camera(camera).fovy[0]))

    def render(
        self,
        data: mujoco.MjData,
        camera: str,
        rgb: bool = True,
        depth: bool = True,
        segmentation: bool = True,
    ) -> CameraFrame:
        """Render the requested modalities of ``camera`` at the current state of ``data``."""
        camera_id = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_CAMERA, camera)
        if camera_id < 0:
            raise ValueError(f"unknown camera {camera!r}")
        renderer = self._renderer
        renderer.update_scene(data, camera=camera_id, scene_option=self._option)
        # mujoco.Renderer.render returns a new array each call: no copies needed.
        rgb_image = renderer.render() if rgb else None
        if depth and segmentation and self.fuse_passes:
            depth_image, seg_image = self._depth_and_segmentation()
        else:
            depth_image = self._depth() if depth else None
            seg_image = self._segmentation() if segmentation else None
        return CameraFrame(
            rgb=rgb_image,
            depth=depth_image,
            segmentation=seg_image,
            intrinsics=self.intrinsics(camera),
            camera_pose=camera_pose(data, camera_id),
        )

    def _depth(self) -> np.ndarray:
        """Planar depth in metres from the Renderer's depth pass (its own reverse-Z linearisation), 0 at the far plane."""
        renderer = self._renderer
        renderer.enable_depth_rendering()
        try:
            depth_image = renderer.render()
        finally:
            renderer.disable_depth_rendering()
        far = self.model.vis.map.zfar * self.model.stat.extent
        depth_image[depth_image >= 0.999 * far] = 0.0
        return depth_image

    def _segmentation(self) -> np.ndarray:
        """Scene-object index per pixel from the Renderer's segmentation pass."""
        renderer = self._renderer
        renderer.enable_segmentation_rendering()
        try:
            ids = renderer.render()
        finally:
            renderer.disable_segmentation_rendering()
        geom_ids, obj_types = ids[..., 0], ids[..., 1]
        is_geom = (obj_types == int(mujoco.mjtObj.mjOBJ_GEOM)) & (geom_ids >= 0)  # int: enum compares per element
        # One gather through a table whose last entry (-1) serves every non-geom pixel.
        return self._segmentation_table[np.where(is_geom, geom_ids, self.model.ngeom)]

    def _depth_and_segmentation(self) -> tuple[np.ndarray, np.ndarray]:
        """Depth and segmentation from one pass: the Renderer's depth pass draws with the segmentation
        flags (ID colours), so its colour buffer, read before anything else draws, holds the segmentation
        pass's image. The depth stays the Renderer's own (its linearisation changed between MuJoCo
        versions); only the colour read-back and the ID decoding below are this class's, and the first
        fused render of each renderer is checked against the separate pass (``fuse_passes`` turns off,
        with a warning, if they ever differ).
        """
        depth_image = self._depth()
        renderer = self._renderer
        ids = np.empty((self.height, self.width, 3), dtype=np.uint8)
        mujoco.mjr_readPixels(ids, None, mujoco.MjrRect(0, 0, self.width, self.height), renderer._mjr_context)
        if renderer._gl_context is not None:  # EGL, OSMesa and GLFW read bottom-up, as the Renderer knows
            ids = ids[::-1]
        seg_image = self._segment_table()[_decode_segids(ids)]
        if not self._fusion_checked:
            self._fusion_checked = True
            separate = self._segmentation()
            if not np.array_equal(separate, seg_image):
                warnings.warn(
                    "segmentation read from the depth pass differs from mujoco.Renderer's segmentation pass; "
                    "rendering them separately from now on",
                    RuntimeWarning,
                    stacklevel=3,
                )
                self.fuse_passes = False
                return depth_image, separate
        return depth_image, seg_image

    def _segment_table(self) -> np.ndarray:
        """Scene-object index per segmentation ID of the current scene: ID k + 1 is ``scene.geoms[k]``
        (mujoco.Renderer's mapping), 0 and every non-geom entry -1."""
        scene = self._renderer.scene
        table = np.full(scene.ngeom + 1, -1, dtype=np.int32)
        geom = int(mujoco.mjtObj.mjOBJ_GEOM)
        for k in range(scene.ngeom):
            visual = scene.geoms[k]
            if visual.segid != -1 and visual.objtype == geom and visual.objid >= 0:
                table[visual.segid + 1] = self._segmentation_table[visual.objid]
        return table

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    def __enter__(self) -> CameraRenderer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _decode_segids(ids: np.ndarray) -> np.ndarray:
    """Segmentation IDs from an ID-colour image (H, W, 3) uint8: R + 256 G + 65536 B, as mujoco.Renderer decodes."""
    ids = ids.astype(np.int32)
    return ids[..., 0] + (ids[..., 1] << 8) + (ids[..., 2] << 16)


# -- sensor models (the ``depth_noise`` and ``rgb_noise`` conditions, hifics_sim.conditions) ----------

# Intel RealSense D455 (datasheet, rev. 2022): stereo baseline 95 mm; depth RMS error < 2 % at 4 m;
# depth unit (z16 stream) 1 mm. Stereo depth error grows with the square of the distance,
# sigma(z) = z^2 * subpixel / (f * baseline); the datasheet's bound at 4 m fixes the factor:
# sigma(z) = 0.02 * 4 m * (z / 4 m)^2 = 0.005 m^-1 * z^2, i.e. 1.25 mm at 0.5 m (worst case in
# spec; a typical unit does better). Assumed rather than measured: holes where the 4-neighbour
# depth jumps by more than D455_EDGE_JUMP_M (stereo matching fails on windows spanning an edge),
# with probability D455_EDGE_DROP; surfaces seen at more than ~75 degrees from their normal
# dropping out in full by 85 degrees; dark surfaces (low reflectance: image luminance divided by
# the lighting gain) below D455_DARK_LUMINANCE dropping out in proportion. The D455's min-Z
# (~0.4 m at 848x480) is not modelled: the paper's wrist camera worked at this range.
D455_BASELINE_M = 0.095
D455_SIGMA_PER_M2 = 0.02 * 4.0 / 4.0**2
D455_DEPTH_UNIT_M = 0.001
D455_EDGE_JUMP_M = 0.01
D455_EDGE_DROP = 0.5
D455_GRAZING_COS = (0.26, 0.087)  # cos 75 deg: returns start to drop; cos 85 deg: none left
# The projector's IR pattern returns from most dark plastics: only near-black pixels thin out.
D455_DARK_LUMINANCE = 0.05  # reflectance (0-1) below which returns thin out, none at 0
_LUMA = np.array([0.2126, 0.7152, 0.0722], dtype=np.float32)


def d455_depth(
    depth: np.ndarray, intrinsics: np.ndarray, reflectance: np.ndarray, rng: np.random.Generator
) -> np.ndarray:
    """A RealSense-D455-like depth image from perfect planar depth (constants above).

    ``reflectance`` (H, W) in [0, 1]: how much light a pixel's surface returns. Returns float32
    metres, 0 = no return: axial Gaussian noise sigma(z) = D455_SIGMA_PER_M2 * z^2, the stereo
    occlusion shadow (background just left of a nearer object is not seen by the right imager,
    95 mm to the right: pixel u at disparity d = f B / z lands at u - d in the right image and is
    hidden when a pixel to its right lands further left), holes at depth edges and on grazing or
    dark surfaces, then 1 mm quantisation. Noise and holes come in 2x2-pixel blocks: stereo matching
    over a window correlates neighbouring depths, and a quarter of the pixels keeps the model cheap
    next to the render (measured: 12.4 -> 3.5 ms at 640x480).
    """
    depth = depth.astype(np.float32, copy=False)
    height, width = depth.shape
    # The block grid: every other pixel, seen by a camera of half the focal length.
    coarse = depth[::2, ::2]
    coarse_intrinsics = np.array(intrinsics, dtype=np.float64)
    coarse_intrinsics[:2] /= 2.0
    drop, occluded = _d455_dropout(coarse, coarse_intrinsics, reflectance[::2, ::2])
    lost = occluded | (rng.random(coarse.shape, dtype=np.float32) < drop)
    factor = rng.standard_normal(coarse.shape, dtype=np.float32)
    factor *= np.float32(D455_SIGMA_PER_M2)
    factor[lost] = np.nan  # carried through the upsampling, then zeroed with the rest

    # In-place float32 arithmetic: noisy = z + sigma(z) * n, with n and the holes per block.
    noisy = np.repeat(np.repeat(factor, 2, axis=0), 2, axis=1)[:height, :width]
    noisy *= depth
    noisy *= depth
    noisy += depth
    noisy *= np.float32(1.0 / D455_DEPTH_UNIT_M)
    np.rint(noisy, out=noisy)
    noisy *= np.float32(D455_DEPTH_UNIT_M)
    np.nan_to_num(noisy, copy=False, nan=0.0)
    noisy[depth <= 0] = 0.0
    return noisy


def _d455_dropout(depth: np.ndarray, intrinsics: np.ndarray, reflectance: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per pixel: the probability that its return is lost (edges, grazing, dark) and whether the
    right imager cannot see it (occlusion)."""
    valid = depth > 0
    fx, fy = np.float32(intrinsics[0, 0]), np.float32(intrinsics[1, 1])
    height, width = depth.shape
    disparity = np.divide(fx * np.float32(D455_BASELINE_M), depth, out=np.zeros_like(depth), where=valid)
    right_column = np.arange(width, dtype=np.float32) - disparity
    nearest_left_of_right = np.minimum.accumulate(right_column[:, ::-1], axis=1)[:, ::-1]
    occluded = np.zeros_like(valid)
    occluded[:, :-1] = nearest_left_of_right[:, 1:] < right_column[:, :-1] - 0.5

    # Forward differences (the last row and column repeat the one before): the depth slopes for
    # the incidence below, their magnitudes for the edges.
    dz_du, dz_dv = np.empty_like(depth), np.empty_like(depth)
    np.subtract(depth[:, 1:], depth[:, :-1], out=dz_du[:, :-1])
    np.subtract(depth[1:], depth[:-1], out=dz_dv[:-1])
    dz_du[:, -1], dz_dv[-1] = dz_du[:, -2], dz_dv[-2]
    jump = np.abs(dz_du)
    np.maximum(jump[:, 1:], jump[:, :-1], out=jump[:, 1:])  # both pixels of a jump
    vertical = np.abs(dz_dv)
    np.maximum(vertical[1:], vertical[:-1], out=vertical[1:])
    np.maximum(jump, vertical, out=jump)
    drop = (jump > D455_EDGE_JUMP_M).astype(np.float32)
    drop *= np.float32(D455_EDGE_DROP)

    # Incidence: with planar depth z(u, v) the back-projected surface's normal is
    # (-fx z_u, -fy z_v, z + (u - cx) z_u + (v - cy) z_v) up to scale, the viewing ray is
    # ((u - cx) / fx, (v - cy) / fy, 1), and their dot product is z.
    u = (np.arange(width, dtype=np.float32) - np.float32(intrinsics[0, 2]))[None]
    v = (np.arange(height, dtype=np.float32) - np.float32(intrinsics[1, 2]))[:, None]
    normal_z = u * dz_du
    normal_z += v * dz_dv
    normal_z += depth
    dz_du *= fx
    dz_dv *= fy
    squared = normal_z * normal_z
    squared += dz_du * dz_du
    squared += dz_dv * dz_dv
    squared *= _squared_ray_lengths(
        float(fx), float(fy), float(intrinsics[0, 2]), float(intrinsics[1, 2]), height, width
    )
    np.sqrt(squared, out=squared)
    cosine = np.divide(depth, squared, out=np.ones_like(depth), where=squared > 0)
    start, end = D455_GRAZING_COS
    for ramp in (
        np.subtract(np.float32(start), cosine, out=cosine) * np.float32(1.0 / (start - end)),
        np.float32(1.0) - reflectance * np.float32(1.0 / D455_DARK_LUMINANCE),
    ):
        np.clip(ramp, 0.0, 1.0, out=ramp)
        np.maximum(drop, ramp, out=drop)
    return drop, occluded


@functools.lru_cache(maxsize=8)
def _squared_ray_lengths(fx: float, fy: float, cx: float, cy: float, height: int, width: int) -> np.ndarray:
    """|((u - cx) / fx, (v - cy) / fy, 1)|^2 per pixel: fixed for a camera, so computed once."""
    u = (np.arange(width, dtype=np.float32) - np.float32(cx)) / np.float32(fx)
    v = (np.arange(height, dtype=np.float32) - np.float32(cy)) / np.float32(fy)
    lengths = 1 + u[None] ** 2 + v[:, None] ** 2
    lengths.flags.writeable = False  # shared between calls
    return lengths


def luminance(rgb: np.ndarray) -> np.ndarray:
    """(H, W) Rec. 709 luminance in [0, 1] of an RGB uint8 image."""
    return (rgb.astype(np.float32) @ _LUMA) / np.float32(255.0)


def sensor_rgb(
    rgb: np.ndarray,
    exposure: float,
    white_balance: tuple[float, float, float],
    shot: float,
    read_sigma: float,
    rng: np.random.Generator,
) -> np.ndarray:
    """A colour sensor's image of the rendered ``rgb``: exposure and white-balance gains, shot
    noise (variance ``shot`` x signal, in 8-bit steps) and read noise, then 8-bit rounding.

    One noise field serves the three channels: demosaicing mixes neighbouring photosites, so a
    real sensor's channel noise is strongly correlated, and one field costs a third of three.
    """
    signal = rgb * (np.float32(exposure) * np.asarray(white_balance, dtype=np.float32))
    sigma = signal * np.float32(shot)
    sigma += np.float32(read_sigma**2)
    np.sqrt(sigma, out=sigma)
    sigma *= rng.standard_normal(rgb.shape[:2], dtype=np.float32)[..., None]
    signal += sigma
    np.rint(signal, out=signal)
    return np.clip(signal, 0, 255, out=signal).astype(np.uint8)
