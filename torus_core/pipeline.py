"""The whole method in one call: ``mesh_torus(points) -> TorusMesh``.

Stages (one module each): graph -> tangent planes and co-closedness weights -> cycles ->
homology (which cycles are the loops) -> one_forms -> parameterization -> triangulation ->
orientation (sidedness) -> validation. ``diagnostics["stage_seconds"]`` times them; the harmonic
map on the first mesh (a one-form solve) counts as ``one_forms``, its triangulations as
``triangulation``. On the fast path the subsample's exact run starts in a second thread before
the graph stage (it needs nothing from the full graph); ``cycles`` is the time spent waiting for
it plus the extension to all points.
"""
from __future__ import annotations

import time
from concurrent.futures import ThreadPoolExecutor
from contextlib import contextmanager

import numpy as np

from .cycles import cycle_incidence, minimum_cycle_basis
from .errors import InputError, NonManifoldError, NotATorusError, ParameterizationFoldError
from .graph import (check_points, knn_graph, merge_duplicates, neighbour_table, scale_points,
                    tangent_planes)
from .homology import check_surface_dimension, loop_candidates, not_a_torus_after_tries
from .coarse import (extend_parameterization, graph_loop, loop_region, subsample,
                     wrapped_differences)
from .one_forms import (coclosed_representative, harmonic_on_mesh, harmonic_one_forms,
                        mean_value_weights, spanning_tree, symmetric_edge_weights)
from .orientation import orient_faces
from .parameterization import (integrate_one_forms, lattice_frame, local_affine_smoothing,
                               parameter_metric, relocate_folded)
from .result import TorusMesh
from .triangulation import (Adjacency, _orientation, ambient_delaunay_flips,
                            embedded_orientation, patch_delaunay, periodic_delaunay,
                            planar_delaunay_flips, retriangulate_around)
from .validation import _folded_across, validate

__all__ = ["DEFAULT_K", "TRIANGULATIONS", "CYCLE_MODES", "EXACT_MAX_POINTS", "mesh_torus"]

#: Default number of nearest neighbours (see README, "Choosing k").
DEFAULT_K = 10
TRIANGULATIONS = ("periodic", "patch")
CYCLE_MODES = ("auto", "exact", "fast")
#: ``cycles="auto"`` uses the exact minimum cycle basis up to this many points.
EXACT_MAX_POINTS = 5000
#: At most this many rounds of "harmonic map on the current mesh, re-triangulate, repair folds"
#: (a clean cloud needs one).
HARMONIC_ROUNDS = 5


class _Stages:
    """Per-stage wall times and progress reporting."""

    STAGES = ["graph", "tangent_planes", "cycles", "one_forms", "parameterization", "triangulation", "orientation",
              "validation"]

    def __init__(self, progress):
        self.progress = progress
        self.times = {}

    @contextmanager
    def __call__(self, name):
        i = self.STAGES.index(name)
        self.fraction = max(getattr(self, "fraction", 0.0), i / len(self.STAGES))
        if self.progress:  # monotone even when stages repeat for another pair of loops
            self.progress(name, self.fraction)
        t0 = time.perf_counter()
        yield
        self.times[name] = self.times.get(name, 0.0) + time.perf_counter() - t0
        if self.progress and i == len(self.STAGES) - 1:
            self.progress("done", 1.0)


def mesh_torus(points, *, k=None, scale="none", columns=None, triangulation="periodic",
               cycles="auto", seed=0, progress=None) -> TorusMesh:
    """Mesh a point cloud sampled from a 2-torus in R^D.

    Parameters
    ----------
    points : (N, D) float array, D >= 3, N >= 50; every distinct point becomes a vertex
    k : int, neighbours per point for the kNN graph (default :data:`DEFAULT_K`)
    scale : "none", "standardize" or D positive weights, applied before distances
    columns : D coordinate names (default ``dim_0 ...``)
    triangulation : "periodic" (global Delaunay of the flat torus) or "patch" (the paper's
        BFS patches, merged)
    cycles : "exact" (the paper: minimum cycle basis of the whole graph), "fast" (the exact
        method on a subsample gives the cohomology class, see :mod:`torus_core.coarse`; same
        result up to a lattice change of basis) or "auto" (exact up to
        :data:`EXACT_MAX_POINTS` points, else fast)
    seed : seed of the random patch centres and of the fast path's subsample
    progress : optional callable(stage: str, fraction: float)

    Returns
    -------
    TorusMesh with vertices (N, D) = the input points, faces (F, 3) consistently oriented,
    uv (N, 2) in [0, 1), the two non-trivial cycles and diagnostics.

    Raises
    ------
    InputError (NaN, too few points, D < 3, bad options), DisconnectedGraphError,
    NotATorusError (sphere, curve, higher genus, ...), ParameterizationFoldError.
    Exact duplicate rows are merged (``input_index`` maps vertices to input rows and
    ``diagnostics["merged_duplicates"]`` says how many).
    """
    stage = _Stages(progress)
    k = DEFAULT_K if k is None else k
    if isinstance(k, bool) or not isinstance(k, (int, np.integer)):
        raise InputError(f"k must be an integer number of neighbours, not {k!r}")
    if triangulation not in TRIANGULATIONS:
        raise InputError(f"triangulation must be one of {', '.join(TRIANGULATIONS)}, not "
                         f"{triangulation!r}")
    if cycles not in CYCLE_MODES:
        raise InputError(f"cycles must be one of {', '.join(CYCLE_MODES)}, not {cycles!r}")
    raw, cols = check_points(points, columns)
    unique, kept, _ = merge_duplicates(raw)
    merged = len(raw) - len(unique)
    check_points(unique, cols)
    x, factors = scale_points(unique, scale)
    n = len(x)
    diag = {"n_input": int(len(raw)), "n_vertices": int(n), "dimension": int(x.shape[1]),
            "merged_duplicates": int(merged), "k": int(k), "scale_factors": factors.tolist(),
            "triangulation": triangulation}

    mode = cycles if cycles != "auto" else ("exact" if n <= EXACT_MAX_POINTS else "fast")
    diag["cycles"] = mode
    if mode == "fast":
        # the subsample's exact run needs nothing from the full graph: run it alongside
        sub = subsample(n, seed=seed)
        pool = ThreadPoolExecutor(1)
        coarse_run = pool.submit(mesh_torus, x[sub], k=k, cycles="exact", seed=seed)
        pool.shutdown(wait=False)
    with stage("graph"):
        edges, lengths = knn_graph(x, int(k))
        nbr, eid, sgn = neighbour_table(n, edges)
        tree = spanning_tree(n, edges)
    with stage("tangent_planes"):
        _, eig, offsets2d = tangent_planes(x, nbr)
        aspect = check_surface_dimension(eig)
        edge_weights = symmetric_edge_weights(eid, mean_value_weights(offsets2d, nbr), len(edges))
    diag.update(n_edges=int(len(edges)), median_edge_length=float(np.median(lengths)),
                local_aspect=aspect)
    geometry = (x, edges, lengths, nbr, eid, sgn, offsets2d, tree)

    if mode == "fast":
        with stage("cycles"):
            coarse = coarse_run.result()
            uv0, nearest = extend_parameterization(x, sub, coarse.faces, coarse.uv)
            omega0 = wrapped_differences(uv0, edges)
            loop_vertices = [graph_loop(x, edges, lengths, sub[c],
                                        loop_region(coarse.faces, c, nearest))
                             for c in (coarse.toroidal_cycle, coarse.poloidal_cycle)]
        diag.update(subsample_size=int(len(sub)),
                    subsample_stage_seconds=coarse.diagnostics["stage_seconds"])
        with stage("one_forms"):
            omega, co_res = coclosed_representative(n, edges, edge_weights, omega0)
        diag["residuals"] = {"coclosedness_max_relative": co_res}
        faces, uv, extra = _mesh_from_forms(geometry, omega, triangulation, seed, stage)
        diag.update(extra)
        lens = [float(lengths_of_loop(x, c)) for c in loop_vertices]
        order = np.argsort(lens)[::-1]
        tor, pol = (loop_vertices[i] for i in order)
        diag.update(toroidal_cycle_length=max(lens), poloidal_cycle_length=min(lens))
        diag["stage_seconds"] = stage.times
        return TorusMesh(vertices=unique, faces=faces, uv=uv, columns=cols, toroidal_cycle=tor,
                         poloidal_cycle=pol, graph_edges=edges, input_index=kept,
                         diagnostics=diag)

    with stage("cycles"):
        basis = minimum_cycle_basis(n, edges, lengths)
        cw = np.array([c.weight for c in basis])
        pairs, gap = loop_candidates(cw)
    diag.update(n_cycles=len(basis), cycle_gap_ratio=gap, longest_local_cycle_length=float(cw[-3]),
                cycle_length_histogram=np.bincount([len(c.vertices) for c in basis]).tolist())

    reasons = []
    for i_tor, i_pol in pairs:
        short = [c for i, c in enumerate(basis) if i not in (i_tor, i_pol)]
        loops = [basis[i_tor], basis[i_pol]]
        try:
            with stage("one_forms"):
                omega, residuals = harmonic_one_forms(
                    n, edges, edge_weights, cycle_incidence(short, len(edges)),
                    cycle_incidence(loops, len(edges)), tree=tree)
            faces, uv, extra = _mesh_from_forms(geometry, omega, triangulation, seed, stage)
        except (ParameterizationFoldError, NotATorusError, NonManifoldError) as e:
            reasons.append(str(e))
            continue
        break
    else:
        diag["stage_seconds"] = stage.times
        raise not_a_torus_after_tries(cw, reasons)
    diag["residuals"] = residuals
    diag.update(extra)
    diag.update(loop_pairs_tried=len(reasons) + 1, toroidal_cycle_length=float(loops[0].weight),
                poloidal_cycle_length=float(loops[1].weight))
    diag["stage_seconds"] = stage.times
    tor = loops[0].vertices
    pol = loops[1].vertices
    return TorusMesh(vertices=unique, faces=faces, uv=uv, columns=cols, toroidal_cycle=tor,
                     poloidal_cycle=pol, graph_edges=edges, input_index=kept, diagnostics=diag)


def _folded_pairs(x, faces, adj):
    """Half-edge pairs (h1, h2) of the folded edges of the mesh (dihedral test). Only the edges
    flips touched since the last call on this adjacency, and the ones folded then, are tested
    again: the verdict depends on nothing else."""
    if "fold" in adj.recheck:
        h1 = adj.canonical(np.concatenate(adj.recheck["fold"] + [np.zeros(0, np.int64)]))
    else:
        h1 = adj.pairs()[0]
    h2 = adj.twin[h1]
    folded = _folded_across(x, faces, h1, h2)
    adj.recheck["fold"] = [h1[folded]]
    return h1[folded], h2[folded]


def lengths_of_loop(x, loop):
    """Length in R^D of the closed walk ``loop``."""
    d = x[np.roll(loop, -1)] - x[loop]
    return np.sqrt(np.einsum("ij,ij->i", d, d)).sum()


def _mesh_from_forms(geometry, omega, triangulation, seed, stage):
    """(u, v) from the one-forms -> triangulation -> orientation -> validation.
    Raises ParameterizationFoldError / NotATorusError if it fails."""
    x, edges, lengths, nbr, eid, sgn, offsets2d, tree = geometry
    n = len(x)
    diag = {}
    with stage("parameterization"):
        uv = np.mod(integrate_one_forms(tree[0], tree[2], edges, omega), 1.0)
        uv, smoothed = local_affine_smoothing(uv, nbr, offsets2d)
    diag["local_smoothing_max_shift"] = smoothed

    def triangulate(uv, previous=None, adj=None, moved=None):
        """Mesh of uv: flips of the previous mesh when it is still embedded (or can be mended
        around the ``moved`` vertices), else a new Delaunay triangulation; then flips in R^D.
        Returns (faces, adjacency, q, lattice, metric, flips in R^D)."""
        du = uv[edges[:, 1]] - uv[edges[:, 0]]
        du -= np.round(du)  # the one-form of uv on the graph edges
        metric = parameter_metric(du, lengths)
        q, lattice, _ = lattice_frame(uv, metric)
        sign = 0
        if triangulation == "periodic" and previous is not None:
            sign = embedded_orientation(q, lattice, previous)
            if not sign and moved is not None:
                previous, adj = retriangulate_around(q, lattice, previous, moved), None
                sign = 0 if previous is None else embedded_orientation(q, lattice, previous)
        if sign:
            # the points moved a little and the last mesh is still embedded: flipping it to
            # Delaunay gives the same triangulation as Qhull at a fraction of the cost
            adj = Adjacency(previous, n) if adj is None else adj
            faces, _ = planar_delaunay_flips(q, lattice, previous, adjacency=adj, sign=sign)
        else:
            if triangulation == "periodic":
                faces = periodic_delaunay(q, lattice)
            else:
                faces = patch_delaunay(n, edges, du, np.linalg.cholesky(metric), nbr, eid, sgn,
                                       seed=seed)
            adj = Adjacency(faces, n)
        faces, n_flips = ambient_delaunay_flips(x, faces, adjacency=adj)
        return faces, adj, q, lattice, metric, n_flips

    # first mesh from the kNN-graph one-forms, then the harmonic map on that mesh (cotangent
    # weights, a one-form solve) and the triangulation of its parameterization
    with stage("triangulation"):
        faces, adj, *_ = triangulate(uv)
    moved = 0
    for rnd in range(HARMONIC_ROUNDS):
        with stage("one_forms"):
            uv, _ = harmonic_on_mesh(x, faces, uv)
        with stage("triangulation"):
            faces, adj, q, lattice, metric, n_flips = triangulate(uv, faces, adj)
            h1, h2 = _folded_pairs(x, faces, adj)
            if not len(h1):
                break
            # swapped close pairs: re-place them by their surroundings; if that leaves folds,
            # smooth again (next round)
            uv_before = uv
            uv, m = relocate_folded(uv, x, faces, np.ones(len(h1), bool), (h1 // 3, h2 // 3))
            moved += m
            faces, adj, q, lattice, metric, n_flips = triangulate(
                uv, faces, adj, moved=np.flatnonzero(np.any(uv != uv_before, axis=1)))
            if not len(_folded_pairs(x, faces, adj)[0]):
                break
    diag["fold_repair_vertices_moved"] = int(moved)
    diag.update(parameter_metric=metric.tolist(), lattice=lattice.tolist(),
                ambient_flips=int(n_flips))

    with stage("orientation"):
        faces, _, _ = orient_faces(faces)  # the paper's sidedness propagation
        # deterministic global sign: counter-clockwise in the parameter plane
        area = _orientation(q, lattice, faces)
        if np.sum(area < 0) > np.sum(area > 0):
            faces = faces[:, ::-1].copy()
        diag["parameter_folds_after_flips"] = int(min(np.sum(area < 0), np.sum(area > 0)))

    with stage("validation"):
        report = validate(x, faces)
    diag["validation"] = report.as_dict()
    if report.folded_edges:
        raise ParameterizationFoldError(
            f"the mesh folds over itself across {report.folded_edges} edge(s) even after edge "
            "flips: the parameterization is not injective there; try a larger k, --scale "
            "standardize, or a denser sample")
    if not report.is_torus:
        raise NotATorusError(
            "the triangulation is not a closed genus-1 surface on all points ("
            f"Euler characteristic {report.euler_characteristic}, closed={report.closed}, "
            f"manifold={report.vertex_manifold}, unused points={report.unreferenced_vertices})")
    return faces, uv, diag
