"""Physics tests render headless: pin EGL unless the caller chose a GL backend."""

import os

os.environ.setdefault("MUJOCO_GL", "egl")


def pytest_configure(config):
    config.addinivalue_line("markers", "slow: long physics runs (deselect with -m 'not slow')")
