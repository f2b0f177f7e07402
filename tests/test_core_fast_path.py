"""The fast path (cohomology class from a subsample) equals the exact MCB path (issue 7)."""
import numpy as np
import pytest

from torus_core import mesh_torus, validate
from torus_core.coarse import SUBSAMPLE

from _clouds import cloud


def _align(uv_fast, uv_exact, edges):
    """Lattice automorphism A (integer 2x2) and shift c with uv_fast = uv_exact A + c mod 1;
    returns (A, max |difference| after aligning)."""
    def d(uv):
        x = uv[edges[:, 1]] - uv[edges[:, 0]]
        return x - np.round(x)

    a, *_ = np.linalg.lstsq(d(uv_exact), d(uv_fast), rcond=None)
    a_int = np.round(a)
    r = uv_fast - uv_exact @ a_int
    r -= r[0]
    r -= np.round(r)
    return a_int, np.abs(r).max()


@pytest.mark.parametrize("kind,n", [("clifford", 2500), ("standard", 3000), ("flat6", 3000)])
def test_fast_and_exact_give_the_same_mesh(kind, n):
    assert n > SUBSAMPLE  # otherwise the subsample is the whole cloud
    p, _, c, kw = cloud(kind, n, seed=7)
    exact = mesh_torus(p, cycles="exact", **kw)
    fast = mesh_torus(p, cycles="fast", **kw)
    assert exact.diagnostics["cycles"] == "exact" and fast.diagnostics["cycles"] == "fast"
    # the subsample ran the cells path (the basis's span, proven equal), not the basis itself
    assert fast.diagnostics["subsample_cycles"] == "cells"
    a, err = _align(fast.uv, exact.uv, exact.graph_edges)
    assert abs(round(np.linalg.det(a))) == 1
    assert err < 1e-6
    assert {tuple(sorted(f)) for f in fast.faces.tolist()} == \
           {tuple(sorted(f)) for f in exact.faces.tolist()}
    assert validate(fast.vertices, fast.faces).is_torus
    # the fast path's loops are closed walks in the graph winding once around the torus
    edges = {tuple(e) for e in fast.graph_edges.tolist()}
    windings = []
    for loop in (fast.toroidal_cycle, fast.poloidal_cycle):
        assert len(set(loop.tolist())) == len(loop)
        assert all((min(a_, b_), max(a_, b_)) in edges for a_, b_ in zip(loop, np.roll(loop, -1)))
        du = fast.uv[np.roll(loop, -1)] - fast.uv[loop]
        windings.append(np.round((du - np.round(du)).sum(axis=0)))
    assert abs(round(np.linalg.det(np.array(windings)))) == 1  # together a lattice basis


def test_auto_mode_picks_exact_for_small_clouds():
    p, _, c, kw = cloud("clifford", 600)
    # "cells" is the exact path's span, proven equal (tests/test_core_cell_span.py)
    assert mesh_torus(p).diagnostics["cycles"] in ("cells", "exact")
