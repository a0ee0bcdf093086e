"""hifics-sim: a MuJoCo benchmark for referring grasp synthesis (HiFi-CS protocol, automatic SA/GA).

Importing the package selects a headless OpenGL backend (``MUJOCO_GL=egl`` unless already set)
and registers the Gymnasium environment ``HiFiCS-Grasp-v0``. It never imports torch.
"""

from assets import _gl  # noqa: F401  (sets MUJOCO_GL; must precede any mujoco import)

__version__ = "0.1.0"

from gymnasium.envs.registration import register as _register  # noqa: E402

ENV_ID = "HiFiCS-Grasp-v0"
_register(id=ENV_ID, entry_point="hifics_sim.env:HiFiCSGraspEnv")
