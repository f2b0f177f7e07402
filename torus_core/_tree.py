"""Path reductions on rooted trees by pointer jumping (no Python loop over nodes)."""
from __future__ import annotations

import numpy as np

__all__ = ["path_to_root_reduce", "pointer_jump"]


def path_to_root_reduce(parent, value, op="sum"):
    """Reduce ``value`` along the path from every node up to its tree root.

    Parameters
    ----------
    parent : (n,) int array, parent of each node; roots have ``parent[x] == x``
    value : (n, ...) array; ``value[x]`` belongs to the tree edge x -> parent[x]
    op : "sum" (float/int values) or "xor" (bool/int bit masks)

    Returns
    -------
    (n, ...) array, the reduction over the edges from x to its root (0 at roots).
    O(n log depth) vectorised work.
    """
    anc = np.asarray(parent, dtype=np.int64).copy()
    acc = np.array(value, copy=True)
    acc[anc == np.arange(len(anc))] = 0
    combine = np.add if op == "sum" else np.bitwise_xor
    while True:
        nxt = anc[anc]
        if np.array_equal(nxt, anc):
            return acc
        acc = combine(acc, np.take(acc, anc, axis=0))
        anc = nxt


def pointer_jump(pointer):
    """The fixpoint every node reaches by following ``pointer`` (n,) int64 (a forest whose roots
    point to themselves): its root. O(n log depth) vectorised work."""
    jump = np.asarray(pointer, dtype=np.int64)
    while True:
        nxt = jump[jump]
        if np.array_equal(nxt, jump):
            return jump
        jump = nxt
