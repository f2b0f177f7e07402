"""From a first (u, v) on the kNN graph to the final mesh: harmonic rounds and fold repair.

The one-forms of the neighbour graph give a (u, v) that is right at large scales but noisy at
the scale of the point spacing. :func:`refine` therefore

1. triangulates that (u, v) (:func:`triangulate`: Delaunay of the flat torus, or the paper's
   patches, then Lawson flips judged on the D-dimensional triangles);
2. recomputes the harmonic map on that mesh (cotangent weights, one Laplacian solve) and
   re-triangulates, by flips from the previous mesh while it is still embedded;
3. where the mesh still folds (two points much closer than the spacing swapped in (u, v)),
   re-places the folded vertices by the affine map of their surroundings and re-triangulates
   around them; then back to 2, at most :data:`HARMONIC_ROUNDS` times (a clean cloud needs one).

Everything here works on the cloud's :class:`CloudGraph`; the orchestration is in
:mod:`torus_core.pipeline`.
"""
from __future__ import annotations

from contextlib import nullcontext
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from .one_forms import harmonic_on_mesh
from .parameterization import (METRIC_EDGES, AffineSmoothing, affine_smoothing, lattice_frame,
                               parameter_metric, relocate_folded, wrapped_differences)
from .topology import Adjacency, fold_metric, folded_across
from .triangulation import (ambient_delaunay_flips, embedded_orientation, patch_delaunay,
                            periodic_delaunay, planar_delaunay_flips, retriangulate_around)

__all__ = ["HARMONIC_ROUNDS", "CloudGraph", "FlatTorusMesh", "RefinedMesh", "triangulate",
           "folded_pairs", "refine"]

#: At most this many rounds of "harmonic map on the current mesh, re-triangulate, repair folds"
#: (a clean cloud needs one).
HARMONIC_ROUNDS = 5


@dataclass(frozen=True)
class CloudGraph:
    """The (scaled) points and their neighbour graph, as every later stage needs them.

    Attributes
    ----------
    points : (n, D) float64, the scaled points
    edges : (E, 2) int64 graph edges (a < b); lengths : (E,) float64 their lengths in R^D
    neighbours, edge_id, edge_sign : (n, m) int64 neighbour table padded with -1
        (:func:`torus_core.graph.neighbour_table`)
    tangent_offsets : (n, m, 2) float64 neighbour offsets in the tangent planes
    tree : (parent, order, tree_edge), each (n,) int64, from
        :func:`torus_core.one_forms.spanning_tree`
    fold_points : (n, D) float64, the points in the metric folds are judged in
        (:func:`torus_core.topology.fold_metric`); None: ``points`` auto-scaled
    """

    points: np.ndarray
    edges: np.ndarray
    lengths: np.ndarray
    neighbours: np.ndarray
    edge_id: np.ndarray
    edge_sign: np.ndarray
    tangent_offsets: np.ndarray
    tree: tuple
    fold_points: np.ndarray | None = None

    @cached_property
    def smoothing(self) -> AffineSmoothing:
        """The :func:`torus_core.parameterization.affine_smoothing` of ``neighbours`` and
        ``tangent_offsets``, built at the first use (every smoothing of this graph's (u, v)
        shares it: ``local_affine_smoothing(uv, ..., operator=graph.smoothing)``)."""
        return affine_smoothing(self.neighbours, self.tangent_offsets)

    def fold_metric_points(self) -> np.ndarray:
        """(n, D) float64 points for the fold test, already in its metric."""
        return fold_metric(self.points) if self.fold_points is None else self.fold_points


@dataclass
class FlatTorusMesh:
    """A triangulation of (u, v) and the flat torus it was made in.

    faces : (F, 3) int64; adjacency : :class:`torus_core.topology.Adjacency` of ``faces``
    q : (n, 2) float64 lattice coordinates; lattice : (2, 2) float64 reduced lattice vectors
    (rows); metric : (2, 2) float64 from :func:`torus_core.parameterization.parameter_metric`;
    ambient_flips : flips in R^D of the last pass
    """

    faces: np.ndarray
    adjacency: Adjacency
    q: np.ndarray
    lattice: np.ndarray
    metric: np.ndarray
    ambient_flips: int


@dataclass
class RefinedMesh:
    """Result of :func:`refine`: the mesh (not yet oriented), its (u, v) and the flat torus."""

    mesh: FlatTorusMesh
    uv: np.ndarray
    fold_repair_vertices_moved: int
    #: the linear solver(s) of the harmonic map rounds (:func:`torus_core.one_forms.solve_laplacian`)
    harmonic_solver: str

    @property
    def faces(self) -> np.ndarray:
        return self.mesh.faces


def triangulate(graph: CloudGraph, uv, method="periodic", seed=0, previous=None, moved=None):
    """Mesh of ``uv`` (n, 2) in [0, 1): flips of the ``previous`` :class:`FlatTorusMesh` when it
    is still embedded (or can be mended around the ``moved`` vertices), else a new Delaunay
    triangulation (``method`` "periodic" or "patch"); then Lawson flips in R^D.

    Returns a :class:`FlatTorusMesh`.
    """
    n = len(graph.points)
    if method == "periodic":
        # the metric fit reads every step-th edge only (METRIC_EDGES): wrap just those
        step = max(1, -(-len(graph.edges) // METRIC_EDGES))
        du = None
        metric = parameter_metric(wrapped_differences(uv, graph.edges[::step]),
                                  graph.lengths[::step])
    else:
        du = wrapped_differences(uv, graph.edges)  # the one-form of uv on the graph edges
        metric = parameter_metric(du, graph.lengths)
    q, lattice, _ = lattice_frame(uv, metric)
    faces = None if previous is None else previous.faces
    adj = None if previous is None else previous.adjacency
    sign = 0
    if method == "periodic" and previous is not None:
        sign = embedded_orientation(q, lattice, faces)
        if not sign and moved is not None:
            mended = retriangulate_around(q, lattice, faces, moved, with_kept=True)
            faces, adj = (None, None) if mended is None else (mended[0], adj)
            sign = 0 if faces is None else embedded_orientation(q, lattice, faces)
            # the flip and fold tests need only look again around the mended faces
            adj = adj.renumbered(faces, n, mended[1]) if sign else None
    if sign:
        # the points moved a little and the last mesh is still embedded: flipping it to
        # Delaunay gives the same triangulation as Qhull at a fraction of the cost
        adj = Adjacency(faces, n) if adj is None else adj
        faces, _ = planar_delaunay_flips(q, lattice, faces, adjacency=adj, sign=sign)
    else:
        if method == "periodic":
            faces = periodic_delaunay(q, lattice)
        else:
            faces = patch_delaunay(n, graph.edges, du, np.linalg.cholesky(metric),
                                   graph.neighbours, graph.edge_id, graph.edge_sign, seed=seed)
        adj = Adjacency(faces, n)
    faces, n_flips = ambient_delaunay_flips(graph.points, faces, adjacency=adj,
                                            fold_points=graph.fold_metric_points())
    return FlatTorusMesh(faces=faces, adjacency=adj, q=q, lattice=lattice, metric=metric,
                         ambient_flips=n_flips)


def folded_pairs(points, mesh: FlatTorusMesh, fold_test=None):
    """Twin half-edges (h1, h2), each (P,) int64, of the edges across which ``mesh`` folds in
    R^D (:func:`torus_core.topology.folded_across`; ``points`` (n, D) already in the fold
    test's metric, :meth:`CloudGraph.fold_metric_points`), or by ``fold_test(faces, h1, h2)``
    -> (P,) bool when given. Only the edges flips touched since the last
    call on this mesh's adjacency, and the ones folded then, are tested again: the verdict
    depends on nothing else."""
    adj = mesh.adjacency
    h1 = adj.pending("fold")
    h2 = adj.twin[h1]
    folded = folded_across(points, mesh.faces, h1, h2, fold_scale=None) if fold_test is None \
        else fold_test(mesh.faces, h1, h2)
    adj.defer("fold", h1[folded])
    return h1[folded], h2[folded]


def refine(graph: CloudGraph, uv, method="periodic", seed=0, stage=None,
           fold_test=None) -> RefinedMesh:
    """Harmonic rounds and fold repair from the graph's (u, v) (module docstring).

    Parameters
    ----------
    graph : :class:`CloudGraph`; uv : (n, 2) float64 in [0, 1) from the graph's one-forms
    method : "periodic" or "patch" (the first triangulation; later ones flip from it)
    seed : seed of the patch centres
    stage : optional callable(name) -> context manager timing the "one_forms" (harmonic map)
        and "triangulation" steps
    fold_test : optional edge-local fold test for :func:`folded_pairs` (default: in R^D);
        when given, folds are not repaired by re-placing vertices (its tangent planes are in
        R^D), only by the harmonic rounds

    Returns :class:`RefinedMesh`; its faces may still fold or not be a torus (the pipeline's
    validation decides).
    """
    stage = stage or (lambda name: nullcontext())
    x = graph.points
    fx = graph.fold_metric_points()
    with stage("triangulation"):
        mesh = triangulate(graph, uv, method, seed)
    moved = 0
    solvers = []
    for _ in range(HARMONIC_ROUNDS):
        with stage("one_forms"):
            uv, _, solver = harmonic_on_mesh(x, mesh.faces, uv)
        if solver not in solvers:
            solvers.append(solver)
        with stage("triangulation"):
            mesh = triangulate(graph, uv, method, seed, previous=mesh)
            h1, h2 = folded_pairs(fx, mesh, fold_test)
            if not len(h1):
                break
            if fold_test is not None:
                # a custom fold test (an unrolled tube): the repair's tangent planes in R^D
                # would not hold the surroundings either; the harmonic rounds alone decide
                continue
            # swapped close pairs: re-place them by their surroundings; if that leaves folds,
            # smooth again (next round)
            uv_before = uv
            uv, m = relocate_folded(uv, x, mesh.faces, np.ones(len(h1), bool), (h1 // 3, h2 // 3))
            moved += m
            mesh = triangulate(graph, uv, method, seed, previous=mesh,
                               moved=np.flatnonzero(np.any(uv != uv_before, axis=1)))
            if not len(folded_pairs(fx, mesh, fold_test)[0]):
                break
    return RefinedMesh(mesh=mesh, uv=uv, fold_repair_vertices_moved=int(moved),
                       harmonic_solver=", ".join(solvers))
