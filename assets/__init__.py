"""Simulator assets: the Panda model files and the graspable object catalog."""

# Headless rendering needs the GL backend chosen before mujoco is first imported.
from assets import _gl  # noqa: F401  (must precede the catalog's mujoco import)
from assets.catalog import add_object_body, catalog, catalog_version, check_splits, get_asset
from assets.object_asset import CATEGORIES, SPLITS, ObjectAsset, VisualPart
from assets.panda import PandaAssetsError, panda_dir

__all__ = [
    "CATEGORIES",
    "ObjectAsset",
    "PandaAssetsError",
    "SPLITS",
    "VisualPart",
    "add_object_body",
    "catalog",
    "catalog_version",
    "check_splits",
    "get_asset",
    "panda_dir",
]
