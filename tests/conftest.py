"""Tests render headless: pin EGL unless the caller chose a GL backend (before any test
module imports MuJoCo)."""

import os

os.environ.setdefault("MUJOCO_GL", "egl")
