"""OpenBLAS's worker threads held at one while torus_core computes.

Our array work is many small or batched products and solves: per-point 6 x 6 quadric fits,
2 x 2 metrics, neighbourhood covariances. numpy's batched linear algebra calls LAPACK once
per small matrix, and OpenBLAS hands each call to its thread pool. On a machine whose other
core is busy (another process, Blender's own threads, or our own second thread), every one of
those hand-overs waits for a core: a batched solve of 2,000 6 x 6 systems took 9-220 ms
instead of 0.6-1.5 ms with one OpenBLAS thread (numpy 1.26's OpenBLAS 0.3.23, 2 cores, load
average 3). torus_core uses both cores explicitly where it pays (row chunks, the worker of
the cells path, PARDISO's own MKL threads, which this leaves alone), so OpenBLAS's threads
only ever compete with it.

:func:`one_openblas_thread` sets every loaded OpenBLAS (numpy's and scipy's) to one thread
for the duration of a call and restores the previous count afterwards. It needs
``threadpoolctl`` and is a no-op without it (then only the speed differs). Nested and
concurrent uses share one setting (:class:`torus_core._shared_setting.SharedSetting`): the
first to enter saves and limits, the last to leave restores. The limit holds for every thread
(our workers included); OpenBLAS 0.3.23 ignores a new count set from another thread than the
one that set it last, so a call from a thread other than the main one may run unlimited (only
slower).
"""
from __future__ import annotations

import functools

from ._shared_setting import SharedSetting

__all__ = ["one_openblas_thread", "with_one_openblas_thread"]


def _start_limit():
    """Limit the loaded OpenBLAS libraries to one thread; returns the undo, or None."""
    try:
        from threadpoolctl import ThreadpoolController
    except ImportError:
        return None
    # a new controller each time: it lists the libraries loaded by now (0.5 ms)
    openblas = ThreadpoolController().select(internal_api="openblas")
    return openblas.limit(limits=1).restore_original_limits if openblas.lib_controllers else None


#: Context manager: OpenBLAS at one thread inside (see the module docstring).
one_openblas_thread = SharedSetting(_start_limit)


def with_one_openblas_thread(fn):
    """Decorator: ``fn`` runs inside :func:`one_openblas_thread`."""
    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        with one_openblas_thread():
            return fn(*args, **kwargs)
    return wrapper
