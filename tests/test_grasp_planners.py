"""The grasp-planner registry: names, plug-ins, and the errors a user sees."""

from __future__ import annotations

import pytest

from grasping import AntipodalGraspSampler
from grasping.planners import available_grasp_planners, load_grasp_planner, register_grasp_planner


class NoSample:
    """Has no sample method: not a grasp planner."""


class FixedWidthSampler(AntipodalGraspSampler):
    """A plug-in: the built-in sampler with another margin."""


def test_registered_names_and_plugins_load() -> None:
    assert {"antipodal", "contact-graspnet"} <= set(available_grasp_planners())
    assert isinstance(load_grasp_planner("antipodal"), AntipodalGraspSampler)
    planner = load_grasp_planner("tests.test_grasp_planners:FixedWidthSampler", width_margin=0.01)
    # (imported afresh by name: the class is not this module object's own)
    assert type(planner).__name__ == "FixedWidthSampler" and planner.width_margin == 0.01


def test_clear_errors() -> None:
    with pytest.raises(ValueError, match=r"unknown grasp planner 'nope'; known: antipodal, contact-graspnet"):
        load_grasp_planner("nope")
    with pytest.raises(ValueError, match=r"cannot import module 'no_such_module'"):
        load_grasp_planner("no_such_module:Planner")
    with pytest.raises(ValueError, match=r"has no attribute 'Missing'"):
        load_grasp_planner("tests.test_grasp_planners:Missing")
    with pytest.raises(ValueError, match=r"NoSample, which has no callable sample method"):
        load_grasp_planner("tests.test_grasp_planners:NoSample")
    with pytest.raises(ValueError, match=r"already registered"):
        register_grasp_planner("antipodal", AntipodalGraspSampler)
    with pytest.raises(ValueError, match=r"without ':'"):
        register_grasp_planner("a:b", AntipodalGraspSampler)


def test_register_a_factory() -> None:
    register_grasp_planner("narrow-antipodal", lambda: AntipodalGraspSampler(max_grasps=1), overwrite=True)
    planner = load_grasp_planner("narrow-antipodal")
    assert planner.max_grasps == 1 and "narrow-antipodal" in available_grasp_planners()
    assert isinstance(planner, AntipodalGraspSampler)


def test_sampler_is_the_deprecated_name_of_planner() -> None:
    import grasping
    import grasping.sampler
    from grasping import GraspPlanner, compute_grasp_plan
    from grasping.synthetic import Shape, render, top_down_camera
    from hifics_sim.agent import RGSAgent

    with pytest.warns(DeprecationWarning, match="use GraspPlanner"):
        assert grasping.GraspSampler is GraspPlanner
    with pytest.warns(DeprecationWarning, match="use GraspPlanner"):
        assert grasping.sampler.GraspSampler is GraspPlanner

    K, pose = top_down_camera()
    view = render([Shape("box", (0.48, 0.0), (0.04, 0.05, 0.05))], K, pose)
    planner = AntipodalGraspSampler(max_grasps=1)
    expected = compute_grasp_plan(view.mask(0), view.depth, K, pose, rng=3, planner=planner).grasps
    assert len(expected) == 1
    with pytest.warns(DeprecationWarning, match=r"compute_grasp_plan\(sampler=\.\.\.\) is deprecated; use planner="):
        plan = compute_grasp_plan(view.mask(0), view.depth, K, pose, rng=3, sampler=planner)
    assert [g.to_action().tolist() for g in plan.grasps] == [g.to_action().tolist() for g in expected]
    with pytest.raises(TypeError, match="both planner= and sampler="):
        compute_grasp_plan(view.mask(0), view.depth, K, pose, planner=planner, sampler=planner)

    with pytest.warns(DeprecationWarning, match=r"RGSAgent\(sampler=\.\.\.\) is deprecated; use planner="):
        agent = RGSAgent(object(), sampler=planner)
    assert agent.planner is planner
    with pytest.warns(DeprecationWarning, match="use RGSAgent.planner"):
        assert agent.sampler is planner
    with pytest.raises(TypeError, match="both planner= and sampler="):
        RGSAgent(object(), planner=planner, sampler=planner)
