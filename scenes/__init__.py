"""Level 1-3 scenes: object selection, placement, attributes and the referring-query ladder."""

from scenes.attributes import assign_attributes
from scenes.ladder import AmbiguousTargetError, minimal_query_attributes, query_ladder
from scenes.sampling import LEVELS, SceneSamplingError, sample_scene
from scenes.scene import Query, Scene, SceneObject
from scenes.selection import choose_instances

__all__ = [
    "LEVELS",
    "AmbiguousTargetError",
    "Query",
    "Scene",
    "SceneObject",
    "SceneSamplingError",
    "assign_attributes",
    "choose_instances",
    "minimal_query_attributes",
    "query_ladder",
    "sample_scene",
]
