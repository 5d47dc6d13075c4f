"""Spawned children that ignore Ctrl-C from their first instruction, not from their first second.

A Ctrl-C in a terminal sends SIGINT to the whole process group: to the trainer and to
every worker process it spawned. The parent alone decides what an interrupt does (it
stops its workers after their update and checkpoints), so its children ignore SIGINT.
But a child started with the ``spawn`` method is a fresh interpreter: until it has
imported torch and unpickled its arguments (1–3 s on these 2 cores) SIGINT still has
Python's default handler, and a Ctrl-C in that window kills it (exit code −2), which the
trainer then counts as a worker death.

``interrupts_blocked_for_children`` blocks SIGINT in the calling thread while children
are started: the blocked mask is inherited through ``fork`` and ``exec``, so a child
starts with SIGINT blocked, and one sent meanwhile waits, pending. The child's
``ignore_interrupts`` then ignores SIGINT and unblocks it, which discards the pending
one. multiprocessing's resource tracker is started first: starting it unblocks SIGINT
in the thread that starts it, which would undo the block for the first child of a
fresh process.

The parent loses no interrupt: one sent to it while its thread blocks SIGINT is taken
by another of its threads or waits until the block ends, and Python runs its handler in
the main thread either way. It can be delayed: ``Process.start`` writes the pickled
process to the child's pipe, and a payload over the pipe's 64 KiB (a spec with many
agents) waits until the child has imported torch to read it; two Ctrl-Cs in that time
count as one.
"""

from __future__ import annotations

import signal
from collections.abc import Iterator
from contextlib import contextmanager
from multiprocessing import resource_tracker

__all__ = ["ignore_interrupts", "interrupts_blocked_for_children"]


@contextmanager
def interrupts_blocked_for_children() -> Iterator[None]:
    """Block SIGINT in this thread inside the block; children started here inherit it."""
    resource_tracker.ensure_running()  # not inside the block: starting it unblocks SIGINT
    previous = signal.pthread_sigmask(signal.SIG_BLOCK, ())  # the mask as it is
    try:  # an interrupt raised while SIGINT is being blocked still restores the mask
        signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, previous)


def ignore_interrupts() -> None:
    """In a child: ignore SIGINT, dropping one that came while it started, then unblock it."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})
