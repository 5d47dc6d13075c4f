"""A process that keeps its freed memory reuses it without page faults."""

from __future__ import annotations

import subprocess
import sys

import pytest

# Run in a fresh interpreter: the thresholds are process-wide and stay set.
_SCRIPT = """
import resource, sys
import numpy as np
from learners.training.allocator import retain_freed_memory
if sys.argv[1] == "retain":
    assert retain_freed_memory()
def faults():
    return resource.getrusage(resource.RUSAGE_SELF).ru_minflt
def step():  # a step's tensors: several blocks of a few MB, all freed at its end
    blocks = [np.ones(300_000) for _ in range(8)]
    del blocks
for _ in range(3):  # warm up, as a training loop's first steps do
    step()
start = faults()
for _ in range(20):
    step()
print(faults() - start)
"""


def _faults(mode: str) -> int:
    out = subprocess.run(
        [sys.executable, "-c", _SCRIPT, mode], capture_output=True, text=True, check=True
    )
    return int(out.stdout.strip())


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="glibc's mallopt")
def test_freed_blocks_are_reused_without_page_faults():
    # 20 steps of 8 × 2.4 MB: ~12,000 pages of first touches if each block came fresh
    assert _faults("retain") < 500
    assert _faults("default") > 5_000
