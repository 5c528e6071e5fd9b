"""Worker processes that do not outlive the process that started them.

A process pool's workers wait for jobs on a pipe; when their parent is killed with SIGKILL
(no clean-up runs), idle workers may wait forever. :func:`die_with_parent`, given as the
pool's ``initializer``, makes each worker exit as soon as its parent is gone, whatever
signal ended it::

    ProcessPoolExecutor(n, initializer=die_with_parent, initargs=(os.getpid(),))
"""

import ctypes
import ctypes.util
import os
import signal
import sys
import threading

__all__ = ["die_with_parent", "init_worker"]

_PR_SET_PDEATHSIG = 1  # prctl(2) option: signal this process when its parent thread exits


def die_with_parent(parent_pid: int, poll: float = 0.5) -> None:
    """Make this (worker) process exit when process ``parent_pid`` is no longer its parent.

    On Linux the kernel delivers SIGKILL at the parent's death (``prctl(PR_SET_PDEATHSIG)``);
    everywhere, a daemon thread also checks every ``poll`` seconds that the parent is alive
    (a worker re-parented to init or a sub-reaper has lost it) and exits the process if not.
    """
    if sys.platform.startswith("linux"):
        try:
            libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True)
            libc.prctl(_PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0)
        except (OSError, AttributeError):
            pass  # no prctl here: the watch below still ends the worker
    if os.getppid() != parent_pid:  # the parent died before the line above took effect
        os._exit(1)

    def watch() -> None:
        while os.getppid() == parent_pid:
            threading.Event().wait(poll)
        os._exit(1)

    threading.Thread(target=watch, name="die-with-parent", daemon=True).start()


def init_worker(parent_pid: int) -> None:
    """The ``initializer`` of the toolkit's process pools: :func:`die_with_parent`, and one
    BLAS thread per worker (a pool of n workers on n cores with BLAS's own threads on top
    oversubscribes them; docs/sweeps.md has a sweep's speed-up with and without this)."""
    from threadpoolctl import threadpool_limits

    threadpool_limits(1)
    die_with_parent(parent_pid)
