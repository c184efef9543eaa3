"""Worker processes that end with the process that started them (the build's pool, the
service's sampling pool): Linux's parent-death signal, and elsewhere (or should it be
missed) a thread that watches the parent's process id. A parent killed with -9 otherwise
leaves its workers computing for minutes. The bottom layer: the standard library only."""

from __future__ import annotations

import os
import threading
import time


def die_with_parent(parent: int) -> None:
    """Call in a worker process: end it (exit status 1) when process ``parent`` ends."""
    import signal
    import sys

    if sys.platform.startswith("linux"):
        try:
            import ctypes

            libc = ctypes.CDLL(None, use_errno=True)
            libc.prctl(1, signal.SIGKILL, 0, 0, 0)  # PR_SET_PDEATHSIG
        except (OSError, AttributeError):
            pass

    def watch() -> None:
        while os.getppid() == parent:
            time.sleep(1.0)
        os._exit(1)

    if os.getppid() != parent:  # the parent died before the signal was set
        os._exit(1)
    threading.Thread(target=watch, name="graspdb-parent-watch", daemon=True).start()
