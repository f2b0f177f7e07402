"""The entries of several parallel arrays where one mask holds, by one index."""
from __future__ import annotations

import numpy as np

__all__ = ["select"]


def select(mask, *arrays):
    """``tuple(a[mask] for a in arrays)`` for a 1-D bool ``mask`` and arrays of its length
    (along their first axis): the mask's positions once (``np.flatnonzero``), then one
    ``np.take`` per array. The same entries in the same order; each boolean index would
    find the positions again, which on the hot candidate filters (10^4-10^6 entries, 3-5
    arrays) took 1.7x as long (docs/speed.md)."""
    at = np.flatnonzero(mask)
    return tuple(np.take(a, at, axis=0) for a in arrays)
