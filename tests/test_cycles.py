"""Exactness and structure of the minimum cycle basis (torus_core.cycles).

Expected values come from outside the code under test: networkx's minimum_cycle_basis (de Pina's
algorithm, slow, so only on small graphs), a brute-force Horton reference written here on edge
sets (networkx shortest paths, every candidate of every vertex, plain GF(2) greedy), closed-form
answers (square-grid torus), and the true angles of synthetic tori (winding numbers).
networkx is in the test extra, not a core dependency: without it the reference tests skip.
"""
from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp
from scipy.spatial import cKDTree

from torus_core.cycles import Cycle, cycle_incidence, minimum_cycle_basis
from torus_core.datasets.synthetic import clifford_torus, flat_torus, standard_torus
from torus_core.errors import InputError, TorusMeshError

GENERATORS = {"clifford": clifford_torus, "flat6": lambda n, seed: flat_torus(n, dim=6, seed=seed),
              "standard": standard_torus}


# ----------------------------------------------------------------------------------- helpers

def knn_graph(points, k):
    """Symmetric kNN graph: (E, 2) int64 edges with a < b, (E,) Euclidean lengths."""
    _, idx = cKDTree(points).query(points, k + 1)
    a = np.repeat(np.arange(len(points)), k)
    b = idx[:, 1:].reshape(-1)
    edges = np.unique(np.sort(np.stack([a, b], axis=1), axis=1), axis=0)
    return edges, np.linalg.norm(points[edges[:, 0]] - points[edges[:, 1]], axis=1)


def torus_graph(name, n, k, seed):
    points, angles, _ = GENERATORS[name](n, seed=seed)
    edges, weights = knn_graph(points, k)
    return points, angles, edges, weights


def networkx():
    """The networkx module, or skip the calling test (a core-only install)."""
    return pytest.importorskip("networkx", reason="networkx (test extra) is the reference MCB")


def to_networkx(n, edges, weights):
    g = networkx().Graph()
    g.add_nodes_from(range(n))
    for (a, b), w in zip(edges.tolist(), weights.tolist()):
        g.add_edge(a, b, weight=w)
    return g


def networkx_weights(n, edges, weights):
    """Sorted weights of networkx's minimum cycle basis."""
    g = to_networkx(n, edges, weights)
    basis = networkx().minimum_cycle_basis(g, weight="weight")
    return np.sort([sum(g[c[i]][c[(i + 1) % len(c)]]["weight"] for i in range(len(c)))
                    for c in basis])


def horton_reference(n, edges, weights):
    """Sorted weights of an MCB by brute force: for every vertex v and edge (x, y) the edge set
    P(v,x) + (x,y) + P(v,y) (a genuine cycle or empty), all sorted by true weight, then the
    GF(2) greedy on edge-id bitsets. Independent of the module under test."""
    nx = networkx()
    g = to_networkx(n, edges, weights)
    eid = {(int(a), int(b)): i for i, (a, b) in enumerate(edges)}
    eid.update({(b, a): i for (a, b), i in list(eid.items())})
    cands = {}
    for v in range(n):
        _, paths = nx.single_source_dijkstra(g, v, weight="weight")
        bits = {x: 0 for x in paths}
        for x, p in paths.items():
            m = 0
            for a, b in zip(p[:-1], p[1:]):
                m ^= 1 << eid[a, b]
            bits[x] = m
        for i, (x, y) in enumerate(edges.tolist()):
            if x in bits and y in bits:
                c = bits[x] ^ bits[y] ^ (1 << i)
                if c:
                    cands[c] = None
    def weight(m):  # sum over the set bits only
        total = 0.0
        while m:
            low = m & -m
            total += weights[low.bit_length() - 1]
            m ^= low
        return total

    rows = {}
    chosen = []
    rank = len(edges) - n + nx.number_connected_components(g)
    for w, c in sorted((weight(c), c) for c in cands):
        while c:
            p = c.bit_length() - 1
            if p not in rows:
                rows[p] = c
                chosen.append(w)
                break
            c ^= rows[p]
        if len(chosen) == rank:
            break
    return np.array(chosen)


def gf2_rank(cycles):
    """Rank over GF(2) of the cycles' edge sets (edge-id bitsets, not the module's coordinates)."""
    rows = {}
    for c in cycles:
        m = 0
        for e in c.edges.tolist():
            m ^= 1 << e
        while m:
            p = m.bit_length() - 1
            if p not in rows:
                rows[p] = m
                break
            m ^= rows[p]
    return len(rows)


def n_components(n, edges):
    a = sp.coo_matrix((np.ones(len(edges)), (edges[:, 0], edges[:, 1])), shape=(n, n))
    return sp.csgraph.connected_components(a, directed=False)[0]


def assert_valid_basis(n, edges, weights, basis):
    """Right size, sorted, every Cycle a simple closed walk with consistent edges/signs/weight,
    GF(2)-independent."""
    dim = len(edges) - n + n_components(n, edges)
    assert len(basis) == dim
    w = np.array([c.weight for c in basis])
    assert np.all(np.diff(w) >= 0)
    for c in basis:
        assert isinstance(c, Cycle)
        v, e, s = c.vertices, c.edges, c.signs
        assert v.dtype == np.int64 and e.dtype == np.int64 and s.dtype == np.int8
        assert len(v) == len(e) == len(s) >= 3
        assert len(np.unique(v)) == len(v), "a basis cycle must be simple"
        nxt = np.roll(v, -1)
        assert np.array_equal(np.sort(edges[e], axis=1), np.sort(np.stack([v, nxt], 1), axis=1))
        assert np.array_equal(s == 1, edges[e, 0] == v)
        assert np.array_equal(s == -1, edges[e, 1] == v)
        assert c.weight == pytest.approx(weights[e].sum(), rel=1e-12)
    assert gf2_rank(basis) == dim


def weights_of(basis):
    return np.array([c.weight for c in basis])


def random_multigraph_components(seed):
    """A graph with several components: a random geometric graph, a complete graph K5, a path,
    an isolated vertex, and (with integer weights) many ties."""
    rng = np.random.default_rng(seed)
    pts = rng.uniform(0, 1, (22, 2))
    geo = [(i, j) for i in range(22) for j in range(i + 1, 22)
           if np.linalg.norm(pts[i] - pts[j]) < 0.38]
    k5 = [(22 + i, 22 + j) for i in range(5) for j in range(i + 1, 5)]
    path = [(27, 28), (28, 29), (29, 30)]
    edges = np.array(geo + k5 + path, dtype=np.int64)
    if seed % 2:
        weights = rng.integers(1, 4, len(edges)).astype(float)  # heavy ties
    else:
        weights = rng.uniform(0.1, 2.0, len(edges))
    return 32, edges, weights


# ------------------------------------------------------------------------------------- tests

@pytest.mark.parametrize("name,n,k,seed", [("clifford", 50, 6, 1), ("flat6", 60, 5, 2),
                                           ("standard", 60, 5, 3)])
def test_matches_networkx_on_small_torus_graphs(name, n, k, seed):
    _, _, edges, weights = torus_graph(name, n, k, seed)
    expected = networkx_weights(n, edges, weights)
    # the brute-force reference used below on larger graphs must agree with networkx too
    np.testing.assert_allclose(horton_reference(n, edges, weights), expected, rtol=1e-12)
    # default settings, phase 1 only (no global phase), and a tiny first threshold with many
    # cycles left to the global phase: same exact weights
    for kw in ({}, {"max_deficit": 0}, {"local_weight": 2.5 * np.median(weights)}):
        basis = minimum_cycle_basis(n, edges, weights, **kw)
        assert_valid_basis(n, edges, weights, basis)
        np.testing.assert_allclose(weights_of(basis), expected, rtol=1e-9)
        assert weights_of(basis).sum() == pytest.approx(expected.sum(), rel=1e-9)


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_matches_networkx_on_random_graphs_with_components(seed):
    n, edges, weights = random_multigraph_components(seed)
    expected = networkx_weights(n, edges, weights)
    c = n_components(n, edges)
    assert c >= 4 and len(expected) == len(edges) - n + c
    basis = minimum_cycle_basis(n, edges, weights)
    assert_valid_basis(n, edges, weights, basis)
    np.testing.assert_allclose(weights_of(basis), expected, rtol=1e-9)
    # everything in the global phase (first threshold far below any cycle)
    basis = minimum_cycle_basis(n, edges, weights, local_weight=1e-3)
    np.testing.assert_allclose(weights_of(basis), expected, rtol=1e-9)


@pytest.mark.parametrize("name,n,k,seed", [("clifford", 120, 8, 4), ("flat6", 150, 10, 5),
                                           ("standard", 100, 9, 6), ("flat6", 140, 8, 7)])
def test_matches_brute_force_horton_on_torus_knn_graphs(name, n, k, seed):
    _, _, edges, weights = torus_graph(name, n, k, seed)
    expected = horton_reference(n, edges, weights)
    for kw in ({}, {"max_deficit": 0}, {"local_weight": 2.0 * np.median(weights),
                                        "max_deficit": 60}):
        stats = {}
        basis = minimum_cycle_basis(n, edges, weights, stats=stats, **kw)
        assert_valid_basis(n, edges, weights, basis)
        np.testing.assert_allclose(weights_of(basis), expected, rtol=1e-9)
        if kw.get("max_deficit") == 0:
            assert stats["global_cycles"] == 0
        else:
            assert stats["global_cycles"] >= 2  # the two loops come from the global phase


def test_square_grid_torus_closed_form():
    """m x m periodic grid, unit weights (every shortest path tied): m^2 - 1 squares of
    weight 4 and two straight loops of weight m."""
    m = 9
    idx = np.arange(m * m).reshape(m, m)
    pairs = np.concatenate([np.stack([idx.ravel(), np.roll(idx, -1, 0).ravel()], 1),
                            np.stack([idx.ravel(), np.roll(idx, -1, 1).ravel()], 1)])
    edges = np.sort(pairs, axis=1)
    weights = np.ones(len(edges))
    basis = minimum_cycle_basis(m * m, edges, weights)
    assert_valid_basis(m * m, edges, weights, basis)
    np.testing.assert_array_equal(weights_of(basis), [4.0] * (m * m - 1) + [float(m)] * 2)
    for loop in basis[-2:]:
        rows, cols = np.divmod(loop.vertices, m)
        assert len(np.unique(rows)) == 1 or len(np.unique(cols)) == 1  # a straight loop


def test_forest_triangles_and_components():
    # two disjoint triangles, a pendant path and an isolated vertex: two cycles, known weights
    edges = np.array([[0, 1], [1, 2], [0, 2], [3, 4], [4, 5], [3, 5], [5, 6], [6, 7]])
    weights = np.array([1.0, 2.0, 2.5, 0.5, 0.5, 0.75, 3.0, 1.0])
    basis = minimum_cycle_basis(9, edges, weights)
    assert_valid_basis(9, edges, weights, basis)
    np.testing.assert_allclose(weights_of(basis), [1.75, 5.5])
    assert set(basis[0].vertices.tolist()) == {3, 4, 5}
    assert minimum_cycle_basis(4, np.array([[0, 1], [1, 2], [1, 3]]), np.ones(3)) == []
    assert minimum_cycle_basis(3, np.zeros((0, 2), np.int64), np.zeros(0)) == []


def winding(cycle, angles):
    """Integer winding numbers (around a, around b) of a closed walk on the angle torus."""
    a = angles[cycle.vertices]
    d = np.roll(a, -1, axis=0) - a
    d = (d + np.pi) % (2 * np.pi) - np.pi
    return np.rint(d.sum(axis=0) / (2 * np.pi)).astype(int)


def test_1000_point_torus_basis_topology():
    n = 1000
    _, angles, edges, weights = torus_graph("flat6", n, 10, 11)
    stats = {}
    basis = minimum_cycle_basis(n, edges, weights, stats=stats)
    assert_valid_basis(n, edges, weights, basis)
    w = weights_of(basis)
    # every cycle but the two heaviest bounds a patch; those two generate H1 of the torus
    wind = np.array([winding(c, angles) for c in basis])
    assert not wind[:-2].any()
    assert abs(round(np.linalg.det(wind[-2:].astype(float)))) == 1
    assert w[-2] > 2 * w[-3]
    assert stats["n_components"] == 1 and stats["dimension"] == len(edges) - n + 1


def test_cycle_incidence_is_a_signed_closed_chain():
    n = 300
    _, _, edges, weights = torus_graph("clifford", n, 8, 12)
    basis = minimum_cycle_basis(n, edges, weights)
    m = cycle_incidence(basis, len(edges))
    assert isinstance(m, sp.csr_matrix) and m.shape == (len(basis), len(edges))
    assert set(np.unique(m.data).tolist()) <= {-1.0, 1.0}
    assert m.nnz == sum(len(c) for c in basis)
    # boundary of every cycle vanishes: cycles are closed, signs follow the traversal
    ids = np.arange(len(edges))
    d = sp.csr_matrix((np.r_[-np.ones(len(edges)), np.ones(len(edges))],
                       (np.r_[edges[:, 0], edges[:, 1]], np.r_[ids, ids])), shape=(n, len(edges)))
    assert abs(m @ d.T).max() == 0
    # row c: +1 on edges run from edges[e, 0] to edges[e, 1]
    c = basis[5]
    row = m.getrow(5).toarray().ravel()
    np.testing.assert_array_equal(row[c.edges], c.signs)
    # total weight through the incidence equals the basis weight
    assert abs(m) @ weights == pytest.approx(weights_of(basis), rel=1e-12)
    assert cycle_incidence([], 4).shape == (0, 4)


def test_ragged_cycle_incidence_is_that_of_the_cycle_objects():
    """On the 9 x 9 periodic grid (closed form: unit squares of weight 4 and straight loops of
    weight 9, given by hand) the array route gives cycle_incidence's rows and the weights."""
    from torus_core.cycles import CycleGraph, edge_ids_of_cycles, make_cycles, ragged_cycle_incidence

    m = 9
    idx = np.arange(m * m).reshape(m, m)
    pairs = np.concatenate([np.stack([idx.ravel(), np.roll(idx, -1, 0).ravel()], 1),
                            np.stack([idx.ravel(), np.roll(idx, -1, 1).ravel()], 1)])
    edges = np.sort(pairs, axis=1)
    g = CycleGraph(m * m, edges, np.ones(len(edges)))
    square = [idx[2, 3], idx[2, 4], idx[3, 4], idx[3, 3]]  # counter-clockwise
    wrapped = [idx[8, 8], idx[8, 0], idx[0, 0], idx[0, 8]]  # across both seams
    loop = list(idx[4])  # a row: around the torus once
    cycles = [square, wrapped, loop]
    flat = np.array([v for c in cycles for v in c], np.int64)
    lengths = np.array([len(c) for c in cycles], np.int64)
    eids = edge_ids_of_cycles(g, flat, lengths)
    inc, weights = ragged_cycle_incidence(g, flat, lengths, eids)
    ref = cycle_incidence(make_cycles(g, flat, lengths, eids), len(edges))
    np.testing.assert_array_equal(weights, [4.0, 4.0, 9.0])
    assert np.array_equal(inc.indptr, ref.indptr) and np.array_equal(inc.indices, ref.indices)
    assert np.array_equal(inc.data, ref.data) and inc.data.dtype == np.float64
    assert np.all(np.diff(inc.indices[:4]) > 0)  # edge ids sorted within a row
    # the square's signs follow its traversal: +1 from the smaller vertex id to the larger
    a, b = flat[:4], np.roll(flat[:4], -1)
    np.testing.assert_array_equal(inc[0, eids[:4]].toarray().ravel(), np.where(a < b, 1.0, -1.0))
    empty, no_weights = ragged_cycle_incidence(g, flat[:0], lengths[:0], eids[:0])
    assert empty.shape == (0, len(edges)) and len(no_weights) == 0


@pytest.mark.parametrize("edges,weights,message", [
    (np.array([[1, 0], [1, 2]]), np.ones(2), "edges\\[:, 0\\] < edges\\[:, 1\\]"),
    (np.array([[0, 1], [1, 5]]), np.ones(2), "endpoints"),
    (np.array([[0, 1], [0, 1]]), np.ones(2), "duplicate"),
    (np.array([[0, 1], [1, 2]]), np.array([1.0, 0.0]), "> 0"),
    (np.array([[0, 1], [1, 2]]), np.array([1.0, np.nan]), "finite"),
    (np.array([[0, 1], [1, 2]]), np.ones(3), "weights for"),
    (np.array([0, 1, 2]), np.ones(3), "\\(E, 2\\)"),
])
def test_bad_input_raises_input_error(edges, weights, message):
    with pytest.raises(InputError, match=message) as info:
        minimum_cycle_basis(3, edges, weights)
    assert isinstance(info.value, TorusMeshError)


@pytest.mark.parametrize("name,n,k,seed", [("clifford", 120, 16, 8), ("flat6", 130, 14, 9)])
def test_dense_graphs_and_restricted_bands_match_brute_force_horton(name, n, k, seed):
    """Large k: most triangles are sums of lighter ones and skip the elimination; a small first
    threshold: later bands search only from the cover of the unspanned edges. Neither may
    change the basis."""
    _, _, edges, weights = torus_graph(name, n, k, seed)
    expected = horton_reference(n, edges, weights)
    stats = {}
    basis = minimum_cycle_basis(n, edges, weights, stats=stats,
                                local_weight=2.2 * np.median(weights))
    assert_valid_basis(n, edges, weights, basis)
    np.testing.assert_allclose(weights_of(basis), expected, rtol=1e-9)
    assert stats["local_triangles_skipped"] > len(basis)  # most candidates never eliminated
    assert len(stats["local_sources"]) >= 2 and min(stats["local_sources"][1:]) < n


def test_adjacency_position_points_at_the_pair_in_the_sorted_rows():
    from torus_core.cycles import CycleGraph

    rng = np.random.default_rng(5)
    n = 30
    pairs = np.array([(a, b) for a in range(n) for b in range(a + 1, n) if rng.random() < 0.3])
    pairs = pairs[rng.permutation(len(pairs))]  # edge ids in no particular order
    weights = rng.random(len(pairs)) + 0.5
    g = CycleGraph(n, pairs, weights)
    for a, b in ((pairs[:, 0], pairs[:, 1]), (pairs[:, 1], pairs[:, 0])):
        pos = g.adjacency_position(a, b)
        assert np.all((g.adj.indptr[a] <= pos) & (pos < g.adj.indptr[a + 1]))
        assert np.array_equal(g.adj.indices[pos], b)
        assert np.array_equal(g.adj.data[pos], weights)
