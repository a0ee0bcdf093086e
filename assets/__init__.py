"""Simulator assets: the Panda model files and the graspable object catalog."""

import os

# Headless rendering needs the GL backend chosen before mujoco is first imported.
os.environ.setdefault("MUJOCO_GL", "egl")

from assets.catalog import add_object_body, catalog, catalog_version, check_splits, get_asset  # noqa: E402
from assets.object_asset import CATEGORIES, SPLITS, ObjectAsset, VisualPart  # noqa: E402
from assets.panda import PandaAssetsError, panda_dir  # noqa: E402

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
