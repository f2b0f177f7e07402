"""Stage 5: Delaunay triangulation in parameter space, and a flip pass judged in R^D.

Two triangulations of the same (u, v) points:

* ``periodic_delaunay`` (default, Tewari et al.): the Delaunay triangulation of the flat torus.
  Points are copied by lattice translations only into a margin around the fundamental domain,
  triangulated with scipy (Qhull), and each periodic triangle is kept in exactly one translate
  (the one whose lowest-index vertex is the original copy). Large clouds are triangulated in
  two strips on two threads (Qhull releases the GIL), each with its own margin.
* ``patch_delaunay`` (the paper's): breadth-first patches of the neighbour graph grown from
  random seeds, each a disk, parameterized in its own chart by integrating the one-forms from
  the seed, Delaunay-triangulated, and merged; a triangle is kept from a patch only when all its
  vertices lie well inside it. On a good cloud the two give the same triangle set.

``ambient_delaunay_flips`` then flips edges whose two opposite angles, measured on the
D-dimensional triangles, sum to more than pi (Lawson's criterion in R^D): where the (u, v) map
is locally noisy this removes the triangles that would fold over their neighbours.

Re-triangulating after the parameterization moved a little (the harmonic map on the first mesh,
a fold repair) does not need Qhull again: ``planar_delaunay_flips`` runs Lawson's algorithm in
the flat torus from the previous mesh, which ends at the same Delaunay triangulation as long as
the previous mesh is still embedded (``embedded_orientation``); ``retriangulate_around`` mends
the few faces around re-placed vertices first. At 10^6 points that is ~2 s instead of ~12 s.
Flips are done in rounds of independent edges, vectorised, on a half-edge
:class:`torus_core.topology.Adjacency` that is updated in place; after the first round only the
edges of changed faces are looked at again.
"""
from __future__ import annotations

import os
from concurrent.futures import ThreadPoolExecutor

import numpy as np
from scipy.spatial import Delaunay, QhullError

from ._chunks import for_row_chunks
from .errors import ParameterizationFoldError
from .parameterization import wrap
from .topology import Adjacency, fold_metric, folded_edges, half_edge_vertices, mesh_edges

__all__ = ["PARALLEL_DELAUNAY_POINTS", "periodic_delaunay", "patch_delaunay", "ambient_delaunay_flips", "planar_delaunay_flips",
           "embedded_orientation", "retriangulate_around", "signed_areas", "flat_torus_areas"]


def signed_areas(y, faces):
    """Signed areas (F,) of triangles in 2D coordinates ``y`` (n, 2)."""
    t = np.take(y, faces, axis=0)
    a, b = t[:, 1] - t[:, 0], t[:, 2] - t[:, 0]
    return 0.5 * (a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0])


def _morton_order(y, bits=8):
    """Permutation (n,) sorting 2D points along a Z-order curve on a 2^bits grid."""
    lo = y.min(axis=0)
    span = max(float((y.max(axis=0) - lo).max()), 1e-300)
    g = np.minimum(((y - lo) / span * (1 << bits)).astype(np.int64), (1 << bits) - 1)

    def spread(v):  # interleave zeros between the bits
        v = (v | (v << 8)) & 0x00FF00FF
        v = (v | (v << 4)) & 0x0F0F0F0F
        v = (v | (v << 2)) & 0x33333333
        return (v | (v << 1)) & 0x55555555

    key = spread(g[:, 0]) | (spread(g[:, 1]) << 1)
    if bits <= 8:  # a 16-bit key: numpy's stable sort is then a radix sort
        key = key.astype(np.uint16)
    return np.argsort(key, kind="stable")


def _delaunay(y):
    # Qhull is about 30% faster on spatially coherent input (measured at 10^6 points)
    order = _morton_order(y)
    try:
        tri = Delaunay(np.take(y, order, axis=0))
    except QhullError as e:
        raise ParameterizationFoldError(
            "the parameter points are degenerate (Qhull failed: "
            f"{str(e).splitlines()[0]}); the cloud may not be a torus") from None
    if len(tri.coplanar):
        raise ParameterizationFoldError(
            f"{len(tri.coplanar)} point(s) coincide with others in parameter space (the "
            "parameterization folds over); try a larger k or a denser, less noisy sample")
    return np.take(order, tri.simplices)


#: From this many points on, :func:`periodic_delaunay` triangulates two halves of the domain
#: in two threads (Qhull releases the GIL): Qhull is the single largest step of the
#: triangulation stage from about 10^5 points on. The halves give the same triangles, in
#: another order (the flip passes after it pick the same flips in either order).
PARALLEL_DELAUNAY_POINTS = 50_000
#: :func:`periodic_delaunay` copies this many point spacings around the domain at first (more
#: where a kept triangle's circumdisk reaches out of the copies). Qhull's time grows with the
#: copies: at 2,000 points 8 spacings meant 3,639 points and 9.5 ms, 5 spacings 2,957 and
#: 7.8 ms. On the quick robustness grid's clouds 5 spacings needed fewer Qhull runs in all
#: than 8 (706 against 753); at 4 and 3 some clean clouds needed a second run.
MARGIN_SPACINGS = 5


def periodic_delaunay(q, basis, margin=None, windows=None):
    """Delaunay triangulation of points on the flat torus.

    Parameters
    ----------
    q : (n, 2) float64 lattice coordinates in [0, 1)^2
    basis : (2, 2) float64 lattice vectors (rows) of the metric plane, reduced
    margin : lattice-coordinate margin copied around the domain (default from the density)
    windows : the domain is cut into this many strips along the first lattice coordinate, each
        triangulated (with its margin) on its own thread; default 2 from
        :data:`PARALLEL_DELAUNAY_POINTS` points on (on a multi-core machine), else 1. A strip
        keeps the triangles whose lowest-index vertex (original copy) lies in it, and every kept
        triangle's circumdisk must lie inside the strip's copied region, so the union is the
        same Delaunay triangulation as one Qhull run on the whole domain.

    Returns (F, 3) int64 faces (F = 2n for a valid torus triangulation), counter-clockwise in
    the metric plane.
    """
    n = len(q)
    area = abs(np.linalg.det(basis))
    h = np.sqrt(area / n)  # typical spacing
    heights = area / np.linalg.norm(basis, axis=1)[::-1]  # width of the domain across each side
    m = np.full(2, MARGIN_SPACINGS * h) / heights if margin is None else np.full(2, float(margin))
    if windows is None:
        windows = 2 if n >= PARALLEL_DELAUNAY_POINTS and (os.cpu_count() or 1) > 1 else 1
    cuts = np.linspace(0.0, 1.0, int(windows) + 1)
    inverse = np.linalg.inv(basis)
    for _ in range(4):
        mm = np.minimum(m, 1.0)
        strips = [(cuts[i], cuts[i + 1]) for i in range(len(cuts) - 1)]
        if len(strips) > 1:
            with ThreadPoolExecutor(len(strips)) as pool:
                parts = list(pool.map(lambda w: _strip_delaunay(q, basis, inverse, heights, mm,
                                                                *w), strips))
        else:
            parts = [_strip_delaunay(q, basis, inverse, heights, mm, *strips[0])]
        faces = np.concatenate([p[0] for p in parts])
        if any(p[2] for p in parts):  # a triangle on two copies of one point
            m = m * 2
            continue
        over = np.max([p[1] for p in parts], axis=0)
        if not over.any() or np.all(mm >= 1.0):
            break
        m = np.maximum(m, mm + 2 * over + 4 * h / heights)
    return faces


def _strip_delaunay(q, basis, inverse, heights, mm, lo, hi):
    """One strip lo <= q[:, 0] < hi of :func:`periodic_delaunay` with the margins ``mm`` (2,).

    Returns (faces (f, 3) int64 counter-clockwise, (2,) float64 how far, per lattice direction,
    the kept triangles' circumdisks reach out of the copied region (0: all inside), whether a
    kept triangle joins two copies of one point (the margin is too small))."""
    box_lo, box_hi = np.array([lo - mm[0], -mm[1]]), np.array([hi + mm[0], 1 + mm[1]])
    copies_q, copies_id, copies_orig = [], [], []
    # the points whose translate by (i, j) lies in the box: one test per axis and shift
    inside = [[(q[:, axis] + s >= box_lo[axis]) & (q[:, axis] + s < box_hi[axis])
               for s in (-1, 0, 1)] for axis in (0, 1)]
    for i in (-1, 0, 1):
        for j in (-1, 0, 1):
            keep = np.flatnonzero(inside[0][i + 1] & inside[1][j + 1])
            copies_q.append(np.take(q, keep, axis=0) + (i, j))
            copies_id.append(keep)
            # the original copy of a point of this strip owns the triangles it is lowest in
            copies_orig.append(np.full(len(keep), i == 0 and j == 0) & (q[keep, 0] >= lo)
                               & (q[keep, 0] < hi))
    cid = np.concatenate(copies_id)
    corig = np.concatenate(copies_orig)
    y = np.concatenate(copies_q) @ basis
    simp = _delaunay(y)
    ids = np.take(cid, simp)
    # keep a triangle in the translate where its lowest-index vertex is the original copy
    lowest = np.argmin(ids, axis=1)
    pick = corig[simp[np.arange(len(simp)), lowest]]
    simp, ids = np.compress(pick, simp, axis=0), np.compress(pick, ids, axis=0)
    faces = ids.astype(np.int64)
    flip = signed_areas(y, simp) < 0
    faces[flip] = faces[flip][:, ::-1]
    if np.any(ids[:, 0] == ids[:, 1]) | np.any(ids[:, 1] == ids[:, 2]) | np.any(ids[:, 0] == ids[:, 2]):
        return faces, np.zeros(2), True
    # every kept triangle's circumdisk must lie inside the copied region (then no copy
    # left out could fall inside it); only triangles near the region's rim can fail
    centre, radius = _circumcircles(y, simp)
    with np.errstate(invalid="ignore"):
        cc = centre @ inverse  # lattice coordinates of the centres
        reach = radius[:, None] / heights[None, :]
        over = np.maximum(np.maximum(box_lo - (cc - reach), (cc + reach) - box_hi), 0.0)
    over = np.nan_to_num(over, nan=1.0, posinf=1.0)  # degenerate (collinear) triangles
    return faces, over.max(axis=0) if len(over) else np.zeros(2), False


def _bfs_patch(nbr, seed, size):
    """Breadth-first patch of at least ``size`` vertices (whole layers) around ``seed``.

    Returns (vertices (k,) int64 in BFS order, depth (k,) int64, parent (k,) int64 local index
    of each vertex's BFS parent, the seed being its own parent)."""
    order, depth, parent = [int(seed)], {int(seed): 0}, {int(seed): int(seed)}
    frontier, d = [int(seed)], 0
    while frontier and len(order) < size:
        d += 1
        nxt = []
        for v in frontier:
            for w in nbr[v]:
                w = int(w)
                if w >= 0 and w not in depth:
                    depth[w], parent[w] = d, v
                    nxt.append(w)
        order += nxt
        frontier = nxt
    local = {v: i for i, v in enumerate(order)}
    return (np.array(order, dtype=np.int64), np.array([depth[v] for v in order]),
            np.array([local[parent[v]] for v in order], dtype=np.int64))


def _circumcircles(y, simp):
    p = np.take(y, simp, axis=0)
    a, b, c = p[:, 0], p[:, 1], p[:, 2]
    d = 2 * (a[:, 0] * (b[:, 1] - c[:, 1]) + b[:, 0] * (c[:, 1] - a[:, 1]) + c[:, 0] * (a[:, 1] - b[:, 1]))
    sa, sb, sc = (v[:, 0] ** 2 + v[:, 1] ** 2 for v in (a, b, c))  # = (v ** 2).sum(1), faster
    # a collinear triangle (d = 0) has no circumcircle: its centre comes out inf / nan, which
    # the caller reads as "not inside the copied region"
    with np.errstate(divide="ignore", invalid="ignore"):
        ux = (sa * (b[:, 1] - c[:, 1]) + sb * (c[:, 1] - a[:, 1]) + sc * (a[:, 1] - b[:, 1])) / d
        uy = (sa * (c[:, 0] - b[:, 0]) + sb * (a[:, 0] - c[:, 0]) + sc * (b[:, 0] - a[:, 0])) / d
    centre = np.column_stack([ux, uy])
    r = a - centre
    return centre, np.sqrt(r[:, 0] ** 2 + r[:, 1] ** 2)


def patch_delaunay(n, edges, omega, metric_transform, nbr, edge_id, sign, seed=0,
                   patch_size=None, max_patches=None):
    """The paper's patch triangulation: BFS disks from random seeds, merged.

    Each patch is grown by breadth-first search from a seed vertex until it holds about
    ``patch_size`` vertices; its chart integrates the one-forms along the BFS tree from the seed
    (``y = p @ metric_transform``). A Delaunay triangle of the chart is kept only when its
    circumdisk lies well inside the disk around the seed that contains no vertex of the patch's
    outer layer, so no point outside the patch can be in it. Seeds are drawn at random among
    vertices not yet deep inside a patch; afterwards, vertices whose star is still open get
    patches of their own.

    Parameters
    ----------
    n : number of vertices
    edges : (E, 2) int64; omega : (E, 2) float64 one-forms
    metric_transform : (2, 2) float64 ``A`` with chart points ``y = p @ A``
    nbr, edge_id, sign : neighbour table from :func:`torus_core.graph.neighbour_table`
    seed : random seed for choosing patch centres
    patch_size : vertices per patch (default: n // 4, clipped to 60..400)

    Returns (F, 3) int64 faces, counter-clockwise in the charts.
    Raises ParameterizationFoldError if patches disagree or leave holes.
    """
    rng = np.random.default_rng(seed)
    size = patch_size or min(400, max(60, n // 4))
    max_patches = max_patches or 4 * n
    step = {}
    for v in range(n):
        for w, e, s in zip(nbr[v], edge_id[v], sign[v]):
            if w >= 0:
                step[(v, int(w))] = omega[e] * s
    deep = np.zeros(n, bool)
    found = {}
    patches = 0

    def run_patch(s0, grow=1.0):
        verts, depth, par = _bfs_patch(nbr, s0, min(int(size * grow), max(size, n // 2)))
        p = np.zeros((len(verts), 2))
        for i in range(1, len(verts)):  # BFS order: parents come first
            p[i] = p[par[i]] + step[(int(verts[par[i]]), int(verts[i]))]
        y = p @ metric_transform
        dist = np.linalg.norm(y - y[0], axis=1)
        outer = depth == depth.max()
        rho = dist[outer].min() if outer.any() and depth.max() > 0 else 0.0
        simp = _delaunay(y)
        centre, radius = _circumcircles(y, simp)
        trusted = np.linalg.norm(centre - y[0], axis=1) + radius < 0.9 * rho
        simp = simp[trusted]
        area = signed_areas(y, simp)
        simp[area < 0] = simp[area < 0][:, ::-1]
        for t in verts[simp]:
            found.setdefault(tuple(sorted(t.tolist())), t)
        deep[verts[dist < 0.45 * rho]] = True
        deep[s0] = True

    while not deep.all() and patches < max_patches:
        run_patch(int(rng.choice(np.flatnonzero(~deep))))
        patches += 1
    for grow in (1.5, 2.5, 4.0):  # close remaining holes with larger patches centred on them
        faces = np.array(list(found.values()), dtype=np.int64).reshape(-1, 3)
        mesh = mesh_edges(faces)
        e, counts = mesh.edges, mesh.counts
        if np.any(counts > 2):
            raise ParameterizationFoldError(
                f"patch triangulations disagree on {int(np.sum(counts > 2))} edge(s): the "
                "parameterization is not consistent between patches (too sparse or folded)")
        open_vertices = np.unique(e[counts == 1])
        missing = np.setdiff1d(np.arange(n), np.unique(faces))
        todo = np.union1d(open_vertices, missing)
        if len(todo) == 0:
            return faces
        for v in todo:
            run_patch(int(v), grow)
    raise ParameterizationFoldError(
        f"patch triangulation leaves {len(todo)} vertices with open stars; the charts do not "
        "cover the torus consistently (too sparse or folded)")


#: A flip pass that tests at least this fraction of a mesh's edges (its first round) computes
#: per-face quantities once for all three corners or sides instead of per edge: an edge's two
#: faces are each shared with two other edges.
PER_FACE_FRACTION = 0.5


#: :func:`_corner_angles` of all corners of a mesh of up to this many faces runs in one piece.
SINGLE_CHUNK_FACES = 1 << 14


def _corner_angles(points, faces, corners=None):
    """The angle at corners of triangles in R^D: (cos, sin, norms) (k,) float64 each, cosine
    and sine times ``norms`` = |u| |v| for the corner's two sides u, v.

    ``points`` (n, D) float64, ``faces`` (F, 3) int64, ``corners`` (k,) int64 flat corner ids
    ``3 f + c`` (vertex ``faces[f, c]``; module :mod:`torus_core.topology`'s numbering); None:
    all corners, each array (3, F) (corner c of face f at [c, f]), from each face's three side
    vectors once (the same floating-point operations as one corner at a time, so the same
    bits)."""
    if corners is not None:
        o, nxt, prv = half_edge_vertices(faces, corners)  # corner c: the half-edge from it
        po = np.take(points, o, axis=0)
        u = np.take(points, nxt, axis=0) - po
        v = np.take(points, prv, axis=0) - po
        dot = np.einsum("ij,ij->i", u, v)
        norms = np.sqrt(np.einsum("ij,ij->i", u, u) * np.einsum("ij,ij->i", v, v))
        return dot, np.sqrt(np.maximum(norms ** 2 - dot ** 2, 0.0)), norms
    out = np.empty((3, 3, len(faces)))  # (cos, sin, norms) x corner x face

    def rows(r):  # small face chunks (in cache), contiguous writes, both cores
        fr = faces[r]
        corner = [np.take(points, fr[:, k], axis=0) for k in range(3)]
        side = [corner[(k + 1) % 3] - corner[k] for k in range(3)]  # k -> k + 1
        sq = [np.einsum("ij,ij->i", e, e) for e in side]
        for k in range(3):  # corner k: u = side k, v = -(side k + 2)
            dot = -np.einsum("ij,ij->i", side[k], side[(k + 2) % 3])
            norms = np.sqrt(sq[k] * sq[(k + 2) % 3])
            out[0, k, r], out[2, k, r] = dot, norms
            out[1, k, r] = np.sqrt(np.maximum(norms ** 2 - dot ** 2, 0.0))

    # up to SINGLE_CHUNK_FACES faces one piece: two chunks, the second partial, on two threads
    # save less than the threads' start-up costs (10^4 faces, chunks of 8,192 and 1,808: 4.6 ms
    # against 1.7 ms in one piece, on a loaded 2-core machine; from 10^5 faces the chunks win)
    for_row_chunks(rows, len(faces), rows=1 << 13 if len(faces) > SINGLE_CHUNK_FACES else
                   max(len(faces), 1))
    return out[0], out[1], out[2]


def _side_vectors(q, basis, faces, halfedges=None):
    """(k, 2) float64 half-edges ``3 f + c`` (corner c to c + 1) of flat-torus triangles as
    vectors of the metric plane, ``wrap(q[target] - q[source]) @ basis``; None: all 3F."""
    if halfedges is None:
        src, dst = faces.reshape(-1), faces[:, [1, 2, 0]].reshape(-1)
    else:
        src, dst, _ = half_edge_vertices(faces, halfedges)
    return wrap(np.take(q, dst, axis=0) - np.take(q, src, axis=0)) @ basis


def ambient_delaunay_flips(points, faces, max_rounds=12, adjacency=None, fold_points=None):
    """Lawson flips with angles measured on the D-dimensional triangles.

    An edge (a, b) between faces (a, b, c) and (b, a, d) is flipped to (c, d) when the angles at
    c and d sum to more than pi, the edge (c, d) does not exist yet, and the new pair is not
    folded in R^D. Faces must be consistently oriented; the orientation is kept. Each round
    flips an independent set of edges (no face twice); after the first round only the edges of
    the faces that changed are looked at again (a flip can only make its quad's edges
    non-Delaunay), so later rounds cost what they flip, not the size of the mesh.

    ``adjacency`` : optional :class:`Adjacency` of ``faces`` (from an earlier flip pass), which
    is then updated in place.
    ``fold_points`` : (N, D) float64 the points in the fold test's metric
    (:func:`torus_core.topology.fold_metric`; computed from ``points`` when omitted).

    Returns (faces (F, 3) int64, number of flips).
    """
    fold_points = fold_metric(points) if fold_points is None else fold_points

    def violation(f, h1, h2):
        # angle(c) + angle(d) > pi  <=>  sin(angle(c) + angle(d)) < 0, at the corners
        # opposite the edge in its two faces
        opposite = np.r_[3 * (h1 // 3) + (h1 % 3 + 2) % 3, 3 * (h2 // 3) + (h2 % 3 + 2) % 3]
        if len(h1) >= PER_FACE_FRACTION * 1.5 * len(f):
            face, corner = np.divmod(opposite, 3)
            at = corner * len(f) + face  # in the (3, F) arrays
            cos, sin, norms = (np.take(x, at) for x in _corner_angles(points, f))
        else:
            cos, sin, norms = _corner_angles(points, f, opposite)
        k = len(h1)
        cos_c, sin_c, nc, cos_d, sin_d, nd = cos[:k], sin[:k], norms[:k], cos[k:], sin[k:], norms[k:]
        s = (sin_c * cos_d + cos_c * sin_d) / np.maximum(nc * nd, 1e-300)
        bad = s < -1e-9
        prio = np.full(k, -np.inf)
        prio[bad] = (np.arctan2(sin_c[bad], cos_c[bad]) + np.arctan2(sin_d[bad], cos_d[bad]))
        return bad, prio

    def acceptable(new1, new2):
        k = len(new1)
        return ~folded_edges(fold_points, np.r_[new1, new2], np.arange(k), np.arange(k) + k,
                             fold_scale=None)

    # positions in R^D never change: a later pass need only look where flips happened since
    return _lawson(len(points), faces, violation, acceptable, max_rounds, adjacency,
                   recheck_key="ambient")


def planar_delaunay_flips(q, basis, faces, max_rounds=200, adjacency=None, sign=None):
    """Lawson flips to the Delaunay triangulation of the flat torus, from a triangulation of the
    same points that is already embedded (no inverted triangle).

    Parameters
    ----------
    q : (n, 2) float64 lattice coordinates in [0, 1)^2; basis : (2, 2) lattice vectors (rows)
    faces : (F, 3) int64 consistently oriented torus triangulation, embedded in the plane
        ``y = q @ basis`` (check with :func:`embedded_orientation`)

    Lawson's algorithm from an embedded triangulation ends at the Delaunay triangulation, the
    one :func:`periodic_delaunay` computes; when the points moved only a little since the
    triangulation was made, it needs a handful of flips instead of a new Qhull run.

    ``adjacency`` : optional :class:`Adjacency` of ``faces``, updated in place.
    ``sign`` : ``embedded_orientation(q, basis, faces)`` when already known.

    Returns (faces (F, 3) int64, number of flips).
    """
    sign = embedded_orientation(q, basis, faces) if sign is None else sign
    if sign == 0:
        raise ParameterizationFoldError("internal: planar flips need an embedded triangulation")

    def violation(f, h1, h2):
        # with a at the origin: b, c, d of the edge (a, b) between faces (a, b, c) and
        # (b, a, d) are the sides a -> b (h1), -(c -> a) and a -> d (after h2 in its face)
        sides = np.r_[h1, 3 * (h1 // 3) + (h1 % 3 + 2) % 3, 3 * (h2 // 3) + (h2 % 3 + 1) % 3]
        if len(h1) >= PER_FACE_FRACTION * 1.5 * len(f):
            vec = np.take(_side_vectors(q, basis, f), sides, axis=0)
        else:
            vec = _side_vectors(q, basis, f, sides)
        k = len(h1)
        pb, pc, pd = vec[:k], -vec[k:2 * k], vec[2 * k:]
        lb, lc, ld = (np.einsum("ij,ij->i", p, p) for p in (pb, pc, pd))
        det = (pb[:, 0] * (pc[:, 1] * ld - lc * pd[:, 1])
               - pb[:, 1] * (pc[:, 0] * ld - lc * pd[:, 0])
               + lb * (pc[:, 0] * pd[:, 1] - pc[:, 1] * pd[:, 0]))
        # incircle(a, b, c, d) = -det[b; c; d]: > 0 when d lies inside the circle through
        # a, b, c (counter-clockwise)
        det = -det * sign / np.maximum(lb * np.sqrt(lc * ld), 1e-300)
        bad = det > 1e-10
        return bad, np.where(bad, det, -np.inf)

    def acceptable(new1, new2):
        return ((flat_torus_areas(q, basis, new1) * sign > 0)
                & (flat_torus_areas(q, basis, new2) * sign > 0))

    return _lawson(len(q), faces, violation, acceptable, max_rounds, adjacency)


def retriangulate_around(q, basis, faces, moved, max_rings=4, with_kept=False):
    """Re-embed a flat-torus triangulation after a few vertices moved.

    The faces around the moved vertices and around every triangle they inverted are replaced
    by the Delaunay triangulation of their vertices (in local unwrapped coordinates), as long
    as that fits the hole exactly (same boundary edges, same number of triangles); the region
    grows ring by ring until it does.

    Parameters
    ----------
    q : (n, 2) float64 lattice coordinates (the new positions); basis : (2, 2) lattice vectors
    faces : (F, 3) int64 consistently oriented torus triangulation (the old mesh)
    moved : (k,) int64 vertices whose position changed

    Returns (F, 3) int64 embedded faces, or None when no region up to ``max_rings`` rings fits
    (then a full :func:`periodic_delaunay` is needed). The faces left as they were come first,
    in their order; ``with_kept``: (faces, kept (k,) int64 their rows in ``faces``) instead.
    """
    import scipy.sparse as sp
    from scipy.sparse.csgraph import connected_components

    f = np.asarray(faces, dtype=np.int64)
    n = len(q)
    area = flat_torus_areas(q, basis, f)
    sign = 1.0 if np.sum(area > 0) >= np.sum(area < 0) else -1.0
    core = np.zeros(n, bool)
    core[np.asarray(moved, dtype=np.int64)] = True
    core[f[area * sign <= 0].reshape(-1)] = True
    for _ in range(max_rings):
        core[f[core[f].any(axis=1)].reshape(-1)] = True  # one more ring
        region = np.flatnonzero(core[f].any(axis=1))
        rf = f[region]
        pairs = mesh_edges(rf)
        f1, f2, h1, h2 = pairs.f1, pairs.f2, pairs.h1, pairs.h2
        _, label = connected_components(
            sp.csr_matrix((np.ones(len(f1)), (f1, f2)), shape=(len(rf), len(rf))), directed=False)
        # boundary half-edges of the region (no partner inside it), directed as in the faces
        paired = np.zeros(3 * len(rf), bool)
        paired[h1] = paired[h2] = True
        bh = np.flatnonzero(~paired)
        bsrc, bdst = rf.reshape(-1)[bh], rf[bh // 3, (bh % 3 + 1) % 3]
        blab = label[bh // 3]
        new_faces = []
        for c in range(label.max() + 1):
            cf = rf[label == c]
            verts = np.unique(cf)
            y = q[verts] - q[verts[0]]
            y = wrap(y) @ basis
            try:
                simp = Delaunay(y).simplices
            except QhullError:
                break
            local = np.full(n, -1, np.int64)
            local[verts] = np.arange(len(verts))
            ps, pd = y[local[bsrc[blab == c]]], y[local[bdst[blab == c]]]
            centre = y[simp].mean(axis=1)
            # winding number of the boundary around each candidate triangle's centroid
            a0 = ps[None, :, :] - centre[:, None, :]
            a1 = pd[None, :, :] - centre[:, None, :]
            ang = np.arctan2(a0[..., 0] * a1[..., 1] - a0[..., 1] * a1[..., 0],
                             np.einsum("tbi,tbi->tb", a0, a1))
            inside = simp[np.abs(ang.sum(axis=1)) > np.pi]
            tri = verts[inside]
            if len(tri) != len(cf):
                break
            have = set(map(tuple, np.sort(np.c_[tri[:, [0, 1]], tri[:, [1, 2]], tri[:, [2, 0]]]
                                          .reshape(-1, 2), axis=1).tolist()))
            need = np.sort(np.c_[bsrc[blab == c], bdst[blab == c]], axis=1)
            if not all(tuple(e) in have for e in need.tolist()):
                break
            wrong = flat_torus_areas(q, basis, tri) * sign < 0
            tri[wrong] = tri[wrong][:, ::-1]
            new_faces.append(tri)
        else:
            keep = np.ones(len(f), bool)
            keep[region] = False
            out = np.concatenate([f[keep]] + new_faces)
            if not embedded_orientation(q, basis, out):
                return None
            return (out, np.flatnonzero(keep)) if with_kept else out
    return None


def flat_torus_areas(q, basis, faces):
    """Signed doubled areas (F,) float64 of triangles on the flat torus, each unwrapped around
    its corner 0. ``q`` (n, 2) lattice coordinates, ``basis`` (2, 2) lattice vectors (rows),
    ``faces`` (F, 3) int64; positive where counter-clockwise in the plane ``q @ basis``."""
    q0 = np.take(q, faces[:, 0], axis=0)
    d1 = wrap(np.take(q, faces[:, 1], axis=0) - q0) @ basis
    d2 = wrap(np.take(q, faces[:, 2], axis=0) - q0) @ basis
    return d1[:, 0] * d2[:, 1] - d1[:, 1] * d2[:, 0]


def embedded_orientation(q, basis, faces):
    """+1 or -1 when every triangle has that orientation on the flat torus (an embedded
    triangulation), 0 when some are inverted or degenerate."""
    area = flat_torus_areas(q, basis, faces)
    if np.all(area > 0):
        return 1
    if np.all(area < 0):
        return -1
    return 0


def _lawson(n, faces, violation, acceptable, max_rounds, adjacency=None, recheck_key=None):
    """Rounds of independent edge flips.

    ``violation(f, h1, h2)`` -> (bad (k,) bool, priority (k,) float) for the edges (a, b)
    between faces (a, b, c) and (b, a, d) of the current faces ``f`` (F, 3), given as their
    half-edges h1 (a -> b) and twins h2 (b -> a), each (k,) int64; ``acceptable(new1, new2)`` -> (k,) bool for the faces a flip
    would create, (c, d, b) and (d, c, a). With ``recheck_key``, a criterion whose verdict on an
    untouched edge cannot change between passes, a pass on a shared ``adjacency`` starts from
    the edges recorded for it instead of all edges. Returns (faces, number of flips)."""
    f = np.array(faces, dtype=np.int64)
    if len(f) == 0:
        return f, 0
    adj = Adjacency(f, n) if adjacency is None else adjacency
    twin = adj.twin
    cand = adj.pending(recheck_key)
    left = np.zeros(0, np.int64)
    total = 0
    for _ in range(max_rounds):
        ekey = adj.ekey
        cand = cand[twin[cand] >= 0]
        if len(cand) == 0:
            break
        bad, prio_all = violation(f, cand, twin[cand])
        idx = np.flatnonzero(bad)
        left = cand[idx]
        if len(idx) == 0:
            break
        score = prio_all[idx]
        viol = cand[idx]
        g1, g2 = viol // 3, twin[viol] // 3
        c1, c2 = viol % 3, twin[viol] % 3
        a, b = f[g1, c1], f[g1, (c1 + 1) % 3]
        c, d = f[g1, (c1 + 2) % 3], f[g2, (c2 + 2) % 3]
        # the new edge (c, d) must not exist already
        newkey = np.minimum(c, d) * n + np.maximum(c, d)
        pos = np.minimum(np.searchsorted(ekey, newkey), len(ekey) - 1)
        ok = ekey[pos] != newkey
        # independent set: an edge flips only if it is the most violating one at both faces
        prio = np.full(len(f), -np.inf)
        np.maximum.at(prio, g1[ok], score[ok])
        np.maximum.at(prio, g2[ok], score[ok])
        ch = np.flatnonzero(ok & (prio[g1] == score) & (prio[g2] == score))
        # ties between two edges of one face: keep the first of them only
        _, first = np.unique(np.r_[g1[ch], g2[ch]], return_index=True)
        keep = np.zeros(2 * len(ch), bool)
        keep[first] = True
        ch = ch[keep[:len(ch)] & keep[len(ch):]]
        # two flips of one round must not create the same new edge
        _, first = np.unique(newkey[ch], return_index=True)
        ch = ch[np.sort(first)]
        if len(ch) == 0:
            break
        # new faces keep the orientation: (a, b, c) & (b, a, d)  ->  (c, d, b) & (d, c, a)
        new1 = np.stack([c[ch], d[ch], b[ch]], axis=1)
        new2 = np.stack([d[ch], c[ch], a[ch]], axis=1)
        ok = acceptable(new1, new2)
        ch, new1, new2 = ch[ok], new1[ok], new2[ok]
        if len(ch) == 0:
            break
        changed = np.r_[g1[ch], g2[ch]]
        changed_half = (3 * changed[:, None] + np.arange(3)).reshape(-1)
        adj.touched(changed_half, by=recheck_key)
        # half-edges outside the changed faces that bordered them keep their ids
        old_half = changed_half
        outer = twin[old_half]
        outer = outer[(outer >= 0)]
        is_changed = np.zeros(len(f), bool)
        is_changed[changed] = True
        outer = outer[~is_changed[outer // 3]]
        f[g1[ch]] = new1
        f[g2[ch]] = new2
        # re-pair the changed faces' half-edges with each other and with the outer ones
        hs = np.r_[old_half, outer]
        src, dst = f.reshape(-1)[hs], f[hs // 3, (hs % 3 + 1) % 3]
        key = np.minimum(src, dst) * n + np.maximum(src, dst)
        o = np.argsort(key, kind="stable")
        k = key[o]
        pair = np.flatnonzero(k[1:] == k[:-1])
        twin[hs[o[pair]]], twin[hs[o[pair + 1]]] = hs[o[pair + 1]], hs[o[pair]]
        ekey = np.delete(ekey, np.searchsorted(ekey, np.minimum(a[ch], b[ch]) * n
                                               + np.maximum(a[ch], b[ch])))
        ins = np.sort(newkey[ch])
        adj.ekey = np.insert(ekey, np.searchsorted(ekey, ins), ins)
        # next round: the edges of the changed faces, and the violating edges not flipped yet
        nxt = np.r_[old_half, viol[~is_changed[viol // 3]]]
        cand = np.unique(np.minimum(nxt, np.where(twin[nxt] >= 0, twin[nxt], nxt)))
        left = cand
        total += len(ch)
    if recheck_key is not None:
        adj.defer(recheck_key, left)  # still violating, or not looked at yet
    return f, total
