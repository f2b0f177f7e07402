"""A process-wide setting held while torus_core computes, shared by nested and concurrent users.

OpenBLAS's thread count (:mod:`torus_core._blas`) and the memory settings
(:mod:`torus_core._memory`) belong to the process, not to one call: when two calls overlap (a
call nested in another, or two threads), the first to enter makes the setting and the last to
leave undoes it, so no call sees it undone under its feet.
"""
from __future__ import annotations

import threading
from contextlib import contextmanager

__all__ = ["SharedSetting"]


class SharedSetting:
    """``with setting(): ...`` holds the setting inside.

    ``start()`` makes the setting and returns a callable that undoes it, or None when there
    is nothing to undo (the setting is not available here: a no-op).
    """

    def __init__(self, start):
        self._start = start
        self._lock = threading.Lock()
        self._undo = None
        #: calls inside the setting now
        self.users = 0

    @contextmanager
    def __call__(self):
        with self._lock:
            if self.users == 0:
                self._undo = self._start()
            self.users += 1
        try:
            yield
        finally:
            with self._lock:
                self.users -= 1
                if self.users == 0 and self._undo is not None:
                    undo, self._undo = self._undo, None
                    undo()
