"""Worker processes that do not outlive their parent: a study's or a calibration's pool."""

from __future__ import annotations

import os
import signal
import sys
import time


def worker_start(parent: int) -> None:
    """A process pool's initializer (``initargs=(os.getpid(),)``): Ctrl-C is the parent's to
    handle, and the worker ends when the parent does, however it ends (a kill -9 runs none of
    the parent's clean-up, and a worker mid-trial would otherwise run on for minutes, then wait
    for work forever, holding the resource tracker open too)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    end_with_parent(parent)


#: prctl's option that signals a process when its parent ends (linux/prctl.h).
_PR_SET_PDEATHSIG = 1
#: How often a worker without prctl checks that its parent is alive [s].
_PARENT_POLL_S = 1.0


def end_with_parent(parent: int) -> None:
    """Ends this process when ``parent`` ends: on Linux the kernel sends SIGKILL (prctl
    PR_SET_PDEATHSIG); elsewhere a daemon thread polls the parent's id. Either way a parent that
    is already gone (it died while this process started) ends it at once."""
    armed = False
    if sys.platform.startswith("linux"):
        import ctypes

        try:
            libc = ctypes.CDLL(None, use_errno=True)
            armed = libc.prctl(_PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0) == 0
        except (OSError, AttributeError):
            armed = False
    if os.getppid() != parent:
        os._exit(1)
    if not armed:
        import threading

        def watch() -> None:
            while os.getppid() == parent:
                time.sleep(_PARENT_POLL_S)
            os._exit(1)

        threading.Thread(target=watch, name="parent-watch", daemon=True).start()
