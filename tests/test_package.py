"""Importing the package stays light and headless."""

import subprocess
import sys


def run_python(code: str) -> str:
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.strip()


def test_import_hifics_sim_does_not_load_torch_or_open_clip():
    code = (
        "import sys, hifics_sim, gymnasium as gym; env = gym.make('HiFiCS-Grasp-v0', image_size=(64, 48));"
        "print(any(m in sys.modules for m in ('torch', 'open_clip')))"
    )
    assert run_python(code) == "False"


def test_import_selects_egl_unless_the_user_chose():
    assert run_python("import hifics_sim, os; print(os.environ['MUJOCO_GL'])") == "egl"
    code = "import os; os.environ['MUJOCO_GL'] = 'osmesa'; import hifics_sim; print(os.environ['MUJOCO_GL'])"
    assert run_python(code) == "osmesa"


def test_torch_grounder_after_the_renderer_does_not_crash():
    # Regression: triton's LLVM loaded after Mesa llvmpipe's segfaulted the process.
    code = (
        "import hifics_sim, numpy as np; from hifics_sim.env import HiFiCSGraspEnv;"
        "env = HiFiCSGraspEnv(level=1, image_size=(64, 48)); obs, info = env.reset(seed=0);"
        "import open_clip, torch; print(torch.ones(2).sum().item())"
    )
    assert run_python(code) == "2.0"
