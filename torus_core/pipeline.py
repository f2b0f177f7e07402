"""The whole method in one call: ``mesh_torus(points) -> TorusMesh``.

The paper's steps, one module each:

0. the input: checked, duplicates merged, columns scaled (:mod:`torus_core.graph`; the
   default ``scale="auto"`` decides per cloud);
1. the k-nearest-neighbour graph, tangent planes and co-closedness weights
   (:mod:`~torus_core.graph`, :func:`~torus_core.one_forms.mean_value_weights`);
2. the minimum cycle basis and the two non-trivial loops (:mod:`~torus_core.cycles`,
   :mod:`~torus_core.homology`), or on the fast path the cohomology class from a subsample
   (:mod:`~torus_core.coarse`);
3. two harmonic one-forms (:mod:`~torus_core.one_forms`);
4. their integral, a doubly periodic (u, v) (:mod:`~torus_core.parameterization`);
5. the Delaunay triangulation of the flat torus, the harmonic map on that mesh and the fold
   repair (:mod:`~torus_core.triangulation`, :mod:`~torus_core.refinement`);
6. sidedness (:mod:`~torus_core.orientation`);
7. validation (:mod:`~torus_core.validation`).

When a step refuses the cloud for a reason another neighbourhood size could fix, the next
setting is tried (:mod:`torus_core.attempts`). ``diagnostics["stage_seconds"]`` times them
(summed over attempts); the harmonic map on the first mesh (a one-form
solve) counts as ``one_forms``, its triangulations as ``triangulation``. On the fast path the
subsample's exact run starts in a second thread before the graph stage (it needs nothing from
the full graph); ``cycles`` is the time spent waiting for it plus the extension to all points.
"""
from __future__ import annotations

import time
from concurrent.futures import ThreadPoolExecutor
from contextlib import ExitStack, contextmanager, nullcontext
from dataclasses import dataclass, replace

import numpy as np
from scipy.spatial import cKDTree

from ._blas import with_one_openblas_thread
from ._memory import LARGE_ARRAY_POINTS, keep_small_arrays, large_array_memory, release_freed
from .cell_span import cell_span, certified_loops
from .coarse import extend_parameterization, graph_loop, loop_region, subsample
from .cycles import cycle_incidence, minimum_cycle_basis
from .denoise import fold_positions
from .errors import (InputError, NonManifoldError, NotATorusError, ParameterizationFoldError,
                     TorusMeshError)
from .attempts import (K_CANDIDATES, MIN_ATTEMPTS, MIN_ATTEMPTS_THIN, Attempt, candidates,
                       run_attempts, subsample_floor, thin_loop_first, with_tube_winding)
from .graph import (auto_scale, check_points, knn_graph, merge_duplicates, merge_near_duplicates,
                    neighbour_table, scale_points, tangent_planes)
from .homology import (POINTS_AROUND_NEEDED, check_surface_dimension, hole_likeness,
                       loop_candidates,
                       not_a_torus_after_tries, thin_loop_estimate, under_sampled_error)
from .one_forms import (analyse_graph_laplacian, coclosed_representative, harmonic_one_forms,
                        mean_value_weights, prepare_graph_laplacian, spanning_tree,
                        symmetric_edge_weights)
from .orientation import orientation_flips
from .parameterization import integrate_one_forms, local_affine_smoothing, wrapped_differences
from .refinement import HARMONIC_ROUNDS, CloudGraph, FlatTorusMesh, refine
from .result import TorusMesh
from .topology import mesh_edges
from .triangulation import flat_torus_areas
from .tube_winding import (frame_neighbours, tube_angles, tube_basis, tube_chart_fold_test,
                           tube_chart_offsets, tube_frames, product_frames)
from .validation import ValidationReport, validate

__all__ = ["DEFAULT_K", "MAX_K", "TRIANGULATIONS", "CYCLE_MODES", "EXACT_MAX_POINTS",
           "HARMONIC_ROUNDS", "STAGES", "mesh_torus", "lengths_of_loop"]

#: Default number of nearest neighbours (see README, "Choosing k").
DEFAULT_K = K_CANDIDATES[0]
TRIANGULATIONS = ("periodic", "patch")
CYCLE_MODES = ("auto", "exact", "fast", "cells")
#: A refused cloud with fewer than this fraction of the points around its thinner loop that
#: meshing needs is refused at once (no other neighbourhood size can resolve it).
HOPELESS_FRACTION = 0.7
#: A cloud refused by every attempt is called under-sampled when the thin-loop estimate is
#: below this many times the need: the estimate reads 5-17 % high on CR3BP tori (measured
#: against the true angles: 9.4-9.8 on a trajectory cloud with 8.0 around).
REFUSED_FRACTION = 1.1
#: A refused cloud with fewer than this many times the needed points around its thinner loop
#: tries the smaller neighbourhoods next (:func:`torus_core.attempts.thin_loop_first`).
REORDER_FRACTION = 1.2
#: Largest k accepted. The cycle stage enumerates the graph's ~n k^2 / 6 triangles: 2,000
#: points take about 5x the time of k = 10 at k = 50, 10x at k = 80 (docs/speed.md).
MAX_K = 60
#: ``cycles="auto"`` uses the exact minimum cycle basis up to this many points.
EXACT_MAX_POINTS = 5000
#: The timed stages, in order (keys of ``diagnostics["stage_seconds"]``).
STAGES = ("graph", "tangent_planes", "cycles", "one_forms", "parameterization", "triangulation",
          "orientation", "validation")


class StageTimer:
    """Per-stage wall times and progress reporting: ``with timer("graph"): ...``;
    ``release_memory``: the timer of a whole run (not of a subsample's run beside it) calls
    :func:`torus_core._memory.release_freed` as each stage starts for the first time."""

    def __init__(self, progress=None, release_memory=False):
        self.progress = progress
        self.release_memory = release_memory
        self.times = {}
        self.fraction = 0.0

    @contextmanager
    def __call__(self, name):
        i = STAGES.index(name)
        self.fraction = max(self.fraction, i / len(STAGES))
        if self.progress:  # monotone even when stages repeat for another pair of loops
            self.progress(name, self.fraction)
        if self.release_memory and name not in self.times:
            # a large cloud, a stage's first start: what the stages before it left free goes
            # back to the kernel (torus_core._memory; at every start the harmonic rounds
            # would fault their memory in again each time)
            release_freed()
        t0 = time.perf_counter()
        yield
        self.times[name] = self.times.get(name, 0.0) + time.perf_counter() - t0
        if self.progress and i == len(STAGES) - 1:
            self.progress("done", 1.0)


@dataclass(frozen=True)
class Loops:
    """The two non-trivial cycles: vertex sequences (L,) int64 (closed walks) and lengths."""

    toroidal: np.ndarray
    poloidal: np.ndarray
    toroidal_length: float
    poloidal_length: float


@dataclass
class MeshedForms:
    """Steps 4-7 from a pair of one-forms: the oriented, validated mesh, its (u, v) and the
    diagnostics of those steps."""

    faces: np.ndarray
    uv: np.ndarray
    diagnostics: dict


@with_one_openblas_thread
def mesh_torus(points, *, k=None, scale="auto", columns=None, triangulation="periodic",
               cycles="auto", seed=0, progress=None) -> TorusMesh:
    """Mesh a point cloud sampled from a 2-torus in R^D.

    Parameters
    ----------
    points : (N, D) float array, D >= 3, N >= 50; every distinct point becomes a vertex
    k : int, neighbours per point for the kNN graph. Default None: :data:`DEFAULT_K` first,
        then the other candidates of :mod:`torus_core.attempts` when a refusal could be fixed
        by another neighbourhood size (within about 3x the time of one attempt). An explicit k
        means exactly that k.
    scale : "auto" (default: :func:`torus_core.graph.auto_scale` brings unit groups such as km
        and km/s to comparable spreads and leaves one-unit clouds alone), "none",
        "standardize" or D positive weights, applied before distances
    columns : D coordinate names (default ``dim_0 ...``)
    triangulation : "periodic" (global Delaunay of the flat torus) or "patch" (the paper's
        BFS patches, merged)
    cycles : "exact" (the paper: minimum cycle basis of the whole graph), "cells" (the short
        cycles' span from the graph's triangles and hole cycles, used when it is proven equal
        to the exact one, see :mod:`torus_core.cell_span`; else the exact path runs), "fast"
        (the exact method on a subsample gives the cohomology class, see
        :mod:`torus_core.coarse`; same result up to a lattice change of basis) or "auto"
        ("cells" up to :data:`EXACT_MAX_POINTS` points, else fast)
    seed : seed of the random patch centres and of the fast path's subsample
    progress : optional callable(stage: str, fraction: float)

    Returns
    -------
    TorusMesh with vertices (M, D) = the distinct input points, faces (F, 3) consistently
    oriented, uv (M, 2) in [0, 1), the two non-trivial cycles and diagnostics
    (``diagnostics["scale"]``: what the scaling chose; ``diagnostics["attempts"]``: the
    settings tried, with their refusals).

    Raises
    ------
    InputError (NaN, too few points, D < 3, bad options), DisconnectedGraphError,
    NotATorusError (sphere, curve, higher genus, ...), ParameterizationFoldError; after
    automatic attempts the message lists every setting tried.
    Exact duplicate rows, and rows closer than :data:`torus_core.graph.DUPLICATE_TOLERANCE`
    times the median nearest-neighbour spacing (in the scaled coordinates), are merged
    (``input_index`` maps vertices to input rows, ``diagnostics["merged_duplicates"]`` says
    how many, ``diagnostics["duplicate_radius"]`` within which distance).
    """
    stage = StageTimer(progress, release_memory=True)
    _check_options(k, triangulation, cycles, seed)
    # 0. the input
    raw, cols = check_points(points, columns)
    # temporaries reuse the heap instead of fresh pages (torus_core._memory): a small cloud's
    # through glibc's own dynamic threshold, a large cloud's while the setting holds
    keep_small_arrays()
    with large_array_memory(len(raw) >= LARGE_ARRAY_POINTS):
        return _mesh_points(raw, cols, k, scale, triangulation, cycles, seed, stage, progress)


def _mesh_points(raw, cols, k, scale, triangulation, cycles, seed, stage, progress):
    """:func:`mesh_torus` on its checked points ``raw`` (N, D) float64 with their column
    names, the options checked too."""
    unique, kept, _ = merge_duplicates(raw)
    check_points(unique, cols)
    # folds are judged in the metric auto_scale picks, whatever ``scale`` is: a change of
    # units cannot fold a surface, and neither can noise on a near-constant column
    choice = auto_scale(unique, cols)
    if isinstance(scale, str) and scale == "auto":
        x, factors = unique * choice.factors, choice.factors
        scale_note = f"auto: {choice.description}"
    else:
        x, factors = scale_points(unique, scale)
        scale_note = scale if isinstance(scale, str) else "weights"
    # one search tree of x serves the duplicate merge, the noise test and the kNN graph (each
    # build is ~1 s at 10^6 points) as long as those look at these very points
    tree = cKDTree(x)
    near, _, radius = merge_near_duplicates(x, tree=tree)
    if len(near) < len(x):
        unique, kept, x = unique[near], kept[near], x[near]
        check_points(unique, cols)
        tree = cKDTree(x)
    fold_x = unique * choice.factors
    # a noisy cloud's spikes are not folds: every step (graph, tangent planes, harmonic map,
    # flips, fold test) then works on locally denoised positions; the vertices stay the input
    denoised, noise = fold_positions(fold_x, seed=seed,
                                     tree=tree if np.array_equal(fold_x, x) else None)
    if noise.noisy:
        x = x + (denoised - fold_x) * (factors / choice.factors)
        fold_x = denoised
        tree = None
    n = len(x)
    if k is not None and not 3 <= k < n:
        raise InputError(f"k = {k} neighbours is not usable for {n} points; use 3 <= k < N "
                         "(typical: 8 to 14)")
    mode = cycles if cycles != "auto" else ("cells" if n <= EXACT_MAX_POINTS else "fast")
    if progress and scale_note.startswith("auto") and np.any(factors != 1.0):
        progress(f"scale {scale_note}", 0.0)  # what the automatic scaling chose, when it scaled
    thin_memo = []

    def thin_loop():
        """The thin-loop estimate of the cloud (computed once, when first needed)."""
        if not thin_memo:
            thin_memo.append(thin_loop_estimate(x, seed=seed))
        return thin_memo[0]

    def points_around():
        """Points around the thin loop by the estimate; None when the cloud has no thin loop."""
        thin = thin_loop()
        return None if thin is None else thin.points_around

    floor = None
    if mode == "fast" and cycles == "auto":
        # a thin torus: the estimate sizes the subsample so that it keeps the thin loop, or
        # picks the exact path on every point when no subsample much smaller than the cloud does
        floor = subsample_floor(points_around(), n)
    settings = candidates(k, mode == "fast", min_subsample=floor, n_points=n)
    tried = []

    def attempt(setting):
        if progress and tried:
            progress(f"retry with {setting.label()}", stage.fraction)
        tried.append(setting)
        # a setting without a subsample runs on every point: the default exact path
        # ("cells") unless the user asked for the paper's "exact"
        if setting.tube_winding:
            return _mesh_attempt(x, fold_x, setting, "tube", triangulation, seed, stage, tree,
                                 points_around=points_around())
        return _mesh_attempt(x, fold_x, setting, "exact" if mode == "exact" else "cells",
                             triangulation, seed, stage, tree)

    def under_sampled(e, margin=1.0):
        """UnderSampledError when the refused cloud is a tube with too few points around
        (a torus too thin for its sampling looks locally 3D or has no clear loops)."""
        if not isinstance(e, (NotATorusError, ParameterizationFoldError, NonManifoldError)) \
                or "one-dimensional" in str(e):
            return None
        thin = thin_loop()
        if thin is None or thin.points_around >= margin * POINTS_AROUND_NEEDED:
            return None
        log = getattr(e, "attempts", None)
        return under_sampled_error(thin, n, f" (tried {log.labels()})" if log else "")

    def replan(error, rest):
        """After the first refusal: a barely sampled thin loop tries k = 8 next; an
        under-sampled one needs fewer attempts before the time budget may stop them."""
        thin = thin_loop()
        around = np.inf if thin is None else thin.points_around / POINTS_AROUND_NEEDED
        rest = thin_loop_first(rest) if around < REORDER_FRACTION else rest
        # a random thin tube: the thin loop's copies among the short cycles, told by winding
        rest = with_tube_winding(rest, points_around(), n,
                                 product_like=thin is None and product_frames(x) is not None)
        return rest, MIN_ATTEMPTS_THIN if around < 1.0 else MIN_ATTEMPTS

    try:
        # far below the need no other k helps: refuse after the first attempt
        out, log = run_attempts(attempt, settings, n,
                                automatic_k=k is None,
                                hopeless=lambda e: under_sampled(e, HOPELESS_FRACTION),
                                replan=replan)
    except TorusMeshError as e:
        verdict = under_sampled(e, REFUSED_FRACTION)
        if verdict is not None:
            raise verdict from None
        raise
    diag = {"n_input": int(len(raw)), "n_vertices": int(n), "dimension": int(x.shape[1]),
            "merged_duplicates": int(len(raw) - n), "duplicate_radius": radius,
            "k": int(out.k), "scale": scale_note, "scale_factors": factors.tolist(),
            "triangulation": triangulation, "cycles": mode, "attempts": log.as_list(),
            "noise": noise.as_dict()}  # "cycles": the attempt's own word where it has one
    diag.update(out.diagnostics)
    diag["stage_seconds"] = stage.times
    return TorusMesh(vertices=unique, faces=out.meshed.faces, uv=out.meshed.uv, columns=cols,
                     toroidal_cycle=out.loops.toroidal, poloidal_cycle=out.loops.poloidal,
                     graph_edges=out.graph_edges, input_index=kept, diagnostics=diag)


@dataclass
class AttemptResult:
    """One successful attempt: its k, mesh, loops, graph edges (E, 2) int64, diagnostics."""

    k: int
    meshed: MeshedForms
    loops: Loops
    graph_edges: np.ndarray
    diagnostics: dict


def _mesh_attempt(x, fold_x, setting, exact_mode, triangulation, seed, stage,
                  tree=None, points_around=None) -> AttemptResult:
    """Steps 1-7 on the scaled, distinct points x (n, D) with the neighbourhood size and graph
    of ``setting`` (:class:`torus_core.attempts.Attempt`): the fast path when it has a
    subsample size, else ``exact_mode`` ("cells", "exact" or "tube": the tube winding, for
    a cloud with about ``points_around`` points around its thin loop, None: product-like)
    on every point; folds judged on ``fold_x`` (n, D); ``tree`` an optional cKDTree of x."""
    k = setting.k
    diag = {}
    fast = bool(setting.subsample)
    if fast:
        # the subsample's choice and exact run need nothing from the full graph: run them
        # alongside (the farthest-point choice is a sequential loop, 0.1 s at 10^5 points)
        pool = ThreadPoolExecutor(1)
        coarse_run = pool.submit(_subsample_run, x, fold_x, setting.subsample, k,
                                 triangulation, seed)
        pool.shutdown(wait=False)
    if not fast and exact_mode == "cells":
        # the cells path's parts that do not wait for each other share a worker thread: the
        # cell span needs only the edges (it runs while the worker finds the tangent planes
        # and factorizes the Laplacian of their weights), the loops' lower bound only omega
        cells_info = {}

        def beside(edges, lengths, executor, weights):
            laplacian = executor.submit(lambda: prepare_graph_laplacian(len(x), edges, weights()))
            return cell_span(len(x), edges, lengths, stats=cells_info,
                             executor=executor), laplacian

        with ThreadPoolExecutor(1) as pool:
            graph, edge_weights, _, (span, laplacian) = _neighbour_graph(
                x, k, stage, diag, fold_x, setting.graph, tree, beside=beside, executor=pool)
            done = _mesh_cells(graph, edge_weights, span, cells_info, triangulation, seed,
                               stage, diag, pool, laplacian.result)
        meshed, loops = done or _mesh_exact(graph, edge_weights, triangulation, seed, stage, diag)
        return AttemptResult(k, meshed, loops, graph.edges, diag)
    # 1. the neighbour graph and the co-closedness weights
    graph, edge_weights, analysis, _ = _neighbour_graph(x, k, stage, diag, fold_x, setting.graph,
                                                        tree, analyse=fast)
    # 2. - 7. cycles, one-forms, (u, v), mesh, sidedness, validation
    if fast:
        with analysis or nullcontext():
            meshed, loops = _mesh_fast(graph, edge_weights, coarse_run.result, triangulation,
                                       seed, stage, diag, analysis)
    elif exact_mode == "tube":
        meshed, loops = _mesh_tube(graph, edge_weights, triangulation, seed, stage, diag,
                                   points_around)
    else:
        meshed, loops = _mesh_exact(graph, edge_weights, triangulation, seed, stage, diag)
    return AttemptResult(k, meshed, loops, graph.edges, diag)


def _subsample_run(x, fold_x, size, k, triangulation, seed):
    """The fast path's subsample (size,) int64 of the points x (n, D) and its
    :func:`_subsample_attempt`."""
    sub = subsample(len(x), size=size, seed=seed, points=x)
    return sub, _subsample_attempt(x[sub], fold_x[sub], k, triangulation, seed)


def _subsample_attempt(x, fold_x, k, triangulation, seed) -> AttemptResult:
    """The fast path's exact run on the subsample x (s, D): one attempt at exactly k (the
    caller's attempts vary k and the subsample), its stage times in its diagnostics.

    The run is the cells path (:mod:`torus_core.cell_span`, the exact path's span where it is
    proven equal, else the minimum cycle basis): the same mesh and class as the minimum cycle
    basis, 3-4x faster at 1,500 points (docs/speed.md), the wait that dominated the fast path
    at 10^4 points. Its loops may differ from the basis's by a change of lattice basis."""
    stage = StageTimer()
    out = _mesh_attempt(x, fold_x, Attempt(k), "cells", triangulation, seed, stage)
    out.diagnostics["stage_seconds"] = stage.times
    return out


def _check_options(k, triangulation, cycles, seed):
    """InputError for a bad option (k None: automatic)."""
    if k is None:
        k = DEFAULT_K
    elif isinstance(k, bool) or not isinstance(k, (int, np.integer)):
        raise InputError(f"k must be an integer number of neighbours, not {k!r}")
    if k > MAX_K:
        raise InputError(f"k = {k} is above {MAX_K}: the cycle stage costs about k^2 (the "
                         f"graph's triangles; k = 50 already takes ~5x the time of k = 10); "
                         f"k = 10 to 20 suits most clouds, denser sampling helps more than a "
                         f"larger k")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise InputError(f"seed must be a non-negative integer, not {seed!r}")
    if triangulation not in TRIANGULATIONS:
        raise InputError(f"triangulation must be one of {', '.join(TRIANGULATIONS)}, not "
                         f"{triangulation!r}")
    if cycles not in CYCLE_MODES:
        raise InputError(f"cycles must be one of {', '.join(CYCLE_MODES)}, not {cycles!r}")


def _neighbour_graph(x, k, stage, diag, fold_x=None, kind="knn", search_tree=None,
                     analyse=False, beside=None, executor=None):
    """Step 1: kNN graph, spanning tree, tangent planes and symmetric mean value weights
    (``search_tree`` an optional cKDTree of x). Returns (CloudGraph, edge weights (E,) float64,
    the graph Laplacian's :func:`~torus_core.one_forms.analyse_graph_laplacian` when
    ``analyse`` (it runs beside the tangent planes; None without PARDISO), the result of
    ``beside``).

    ``beside``: optional callable (edges, lengths, executor, weights) -> anything, timed as
    the "cycles" stage; it runs in this thread while the one worker of ``executor`` (required
    with it) finds the tangent planes (it may give that worker more work: it is free once
    they are done; ``weights()`` returns the edge weights (E,) float64, waiting for them: a
    job it gives the worker may call it). A surface test failure is raised after it
    returns."""
    with stage("graph"):
        edges, lengths = knn_graph(x, k, kind, tree=search_tree)
        nbr, eid, sgn = neighbour_table(len(x), edges)
        tree = spanning_tree(len(x), edges, table=(nbr, eid))
    analysis = analyse_graph_laplacian(len(x), edges) if analyse else None
    early = None
    with ExitStack() as on_error:  # the analysis is closed here only if this step fails
        if analysis is not None:
            on_error.enter_context(analysis)
        if beside is None:
            with stage("tangent_planes"):
                aspect, offsets2d, edge_weights = _tangent_step(x, nbr, eid, len(edges))
        else:
            planes = executor.submit(_tangent_step, x, nbr, eid, len(edges))
            with stage("cycles"):
                early = beside(edges, lengths, executor, lambda: planes.result()[2])
            with stage("tangent_planes"):  # the wait for them, if any
                aspect, offsets2d, edge_weights = planes.result()
        on_error.pop_all()  # success: the caller owns the analysis
    diag.update(n_edges=int(len(edges)), median_edge_length=float(np.median(lengths)),
                local_aspect=aspect)
    graph = CloudGraph(points=x, edges=edges, lengths=lengths, neighbours=nbr, edge_id=eid,
                       edge_sign=sgn, tangent_offsets=offsets2d, tree=tree, fold_points=fold_x)
    return graph, edge_weights, analysis, early


def _tangent_step(x, nbr, eid, n_edges):
    """Tangent planes of the points x (n, D) from their neighbour table, the surface test, and
    the symmetric mean value weights: (local aspect, offsets2d (n, m, 2), weights (E,))."""
    _, eig, offsets2d = tangent_planes(x, nbr)
    aspect = check_surface_dimension(eig)
    edge_weights = symmetric_edge_weights(eid, mean_value_weights(offsets2d, nbr), n_edges)
    return aspect, offsets2d, edge_weights


def _mesh_fast(graph, edge_weights, coarse_result, triangulation, seed, stage, diag,
               analysis=None):
    """Steps 2-7 on the fast path: the class of the subsample's (u, v) (``coarse_result()``
    returns the subsample and its :class:`AttemptResult`, :func:`_subsample_run`) extended to
    all points, its co-closed representative, the mesh. ``analysis``: the graph Laplacian's
    :func:`~torus_core.one_forms.analyse_graph_laplacian`, started beside the tangent planes."""
    x, edges = graph.points, graph.edges
    with stage("cycles"):
        sub, coarse = coarse_result()
        uv0, nearest = extend_parameterization(x, sub, coarse.meshed.faces, coarse.meshed.uv)
        omega0 = wrapped_differences(uv0, edges)
    diag.update(subsample_size=int(len(sub)),
                subsample_cycles=coarse.diagnostics.get("cycles", "exact"),
                subsample_stage_seconds=coarse.diagnostics["stage_seconds"])
    with stage("one_forms"):
        omega, diag["residuals"] = coclosed_representative(len(x), edges, edge_weights, omega0,
                                                           analysis)
    # the two loops in the graph (1.3-1.7 s at 10^6 points, mostly Dijkstra, which releases
    # the GIL) are needed only in the result: a worker finds them while (u, v) is smoothed
    # and triangulated
    with ThreadPoolExecutor(1) as pool:
        loops = pool.submit(lambda: [
            graph_loop(x, edges, graph.lengths, sub[c],
                       loop_region(coarse.meshed.faces, c, nearest), graph.edge_id)
            for c in (coarse.loops.toroidal, coarse.loops.poloidal)])
        # a refusal (or Ctrl-C) waits for a search already running: under 2 s at 10^6 points
        meshed = _mesh_from_forms(graph, omega, triangulation, seed, stage)
        loop_vertices = loops.result()
    diag.update(meshed.diagnostics)
    lens = [float(lengths_of_loop(x, c)) for c in loop_vertices]
    tor, pol = (loop_vertices[i] for i in np.argsort(lens)[::-1])
    diag.update(toroidal_cycle_length=max(lens), poloidal_cycle_length=min(lens))
    return meshed, Loops(tor, pol, max(lens), min(lens))


def _mesh_cells(graph, edge_weights, span, info, triangulation, seed, stage, diag,
                executor=None, prepared=None):
    """Steps 2-7 with the short cycles' span from triangles and hole cycles
    (:mod:`torus_core.cell_span`; ``span`` its :func:`cell_span` of the graph, found in step 1,
    ``info`` that call's stats), or None when that span is not proven to be the exact path's,
    or its mesh is refused (then the exact path decides, with its own messages).
    ``executor``: one worker thread for :func:`certified_loops`; ``prepared``: optional
    callable returning the graph Laplacian's :func:`prepare_graph_laplacian` with
    ``edge_weights``. ``diag["cycles"]`` says which path gave the mesh."""
    n, edges = len(graph.points), graph.edges
    found = None
    if span is not None:
        with stage("one_forms"):
            omega, residuals = coclosed_representative(
                n, edges, edge_weights, span.omega0,
                prepared=None if prepared is None else prepared())
        with stage("cycles"):
            found = certified_loops(
                span, omega, graph.tree, stats=info,
                smooth=lambda uv: local_affine_smoothing(uv, graph.neighbours,
                                                          graph.tangent_offsets,
                                                          operator=graph.smoothing)[0],
                hole_score=lambda v: hole_likeness(graph.points, graph.neighbours, v),
                executor=executor)
    cells_diag = {k: v for k, v in info.items() if k != "hole_passes"}
    if found is None:
        diag.update(cycles="exact", cells=cells_diag)
        return None
    pol, tor = found.cycles  # lightest first; the toroidal loop is the longer one
    # unit periods on (toroidal, poloidal), as on the exact path: a change of lattice basis
    omega = omega @ np.linalg.inv(found.classes[::-1].astype(np.float64))
    loops_inc = cycle_incidence([tor, pol], len(edges))
    residuals.update(closedness_max_abs=float(np.abs(span.cells @ omega).max()),
                     period_max_abs=float(np.abs(loops_inc @ omega - np.eye(2)).max()))
    try:
        # the smoothing operator certified_loops built (a second use: no rebuild)
        meshed = _mesh_from_forms(graph, omega, triangulation, seed, stage,
                                  smoothing=graph.smoothing)
    except (ParameterizationFoldError, NotATorusError, NonManifoldError) as e:
        diag.update(cycles="exact", cells=dict(cells_diag, reason=f"refused: {e}"))
        return None
    lengths = np.concatenate([span.cell_lengths, [len(pol), len(tor)]])
    diag.update(cycles="cells", cells=cells_diag, n_cycles=int(len(edges) - n + 1),
                cycle_gap_ratio=float(found.shortest_loop_bound / span.heaviest_cell),
                longest_local_cycle_length=float(span.heaviest_cell),
                cycle_length_histogram=np.bincount(lengths).tolist(), residuals=residuals)
    diag.update(meshed.diagnostics)
    diag.update(loop_pairs_tried=1, toroidal_cycle_length=float(tor.weight),
                poloidal_cycle_length=float(pol.weight))
    return meshed, Loops(tor.vertices, pol.vertices, float(tor.weight), float(pol.weight))


def _mesh_exact(graph, edge_weights, triangulation, seed, stage, diag):
    """Steps 2-7 on the exact path: the minimum cycle basis, then each candidate pair of loops
    (best first) until one gives a valid torus."""
    n, edges = len(graph.points), graph.edges
    with stage("cycles"):
        basis = minimum_cycle_basis(n, edges, graph.lengths)
        cw = np.array([c.weight for c in basis])
        found = loop_candidates(cw, lambda i: hole_likeness(graph.points, graph.neighbours,
                                                            basis[i].vertices))
        pairs, gap = found.pairs, found.gap
    diag.update(n_cycles=len(basis), cycle_gap_ratio=gap, longest_local_cycle_length=float(cw[-3]),
                cycle_length_histogram=np.bincount([len(c.vertices) for c in basis]).tolist())
    reasons = []
    for i_tor, i_pol in pairs:
        short = [c for i, c in enumerate(basis) if i not in (i_tor, i_pol)]
        tor, pol = basis[i_tor], basis[i_pol]
        try:
            with stage("one_forms"):
                omega, residuals = harmonic_one_forms(
                    n, edges, edge_weights, cycle_incidence(short, len(edges)),
                    cycle_incidence([tor, pol], len(edges)), tree=graph.tree)
            meshed = _mesh_from_forms(graph, omega, triangulation, seed, stage)
        except (ParameterizationFoldError, NotATorusError, NonManifoldError) as e:
            reasons.append(str(e))
            continue
        diag["residuals"] = residuals
        diag.update(meshed.diagnostics)
        diag.update(loop_pairs_tried=len(reasons) + 1, toroidal_cycle_length=float(tor.weight),
                    poloidal_cycle_length=float(pol.weight))
        return meshed, Loops(tor.vertices, pol.vertices, float(tor.weight), float(pol.weight))
    raise not_a_torus_after_tries(cw, reasons)


def _mesh_tube(graph, edge_weights, triangulation, seed, stage, diag, points_around):
    """Steps 2-7 with the minimum cycle basis whose short cycles keep their winding around a
    thin tube (:mod:`torus_core.tube_winding`): a random thin torus's kNN graph has holes as
    long as the thin loop, and several of its short basis cycles go around the loop."""
    n, edges = len(graph.points), graph.edges
    with stage("cycles"):
        basis = minimum_cycle_basis(n, edges, graph.lengths)
        if points_around is None:
            frames = product_frames(graph.points)
            if frames is None:
                raise NotATorusError("tube winding: the cloud is neither a thin tube nor "
                                     "product-like")
        else:
            frames = tube_frames(graph.points, graph.tree, frame_neighbours(points_around))
        tube = tube_basis(basis, cycle_incidence(basis, len(edges)),
                          tube_angles(frames, graph.points, edges))
        # the local steps (weights, affine smoothing) in the unrolled tube
        offsets2d = tube_chart_offsets(frames, graph.points, graph.neighbours)
        graph = replace(graph, tangent_offsets=offsets2d)
        edge_weights = symmetric_edge_weights(graph.edge_id,
                                              mean_value_weights(offsets2d, graph.neighbours),
                                              len(edges))
    with stage("one_forms"):
        omega, residuals = harmonic_one_forms(n, edges, edge_weights, tube.constraints,
                                              tube.loops, tree=graph.tree)
    # folds judged in the unrolled tube: a correct mesh of a tube this coarse has faces that
    # bend by more than the dihedral test allows
    meshed = _mesh_from_forms(graph, omega, triangulation, seed, stage,
                              fold_test=tube_chart_fold_test(frames, graph.points))
    tor, pol = basis[tube.toroidal], basis[tube.poloidal]
    cw = np.array([c.weight for c in basis])
    diag.update(cycles="tube winding", n_cycles=len(basis), residuals=residuals,
                tube_winding={"frames": "product" if points_around is None else
                              f"tube, {frame_neighbours(points_around)} neighbours",
                              "frame_neighbours": None if points_around is None else
                              frame_neighbours(points_around),
                              "winding_short_cycles": tube.n_winding,
                              "worst_fraction": round(tube.worst_fraction, 4)},
                cycle_gap_ratio=float(tor.weight / np.delete(cw, tube.toroidal).max()),
                longest_local_cycle_length=float(np.sort(cw)[-2]),
                cycle_length_histogram=np.bincount([len(c.vertices) for c in basis]).tolist())
    diag.update(meshed.diagnostics)
    diag.update(loop_pairs_tried=1, toroidal_cycle_length=float(tor.weight),
                poloidal_cycle_length=float(pol.weight))
    return meshed, Loops(tor.vertices, pol.vertices, float(tor.weight), float(pol.weight))


def _mesh_from_forms(graph, omega, triangulation, seed, stage, fold_test=None,
                     smoothing=None) -> MeshedForms:
    """Steps 4-7 from the one-forms (E, 2): (u, v) -> mesh -> sidedness -> validation.
    ``fold_test``: an edge-local fold test (faces, h1, h2) -> bool replacing the dihedral test
    in R^D (:func:`torus_core.tube_winding.tube_chart_fold_test`), for the refinement and the
    validation; ``smoothing``: the graph's affine smoothing operator when one exists already
    (``graph.smoothing``; None: built and dropped here, so that a large cloud does not keep it).
    Raises ParameterizationFoldError / NotATorusError if the result is not a valid torus."""
    diag = {}
    with stage("parameterization"):
        parent, _, tree_edge = graph.tree
        uv = np.mod(integrate_one_forms(parent, tree_edge, graph.edges, omega), 1.0)
        uv, smoothed = local_affine_smoothing(uv, graph.neighbours, graph.tangent_offsets,
                                              operator=smoothing)
    diag["local_smoothing_max_shift"] = smoothed
    refined = refine(graph, uv, triangulation, seed, stage, fold_test=fold_test)
    mesh = refined.mesh
    diag.update(harmonic_map_solver=refined.harmonic_solver,
                fold_repair_vertices_moved=refined.fold_repair_vertices_moved,
                parameter_metric=mesh.metric.tolist(), lattice=mesh.lattice.tolist(),
                ambient_flips=int(mesh.ambient_flips))
    with stage("orientation"):
        faces, diag["parameter_folds_after_flips"], edges = _sidedness(mesh)
    with stage("validation"):
        report = validate(graph.fold_metric_points(), faces, fold_scale=None, edges=edges)
        if fold_test is not None:
            edges = mesh_edges(faces) if edges is None else edges
            ambient = report.folded_edges
            report = replace(report, folded_edges=int(fold_test(faces, edges.h1, edges.h2).sum()))
            diag["dihedral_folded_edges"] = int(ambient)
    diag["validation"] = report.as_dict()
    _require_torus(report)
    return MeshedForms(faces=faces, uv=refined.uv, diagnostics=diag)


def _sidedness(mesh: FlatTorusMesh):
    """Step 6: the paper's sidedness propagation, then one deterministic global sign
    (counter-clockwise in the parameter plane). Returns (faces (F, 3) int64, number of faces
    whose flat-torus orientation disagrees with the majority, the
    :func:`torus_core.topology.mesh_edges` of the returned faces when no face was reversed,
    else None)."""
    edges = mesh_edges(mesh.faces)
    flipped = orientation_flips(mesh.faces, edges)
    faces = mesh.faces.copy()
    faces[flipped] = faces[flipped][:, ::-1]
    area = flat_torus_areas(mesh.q, mesh.lattice, faces)
    if np.sum(area < 0) > np.sum(area > 0):
        faces = faces[:, ::-1].copy()
        flipped[:] = True
    return (faces, int(min(np.sum(area < 0), np.sum(area > 0))),
            None if flipped.any() else edges)


def _require_torus(report: ValidationReport):
    """ParameterizationFoldError / NotATorusError unless the validated mesh is a torus."""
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


def lengths_of_loop(x, loop):
    """Length in R^D of the closed walk ``loop`` (L,) int64 through the points ``x`` (n, D)."""
    d = x[np.roll(loop, -1)] - x[loop]
    return np.sqrt(np.einsum("ij,ij->i", d, d)).sum()
