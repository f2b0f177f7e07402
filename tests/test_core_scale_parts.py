"""The building blocks the fast path relies on at 10^5..10^6 points (issue 7): each checked
against an independent computation, on small inputs."""
import numpy as np
import pytest
from scipy.spatial import cKDTree

from torus_core.graph import knn_graph, neighbour_offsets, neighbour_table, tangent_planes
from torus_core.one_forms import spanning_tree
from torus_core.parameterization import parameter_metric
from torus_core.triangulation import (embedded_orientation, periodic_delaunay,
                                      planar_delaunay_flips, retriangulate_around)
from torus_core.validation import validate

BASIS = np.array([[1.0, 0.0], [0.3, 0.8]])


def _face_set(faces):
    return {tuple(sorted(t)) for t in np.asarray(faces).tolist()}


def test_knn_graph_is_the_symmetrised_neighbour_relation():
    rng = np.random.default_rng(0)
    p = rng.normal(size=(400, 4))
    edges, lengths = knn_graph(p, 6)
    _, idx = cKDTree(p).query(p, k=7)
    want = {tuple(sorted((i, int(j)))) for i in range(400) for j in idx[i, 1:]}
    assert set(map(tuple, edges.tolist())) == want
    assert np.all(edges[:, 0] < edges[:, 1])
    assert np.array_equal(np.lexsort(edges.T[::-1]), np.arange(len(edges)))  # sorted
    assert np.allclose(lengths, np.linalg.norm(p[edges[:, 0]] - p[edges[:, 1]], axis=1))


def test_neighbour_table_lists_every_edge_from_both_ends():
    rng = np.random.default_rng(1)
    p = rng.normal(size=(300, 3))
    edges, _ = knn_graph(p, 5)
    nbr, eid, sgn = neighbour_table(300, edges)
    for i in (0, 17, 299):
        row = nbr[i][nbr[i] >= 0]
        want = sorted(set(edges[edges[:, 0] == i, 1]) | set(edges[edges[:, 1] == i, 0]))
        assert row.tolist() == want
        for j, e, s in zip(nbr[i], eid[i], sgn[i]):
            if j >= 0:
                assert tuple(edges[e]) == ((i, j) if s > 0 else (j, i))


def test_neighbour_table_of_sorted_edges_is_the_table_of_any_edge_order():
    """The sort-free table of sorted edges (a kNN graph's, a mesh's) equals the general
    construction from the same edges listed in another order, reversed (ids mapped back)."""
    rng = np.random.default_rng(11)
    for n, k in ((300, 5), (2000, 9)):
        p = rng.normal(size=(n, 4))
        edges, _ = knn_graph(p, k)
        perm = rng.permutation(len(edges))
        nbr, eid, sgn = neighbour_table(n, edges)
        nbr2, eid2, sgn2 = neighbour_table(n, edges[perm][:, ::-1])
        assert np.array_equal(nbr, nbr2)
        assert np.array_equal(eid, np.where(eid2 >= 0, perm[eid2], -1))
        assert np.array_equal(sgn, -sgn2)  # every edge was listed the other way round
        assert (nbr >= 0).sum() == 2 * len(edges)


def test_tangent_planes_span_the_plane_of_planar_neighbourhoods():
    rng = np.random.default_rng(2)
    # points on a tilted plane in R^5: every local tangent plane is that plane
    a = np.linalg.qr(rng.normal(size=(5, 2)))[0]
    p = rng.random((40000, 2)) @ a.T  # > one chunk of rows, so the threaded path runs
    edges, _ = knn_graph(p, 8)
    nbr, _, _ = neighbour_table(len(p), edges)
    basis, eig, off = tangent_planes(p, nbr)
    proj = np.einsum("ij,njk->nik", a.T, basis)  # (n, 2, 2) = a^T basis, orthogonal if in plane
    assert np.allclose(np.abs(np.linalg.det(proj)), 1.0, atol=1e-9)
    assert np.all(eig[:, 2] < 1e-12 * eig[:, 0])
    i = 12345
    v = nbr[i][nbr[i] >= 0]
    assert np.allclose(off[i, :len(v)], (p[v] - p[i]) @ basis[i])


def test_spanning_tree_edges_join_each_vertex_to_its_parent():
    rng = np.random.default_rng(3)
    p = rng.normal(size=(500, 3))
    edges, _ = knn_graph(p, 6)
    parent, order, tree_edge = spanning_tree(500, edges)
    assert parent[0] == 0 and tree_edge[0] == -1
    rest = np.arange(1, 500)
    assert np.all(np.sort(edges[tree_edge[rest]], axis=1)
                  == np.sort(np.c_[rest, parent[rest]], axis=1))
    # the same tree when the tree edges are read from the neighbour table
    nbr, eid, _ = neighbour_table(500, edges)
    for got, want in zip(spanning_tree(500, edges, table=(nbr, eid)), (parent, order, tree_edge)):
        assert np.array_equal(got, want)
    # edges in no particular order, each stored b -> a: still a tree of the graph
    mixed = edges[np.random.default_rng(4).permutation(len(edges))][:, ::-1]
    parent, order, tree_edge = spanning_tree(500, mixed)
    assert parent[0] == 0 and tree_edge[0] == -1 and sorted(order) == list(range(500))
    assert np.all(np.sort(mixed[tree_edge[rest]], axis=1)
                  == np.sort(np.c_[rest, parent[rest]], axis=1))


def test_metric_fit_ignores_a_few_wild_edges():
    rng = np.random.default_rng(4)
    g = np.array([[4.0, 1.0], [1.0, 2.0]])
    omega = rng.normal(size=(20000, 2)) * 1e-3
    lengths = np.sqrt(np.einsum("ei,ij,ej->e", omega, g, omega))
    omega[:100] *= 300  # 0.5% of the edges cross a fold: their one-form is far too long
    assert np.allclose(parameter_metric(omega, lengths), g, rtol=1e-9)


def _jittered_delaunay(seed, n=3000):
    rng = np.random.default_rng(seed)
    q = rng.random((n, 2))
    return rng, q, periodic_delaunay(q, BASIS)


def test_planar_flips_reach_qhulls_delaunay_from_a_moved_embedded_mesh():
    rng, q, faces = _jittered_delaunay(5)
    # a smooth periodic deformation (random jitter would invert the thinnest slivers)
    q2 = np.mod(q + 0.01 * np.sin(2 * np.pi * q[:, ::-1]), 1.0)
    assert embedded_orientation(q2, BASIS, faces) != 0
    flipped, k = planar_delaunay_flips(q2, BASIS, faces)
    assert k > 0
    assert _face_set(flipped) == _face_set(periodic_delaunay(q2, BASIS))


def test_mending_after_swapping_two_points_gives_an_embedded_torus():
    rng, q, faces = _jittered_delaunay(6)
    a, b = faces[100, 0], faces[100, 1]
    q2 = q.copy()
    q2[[a, b]] = q[[b, a]]  # swapped: their triangles are inverted now
    assert embedded_orientation(q2, BASIS, faces) == 0
    mended = retriangulate_around(q2, BASIS, faces, np.array([a, b]))
    assert mended is not None and embedded_orientation(q2, BASIS, mended) != 0
    pts = np.c_[np.cos(2 * np.pi * q2), np.sin(2 * np.pi * q2)]  # the flat torus in R^4
    report = validate(pts, mended)
    assert report.is_torus and report.n_faces == 2 * len(q)
    flipped, _ = planar_delaunay_flips(q2, BASIS, mended)
    assert _face_set(flipped) == _face_set(periodic_delaunay(q2, BASIS))


# -- building blocks made faster for 10^6 points (issue 15) -----------------------------------

def test_multigrid_cg_matches_a_direct_solve_on_a_knn_laplacian():
    import scipy.sparse as sp
    from scipy.sparse.linalg import spsolve
    from torus_core.multigrid import COARSE_SIZE, multigrid_solve
    from torus_core.one_forms import graph_laplacian

    rng = np.random.default_rng(3)
    t = rng.random((12000, 2)) * 2 * np.pi  # a flat torus in R^4: a surface-like graph
    p = np.c_[np.cos(t), np.sin(t)]
    edges, lengths = knn_graph(p, 10)
    lap = graph_laplacian(len(p), edges, 1.0 / lengths)
    a = lap[1:, 1:].tocsc()
    b = rng.normal(size=(len(p) - 1, 2))
    want = np.column_stack([spsolve(a, b[:, c]) for c in range(2)])
    got = multigrid_solve(a, b)
    assert got.converged and 3 <= got.iterations < 60  # a V-cycle, not plain CG (~300)
    assert len(p) > 3 * COARSE_SIZE  # at least two levels were used
    assert np.abs(got.values - want).max() < 1e-8 * np.abs(want).max()
    # a singular system (two separate pieces, one not pinned) is reported, not returned
    two = sp.block_diag([a, lap]).tocsr()
    assert not multigrid_solve(two, np.r_[b, rng.normal(size=(len(p), 2))], maxiter=40).converged


def test_laplacians_without_pardiso_use_multigrid_from_its_threshold(monkeypatch):
    from torus_core import one_forms
    from torus_core.one_forms import graph_laplacian, solve_laplacian

    rng = np.random.default_rng(4)
    t = rng.random((6000, 2)) * 2 * np.pi
    p = np.c_[np.cos(t), np.sin(t)]
    edges, lengths = knn_graph(p, 8)
    lap = graph_laplacian(len(p), edges, 1.0 / lengths)
    rhs = rng.normal(size=(len(p), 2))
    rhs -= rhs.mean(axis=0)
    monkeypatch.setattr(one_forms, "pardiso_solver", lambda: None)
    direct = solve_laplacian(lap, rhs)
    monkeypatch.setattr(one_forms, "MULTIGRID_MIN_UNKNOWNS", 5000)
    cg = solve_laplacian(lap, rhs)
    assert (direct.solver, cg.solver) == ("superlu", "multigrid-cg")
    assert np.all(cg.values[0] == 0)
    assert np.abs(cg.values - direct.values).max() < 1e-8 * np.abs(direct.values).max()


def test_graph_laplacian_solve_from_the_edge_list_is_the_full_matrix_solve(monkeypatch):
    from torus_core import one_forms
    from torus_core.one_forms import graph_laplacian, solve_graph_laplacian, solve_laplacian

    rng = np.random.default_rng(5)
    t = rng.random((3000, 2)) * 2 * np.pi
    p = np.c_[np.cos(t), np.sin(t)]
    edges, lengths = knn_graph(p, 8)
    w = 1.0 / lengths
    lap = graph_laplacian(len(p), edges, w)
    rhs = rng.normal(size=(len(p), 2))
    rhs -= rhs.mean(axis=0)
    # PARDISO (when installed) from 1,000 unknowns: the upper triangle from the edge list
    monkeypatch.setattr(one_forms, "PARDISO_MIN_UNKNOWNS", 1000)
    full = solve_laplacian(lap, rhs)
    listed = solve_graph_laplacian(len(p), edges, w, rhs)
    shuffled = rng.permutation(len(edges))  # not sorted: the full matrix is built instead
    flipped = solve_graph_laplacian(len(p), edges[shuffled][:, ::-1], w[shuffled], rhs)
    assert full.solver == listed.solver == flipped.solver
    scale = np.abs(full.values).max()
    for got in (listed, flipped):
        assert np.all(got.values[0] == 0)
        assert np.abs(got.values - full.values).max() < 1e-12 * scale
    residual = lap @ full.values - rhs
    assert np.abs(residual[1:]).max() < 1e-9 * np.abs(rhs).max()


def test_near_duplicate_pairs_are_exactly_the_pairs_within_the_radius():
    from torus_core.graph import _pairs_within

    rng = np.random.default_rng(5)
    p = rng.random((3000, 4))
    dup = rng.choice(3000, 300)
    p = np.r_[p, p[dup] + 1e-9 * rng.normal(size=(300, 4)), p[dup[:7]] + 3e-9]
    tree = cKDTree(p)
    for r in (1e-9, 4e-9, 1e-7, 0.02):
        want = tree.query_pairs(r, output_type="ndarray")
        got = _pairs_within(tree, p, r)
        assert len(got) == len(want) and len(want) > 0
        assert set(map(tuple, got.tolist())) == set(map(tuple, want.tolist()))


def test_half_edge_sort_is_numpys_stable_argsort():
    from torus_core.topology import _stable_sort

    rng = np.random.default_rng(6)
    for n, k in ((7, 50), (2000, 60000)):
        key = rng.integers(0, n, k) * n + rng.integers(0, n, k)
        key[: k // 3] = key[k // 3: 2 * (k // 3)]  # many ties
        ordered, order = _stable_sort(key, n * n)
        assert np.array_equal(order, np.argsort(key, kind="stable"))
        assert np.array_equal(ordered, np.sort(key))
    big = np.array([3, 1, 3, 2], dtype=np.int64) * 2 ** 61  # no room for the position: fallback
    ordered, order = _stable_sort(big, 2 ** 63 - 1)
    assert order.tolist() == [1, 3, 0, 2] and np.array_equal(ordered, big[[1, 3, 0, 2]])


def test_periodic_delaunay_in_strips_is_the_same_triangulation():
    for seed in (7, 8):
        rng = np.random.default_rng(seed)
        q = rng.random((4000, 2))
        whole = periodic_delaunay(q, BASIS, windows=1)
        assert len(whole) == 2 * len(q)
        for windows in (2, 3):
            strips = periodic_delaunay(q, BASIS, windows=windows)
            assert len(strips) == len(whole) and _face_set(strips) == _face_set(whole)
            assert embedded_orientation(q, BASIS, strips) == 1  # counter-clockwise


def test_flip_and_fold_passes_after_mending_only_need_the_mended_faces():
    from torus_core.refinement import folded_pairs, FlatTorusMesh
    from torus_core.topology import Adjacency
    from torus_core.triangulation import ambient_delaunay_flips

    rng, q, faces = _jittered_delaunay(9)
    n = len(q)
    pts = np.c_[np.cos(2 * np.pi * q), np.sin(2 * np.pi * q)]  # the flat torus in R^4
    pts += 0.002 * rng.normal(size=pts.shape)  # some edges now violate the ambient test
    adj = Adjacency(faces, n)
    faces, flips = ambient_delaunay_flips(pts, faces, adjacency=adj, fold_points=pts)
    assert flips > 0
    mesh = FlatTorusMesh(faces, adj, q, BASIS, np.eye(2), flips)
    folded_pairs(pts, mesh)  # the fold test's pending list exists now
    a, b = faces[50, 0], faces[50, 1]
    q2 = q.copy()
    q2[[a, b]] = q[[b, a]]
    mended, kept = retriangulate_around(q2, BASIS, faces, np.array([a, b]), with_kept=True)
    assert np.array_equal(mended[:len(kept)], faces[kept]) and len(kept) < len(faces)
    carried = adj.renumbered(mended, n, kept)
    got = ambient_delaunay_flips(pts, mended, adjacency=carried, fold_points=pts)
    want = ambient_delaunay_flips(pts, mended, adjacency=Adjacency(mended, n), fold_points=pts)
    assert np.array_equal(got[0], want[0]) and got[1] == want[1] > 0
    h_got = folded_pairs(pts, FlatTorusMesh(got[0], carried, q2, BASIS, np.eye(2), 0))[0]
    fresh = Adjacency(got[0], n)
    h_want = folded_pairs(pts, FlatTorusMesh(got[0], fresh, q2, BASIS, np.eye(2), 0))[0]
    assert set((h_got // 3).tolist()) == set((h_want // 3).tolist())
    assert len(carried.pending("ambient")) < len(fresh.pending("ambient")) / 10


def test_neighbour_offsets_are_the_neighbour_differences_and_zero_at_padding():
    rng = np.random.default_rng(7)
    p = rng.normal(size=(300, 4))
    edges, _ = knn_graph(p, 6)
    nbr, _, _ = neighbour_table(len(p), edges)
    assert (nbr < 0).any()  # the table is padded
    for rows in (slice(None), slice(40, 170), slice(3, 290, 7)):
        x = neighbour_offsets(p, nbr, rows)
        idx = np.arange(len(p))[rows]
        assert x.shape == (len(idx), nbr.shape[1], 4)
        for r, i in enumerate(idx):
            for j in range(nbr.shape[1]):
                want = p[nbr[i, j]] - p[i] if nbr[i, j] >= 0 else np.zeros(4)
                assert np.array_equal(x[r, j], want)


def test_pardiso_orderings_give_the_same_mesh_laplacian_solution(monkeypatch):
    """Both PARDISO orderings (minimum degree up to 200,000 unknowns, METIS above) solve the
    cotangent Laplacian of a torus mesh to the same values as SuperLU (rounding only)."""
    from torus_core import one_forms
    from torus_core.one_forms import cotangent_weights, solve_graph_laplacian, spd_lu

    pytest.importorskip("pypardiso", reason="the 'fast' extra")
    if one_forms.pardiso_solver() is None:
        pytest.skip("pypardiso is installed but MKL cannot be loaded")
    m = 60  # a 60 x 60 grid on the Clifford torus, each square cut in two triangles
    i, j = np.divmod(np.arange(m * m), m)
    a = 2 * np.pi * np.c_[i, j] / m
    rng = np.random.default_rng(3)
    a += 0.3 * (2 * np.pi / m) * rng.random(a.shape)
    pts = np.c_[np.cos(a[:, 0]), np.sin(a[:, 0]), np.cos(a[:, 1]), np.sin(a[:, 1])]
    v00, v10 = i * m + j, ((i + 1) % m) * m + j
    v01, v11 = i * m + (j + 1) % m, ((i + 1) % m) * m + (j + 1) % m
    faces = np.r_[np.c_[v00, v10, v11], np.c_[v00, v11, v01]]
    edges, w = cotangent_weights(pts, faces)
    assert len(edges) == 3 * m * m  # closed torus mesh: E = 3V
    rhs = rng.normal(size=(m * m, 2))
    rhs -= rhs.mean(axis=0)
    lap = one_forms.graph_laplacian(m * m, edges, w)
    want = np.zeros_like(rhs)
    want[1:] = spd_lu(lap[1:, 1:]).solve(rhs[1:])
    monkeypatch.setattr(one_forms, "PARDISO_MIN_UNKNOWNS", 1000)
    for ordering in one_forms.PARDISO_ORDERINGS:
        got = solve_graph_laplacian(m * m, edges, w, rhs, ordering=ordering)
        assert got.solver == "pardiso"
        assert np.all(got.values[0] == 0)
        assert np.abs(got.values - want).max() < 1e-10 * np.abs(want).max()


def test_pardiso_analysis_started_early_gives_the_same_solution_bits(monkeypatch):
    """PARDISO's analysis run on a thread before the weights exist
    (:func:`analyse_graph_laplacian`), then factorized and solved, returns the same values bit
    for bit as one solve, for both orderings; an analysis that never solves can be closed; no
    analysis where PARDISO would not run."""
    from torus_core import one_forms
    from torus_core.one_forms import analyse_graph_laplacian, solve_graph_laplacian

    pytest.importorskip("pypardiso", reason="the 'fast' extra")
    if one_forms.pardiso_solver() is None:
        pytest.skip("pypardiso is installed but MKL cannot be loaded")
    rng = np.random.default_rng(12)
    t = rng.random((3000, 2)) * 2 * np.pi
    p = np.c_[np.cos(t), np.sin(t)]
    edges, lengths = knn_graph(p, 8)
    rhs = rng.normal(size=(len(p), 2))
    rhs -= rhs.mean(axis=0)
    assert analyse_graph_laplacian(len(p), edges) is None  # below the thresholds
    monkeypatch.setattr(one_forms, "PARDISO_MIN_UNKNOWNS", 1000)
    assert analyse_graph_laplacian(len(p), edges) is None  # below EARLY_ANALYSIS_MIN_UNKNOWNS
    monkeypatch.setattr(one_forms, "EARLY_ANALYSIS_MIN_UNKNOWNS", 1000)
    assert analyse_graph_laplacian(len(p), edges[::-1]) is None  # not sorted
    for ordering in one_forms.PARDISO_ORDERINGS:
        want = solve_graph_laplacian(len(p), edges, 1.0 / lengths, rhs, ordering=ordering)
        analysis = analyse_graph_laplacian(len(p), edges, ordering=ordering)
        got = solve_graph_laplacian(len(p), edges, 1.0 / lengths, rhs, analysis=analysis)
        assert want.solver == got.solver == "pardiso"
        assert np.array_equal(got.values, want.values)
        assert np.abs(graph_laplacian_residual(len(p), edges, 1.0 / lengths, got.values, rhs)) \
            < 1e-9 * np.abs(rhs).max()
    unused = analyse_graph_laplacian(len(p), edges)
    unused.close()
    unused.close()
    # a pypardiso without the phase-by-phase calls this relies on: the one-call path
    from pypardiso.pardiso_wrapper import PyPardisoSolver

    monkeypatch.delattr(PyPardisoSolver, "_call_pardiso")
    assert analyse_graph_laplacian(len(p), edges) is None


def graph_laplacian_residual(n, edges, weights, f, rhs):
    """Largest |L f - rhs| off the pinned vertex 0."""
    from torus_core.one_forms import graph_laplacian

    return float(np.abs((graph_laplacian(n, edges, weights) @ f - rhs)[1:]).max())
