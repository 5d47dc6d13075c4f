"""Headless rendering: EGL and OSMesa each render a frame (in a child process each)."""

import ctypes.util
import os
import subprocess
import sys

import pytest

from mjnav.physics import gl


@pytest.mark.parametrize("backend", ["egl", "osmesa"])
def test_backend_renders(backend):
    if backend == "osmesa" and ctypes.util.find_library("OSMesa") is None:
        pytest.skip("libOSMesa is not installed (apt-get install -y libosmesa6; .ci/run does)")
    result = gl.probe(backend, frames=5)
    assert result.ok, f"{backend} does not render: {result.error}"
    assert result.ms_per_frame is not None and result.ms_per_frame > 0


def test_select_honours_mujoco_gl_and_grid_never_imports_mujoco():
    code = (
        "import sys, mjnav; mjnav.parallel_env('grid').reset(seed=0); "
        "assert 'mujoco' not in sys.modules; "
        "from mjnav.physics import gl; print(gl.select())"
    )
    env = {**os.environ, "MUJOCO_GL": "osmesa"}
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "osmesa"


def test_select_picks_a_working_backend_when_unset():
    code = "from mjnav.physics import mj; print(mj.GL_BACKEND)"
    env = {k: v for k, v in os.environ.items() if k not in ("MUJOCO_GL", "PYOPENGL_PLATFORM")}
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() in gl.CANDIDATES


def test_env_closes_cleanly_at_exit():
    code = (
        "import mjnav; e = mjnav.parallel_env('mujoco', size=7, n_agents=1); "
        "e.reset(seed=0); e.step({'robot_0': 0}); e.render_mode = 'rgb_array'; e.render(); e.close()"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    assert "Error" not in out.stderr and "Exception" not in out.stderr, out.stderr
