"""Work on both cores: per-vertex work in row chunks, items shared with a worker thread,
and a call run ahead on one.

The (n, m, D) neighbour arrays of a million-point cloud are gigabytes; processed a chunk of rows
at a time they stay in cache-sized pieces, and numpy releases the GIL inside the heavy kernels,
so two threads on disjoint chunks use both cores. The cells path keeps one worker thread for a
whole attempt (:func:`shared_map`, :class:`Later`).
"""
from __future__ import annotations

import os
import threading
from concurrent.futures import ThreadPoolExecutor

__all__ = ["CHUNK_ROWS", "for_row_chunks", "shared_map", "Later"]

#: Rows per chunk.
CHUNK_ROWS = 16384


def for_row_chunks(fn, n, rows=CHUNK_ROWS):
    """Call ``fn(slice)`` for consecutive row slices covering range(n), on up to two threads.

    ``fn`` must only write its own rows of preallocated outputs.
    """
    slices = [slice(i, min(i + rows, n)) for i in range(0, n, rows)]
    workers = min(2, os.cpu_count() or 1, len(slices))
    if workers <= 1:
        for s in slices:
            fn(s)
        return
    with ThreadPoolExecutor(workers) as pool:
        for _ in pool.map(fn, slices):  # re-raises the first exception
            pass


def shared_map(fn, items, executor=None):
    """``[fn(x) for x in items]``, with the items shared between this thread and the
    ``executor``'s (one worker; None: this thread alone). Each thread takes the next item
    when it is done with one, so a worker still busy with earlier work takes fewer (or none:
    then its share is cancelled, never waited for). numpy and scipy's Dijkstra release the
    GIL in their kernels, so the two threads overlap. The results are in the items' order,
    whoever computed them."""
    if executor is None or len(items) < 2:
        return [fn(x) for x in items]
    out = [None] * len(items)
    todo = iter(range(len(items)))
    lock = threading.Lock()
    stop = threading.Event()  # this thread failed (or Ctrl-C): the worker takes no more

    def drain():
        while not stop.is_set():
            with lock:
                i = next(todo, None)
            if i is None:
                return
            out[i] = fn(items[i])

    other = executor.submit(drain)
    try:
        drain()
    except BaseException:
        stop.set()
        other.cancel()
        raise
    if not other.cancel():  # it started: let it finish the item it holds (re-raises)
        other.result()
    return out


class Later:
    """``fn(*args)`` on the executor's thread from now on, or, without an executor, on the
    first :meth:`result` call (then in this thread); :attr:`computed` says whether it ran or
    runs."""

    def __init__(self, executor, fn, *args):
        self._fn, self._args = fn, args
        self._future = None if executor is None else executor.submit(fn, *args)
        self._value = None

    @property
    def computed(self) -> bool:
        return self._future is not None or self._value is not None

    def result(self):
        if self._future is not None:
            return self._future.result()
        if self._value is None:
            self._value = self._fn(*self._args)
        return self._value
