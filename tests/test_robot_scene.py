"""The tabletop scene: compilation, cameras, depth, projection and reach."""

import mujoco
import numpy as np
import pytest

from hifics_sim.rendering import CameraRenderer
from hifics_sim.robot import (
    MAX_OPENING,
    TABLE_TOP_Z,
    WORKSPACE_X,
    WORKSPACE_Y,
    build_scene_spec,
    top_down_quaternion,
)


@pytest.fixture(scope="module")
def scene():
    model = build_scene_spec().compile()
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key("observe").id)
    mujoco.mj_forward(model, data)
    renderer = CameraRenderer(model, 640, 480)
    yield model, data, renderer
    renderer.close()


def project(point_world, intrinsics, camera_pose):
    point_cam = np.linalg.inv(camera_pose) @ np.append(point_world, 1.0)
    uv = intrinsics @ point_cam[:3]
    return uv[:2] / uv[2], point_cam[2]


def test_scene_has_the_named_parts(scene):
    model, data, _ = scene
    for name in ("tcp",):
        assert mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, name) >= 0
    for name in ("wrist", "overview"):
        assert mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, name) >= 0
    assert model.opt.timestep == pytest.approx(0.002)
    assert model.opt.cone == mujoco.mjtCone.mjCONE_ELLIPTIC
    assert model.opt.impratio >= 5
    gripper = model.actuator("gripper")
    assert gripper.ctrlrange[1] == pytest.approx(MAX_OPENING)


def test_render_shapes_and_dtypes(scene):
    model, data, renderer = scene
    frame = renderer.render(data, "wrist")
    assert frame.rgb.shape == (480, 640, 3) and frame.rgb.dtype == np.uint8
    assert frame.depth.shape == (480, 640) and frame.depth.dtype == np.float32
    assert frame.segmentation.shape == (480, 640) and frame.segmentation.dtype == np.int32
    assert frame.intrinsics.shape == (3, 3) and frame.camera_pose.shape == (4, 4)
    assert np.all(frame.segmentation == -1)  # no objects: everything is table/background
    rotation = frame.camera_pose[:3, :3]
    np.testing.assert_allclose(rotation @ rotation.T, np.eye(3), atol=1e-6)
    # observe looks straight down: optical axis = world -z
    np.testing.assert_allclose(rotation[:, 2], [0, 0, -1], atol=1e-3)


def test_depth_matches_mj_ray(scene):
    model, data, renderer = scene
    frame = renderer.render(data, "wrist", rgb=False, segmentation=False)
    K, pose = frame.intrinsics, frame.camera_pose
    geomgroup = np.array([1, 1, 1, 0, 0, 0], dtype=np.uint8)
    geomid = np.zeros(1, dtype=np.int32)
    for u, v in [(0, 0), (639, 479), (320, 240), (100, 400), (600, 50), (313, 97)]:
        direction_cam = np.array([(u - K[0, 2]) / K[0, 0], (v - K[1, 2]) / K[1, 1], 1.0])
        direction_world = pose[:3, :3] @ direction_cam
        # with an unnormalised direction whose camera-z is 1, the ray parameter IS the planar depth
        t = mujoco.mj_ray(model, data, pose[:3, 3], direction_world, geomgroup, 1, -1, geomid)
        assert t > 0
        assert abs(frame.depth[v, u] - t) < 1e-3, (u, v, frame.depth[v, u], t)


def test_projection_lands_on_rendered_marker():
    spec = build_scene_spec()
    marker = np.array([0.55, 0.12, 0.06])
    spec.worldbody.add_geom(
        name="marker",
        type=mujoco.mjtGeom.mjGEOM_SPHERE,
        size=[0.008, 0, 0],
        pos=marker.tolist(),
        rgba=[1, 0, 0, 1],
        contype=0,
        conaffinity=0,
    )
    model = spec.compile()
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key("observe").id)
    mujoco.mj_forward(model, data)
    with CameraRenderer(model, 640, 480) as renderer:
        frame = renderer.render(data, "wrist", depth=False, segmentation=False)
    # segment the marker by colour: strongly red, weakly green/blue
    rgb = frame.rgb.astype(int)
    red = (rgb[..., 0] > 120) & (rgb[..., 1] < 60) & (rgb[..., 2] < 60)
    assert red.sum() > 20
    rows, cols = np.nonzero(red)
    # the sphere's image is centred on the projection of its centre up to perspective skew (< 1 px here)
    (u, v), _ = project(marker, frame.intrinsics, frame.camera_pose)
    assert abs(cols.mean() - u) < 1.0 and abs(rows.mean() - v) < 1.0


def test_observe_view_contains_the_whole_workspace(scene):
    model, data, renderer = scene
    K = renderer.intrinsics("wrist")
    from hifics_sim.rendering import camera_pose

    pose = camera_pose(data, model.camera("wrist").id)
    for x in WORKSPACE_X:
        for y in WORKSPACE_Y:
            (u, v), z = project(np.array([x, y, TABLE_TOP_Z]), K, pose)
            assert z > 0 and 0 <= u <= 639 and 0 <= v <= 479, (x, y, u, v)


def test_ik_reaches_top_down_poses_above_workspace_corners(scene):
    from grasping.ik import TcpIK

    model, data, _ = scene
    ik = TcpIK(model)
    seed = model.key("observe").qpos.copy()
    for x in WORKSPACE_X:
        for y in WORKSPACE_Y:
            target = np.array([x, y, TABLE_TOP_Z + 0.05])
            result = ik.solve(seed, target, top_down_quaternion(), max_iterations=200)
            check = mujoco.MjData(model)
            check.qpos[:] = result.qpos
            mujoco.mj_kinematics(model, check)
            error = np.linalg.norm(check.site("tcp").xpos - target)
            assert error < 1e-3, (x, y, error)
            lower, upper = model.jnt_range[:7].T
            assert np.all(result.qpos[:7] >= lower - 1e-6) and np.all(result.qpos[:7] <= upper + 1e-6)
