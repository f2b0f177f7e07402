"""The shortcuts of the stages after the cycle stage (issue 15): each gives what the longer
computation it replaces gives, on small inputs (bit for bit where the mesh depends on it)."""
import numpy as np
import pytest
import scipy.sparse as sp
from scipy.spatial import cKDTree

from torus_core.graph import _pairs_within, knn_graph, merge_near_duplicates
from torus_core.one_forms import (graph_laplacian, pinned_laplacian, solve_graph_laplacian,
                                  solve_laplacian)
from torus_core.parameterization import affine_smoothing, local_affine_smoothing
from torus_core.topology import Adjacency, mesh_edges
from torus_core.triangulation import ambient_delaunay_flips, periodic_delaunay

BASIS = np.array([[1.0, 0.0], [0.3, 0.8]])


def _graphs():
    """(n, edges, weights): a kNN graph on a flat torus, one where vertex 0 is joined to every
    other vertex, and a path."""
    rng = np.random.default_rng(2)
    t = rng.random((400, 2)) * 2 * np.pi
    edges, lengths = knn_graph(np.c_[np.cos(t), np.sin(t)], 8)
    yield 400, edges, 1.0 / lengths
    n = 30
    star = np.array([(0, j) for j in range(1, n)] + [(i, i + 1) for i in range(1, n - 1)])
    yield n, star, rng.random(len(star))
    path = np.array([(i, i + 1) for i in range(9)])
    yield 10, path, rng.random(9)


def test_pinned_laplacian_is_the_sliced_full_matrix():
    for n, edges, w in _graphs():
        want = sp.csc_matrix(graph_laplacian(n, edges, w)[1:, 1:])
        got = pinned_laplacian(n, edges, w)
        assert got.shape == want.shape == (n - 1, n - 1)
        for name in ("indptr", "indices", "data"):
            assert np.array_equal(getattr(got, name), getattr(want, name)), name


def test_superlu_solve_from_the_edge_list_has_the_full_matrix_bits():
    rng = np.random.default_rng(3)
    for n, edges, w in _graphs():
        rhs = rng.normal(size=(n, 2))
        rhs -= rhs.mean(axis=0)
        want = solve_laplacian(graph_laplacian(n, edges, w), rhs)
        got = solve_graph_laplacian(n, edges, w, rhs)
        assert got.solver == want.solver == "superlu"
        assert np.array_equal(got.values, want.values)
        assert np.abs(graph_laplacian(n, edges, w) @ got.values - rhs)[1:].max() < 1e-9


def test_adjacency_after_flips_is_the_adjacency_of_its_faces():
    rng = np.random.default_rng(4)
    q = rng.random((2000, 2))
    faces = periodic_delaunay(q, BASIS)
    pts = np.c_[np.cos(2 * np.pi * q), np.sin(2 * np.pi * q)] + 0.002 * rng.normal(size=(2000, 4))
    adj = Adjacency(faces, len(q))
    faces, flips = ambient_delaunay_flips(pts, faces, adjacency=adj, fold_points=pts)
    assert flips > 0  # the twins and keys were updated in place
    fresh = Adjacency(faces, len(q))
    assert np.array_equal(adj.twin, fresh.twin)
    assert np.array_equal(adj.ekey, fresh.ekey)
    edges = mesh_edges(faces)
    assert np.array_equal(adj.ekey, edges.edges[:, 0] * len(q) + edges.edges[:, 1])


def test_affine_smoothing_operator_gives_the_same_bits():
    from torus_core.graph import neighbour_table, tangent_planes
    from torus_core.refinement import CloudGraph

    rng = np.random.default_rng(5)
    q = rng.random((1500, 2))
    p = np.c_[np.cos(2 * np.pi * q), np.sin(2 * np.pi * q)]
    edges, _ = knn_graph(p, 8)
    nbr, eid, sgn = neighbour_table(len(p), edges)
    offsets2d = tangent_planes(p, nbr)[2]
    uv = np.mod(q + 0.003 * rng.normal(size=q.shape), 1.0)
    want = local_affine_smoothing(uv, nbr, offsets2d)
    op = affine_smoothing(nbr, offsets2d)
    got = local_affine_smoothing(uv, nbr, offsets2d, operator=op)
    assert np.array_equal(got[0], want[0]) and got[1] == want[1] > 0
    graph = CloudGraph(points=p, edges=edges, lengths=None, neighbours=nbr, edge_id=eid,
                       edge_sign=sgn, tangent_offsets=offsets2d, tree=None)
    assert graph.smoothing is graph.smoothing  # built once
    again = local_affine_smoothing(uv, nbr, offsets2d, operator=graph.smoothing)
    assert np.array_equal(again[0], want[0])


def test_duplicate_merge_with_one_query_finds_the_pairs_within_the_radius():
    rng = np.random.default_rng(6)
    p = rng.random((2000, 3))
    dup = rng.choice(2000, 40, replace=False)
    p = np.r_[p, p[dup] + 1e-9 * rng.normal(size=(40, 3))]
    tree = cKDTree(p)
    kept, inverse, radius = merge_near_duplicates(p, tree=tree)
    pairs = tree.query_pairs(radius, output_type="ndarray")
    assert len(pairs) >= 40 and len(kept) == len(p) - len(pairs)
    assert np.array_equal(inverse[pairs[:, 0]], inverse[pairs[:, 1]])
    nearest = tree.query(p, k=2)[0][:, 1]
    got = _pairs_within(tree, p, radius, nearest)
    assert set(map(tuple, got.tolist())) == set(map(tuple, _pairs_within(tree, p, radius).tolist()))


if __name__ == "__main__":
    pytest.main([__file__, "-q"])


def test_a_prepared_laplacian_solves_as_solve_graph_laplacian():
    """Factorized ahead of the right-hand side (SuperLU sizes) or not (a graph too small for
    SuperLU's shortcut, an unsorted edge list): the same values and solver name."""
    from torus_core.graph import knn_graph
    from torus_core.one_forms import prepare_graph_laplacian, solve_graph_laplacian

    rng = np.random.default_rng(4)
    from torus_core.datasets import flat_torus

    p = flat_torus(1500, dim=4, seed=4)[0]
    edges, lengths = knn_graph(p, 10)
    weights = rng.uniform(0.5, 2.0, len(edges))
    rhs = rng.normal(size=(len(p), 2))
    rhs -= rhs.mean(axis=0)
    for e, w in ((edges, weights), (edges[::-1].copy(), weights[::-1].copy())):
        prepared = prepare_graph_laplacian(len(p), e, w)
        want = solve_graph_laplacian(len(p), e, w, rhs)
        got = prepared.solve(rhs)
        assert got.description == want.description
        assert np.array_equal(got.values, want.values)
    assert prepared._lu is None and prepare_graph_laplacian(len(p), edges, weights)._lu is not None
