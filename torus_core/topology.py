"""Mesh topology of triangle lists: half-edges, edge maps, adjacency and the fold test.

Every stage that looks at a mesh's connectivity (triangulation, refinement, orientation,
validation, the fast path, cotangent weights, figures) uses these helpers, with one convention:

**Half-edge convention.** Faces are an (F, 3) int64 array of vertex indices. Half-edge
``h = 3 f + c`` (c in 0, 1, 2) runs from corner c to corner ``(c + 1) % 3`` of face f, i.e.
from vertex ``faces[f, c]`` to ``faces[f, (c + 1) % 3]``; the corner opposite it is
``(c + 2) % 3``. ``faces.reshape(-1)[h]`` is the half-edge's source vertex. On an edge-manifold
mesh each undirected edge has one or two half-edges; its *twin* is the other one (-1 on the
boundary). Two faces are consistently oriented across an edge when its two half-edges run in
opposite directions. Undirected edges are (E, 2) int64 rows ``(a, b)`` with ``a < b``, sorted
lexicographically (by the key ``a * n + b``).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ._chunks import for_row_chunks
from .errors import InputError

__all__ = ["check_faces", "sorted_distinct_edges", "MeshEdges", "mesh_edges",
           "half_edge_vertices", "Adjacency", "fold_test", "fold_metric", "folded_across",
           "folded_edges"]


def check_faces(faces) -> np.ndarray:
    """``faces`` as an (F, 3) int64 array of non-negative vertex indices.

    Raises InputError for another shape, non-integer values or negative indices."""
    f = np.asarray(faces)
    if f.ndim != 2 or f.shape[1] != 3:
        raise InputError(f"faces must be an (F, 3) array of vertex indices, got shape {f.shape}")
    if f.size and (not np.issubdtype(f.dtype, np.integer)):
        if not np.all(np.equal(np.mod(f, 1), 0)):
            raise InputError("faces must hold integer vertex indices")
    f = f.astype(np.int64, copy=False)
    if f.size and f.min() < 0:
        raise InputError("faces hold a negative vertex index")
    return f


def sorted_distinct_edges(n, edges) -> bool:
    """Whether (E, 2) int64 edges on n vertices follow the module's convention for undirected
    edges (a < b, sorted by the key ``a * n + b``, distinct), as :func:`mesh_edges` and
    :func:`torus_core.graph.knn_graph` return them."""
    if not len(edges):
        return False
    key = edges[:, 0] * n + edges[:, 1]
    return bool(np.all(edges[:, 0] < edges[:, 1]) and np.all(key[1:] > key[:-1]))


@dataclass(frozen=True)
class MeshEdges:
    """Undirected edges of a triangle list and the half-edges on them (module convention).

    Attributes
    ----------
    edges : (E, 2) int64, ``edges[:, 0] < edges[:, 1]``, sorted
    edge_of_halfedge : (3F,) int64, index into ``edges`` of every half-edge
    counts : (E,) int64, number of half-edges (faces) on each edge: 2 everywhere when closed
    h1, h2 : (P,) int64, the two half-edges of every edge with exactly two, ``h1 < h2``
    same_direction : (P,) bool, True where h1 and h2 run the same way (the two faces are
        inconsistently oriented)
    """

    edges: np.ndarray
    edge_of_halfedge: np.ndarray
    counts: np.ndarray
    h1: np.ndarray
    h2: np.ndarray
    same_direction: np.ndarray

    @property
    def f1(self) -> np.ndarray:
        """(P,) int64 face of ``h1``."""
        return self.h1 // 3

    @property
    def f2(self) -> np.ndarray:
        """(P,) int64 face of ``h2``."""
        return self.h2 // 3


def mesh_edges(faces) -> MeshEdges:
    """:class:`MeshEdges` of an (F, 3) triangle list: one stable sort of its 3F half-edges."""
    f = check_faces(faces)
    src = f.reshape(-1)
    dst = f[:, [1, 2, 0]].reshape(-1)
    lo, hi = np.minimum(src, dst), np.maximum(src, dst)
    n = max(int(f.max()) + 1 if f.size else 0, 1)
    key = lo * n + hi
    sk, order = _stable_sort(key, n * n)
    new = np.r_[True, sk[1:] != sk[:-1]] if len(sk) else np.zeros(0, bool)
    start = np.flatnonzero(new)
    uniq = np.take(sk, start)
    counts = np.diff(np.r_[start, len(sk)])
    e_of_h = np.empty(len(sk), np.int64)
    e_of_h[order] = np.cumsum(new) - 1
    edges = np.stack(np.divmod(uniq, n), axis=1)
    first = start[counts == 2]
    h1, h2 = np.take(order, first), np.take(order, first + 1)  # stable sort: h1 < h2
    return MeshEdges(edges=edges, edge_of_halfedge=e_of_h, counts=counts, h1=h1, h2=h2,
                     same_direction=np.take(src, h1) == np.take(src, h2))


def _stable_sort(key, bound):
    """(sorted keys, ``np.argsort(key, kind="stable")``) for (k,) int64 keys in [0, bound).
    When the key and the position fit in 63 bits together, one sort of the values
    ``key * k + position`` (no index array to carry: about 3x faster than an argsort) gives
    both (at 10^6 points a mesh has 6e6 half-edges)."""
    k = len(key)
    if k < 2 or (bound - 1) > (np.iinfo(np.int64).max - k) // k:
        order = np.argsort(key, kind="stable")
        return key[order], order
    return np.divmod(np.sort(key * k + np.arange(k, dtype=np.int64)), k)


_NEXT_CORNER, _PREVIOUS_CORNER = np.array([1, 2, 0]), np.array([2, 0, 1])  # c + 1, c + 2 mod 3


def half_edge_vertices(faces, h):
    """(source, target, opposite) vertex arrays of half-edges ``h`` (k,) of (F, 3) ``faces``."""
    flat = np.ascontiguousarray(faces).reshape(-1)
    c = h % 3
    base = h - c  # flat gathers and corner tables: cheaper than faces[h // 3, (c + 1) % 3]
    return (np.take(flat, h), np.take(flat, base + np.take(_NEXT_CORNER, c)),
            np.take(flat, base + np.take(_PREVIOUS_CORNER, c)))


class Adjacency:
    """Half-edge twins and sorted edge keys of a triangle mesh, kept up to date by edge flips.

    ``twin[h]`` is the half-edge paired with half-edge h (module convention), -1 on the
    boundary; ``ekey`` the sorted keys ``a * n + b`` (a < b) of all edges. A flip pass
    (:func:`torus_core.triangulation.ambient_delaunay_flips`) changes ``faces``, ``twin`` and
    ``ekey`` together.

    Criteria whose verdict on an edge depends only on the edge's two faces (the ambient
    Delaunay test, the fold test) need not look again at edges no flip has touched: each such
    criterion, named by a key, keeps a list of half-edges pending for its next pass
    (:meth:`pending`, :meth:`defer`, :meth:`touched`).
    """

    def __init__(self, faces, n):
        e = mesh_edges(faces)
        self.twin = np.full(3 * len(faces), -1, np.int64)
        self.twin[e.h1], self.twin[e.h2] = e.h2, e.h1
        self.ekey = e.edges[:, 0] * n + e.edges[:, 1]
        self._n = n  # the keys' multiplier
        self._pending = {}  # criterion key -> list of (k,) int64 half-edge arrays

    def pairs(self):
        """(h1, h2) the two half-edges of every interior edge, h1 < h2."""
        h1 = np.flatnonzero(self.twin > np.arange(len(self.twin)))
        return h1, self.twin[h1]

    def canonical(self, h):
        """The unique interior edges among half-edges h, each as its smaller half-edge."""
        h = h[self.twin[h] >= 0]
        return np.unique(np.minimum(h, self.twin[h]))

    def pending(self, key):
        """Interior edges (as their smaller half-edge, sorted) that criterion ``key`` must test:
        all of them at its first pass, later the ones deferred or touched since. Starts a new
        empty pending list for ``key`` (``key=None``: a criterion that keeps none)."""
        if key in self._pending:
            h = self.canonical(np.concatenate(self._pending[key] + [np.zeros(0, np.int64)]))
        else:
            h = self.pairs()[0]
        if key is not None:
            self._pending[key] = []
        return h

    def defer(self, key, h):
        """Test half-edges ``h`` again at criterion ``key``'s next pass."""
        self._pending[key].append(h)

    def renumbered(self, faces, n, kept) -> "Adjacency":
        """The adjacency of ``faces`` (F, 3) int64, whose first rows are this mesh's faces
        ``kept`` (k,) int64 (same vertex order) and the rest new: each criterion's pending
        half-edges carry over to the new numbering, with all of the new faces' half-edges
        (a criterion's verdict on two kept faces is still the one it found)."""
        new = Adjacency(faces, n)
        where = np.full(len(self.twin) // 3, -1, np.int64)
        where[kept] = np.arange(len(kept))
        added = np.arange(3 * len(kept), 3 * len(faces), dtype=np.int64)
        for key, lists in self._pending.items():
            h = np.concatenate(lists + [np.zeros(0, np.int64)])
            f = where[h // 3]
            new._pending[key] = [3 * f[f >= 0] + h[f >= 0] % 3, added]
        return new

    def touched(self, h, by=None):
        """Half-edges ``h`` changed (by a flip of criterion ``by``): every other criterion must
        test them again."""
        for key, pending in self._pending.items():
            if key != by:
                pending.append(h)


def fold_test(points, a, b, c, d):
    """(k,) bool, True where vertices c and d lie on the same side of the edge (a, b) in R^D.

    Across an edge (a, b) shared by faces (a, b, c) and (b, a, d) the parts of c - a and d - a
    orthogonal to the edge point to opposite sides on an unfolded surface; on the same side
    (dihedral angle below 90 degrees) the surface is folded over itself. ``points`` (N, D)
    float64; a, b, c, d (k,) int vertex indices.
    """
    out = np.empty(len(a), bool)

    def rows(r):
        # (pc - (pc.e) e / |e|^2) . (pd - (pd.e) e / |e|^2) > 0, times |e|^2: only dot products
        # (no normalised copies), in row chunks that stay in cache
        pa = np.take(points, a[r], axis=0)
        e, pc, pd = (np.take(points, x[r], axis=0) for x in (b, c, d))
        e -= pa  # in place: no more temporaries than the four gathers
        pc -= pa
        pd -= pa
        dot = lambda u, v: np.einsum("ij,ij->i", u, v)  # noqa: E731
        out[r] = dot(pc, pd) * dot(e, e) - dot(pc, e) * dot(pd, e) > 0

    for_row_chunks(rows, len(a), rows=1 << 16)
    return out


def fold_metric(points, fold_scale="auto"):
    """The points (N, D) float64 in the metric folds are judged in: ``fold_scale`` "auto"
    scales them by :func:`torus_core.graph.auto_scale` (a change of units cannot fold a
    surface, but units differing by orders of magnitude would dominate the dot products, and a
    near-constant noise column must not be blown up to the size of the others, as unit
    variance would), then, on a measurably noisy cloud, moves them to their locally denoised
    positions as the pipeline does (:func:`torus_core.denoise.fold_positions`: a noise spike
    is not a fold); None: as given (already in that metric)."""
    if fold_scale is None or len(points) < 3:
        return points
    from .denoise import fold_positions
    from .graph import auto_scale

    return fold_positions(points * auto_scale(points).factors)[0]


def folded_across(points, faces, h1, h2, fold_scale="auto"):
    """(P,) bool fold test (:func:`folded_edges`) across the twin half-edge pairs (h1, h2).

    ``points`` (N, D) float64, ``faces`` (F, 3) int64 consistently oriented; ``fold_scale``
    as in :func:`fold_metric`."""
    a, b, c = half_edge_vertices(faces, h1)
    d = half_edge_vertices(faces, h2)[2]
    return fold_test(fold_metric(points, fold_scale), a, b, c, d)


def folded_edges(vertices, faces, f1=None, f2=None, fold_scale="auto") -> np.ndarray:
    """Edges across which two consistently oriented faces fold over each other.

    Across an edge (a, b) shared by faces (a, b, c) and (b, a, d) the two opposite vertices
    must lie on opposite sides of the edge (:func:`fold_test`). Only distances in R^D are used,
    no tangent-plane estimate, so strongly curved but well-sampled regions are not mistaken for
    folds. Columns are first scaled by :func:`fold_metric`.

    Parameters
    ----------
    vertices : (N, D) float array, any D >= 2
    faces : (F, 3) int array, consistently oriented
    f1, f2 : optional (P,) int arrays of adjacent face pairs (default: every interior edge,
        in the order of :func:`mesh_edges`)
    fold_scale : as in :func:`fold_metric`

    Returns (P,) bool over the adjacent face pairs, True where folded.
    """
    v = np.asarray(vertices, dtype=np.float64)
    f = check_faces(faces)
    if f1 is None:
        e = mesh_edges(f)
        return folded_across(v, f, e.h1, e.h2, fold_scale)
    if len(f1) == 0:
        return np.zeros(0, bool)
    t1, t2 = f[f1], f[f2]
    r = np.arange(len(t1))
    # the corner of each face that is not on the shared edge
    k1 = np.argmin((t1[:, :, None] == t2[:, None, :]).any(axis=2), axis=1)
    k2 = np.argmin((t2[:, :, None] == t1[:, None, :]).any(axis=2), axis=1)
    return fold_test(fold_metric(v, fold_scale), t1[r, (k1 + 1) % 3], t1[r, (k1 + 2) % 3], t1[r, k1],
                     t2[r, k2])
