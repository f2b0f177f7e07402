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
for the duration of a call and restores the previous count afterwards. On Linux it finds them
in ``/proc/self/maps`` and calls their ``openblas_set_num_threads`` itself: under 1 ms per
call, where threadpoolctl's import and first scan of all loaded libraries took 6-10 ms in a
fresh process (every CLI run), 5-7 % of meshing 2,000 points. Elsewhere, and for an OpenBLAS
built on OpenMP (whose count is per thread), ``threadpoolctl`` does it; without it that case
is a no-op (then only the speed differs). Nested and concurrent uses share one setting
(:class:`torus_core._shared_setting.SharedSetting`): the first to enter saves and limits, the
last to leave restores. The limit holds for every thread (our workers included); OpenBLAS
0.3.23 ignores a new count set from another thread than the one that set it last, so a call
from a thread other than the main one may run unlimited (only slower).
"""
from __future__ import annotations

import ctypes
import functools
import itertools
import os
import sys

from ._shared_setting import SharedSetting

__all__ = ["one_openblas_thread", "with_one_openblas_thread"]

#: File names of OpenBLAS builds (numpy's and scipy's wheels, distributions' packages), and
#: the affixes of their symbols (``scipy_openblas_set_num_threads64_``, ...), as threadpoolctl
#: lists them
_OPENBLAS_FILES = ("libopenblas", "libscipy_openblas")
_SYMBOL_AFFIXES = tuple(itertools.product(("", "scipy_"), ("", "64_", "_64")))
_OPENMP_LAYER = 2  # openblas_get_parallel(): 0 sequential, 1 pthreads, 2 OpenMP


class _Unhandled(Exception):
    """The direct route cannot set every loaded OpenBLAS: threadpoolctl decides."""


def _loaded_openblas_paths():
    """Paths of the OpenBLAS libraries mapped into this process (Linux), in a fixed order."""
    with open("/proc/self/maps", "rb") as f:
        maps = f.read()
    paths = set()
    for line in maps.split(b"\n"):
        if b"openblas" not in line:  # a cheap filter first: Blender maps thousands of lines
            continue
        fields = line.decode("utf-8", "replace").split(maxsplit=5)  # ... inode [path]
        path = fields[5].strip() if len(fields) == 6 else ""
        if path.startswith("/") and os.path.basename(path).startswith(_OPENBLAS_FILES):
            paths.add(path)
    return sorted(paths)


@functools.lru_cache(maxsize=None)  # a mapped library stays mapped: look it up once
def _thread_count_functions(path):
    """(get, set) of the OpenBLAS at ``path``, or None when it runs sequentially."""
    lib = ctypes.CDLL(path)  # already mapped: this only finds the handle
    for prefix, suffix in _SYMBOL_AFFIXES:
        get = getattr(lib, f"{prefix}openblas_get_num_threads{suffix}", None)
        if get is None:
            continue
        parallel = getattr(lib, f"{prefix}openblas_get_parallel{suffix}", None)
        layer = parallel() if parallel is not None else 1
        if layer == 0:
            return None
        if layer == _OPENMP_LAYER:
            raise _Unhandled(path)
        put = getattr(lib, f"{prefix}openblas_set_num_threads{suffix}")
        get.restype, put.argtypes = ctypes.c_int, [ctypes.c_int]
        return get, put
    raise _Unhandled(path)  # an OpenBLAS without the usual entry points


def _limit_directly():
    """Limit the loaded OpenBLAS libraries to one thread by their own functions; the undo,
    or None when none is loaded. Raises _Unhandled (or OSError) where threadpoolctl decides."""
    if not sys.platform.startswith("linux"):
        raise _Unhandled(sys.platform)
    controls = [c for c in map(_thread_count_functions, _loaded_openblas_paths()) if c]
    before = [get() for get, _ in controls]
    for _, put in controls:
        put(1)
    if not controls:
        return None
    return lambda: [put(n) for (_, put), n in zip(controls, before)]


def _limit_with_threadpoolctl():
    """The same by threadpoolctl; the undo, or None (no threadpoolctl, or no OpenBLAS)."""
    try:
        from threadpoolctl import ThreadpoolController
    except ImportError:
        return None
    # a new controller each time: it lists the libraries loaded by now (0.5 ms)
    openblas = ThreadpoolController().select(internal_api="openblas")
    return openblas.limit(limits=1).restore_original_limits if openblas.lib_controllers else None


def _start_limit():
    """Limit the loaded OpenBLAS libraries to one thread; returns the undo, or None."""
    try:
        return _limit_directly()
    except (_Unhandled, OSError, AttributeError):
        return _limit_with_threadpoolctl()


#: Context manager: OpenBLAS at one thread inside (see the module docstring).
one_openblas_thread = SharedSetting(_start_limit)


def with_one_openblas_thread(fn):
    """Decorator: ``fn`` runs inside :func:`one_openblas_thread`."""
    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        with one_openblas_thread():
            return fn(*args, **kwargs)
    return wrapper
