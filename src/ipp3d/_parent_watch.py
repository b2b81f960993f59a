"""Pool workers that exit when the process that started them dies.

``ProcessPoolExecutor`` workers block on their task queue; if the parent is killed
(``SIGKILL``, out of memory) they are re-parented and wait forever, holding a core and
the memory of a loaded world each. :func:`exit_with_parent`, called from a pool
initializer, starts a daemon thread that ends the worker once its parent is gone.
"""

from __future__ import annotations

import os
import threading
import time

PARENT_POLL_S = 1.0
"""Seconds between checks of the parent process."""

_EXIT_CODE = 70
"""Exit status of a worker whose parent died (``EX_SOFTWARE``)."""


def exit_with_parent(poll_s: float = PARENT_POLL_S) -> None:
    """End this process (without cleanup) as soon as its parent process has exited."""
    parent = os.getppid()

    def watch() -> None:
        while True:
            time.sleep(poll_s)
            if os.getppid() != parent:
                os._exit(_EXIT_CODE)

    threading.Thread(target=watch, name="ipp3d-parent-watch", daemon=True).start()
