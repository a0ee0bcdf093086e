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
