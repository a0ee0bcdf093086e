"""hifics-sim: a MuJoCo benchmark for referring grasp synthesis (HiFi-CS protocol, automatic SA/GA).

Importing the package selects a headless OpenGL backend (``MUJOCO_GL=egl`` unless already set)
and registers the Gymnasium environment ``HiFiCS-Grasp-v0``. It never imports torch.

What users program against is importable from here (each name loads its module on first use, so
``import hifics_sim`` stays light)::

    from hifics_sim import HiFiCSGraspEnv, RGSAgent, load_grounder, register_grounder, run_episode
    from hifics_sim import run_benchmark, BenchConfig, Execution, EpisodeRecord, read_results
"""

from importlib import import_module as _import_module

from assets import _gl  # noqa: F401  (sets MUJOCO_GL; must precede any mujoco import)

__version__ = "0.1.0"

from gymnasium.envs.registration import register as _register  # noqa: E402

ENV_ID = "HiFiCS-Grasp-v0"
_register(id=ENV_ID, entry_point="hifics_sim.env:HiFiCSGraspEnv")

# The front door: name -> the module that defines it.
_EXPORTS = {
    "HiFiCSGraspEnv": "hifics_sim.env",
    "RGSAgent": "hifics_sim.agent",
    "run_episode": "hifics_sim.rollout",
    "Rollout": "hifics_sim.rollout",
    "load_grounder": "grounding.registry",
    "register_grounder": "grounding.registry",
    "available_grounders": "grounding.registry",
    "run_benchmark": "hifics_sim.bench.runner",
    "Execution": "hifics_sim.bench.runner",
    "BenchConfig": "hifics_sim.bench.plan",
    "EpisodeRecord": "hifics_sim.bench.record",
    "read_results": "hifics_sim.bench.results",
    "compare_runs": "hifics_sim.bench.compare",
}
__all__ = ["ENV_ID", "__version__", *_EXPORTS]


def __getattr__(name: str):
    if name in _EXPORTS:
        value = getattr(_import_module(_EXPORTS[name]), name)
        globals()[name] = value  # looked up once
        return value
    raise AttributeError(f"module 'hifics_sim' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted({*globals(), *_EXPORTS})
