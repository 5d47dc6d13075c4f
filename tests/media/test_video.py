"""Rollout videos decode as H.264 with the frame count the writer reported."""

import imageio.v2 as imageio
import pytest

import mjnav
from mjnav.media.video import record_rollout


@pytest.mark.parametrize("backend", ["grid", "mujoco"])
def test_video_decodes_with_expected_frames(backend, tmp_path):
    env = mjnav.parallel_env(backend, size=9, comm_bits=4, max_steps=6)
    path = tmp_path / f"{backend}.mp4"
    frames = record_rollout(env, path, steps=6, seed=0, frames_per_move=3)
    env.close()
    if backend == "grid":
        assert frames == 3 * 7  # the reset frame and 6 steps, each held 3 frames
    else:
        assert frames > 7  # several frames per move, from intermediate physics states
    reader = imageio.get_reader(str(path))
    meta = reader.get_meta_data()
    decoded = sum(1 for _ in reader)
    reader.close()
    assert decoded == frames
    assert meta["codec"] == "h264"
    assert meta["size"][0] % 2 == 0 and meta["size"][1] % 2 == 0
