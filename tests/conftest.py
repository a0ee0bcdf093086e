"""Headless rendering for every test: select EGL before any test module imports mujoco."""

import hifics_sim  # noqa: F401
