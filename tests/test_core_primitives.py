"""Closed-form checks of the mesh and one-form primitives (expected values worked out by hand).

Half-edge convention (torus_core.topology), cotangent weights on one triangle, mean value
weights reproducing linear functions, the fold test on hand-made folds, and the Laplacian
solver's choice of PARDISO or SuperLU, with PARDISO's failure forced.
"""
import numpy as np
import pytest

from torus_core import one_forms
from torus_core.errors import InputError
from torus_core.one_forms import (cotangent_weights, graph_laplacian, mean_value_weights,
                                  solve_laplacian)
from torus_core.parameterization import wrap
from torus_core.topology import (Adjacency, check_faces, fold_test, folded_edges,
                                 half_edge_vertices, mesh_edges)
from torus_core.validation import validate


def _embed(p2, dim, seed):
    """2D points -> R^dim by a random rotation and shift (angles and sides are kept)."""
    rng = np.random.default_rng(seed)
    q, _ = np.linalg.qr(rng.normal(size=(dim, dim)))
    p = np.zeros((len(p2), dim))
    p[:, :2] = p2
    return p @ q.T + rng.normal(size=dim)


# -- half-edge convention ------------------------------------------------------------------

def test_half_edge_convention_on_two_triangles():
    faces = np.array([[0, 1, 2], [2, 1, 3]])
    e = mesh_edges(faces)
    assert e.edges.tolist() == [[0, 1], [0, 2], [1, 2], [1, 3], [2, 3]]
    # h = 3 f + c runs faces[f, c] -> faces[f, (c + 1) % 3]:
    # 0->1, 1->2, 2->0 | 2->1, 1->3, 3->2
    assert e.edge_of_halfedge.tolist() == [0, 2, 1, 2, 3, 4]
    assert e.counts.tolist() == [1, 1, 2, 1, 1]
    assert (e.h1.tolist(), e.h2.tolist()) == ([1], [3])
    assert (e.f1.tolist(), e.f2.tolist()) == ([0], [1])
    assert e.same_direction.tolist() == [False]  # 1->2 and 2->1: consistently oriented
    src, dst, opp = half_edge_vertices(faces, np.array([1, 3, 4]))
    assert (src.tolist(), dst.tolist(), opp.tolist()) == ([1, 2, 1], [2, 1, 3], [0, 3, 2])
    adj = Adjacency(faces, 4)
    assert adj.twin.tolist() == [-1, 3, -1, 1, -1, -1]
    assert adj.ekey.tolist() == [0 * 4 + 1, 0 * 4 + 2, 1 * 4 + 2, 1 * 4 + 3, 2 * 4 + 3]
    # reversing the second face makes both half-edges of edge (1, 2) run the same way
    assert mesh_edges([[0, 1, 2], [1, 2, 3]]).same_direction.tolist() == [True]


def test_adjacency_pending_lists_per_criterion():
    # a closed octahedron: 12 interior edges, each the smaller of its two half-edges
    faces = np.array([[0, 2, 4], [2, 1, 4], [1, 3, 4], [3, 0, 4],
                      [2, 0, 5], [1, 2, 5], [3, 1, 5], [0, 3, 5]])
    adj = Adjacency(faces, 6)
    h1, h2 = adj.pairs()
    assert len(h1) == 12 and np.all(h1 < h2) and np.all(adj.twin[h2] == h1)
    assert np.array_equal(adj.pending("a"), h1)  # first pass: every edge
    assert len(adj.pending("a")) == 0  # nothing deferred or touched since
    adj.defer("a", np.array([h2[0]]))  # either half-edge names the edge
    adj.touched(np.array([h1[3], h1[5]]), by="a")  # a's own flips do not count for a
    adj.pending("b")
    adj.touched(np.array([h2[5]]), by="a")  # ... but for b
    assert adj.pending("a").tolist() == [h1[0]]
    assert adj.pending("b").tolist() == [h1[5]]
    assert np.array_equal(adj.pending(None), h1)  # a criterion without a list: all edges


def test_check_faces_rejects_what_is_not_a_face_list():
    assert check_faces([[0, 1, 2.0]]).dtype == np.int64
    for bad in ([[0, 1]], [[0, 1, 2.5]], [[0, -1, 2]]):
        with pytest.raises(InputError):
            check_faces(bad)


# -- cotangent weights -----------------------------------------------------------------------

def test_cotangent_weights_on_one_triangle():
    # A = (0, 0), B = (4, 0), C = (1, 2): cot A = 4/8, cot B = 12/8, cot C = 1/8 (dot / cross)
    p2 = np.array([[0.0, 0.0], [4.0, 0.0], [1.0, 2.0]])
    for dim in (2, 3, 6):
        pts = _embed(p2, dim, seed=dim)
        edges, w = cotangent_weights(pts, np.array([[0, 1, 2]]))
        assert edges.tolist() == [[0, 1], [0, 2], [1, 2]]
        # weight (cot of the opposite angle) / 2: AB <- C, AC <- B, BC <- A
        np.testing.assert_allclose(w, [1 / 16, 3 / 4, 1 / 4], rtol=1e-12)


def test_cotangent_weights_add_over_two_faces_and_clip_right_angles():
    # unit square split along (0, 2): both angles opposite the diagonal are right angles
    pts = _embed(np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]]), 4, seed=1)
    edges, w = cotangent_weights(pts, np.array([[0, 1, 2], [0, 2, 3]]))
    assert edges.tolist() == [[0, 1], [0, 2], [0, 3], [1, 2], [2, 3]]
    # each side is opposite a 45 degree angle: cot = 1, weight 1/2; the diagonal's
    # (0 + 0) / 2 = 0 is clipped to 1e-3 times the median weight (1/2)
    np.testing.assert_allclose(w, [0.5, 0.5e-3, 0.5, 0.5, 0.5], rtol=1e-9)


# -- mean value weights ------------------------------------------------------------------------

def test_mean_value_weights_reproduce_linear_functions():
    rng = np.random.default_rng(7)
    rows, m = 50, 12
    offsets = np.zeros((rows, m, 2))
    nbr = np.full((rows, m), -1)
    for i in range(rows):
        k = rng.integers(5, m + 1)  # padded rows of different degree
        # angles around the vertex with every gap below 0.95 pi (no clipping)
        ang = np.sort(2 * np.pi * (np.arange(k) + rng.uniform(-0.3, 0.3, k)) / k)
        r = rng.uniform(0.2, 3.0, k)
        slots = rng.permutation(m)[:k]  # neighbours in any order, padding anywhere
        offsets[i, slots] = np.c_[r * np.cos(ang), r * np.sin(ang)]
        nbr[i, slots] = rng.integers(0, 1000, k)
    w = mean_value_weights(offsets, nbr)
    assert np.all(w[nbr < 0] == 0) and np.all(w[nbr >= 0] > 0)
    np.testing.assert_allclose(w.sum(axis=1), 1.0, rtol=1e-12)
    # linear precision: sum_j w_j p_j = p_i (the origin), so any linear function is reproduced
    np.testing.assert_allclose(np.einsum("nk,nkj->nj", w, offsets), 0.0, atol=1e-12)


def test_mean_value_weights_of_a_regular_polygon_are_equal():
    ang = 2 * np.pi * np.arange(6) / 6 + 0.3
    offsets = 2.5 * np.c_[np.cos(ang), np.sin(ang)][None]
    w = mean_value_weights(offsets, np.arange(6)[None])
    np.testing.assert_allclose(w, np.full((1, 6), 1 / 6), rtol=1e-12)


# -- fold test ---------------------------------------------------------------------------------

def _hinge(dihedral_deg):
    """Edge (0, 1) on the x axis, face (0, 1, 2) in the xy half-plane y > 0, face (1, 0, 3) in
    the half-plane at the given dihedral angle from it."""
    t = np.radians(dihedral_deg)
    return np.array([[0.0, 0, 0], [2, 0, 0], [0.7, 1, 0], [1.3, np.cos(t), np.sin(t)]])


def test_fold_test_threshold_is_a_right_dihedral_angle():
    a, b, c, d = (np.array([i]) for i in range(4))
    assert fold_test(_hinge(180), a, b, c, d).tolist() == [False]  # flat
    assert fold_test(_hinge(100), a, b, c, d).tolist() == [False]  # sharp crease, not folded
    assert fold_test(_hinge(80), a, b, c, d).tolist() == [True]
    assert fold_test(_hinge(10), a, b, c, d).tolist() == [True]  # folded back onto itself


def test_folded_edges_and_validate_on_a_hand_made_fold():
    faces = np.array([[0, 1, 2], [1, 0, 3]])
    flat = np.array([[0.0, 0, 0], [2, 0, 0], [0.7, 1, 0], [1.3, -1, 0]])
    folded = flat.copy()
    folded[3] = [1.3, 0.9, 0.2]  # d swung over to c's side of the edge
    assert folded_edges(flat, faces).tolist() == [False]
    assert folded_edges(folded, faces).tolist() == [True]
    # units differing by 10^4 change neither verdict; nor does the embedding dimension
    scale = np.array([1.0, 1e4, 1e-2])
    assert folded_edges(flat * scale, faces).tolist() == [False]
    assert folded_edges(folded * scale, faces).tolist() == [True]
    folded6 = np.c_[folded, np.zeros((4, 3))]
    assert folded_edges(folded6, faces, np.array([0]), np.array([1])).tolist() == [True]
    assert validate(folded, faces).folded_edges == 1
    assert validate(flat, faces).folded_edges == 0


def test_vertex_manifold_on_two_octahedra_sharing_a_vertex():
    octa = np.array([[0, 2, 4], [2, 1, 4], [1, 3, 4], [3, 0, 4],
                     [2, 0, 5], [1, 2, 5], [3, 1, 5], [0, 3, 5]])
    second = np.where(octa == 0, 0, octa + 5)  # vertices 0, 6 .. 10: pinched at vertex 0
    points = np.random.default_rng(0).normal(size=(11, 3))
    one = validate(points[:6], octa)
    assert one.closed and one.consistently_oriented and one.vertex_manifold
    assert one.euler_characteristic == 2 and one.genus == 0
    both = np.r_[octa, second]
    two = validate(points, both)
    # closed and consistent: the fan test follows the corners around each vertex, and vertex
    # 0 has two fans of four corners each
    assert two.closed and two.consistently_oriented and two.n_components == 1
    assert not two.vertex_manifold and not two.is_torus
    # the same with one face reversed: not consistent, the graph search decides
    flipped = both.copy()
    flipped[9] = flipped[9, ::-1]
    r = validate(points, flipped)
    assert not r.consistently_oriented and r.orientable and not r.vertex_manifold
    assert validate(points[:6], octa[:, ::-1]).vertex_manifold


def test_validate_counts_duplicate_faces_whatever_their_vertex_order():
    faces = np.array([[0, 1, 2], [2, 1, 0], [1, 2, 3], [3, 2, 1], [1, 3, 2]])
    assert validate(np.zeros((4, 3)), faces).duplicate_faces == 3  # 1 + 2 repeats
    # so many vertices that one integer key per face would overflow: the lexsort path
    many = 2_100_001
    assert many ** 3 > np.iinfo(np.int64).max
    assert validate(np.zeros((many, 2)), faces + many - 4).duplicate_faces == 3


def test_wrap_to_the_nearest_period():
    d = np.array([0.2, 0.7, -0.7, 1.45, -3.2])
    np.testing.assert_allclose(wrap(d), [0.2, -0.3, 0.3, 0.45, -0.2], atol=1e-15)
    np.testing.assert_allclose(wrap(d * 2 * np.pi, 2 * np.pi),
                               2 * np.pi * np.array([0.2, -0.3, 0.3, 0.45, -0.2]), atol=1e-12)


# -- the Laplacian solver ---------------------------------------------------------------------

def _torus_grid_laplacian(side=40, seed=0):
    """Weighted Laplacian of a side x side periodic grid and a right-hand side with zero sums."""
    rng = np.random.default_rng(seed)
    idx = np.arange(side * side).reshape(side, side)
    edges = np.r_[np.c_[idx.ravel(), np.roll(idx, -1, 0).ravel()],
                  np.c_[idx.ravel(), np.roll(idx, -1, 1).ravel()]]
    edges = np.sort(edges, axis=1)
    lap = graph_laplacian(side * side, edges, rng.uniform(0.5, 2.0, len(edges)))
    rhs = rng.normal(size=(side * side, 2))
    return lap, rhs - rhs.mean(axis=0)


def _check_solution(lap, rhs, f):
    assert np.all(f[0] == 0)
    np.testing.assert_allclose(lap @ f, rhs, atol=1e-8 * np.abs(rhs).max())


def test_small_systems_use_superlu():
    lap, rhs = _torus_grid_laplacian()
    sol = solve_laplacian(lap, rhs)
    assert (sol.solver, sol.pardiso_error, sol.description) == ("superlu", None, "superlu")
    _check_solution(lap, rhs, sol.values)


def test_pardiso_solves_when_forced(monkeypatch):
    pytest.importorskip("pypardiso", reason="the 'fast' extra")
    if one_forms.pardiso_solver() is None:
        pytest.skip("pypardiso is installed but MKL cannot be loaded")
    lap, rhs = _torus_grid_laplacian()
    monkeypatch.setattr(one_forms, "PARDISO_MIN_UNKNOWNS", 0)
    sol = solve_laplacian(lap, rhs)
    assert (sol.solver, sol.pardiso_error, sol.description) == ("pardiso", None, "pardiso")
    _check_solution(lap, rhs, sol.values)


class _FailingPardiso:
    """Stands in for pypardiso's solver: accepts the settings, then fails or returns NaN."""

    def __init__(self, error):
        self.error, self.mtype, self.iparm = error, 11, np.zeros(64, np.int64)

    def set_matrix_type(self, t):
        self.mtype = t

    def set_iparm(self, i, v):
        self.iparm[i] = v

    def free_memory(self, everything=False):
        pass

    def solve(self, a, b):
        if self.error is not None:
            raise self.error
        return np.full(b.shape, np.nan)


def test_pardiso_failure_falls_back_to_superlu_and_says_why(monkeypatch):
    pytest.importorskip("pypardiso", reason="the 'fast' extra")
    from pypardiso.pardiso_wrapper import PyPardisoError

    lap, rhs = _torus_grid_laplacian()
    monkeypatch.setattr(one_forms, "PARDISO_MIN_UNKNOWNS", 0)
    fake = _FailingPardiso(PyPardisoError(-4))  # -4: zero pivot
    monkeypatch.setattr(one_forms, "pardiso_solver", lambda: fake)
    sol = solve_laplacian(lap, rhs)
    assert sol.solver == "superlu" and "error code -4" in sol.pardiso_error
    assert sol.description.startswith("superlu (PARDISO failed: ")
    assert fake.mtype == 11 and not fake.iparm.any()  # the shared solver's settings restored
    _check_solution(lap, rhs, sol.values)
    monkeypatch.setattr(one_forms, "pardiso_solver", lambda: _FailingPardiso(None))
    sol = solve_laplacian(lap, rhs)
    assert (sol.solver, sol.pardiso_error) == ("superlu", "non-finite solution")
    _check_solution(lap, rhs, sol.values)
    # any other exception is a bug, not a reason to fall back silently
    monkeypatch.setattr(one_forms, "pardiso_solver", lambda: _FailingPardiso(ValueError("bug")))
    with pytest.raises(ValueError):
        solve_laplacian(lap, rhs)


def test_pipeline_diagnostics_name_the_linear_solvers(monkeypatch):
    from torus_core import mesh_torus
    from torus_core.datasets import clifford_torus

    pts, _, cols = clifford_torus(300, seed=3)
    d = mesh_torus(pts, columns=cols).diagnostics
    assert d["residuals"]["linear_solver"] == "superlu"
    assert d["harmonic_map_solver"] == "superlu"
    pytest.importorskip("pypardiso", reason="the 'fast' extra")
    monkeypatch.setattr(one_forms, "PARDISO_MIN_UNKNOWNS", 0)
    if one_forms.pardiso_solver() is not None:
        d = mesh_torus(pts, columns=cols).diagnostics
        assert d["residuals"]["linear_solver"] == "pardiso"
        assert d["harmonic_map_solver"] == "pardiso"
    monkeypatch.setattr(one_forms, "pardiso_solver", lambda: _FailingPardiso(None))
    d = mesh_torus(pts, columns=cols).diagnostics
    assert d["residuals"]["linear_solver"] == "superlu (PARDISO failed: non-finite solution)"
    assert d["harmonic_map_solver"] == "superlu (PARDISO failed: non-finite solution)"
