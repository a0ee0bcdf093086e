"""Visual grounding: the ``Grounder`` contract (``grounding.base``) and registry (``grounding.registry``),
the oracle, HiFi-CS and metrics.

Training code lives in ``grounding.training``, which nothing here imports.

``import grounding`` stays light (numpy only); the torch-based names (``HiFiCS``, ``HiFiCSGrounder``,
``HiFiCSConfig``) import ``grounding.hifics`` on first access.
"""

from grounding.base import BaseGrounder, Grounder, PredictAdapter, uses_ground_truth
from grounding.dataset import GroundingDataset, GroundingRecord, read_split, write_split
from grounding.metrics import GroundingScores, mask_iou, mean_iou, precision_at, summarize
from grounding.oracle import OracleGrounder
from grounding.registry import available_grounders, load_grounder, register_grounder

_LAZY = {"HiFiCS", "HiFiCSConfig", "HiFiCSGrounder"}

__all__ = [
    "BaseGrounder",
    "Grounder",
    "GroundingDataset",
    "GroundingRecord",
    "GroundingScores",
    "HiFiCS",
    "HiFiCSConfig",
    "HiFiCSGrounder",
    "OracleGrounder",
    "PredictAdapter",
    "available_grounders",
    "load_grounder",
    "mask_iou",
    "mean_iou",
    "precision_at",
    "read_split",
    "register_grounder",
    "summarize",
    "uses_ground_truth",
    "write_split",
]


def __getattr__(name: str):
    if name in _LAZY:
        from grounding import hifics

        return getattr(hifics, name)
    raise AttributeError(f"module 'grounding' has no attribute {name!r}")
