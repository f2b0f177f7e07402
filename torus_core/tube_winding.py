"""Which short cycles wind around a thin tube: the thin loop's copies told from the graph's holes.

On a random sample of a thin torus (about 9-14 points around the thinner loop) the kNN graph
has holes as long as the thin loop, and the minimum cycle basis (MCB) then holds several
cycles around the thin loop among its short ones (10-14 on the robustness grid's
``thin rho=0.05 n=2000``, 1 would be right). The paper's closedness equations set their
circulation to zero and kill the thin loop's one-form. Lengths cannot tell the two kinds apart
(the copies are as short as the holes), nor can the flatness of a cycle
(:func:`torus_core.homology.hole_likeness` overlaps), nor free integer periods chosen by the
harmonic energy (a period sent through a hole costs less than the true winding).

Geometry can: at the scale of about m^2 neighbours (m points around the loop) a thin torus is a
piece of tube, whose covariance has one long direction and a closed two-dimensional
cross-section (the picture of :func:`torus_core.homology.thin_loop_estimate`). Each point gets
the cross-section plane of its neighbourhood and its centre; the angle of an edge's far end
around that centre, minus that of its near end, is the edge's *tube angle* (in turns). The
planes are oriented consistently along the graph's spanning tree (a torus is orientable, so
"once around the thin loop" has one sign everywhere). Summed around a cycle:

* a hole bounds a disc on the tube that does not contain the axis: the sum telescopes to 0;
* a copy of the thin loop goes once around the axis: +-1;

up to the frames' change from edge to edge (measured: at most 0.07 turn on the grid's thin
clouds, 99 % of the basis below 0.015). So every basis cycle gets an integer winding, and the
closedness equations become "circulation = winding x thin loop" instead of "= 0": the basis is
rewritten (a unimodular change) as one thin loop, one long loop and C - 2 chains of zero
periods, which :func:`torus_core.one_forms.harmonic_one_forms` solves as on the exact path.

A *product-like* torus (about a product of two closed curves in two 2-planes, as near an
elliptic-elliptic fixed point: the standard map's tori at 500 points, aspect about 2) is no
tube at the scale of a neighbourhood; there one global frame (:func:`product_frames`: the
angle around the centre in the plane of the 3rd-4th principal directions) counts the turns.

Used only after the default attempt was refused on a tube-like or product-like cloud
(:mod:`torus_core.attempts`); a cloud whose sums are not clearly integers, or with no
winding short cycle, or whose longest basis cycle does not stand out, is refused here.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from scipy.spatial import cKDTree

from ._tree import path_to_root_reduce
from .errors import NotATorusError

__all__ = ["FRAME_NEIGHBOURS_MIN", "FRAME_NEIGHBOURS_MAX", "INTEGER_TOLERANCE", "CHART_REACH",
           "chart_folded_edges", "LONG_LOOP_RATIO", "PRODUCT_ANNULUS", "TubeFrames", "TubeBasis", "frame_neighbours",
           "tube_frames", "product_frames",
           "tube_angles", "tube_chart_offsets", "tube_chart_fold_test", "tube_basis"]

#: Neighbours per cross-section frame: about m^2 for m points around the thin loop (a slab of
#: the tube about one circumference long, so about 1.6 tube diameters in radius), clipped.
FRAME_NEIGHBOURS_MIN, FRAME_NEIGHBOURS_MAX = 60, 300
#: A basis cycle's winding sum must lie this close to an integer. Measured: 0.06-0.13 turn on
#: random tubes in R^3 and R^4, 0.28 on a flat torus in R^6 whose cross-section plane turns
#: along the tube. A wrong rounding gives periods that no torus has: the mesh's validation
#: then refuses it.
INTEGER_TOLERANCE = 0.35
#: A face of the unrolled tube that reaches further than this around it (turns, from an edge's
#: first end) cannot be judged in the chart and counts as folded. Measured on random tubes at
#: 9.5-10 points around: correct meshes reach at most 0.35-0.39 (median edge 0.12), the one
#: folded face the chart test missed 0.48-0.49.
CHART_REACH = 0.45
#: A cloud whose projections on the planes of its 1st-2nd and of its 3rd-4th principal
#: directions both keep every point at least this fraction of the median radius from the
#: centre is *product-like* (about a product of two closed curves, e.g. a torus near an
#: elliptic-elliptic fixed point): one global frame serves every point. Measured on
#: standard-map tori at 500 points: 0.71-0.73 and 0.37.
PRODUCT_ANNULUS = 0.2
#: The longest basis cycle (the only one around the thick loop) must be this many times
#: longer than every other basis cycle (measured: 8-21x on thin tubes, 4.3x on the standard
#: map's torus at 500 points).
LONG_LOOP_RATIO = 2.0


@dataclass(frozen=True)
class TubeFrames:
    """The local cross-sections of a tube-like cloud.

    centres : (n, D) float64, the centre of each point's neighbourhood (on the tube's axis)
    axes : (n, D) float64, unit direction along the tube, oriented consistently along the
        spanning tree
    planes : (n, D, 2) float64, orthonormal basis of each cross-section plane, oriented
        consistently along the spanning tree
    radii : (n,) float64, the neighbourhood's RMS distance from the axis in that plane
    """

    centres: np.ndarray
    axes: np.ndarray
    planes: np.ndarray
    radii: np.ndarray


@dataclass(frozen=True)
class TubeBasis:
    """The MCB rewritten with the tube windings.

    constraints : (C - 2, E) float64 sparse signed incidence of chains of zero periods
    loops : (2, E) float64 sparse incidence of (long loop minus its windings, thin loop copy)
    toroidal, poloidal : int, the basis indices of the long loop and the thin loop copy
    windings : (C,) int64, every basis cycle's winding around the tube
    n_winding : int, short basis cycles that wind around the tube (0 on the paper's picture)
    worst_fraction : float, the largest distance of a winding sum from its integer (turns)
    """

    constraints: sp.csr_matrix
    loops: sp.csr_matrix
    toroidal: int
    poloidal: int
    windings: np.ndarray
    n_winding: int
    worst_fraction: float


def frame_neighbours(points_around):
    """Neighbours per frame for about ``points_around`` (float) points around the thin loop."""
    return int(np.clip(round(points_around ** 2), FRAME_NEIGHBOURS_MIN, FRAME_NEIGHBOURS_MAX))


def tube_frames(points, tree, n_neighbours) -> TubeFrames:
    """Cross-section planes and centres of every point's ``n_neighbours`` neighbourhood.

    points : (n, D) float64, scaled; tree : (parent, order, tree_edge) of
    :func:`torus_core.one_forms.spanning_tree` on the cloud's graph. The plane is spanned by
    the 2nd and 3rd principal directions (the 1st runs along the tube); its orientation is
    propagated from the root: a plane whose overlap with its tree parent's has a negative
    determinant is flipped. ``tree`` None: planes and axes as the eigen-solver returns them
    (enough for :func:`tube_chart_fold_test`, whose verdict does not depend on their signs).
    """
    x = np.asarray(points, dtype=np.float64)
    n = len(x)
    k = int(min(n_neighbours, n))
    _, nb = cKDTree(x).query(x, k=k, workers=2)
    centres, axes = np.empty_like(x), np.empty_like(x)
    planes, radii = np.empty((n, x.shape[1], 2)), np.empty(n)
    for lo in range(0, n, 1024):  # (rows, k, D) blocks stay small
        block = x[nb[lo:lo + 1024]]
        c = block.mean(axis=1)
        d = block - c[:, None, :]
        lam, vec = np.linalg.eigh(np.matmul(d.transpose(0, 2, 1), d) / k)
        radii[lo:lo + 1024] = np.sqrt(np.maximum(lam[:, -2] + lam[:, -3], 0))
        centres[lo:lo + 1024] = c
        axes[lo:lo + 1024] = vec[:, :, -1]
        planes[lo:lo + 1024] = vec[:, :, ::-1][:, :, 1:3]
    if tree is None:  # the chart fold test alone: it does not depend on the orientations
        return TubeFrames(centres, axes, planes, radii)
    parent = np.asarray(tree[0], dtype=np.int64)
    root = parent == np.arange(n)
    overlap = np.matmul(planes[parent].transpose(0, 2, 1), planes)
    flip = np.linalg.det(overlap) < 0
    flip[root] = False
    planes[path_to_root_reduce(parent, flip, op="xor"), :, 1] *= -1
    flip = np.einsum("ij,ij->i", axes[parent], axes) < 0
    flip[root] = False
    axes[path_to_root_reduce(parent, flip, op="xor")] *= -1
    return TubeFrames(centres, axes, planes, radii)


def _turns(frames: TubeFrames, x, a, b):
    """(k,) float64 turn of x[b] around the tube from x[a], in the frame of a, in (-1/2, 1/2]."""
    plane, centre = frames.planes[a], frames.centres[a]
    qa = np.einsum("edk,ed->ek", plane, x[a] - centre)
    qb = np.einsum("edk,ed->ek", plane, x[b] - centre)
    turn = np.arctan2(qb[:, 1], qb[:, 0]) - np.arctan2(qa[:, 1], qa[:, 0])
    return np.angle(np.exp(1j * turn)) / (2 * np.pi)


def product_frames(points) -> TubeFrames | None:
    """One global frame for a product-like cloud (:data:`PRODUCT_ANNULUS`), or None.

    A torus that is about a product of two closed curves in two 2-planes (the cloud's 1st-2nd
    and 3rd-4th principal directions) is no thin tube at the scale of a neighbourhood (the
    standard map's tori at 500 points: aspect about 2, 15 points around the thinner loop), but
    the angle around the centre in the second plane counts the turns of the thinner loop for
    every cycle at once. The frames: that plane at the cloud's centre for every point; the axis
    of a point is the direction of turning in the first plane (along the thicker loop).
    ``points`` (n, D) float64, D >= 4."""
    x = np.asarray(points, dtype=np.float64)
    n, d = x.shape
    if d < 4 or n < 8:
        return None
    centre = x.mean(axis=0)
    off = x - centre
    _, vec = np.linalg.eigh(off.T @ off / n)
    thick, thin = vec[:, ::-1][:, :2], vec[:, ::-1][:, 2:4]
    q_thick, q_thin = off @ thick, off @ thin
    for q in (q_thick, q_thin):
        r = np.hypot(q[:, 0], q[:, 1])
        if r.min() < PRODUCT_ANNULUS * np.median(r):
            return None
    axes = np.column_stack([-q_thick[:, 1], q_thick[:, 0]]) @ thick.T
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    radius = float(np.sqrt(np.mean(np.sum(q_thin ** 2, axis=1))))
    return TubeFrames(np.tile(centre, (n, 1)), axes, np.tile(thin, (n, 1, 1)),
                      np.full(n, radius))


def tube_angles(frames: TubeFrames, points, edges):
    """(E,) float64: each edge's turn around the tube, from ``edges[:, 0]`` to ``edges[:, 1]``,
    in the frame of its first end, wrapped to (-1/2, 1/2]."""
    x = np.asarray(points, dtype=np.float64)
    e = np.asarray(edges, dtype=np.int64)
    return _turns(frames, x, e[:, 0], e[:, 1])


def tube_chart_offsets(frames: TubeFrames, points, nbr):
    """(n, m, 2) float64 neighbour offsets in the unrolled tube at each point: (along the
    axis, arc around it), zero at padding (``nbr`` (n, m) padded with -1). They replace the
    tangent-plane offsets (:func:`torus_core.graph.tangent_planes`), whose plane cannot hold
    neighbours that reach a quarter of the way around a thin tube."""
    x = np.asarray(points, dtype=np.float64)
    n, m = nbr.shape
    a = np.repeat(np.arange(n), m)
    b = np.where(nbr >= 0, nbr, np.arange(n)[:, None]).reshape(-1)
    off = _unrolled(frames, x, a, b)
    off[:, 1] *= 2 * np.pi * frames.radii[a]  # turns -> arc length around the tube
    return off.reshape(n, m, 2)


def _unrolled(frames: TubeFrames, x, a, b):
    """(k, 2) float64: x[b] from x[a] in the unrolled tube at a: (along a's axis, turn around
    it in turns, :func:`_turns`)."""
    return np.column_stack([np.einsum("ij,ij->i", frames.axes[a], x[b] - x[a]),
                            _turns(frames, x, a, b)])


def tube_chart_fold_test(frames: TubeFrames, points):
    """An edge-local fold test in the tube's own chart, for
    :func:`torus_core.refinement.refine` and the validation of a tube-winding mesh.

    The dihedral test in R^D (:func:`torus_core.topology.fold_test`) flags an edge whose two
    faces bend by more than 90 degrees: on a tube with 9-12 points around, a correct mesh has
    such edges where the random sample leaves a gap (measured: 1-4 per 2,000-point cloud, zero
    folds against the true angles). In the chart of the edge's first end (along the axis,
    turn around it: the tube unrolled) the two opposite vertices of an unfolded mesh lie on
    opposite sides of the edge; a face reaching more than :data:`CHART_REACH` around
    cannot be judged so and counts as folded. Returns callable(faces (F, 3), h1 (P,), h2 (P,)) -> (P,) bool,
    True where folded (the twin half-edges' convention of :mod:`torus_core.topology`)."""
    from .topology import half_edge_vertices

    x = np.asarray(points, dtype=np.float64)

    def test(faces, h1, h2):
        a, b, c = half_edge_vertices(faces, h1)
        d = half_edge_vertices(faces, h2)[2]
        e, pc, pd = (_unrolled(frames, x, a, v) for v in (b, c, d))
        side_c = e[:, 0] * pc[:, 1] - e[:, 1] * pc[:, 0]
        side_d = e[:, 0] * pd[:, 1] - e[:, 1] * pd[:, 0]
        reach = np.abs(np.column_stack([e[:, 1], pc[:, 1], pd[:, 1]])).max(axis=1)
        return (side_c * side_d > 0) | (reach > CHART_REACH)

    return test


def chart_folded_edges(points, faces, frame_neighbours_used):
    """Folded edges of a tube-winding mesh by :func:`tube_chart_fold_test`, recomputed from
    the mesh alone (what ``torus-mesh check`` and :meth:`torus_core.TorusMesh.validate` use
    instead of trusting the mesh's stored diagnostics).

    points : (N, D) float64 in the metric folds are judged in
    (:func:`torus_core.topology.fold_metric`); faces : (F, 3) int64, consistently oriented,
    edge-manifold; frame_neighbours_used : int, the neighbours per frame the mesh was made
    with, or None for a product-like cloud (:func:`product_frames`). Returns int, or None when
    the frames cannot be built (not product-like)."""
    from .topology import mesh_edges

    x = np.asarray(points, dtype=np.float64)
    frames = product_frames(x) if frame_neighbours_used is None else \
        tube_frames(x, None, int(frame_neighbours_used))
    if frames is None:
        return None
    e = mesh_edges(faces)
    return int(np.sum(tube_chart_fold_test(frames, x)(np.asarray(faces, np.int64), e.h1, e.h2)))


def tube_basis(basis, incidence, turns) -> TubeBasis:
    """Rewrite the minimum cycle basis with each cycle's winding around the tube.

    basis : list of :class:`torus_core.cycles.Cycle`, lightest first (the MCB); incidence :
    (C, E) its :func:`torus_core.cycles.cycle_incidence`; turns : (E,) :func:`tube_angles`.

    The longest cycle is the long loop (it must stand out by :data:`LONG_LOOP_RATIO`: every
    other cycle is then of zero class along the thick loop); the lightest short cycle of
    winding +-1 is the thin loop P. Every other cycle c of winding w becomes c - w P (zero
    periods), the long loop L becomes L - w_L P: a unimodular change of basis. Raises
    NotATorusError when the windings are not clearly integers or no short cycle winds.
    """
    inc = sp.csr_matrix(incidence)
    c = inc.shape[0]
    weights = np.array([cy.weight for cy in basis], dtype=np.float64)
    sums = inc @ np.asarray(turns, dtype=np.float64)
    windings = np.rint(sums).astype(np.int64)
    worst = float(np.abs(sums - windings).max()) if c else 0.0
    tor = int(np.argmax(weights))
    others = np.delete(weights, tor)
    if c < 3 or weights[tor] < LONG_LOOP_RATIO * others.max():
        raise NotATorusError(
            "tube winding: no basis cycle stands out as the loop around the thick direction "
            f"(longest {weights[tor]:.3g}, next {others.max() if len(others) else 0:.3g})")
    if worst > INTEGER_TOLERANCE:
        raise NotATorusError(
            f"tube winding: the cloud is not a clean tube at this scale (a cycle turns "
            f"{worst:.2f} off a whole number of times around it)")
    short = np.flatnonzero((np.abs(windings) == 1) & (np.arange(c) != tor))
    if not len(short):
        raise NotATorusError("tube winding: no short cycle winds around the tube")
    pol = int(short[np.argmin(weights[short])])
    sign = int(windings[pol])
    p_row = inc[pol] * sign  # winds +1
    # every row minus its winding times P: zero circulation of the thin loop's form
    rewritten = (inc - sp.csr_matrix(windings[:, None].astype(np.float64)) @ p_row).tocsr()
    keep = np.setdiff1d(np.arange(c), [tor, pol])
    loops = sp.vstack([rewritten[tor], p_row]).tocsr()
    n_winding = int(np.sum((windings != 0) & (np.arange(c) != tor)))
    return TubeBasis(constraints=rewritten[keep], loops=loops, toroidal=tor, poloidal=pol,
                     windings=windings, n_winding=n_winding, worst_fraction=worst)
