"""Memory settings for the large temporaries of a large cloud, held while torus_core meshes it.

The stages of a million-point cloud make and drop hundreds of arrays of 10-500 MB. Two
process-wide defaults make the kernel page-fault and zero every one of them again:

* glibc's malloc serves an allocation above its mmap threshold (128 KiB at first, rising with
  use to at most 32 MiB) with fresh pages from the kernel and gives them back at ``free``;
* numpy advises the kernel to back every array of 4 MiB and more with transparent huge pages
  (``MADV_HUGEPAGE``). Where the kernel honours that advice only (``transparent_hugepage`` set
  to ``madvise``, the usual default), a fault in such an array zeroes a whole 2 MiB page and
  may stall in a synchronous compaction first (numpy/numpy#31590); the advice also stays on
  heap memory after the array is freed.

At 10^6 points on the development machine (2 cores, ``madvise``; this code, runs interleaved):
64-67 s with numpy's advice on and the heap kept (31-34 s of it system time); 51-55 s with the
advice off and glibc's default heap (18-20 s); 41-49 s with the advice off and the heap kept
(6-17 s). The peak RSS was 3.0-3.3 GiB in each case. docs/speed.md has the runs.

:func:`large_array_memory` therefore, while held (:class:`torus_core._shared_setting.SharedSetting`):

* raises glibc's M_MMAP_THRESHOLD and M_TRIM_THRESHOLD (``mallopt``), so freed arrays stay in
  the heap and the next ones reuse them; :func:`release_freed` hands the free memory back to
  the kernel (``malloc_trim``) when the pipeline starts a stage for the first time and at
  least :data:`RELEASE_MIN_FREE` is free, so one stage's leftovers do not add to the next
  one's peak;
* turns numpy's huge-page advice off.

When the last user leaves, both thresholds go back to glibc's initial 128 KiB (glibc's dynamic
threshold is not restored: no call does that; later large allocations are mapped, as in a
fresh process), the free memory goes back to the kernel, and numpy's advice to what it was, so
a long-lived process (Blender, a notebook) neither keeps the peak nor changes its behaviour.

The heap part is a no-op where the C library is not glibc (macOS, Windows, musl) and when the
user set malloc's own environment variables (``MALLOC_*_``, ``GLIBC_TUNABLES``); the huge-page
part when numpy has no such switch or the user set ``NUMPY_MADVISE_HUGEPAGE``: their choice
stands. Only the speed depends on any of this, never a result.

Below that size :func:`keep_small_arrays` only moves glibc's own dynamic threshold up, once per
process (see there).
"""
from __future__ import annotations

import ctypes
import os
import sys
from contextlib import nullcontext

from ._shared_setting import SharedSetting

__all__ = ["LARGE_ARRAY_POINTS", "RELEASE_MIN_FREE", "large_array_memory", "release_freed",
           "keep_small_arrays"]

#: From this many points on, :func:`torus_core.mesh_torus` holds :func:`large_array_memory`:
#: its arrays are then tens of MB and more (at 10^5 points the run takes the same time either
#: way).
LARGE_ARRAY_POINTS = 100_000

_M_TRIM_THRESHOLD, _M_MMAP_THRESHOLD = -1, -3  # glibc's <malloc.h>
_GLIBC_INITIAL_THRESHOLD = 128 * 1024
_KEPT = 2 ** 31 - 1  # mallopt takes an int: allocations up to 2 GiB come from the heap
_held = []  # the glibc handle while the heap part holds


class _Mallinfo2(ctypes.Structure):
    _fields_ = [(name, ctypes.c_size_t) for name in (
        "arena", "ordblks", "smblks", "hblks", "hblkhd", "usmblks", "fsmblks", "uordblks",
        "fordblks", "keepcost")]


def _glibc():
    """The process's glibc (ctypes), or None: another C library, or malloc tuned by the user."""
    if not sys.platform.startswith("linux") or "GLIBC_TUNABLES" in os.environ or any(
            name.startswith("MALLOC_") and name.endswith("_") for name in os.environ):
        return None
    try:
        libc = ctypes.CDLL(None)
        libc.gnu_get_libc_version  # noqa: B018 (only glibc has it)
        mallopt, malloc_trim = libc.mallopt, libc.malloc_trim
    except (OSError, AttributeError):
        return None
    mallopt.argtypes, mallopt.restype = [ctypes.c_int, ctypes.c_int], ctypes.c_int
    malloc_trim.argtypes, malloc_trim.restype = [ctypes.c_size_t], ctypes.c_int
    if hasattr(libc, "mallinfo2"):  # glibc >= 2.33
        libc.mallinfo2.argtypes, libc.mallinfo2.restype = [], _Mallinfo2
    return libc


def _hugepage_switch():
    """numpy's ``_set_madvise_hugepage(bool) -> previous``, or None (absent, or the user's
    ``NUMPY_MADVISE_HUGEPAGE`` stands)."""
    if "NUMPY_MADVISE_HUGEPAGE" in os.environ:
        return None
    try:
        from numpy._core import multiarray  # numpy >= 1.26 (numpy.core warns on numpy 2)
    except ImportError:
        return None
    return getattr(multiarray, "_set_madvise_hugepage", None)


def _start():
    """Both parts of the setting; returns their undo, or None when neither applies."""
    undo = []
    switch = _hugepage_switch()
    if switch is not None:
        before = bool(switch(False))
        undo.append(lambda: switch(before))
    libc = _glibc()
    if libc is not None:
        def restore_heap():
            _held.clear()
            libc.mallopt(_M_MMAP_THRESHOLD, _GLIBC_INITIAL_THRESHOLD)
            libc.mallopt(_M_TRIM_THRESHOLD, _GLIBC_INITIAL_THRESHOLD)
            libc.malloc_trim(0)

        if libc.mallopt(_M_MMAP_THRESHOLD, _KEPT) and libc.mallopt(_M_TRIM_THRESHOLD, _KEPT):
            _held.append(libc)
        undo.append(restore_heap)  # also after a refusal: the first value may have been set
    if not undo:
        return None
    return lambda: [u() for u in undo[::-1]]


_setting = SharedSetting(_start)


#: :func:`release_freed` hands the heap's free memory back only from this much on. A stage of
#: a 10^6-point cloud leaves gigabytes free, and never releasing them raised the peak from 3.0
#: to 3.8 GiB; at 10^5 points the stages leave 3-260 MiB, which the next stages' arrays
#: reuse, and releasing them made the run fault those pages in again: 205,000 page faults
#: instead of 108,000 (docs/speed.md).
RELEASE_MIN_FREE = 512 * 2 ** 20


def _free_heap_bytes(libc):
    """Bytes in glibc's free heap chunks (``mallinfo2().fordblks``, glibc >= 2.33), or None;
    ``libc`` from :func:`_glibc` (which declares ``mallinfo2``)."""
    return libc.mallinfo2().fordblks if hasattr(libc, "mallinfo2") else None


def release_freed():
    """While :func:`large_array_memory` holds: hand the memory freed so far back to the kernel
    (``malloc_trim``) when the heap holds at least :data:`RELEASE_MIN_FREE` of it free (or
    glibc cannot say how much); else nothing. At every stage start rather than at each
    stage's first, the harmonic rounds would fault their memory in again each round; never
    releasing, the peak at 10^6 points rose from 3.0 to 3.8 GiB (docs/speed.md)."""
    for libc in list(_held):
        free = _free_heap_bytes(libc)
        if free is None or free >= RELEASE_MIN_FREE:
            libc.malloc_trim(0)


def large_array_memory(active=True):
    """Context manager: freed large arrays stay in the heap for the next ones, and numpy does
    not ask for huge pages, inside (see the module docstring); ``active`` False: nothing
    changes."""
    return _setting() if active else nullcontext()


#: :func:`keep_small_arrays` raises glibc's dynamic mmap threshold to this (glibc's own ceiling
#: is 32 MiB on 64-bit systems; a chunk must stay below it to move the threshold).
_DYNAMIC_THRESHOLD = 16 * 2 ** 20
_raised = []


def keep_small_arrays():
    """Let glibc serve the arrays of a small cloud (up to 16 MiB each) from its heap.

    A fresh process maps every allocation above glibc's initial mmap threshold (128 KiB) to
    fresh pages and unmaps it at ``free``: at 2,000 points a first mesh page-faulted about
    9,500 times (its resident set grew by 26-29 MB), while its numpy arrays peak at 12-16 MB.
    glibc raises the threshold by itself to the size of a mapped chunk that is freed (its
    *dynamic* threshold, up to 32 MiB), and its trim threshold to twice that. This frees one
    unused 16 MiB chunk (mapped, never touched: a few microseconds), once per process, so
    that glibc does so at the start rather than after the run. It is the heuristic glibc
    applies whenever any program frees such a chunk, and nothing is switched off (unlike
    ``mallopt``, which ends the dynamic threshold for the rest of the process,
    :func:`large_array_memory`). The free heap kept afterwards is at most glibc's trim
    threshold (32 MiB). A no-op outside glibc, when the user tuned malloc (:func:`_glibc`),
    and after ``mallopt`` fixed the threshold.
    """
    if _raised:
        return
    _raised.append(True)
    libc = _glibc()
    if libc is None:
        return
    libc.malloc.argtypes, libc.malloc.restype = [ctypes.c_size_t], ctypes.c_void_p
    libc.free.argtypes, libc.free.restype = [ctypes.c_void_p], None
    chunk = libc.malloc(_DYNAMIC_THRESHOLD)
    if chunk:
        libc.free(chunk)
