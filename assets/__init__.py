"""Simulator assets: the Panda model files and the graspable object catalog."""

from assets.catalog import add_object_body, catalog, get_asset
from assets.object_asset import CATEGORIES, ObjectAsset, VisualPart
from assets.panda import PandaAssetsError, panda_dir

__all__ = [
    "CATEGORIES",
    "ObjectAsset",
    "PandaAssetsError",
    "VisualPart",
    "add_object_body",
    "catalog",
    "get_asset",
    "panda_dir",
]
