"""Per-vertex work in row chunks: bounded temporaries, and both cores.

The (n, m, D) neighbour arrays of a million-point cloud are gigabytes; processed a chunk of rows
at a time they stay in cache-sized pieces, and numpy releases the GIL inside the heavy kernels,
so two threads on disjoint chunks use both cores.
"""
from __future__ import annotations

import os
from concurrent.futures import ThreadPoolExecutor

__all__ = ["CHUNK_ROWS", "for_row_chunks"]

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
