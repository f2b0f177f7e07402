"""Stage 2: an exact minimum cycle basis (MCB) of the weighted kNN graph, numpy/scipy only.

The basis is taken over GF(2): a cycle is a set of edges in which every vertex has even degree,
its weight is the sum of its edge weights, and an MCB is a basis of the cycle space (dimension
E - n + c for c connected components) of least total weight. Its sorted weight sequence is
unique (matroid property) even when the basis itself is not.

Algorithm (exact; Horton's candidates + matroid greedy, in two phases)
---------------------------------------------------------------------
*Candidates.* For a source v with a shortest-path tree T_v and a non-tree edge e = (x, y) whose
endpoints lie in different branches of T_v (the first hops from v differ; x = v is allowed),
the Horton candidate C(v, e) = P_v(x) + e + P_v(y) is a simple cycle of weight
d(v, x) + w(e) + d(v, y).

*Why candidates suffice, for any choice of trees.* Let C be a simple cycle of weight W and v a
vertex on it. Summing P_v(x) + e + P_v(y) over the edges e = (x, y) of C telescopes to C. Each
term is (a) empty when e is in T_v, (b) a candidate of weight <= W whose arcs satisfy
d(v, x), d(v, y) <= W/2 (a shortest path is no longer than the shorter arc of C), or (c) when x
and y share a branch, the fundamental cycle of e below their common ancestor, a simple cycle
lighter than W by twice the (positive) depth of that ancestor. By induction on the weight, every
simple cycle of weight W lies in the span of the candidates of weight <= W with both arcs
<= W/2. So the greedy algorithm of the cycle matroid (sort by weight, keep what is independent)
run over the candidates returns a minimum cycle basis. The argument needs neither unique
shortest paths nor a tie-breaking perturbation: ties only decide *which* of several minimum
bases is returned (scipy's Dijkstra is deterministic, so the result is reproducible), never
its weights.

*Phase 1, local cycles.* For a threshold W (a multiple of the median edge weight), Dijkstra
from every vertex truncated at radius W/2 yields all candidates of weight <= W with arcs
<= W/2. By the argument above, greedy over them gives exactly the part of an MCB of weight
<= W. A cycle is found from many sources, so candidates are de-duplicated by a 128-bit hash
(XOR of random per-edge hashes along tree paths, computed for all vertices at once by pointer
jumping; a false merge has probability ~1e-27). A candidate with a chord lighter than both arcs
it cuts off is the sum of two strictly lighter cycles, so greedy would reject it: it is dropped
before elimination (in a Euclidean kNN graph every chord qualifies, leaving induced cycles).
Independence is tested by GF(2) Gaussian elimination on Python-int bitsets: a cycle is
represented by its edges outside one fixed spanning forest T0 (a bijection of the cycle space
onto GF(2)^(E-n+c)); the highest set bit is the pivot, rows are stored shifted by their lowest
bit. Coordinates follow a reverse Cuthill-McKee order so that local cycles stay local.
If more than ``max_deficit`` basis cycles are still missing, W grows and phase 1 continues
with the candidates of the new weight band (the accepted prefix stays valid). A band after the
first only searches from the sources that phase 2 would use (below): a vertex cover of the
edges carrying a non-zero cocycle of what is still missing, so it costs what is missing, not n
balls again. Truncated searches run on the subgraph within the radius of the chunk's sources
(every vertex of a shortest path no longer than the radius lies in it), so a chunk costs its
balls, not S x n.

*Phase 2, the last r cycles (for a torus: the two non-trivial loops, plus the few local
cycles heavier than W).* From the echelon basis we compute r GF(2) cocycles phi_1..phi_r
(functionals on the T0 coordinates that vanish on the accepted span and are independent modulo
it), packed as an r-bit label per edge (0 on T0 edges). A cycle's class phi(C) in GF(2)^r is
the XOR of its edge labels, so with full Dijkstra from a source v the class of every candidate
(v, e) is par_v[x] ^ par_v[y] ^ phi(e), par_v being the XOR of labels along tree paths (pointer
jumping), all vectorised over (sources x edges). Greedy over the classes, each represented by
its lightest candidate, accepting classes independent of those already accepted, completes the
MCB exactly (class 0 = already spanned). Sources only need to cover the edges with a non-zero
label: a cycle of non-zero class contains such an edge, hence one of the chosen sources, and
the decomposition argument above, run from that vertex, shows that candidates from these
sources suffice. T0 is a shortest-path tree, so the labels live near its root's cut locus: a
few hundred sources for thousands of vertices.

Cost: phase 1 is O(n * ball) Dijkstra work plus the elimination; phase 2 is full Dijkstra from
the chosen sources plus O(sources * E) vectorised work; both in chunks of about
CHUNK_ENTRIES array entries, so memory stays near-linear (no dense n x n array).
"""
from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from scipy.sparse import csgraph

from ._select import select
from ._tree import path_to_root_reduce, pointer_jump
from .errors import InputError, TorusMeshError

__all__ = ["Cycle", "CycleGraph", "ShortestPathForests", "GF2Echelon", "minimum_cycle_basis",
           "lightest_independent_classes", "make_cycles", "edge_ids_of_cycles", "vertex_cover",
           "cycle_incidence", "ragged_cycle_incidence"]

#: Phase 1 starts with cycles up to this many median edge weights.
LOCAL_WEIGHT_FACTOR = 4.0
#: Growth of the phase-1 threshold while too many basis cycles are missing.
LOCAL_WEIGHT_GROWTH = 1.5
#: Phase 2 completes at most this many cycles (their classes are packed in one uint64).
MAX_DEFICIT = 60
#: Target number of array entries per vectorised chunk (sources x vertices or x edges).
CHUNK_ENTRIES = 500_000
#: Truncated shortest-path trees of S sources on n vertices search the whole graph when
#: S n is at most this (dense (S, n) arrays cheaper than extracting the sources' balls)
WHOLE_GRAPH_ENTRIES = 250_000
#: :meth:`CycleGraph.edge_id` scans a padded neighbour table up to this maximum degree.
_TABLE_MAX_DEGREE = 64
#: :meth:`CycleGraph.edge_id` scans the neighbour rows of at most this many pairs at a time
#: (as fast as one scan of all, with a bounded temporary).
_EDGE_ID_ROWS = 4096
#: Relative slack on distance / weight thresholds against floating-point rounding.
_SLACK = 1e-9
#: The triangle test below uses a dense (n + 1)^2 float32 weight matrix up to this many vertices.
DENSE_MAX_VERTICES = 5000
#: Relative margin of that test: float32 sums of three weights are within 3e-7 of the truth.
_TRIANGLE_MARGIN = 1e-5


@dataclass
class Cycle:
    """One cycle of the basis.

    Attributes
    ----------
    vertices : (L,) int64, the cycle in traversal order (closed: last -> first is an edge)
    edges : (L,) int64, edge ids; ``edges[i]`` joins ``vertices[i]`` and ``vertices[(i+1) % L]``
    signs : (L,) int8, +1 where the edge is traversed from ``edge_list[e, 0]`` to
        ``edge_list[e, 1]``, else -1
    weight : float, sum of the edge weights
    """

    vertices: np.ndarray
    edges: np.ndarray
    signs: np.ndarray
    weight: float

    def __len__(self) -> int:
        return len(self.vertices)


# --------------------------------------------------------------------------------------------
# graph bookkeeping


class CycleGraph:
    """Adjacency, edge-id lookup and the fixed spanning forest T0 of an undirected graph."""

    def __init__(self, n, edges, weights):
        self.n = n
        self.edges = edges
        self.weights = weights
        E = len(edges)
        a, b = edges[:, 0], edges[:, 1]
        rows = np.concatenate([a, b])
        cols = np.concatenate([b, a])
        eids = np.concatenate([np.arange(E), np.arange(E)])
        # directed keys a*n+b, sorted: edge id of (a, b) by binary search
        keys = rows * n + cols
        order = np.argsort(keys)  # distinct keys: any sort gives this order
        self._keys = keys[order]
        self._key_eid = eids[order]
        # the same lookup as a padded (n, max degree) neighbour table: on kNN graphs (small
        # degrees) a row scan beats the binary search's cache misses
        key_row = self._keys // n
        deg = np.bincount(key_row, minlength=n)
        self._width = int(deg.max()) if E else 0
        self._nbr = self._nbr_eid = None
        if E and self._width <= _TABLE_MAX_DEGREE:
            at = np.arange(2 * E) - np.repeat(np.cumsum(deg) - deg, deg)
            self._nbr = np.full((n, self._width), -1, np.int32)
            self._nbr[key_row, at] = self._keys - key_row * n
            self._nbr_eid = np.zeros(n * self._width, np.int64)
            self._nbr_eid[key_row * self._width + at] = self._key_eid
        self.adj = sp.csr_matrix((np.concatenate([weights, weights]), (rows, cols)), shape=(n, n))
        # edges grouped by their smaller endpoint (used to enumerate candidate edges)
        up = np.argsort(a * E + np.arange(E))  # stable by a (distinct keys: a quicksort)
        self.up_eid = up
        self.up_hi = b[up]  # larger endpoint and weight of those edges, in that order
        self.up_weight = weights[up]
        self.up_ptr = np.concatenate([[0], np.cumsum(np.bincount(a, minlength=n))])
        self.n_components, self.labels = csgraph.connected_components(self.adj, directed=False)
        # vertex order that keeps neighbourhoods contiguous (chunks of sources, coordinates)
        self.order = csgraph.reverse_cuthill_mckee(self.adj, symmetric_mode=True).astype(np.int64)
        self.rank = np.empty(n, np.int64)
        self.rank[self.order] = np.arange(n)
        # T0: a shortest-path forest (one root per component); its non-tree edges are the
        # cycle-space coordinates. With a shortest-path tree the phase-2 cocycles are supported
        # near the root's cut locus and behind the few missing local cycles: few sources.
        _, first = np.unique(self.labels[self.order], return_index=True)
        roots = self.order[first]
        _, pred, _ = csgraph.dijkstra(self.adj, directed=True, indices=roots, min_only=True,
                                      return_predecessors=True)
        child = np.flatnonzero(pred >= 0)
        in_tree = np.zeros(E, bool)
        in_tree[self.edge_id(pred[child].astype(np.int64), child)] = True
        off = np.flatnonzero(~in_tree)
        hi = np.maximum(self.rank[a[off]], self.rank[b[off]])
        lo = np.minimum(self.rank[a[off]], self.rank[b[off]])
        off = off[np.argsort(hi * n + lo)]  # by (hi, lo): distinct for distinct edges
        self.coord = np.full(E, -1, np.int64)
        self.coord[off] = np.arange(len(off))
        self.coord_edge = off
        self.dim = len(off)
        assert self.dim == E - n + self.n_components

    def edge_id(self, a, b):
        """Edge ids (int64, same shape) of the vertex pairs (a, b); the pairs must be edges."""
        a, b = np.asarray(a), np.asarray(b)
        if self._nbr is None or a.ndim != 1:
            return self._key_eid[np.searchsorted(self._keys, a * self.n + b)]
        if len(a) <= _EDGE_ID_ROWS:
            col = np.argmax(np.take(self._nbr, a, axis=0) == b.astype(np.int32)[:, None], axis=1)
            return np.take(self._nbr_eid, a * self._width + col)
        # in row blocks: the (pairs, width) scan of 16 full trees at 2,000 points was the
        # cell span's largest temporary (3 MB), and fresh memory costs page faults
        out = np.empty(len(a), np.int64)
        for s0 in range(0, len(a), _EDGE_ID_ROWS):
            out[s0:s0 + _EDGE_ID_ROWS] = self.edge_id(a[s0:s0 + _EDGE_ID_ROWS],
                                                      b[s0:s0 + _EDGE_ID_ROWS])
        return out

    def adjacency_position(self, a, b):
        """Positions (int64) of the pairs (a, b) in ``adj.indices`` / ``adj.data`` (rows sorted
        by column); the pairs must be edges."""
        return np.searchsorted(self._keys, a * self.n + b)

    def find_edge(self, a, b):
        """Edge ids of the vertex pairs (a, b), -1 where (a, b) is not an edge."""
        key = a * self.n + b
        pos = np.minimum(np.searchsorted(self._keys, key), len(self._keys) - 1)
        return np.where(self._keys[pos] == key, self._key_eid[pos], -1)


def _check_input(n, edges, weights):
    try:
        n = int(n)
    except (TypeError, ValueError):
        raise InputError(f"n must be a number of vertices, not {n!r}") from None
    if n < 0:
        raise InputError(f"n must be >= 0, got {n}")
    e = np.asarray(edges)
    if e.size == 0:
        e = e.reshape(0, 2)
    if e.ndim != 2 or e.shape[1] != 2:
        raise InputError(f"edges must be an (E, 2) array of vertex pairs, got shape {e.shape}")
    if e.size and not np.issubdtype(e.dtype, np.integer):
        raise InputError("edges must hold integer vertex indices")
    e = e.astype(np.int64)
    w = np.asarray(weights, dtype=np.float64).reshape(-1)
    if len(w) != len(e):
        raise InputError(f"{len(w)} weights for {len(e)} edges; give one weight per edge")
    if len(e):
        if e.min() < 0 or e.max() >= n:
            raise InputError(f"edge endpoints must lie in 0..{n - 1}")
        if np.any(e[:, 0] >= e[:, 1]):
            raise InputError("edges must satisfy edges[:, 0] < edges[:, 1] (no loops); sort "
                             "each pair and drop self-loops")
        if len(np.unique(e[:, 0] * n + e[:, 1])) != len(e):
            raise InputError("edges hold duplicate pairs; pass each undirected edge once")
        if not np.all(np.isfinite(w)) or np.any(w <= 0):
            raise InputError("edge weights must be finite and > 0 (e.g. Euclidean lengths of "
                             "distinct points; merge duplicate points first)")
    return n, e, w


# --------------------------------------------------------------------------------------------
# shortest-path forests of a chunk of sources, compacted to the reached (source, vertex) pairs


class ShortestPathForests:
    """Shortest-path trees of several sources, stored over the reached (row, vertex) pairs.

    Attributes (R = number of reached pairs)
    ----------
    row, vertex : (R,) int64, source row in the chunk and graph vertex of every pair
    dist : (R,) float64, distance from the row's source
    parent : (R,) int64, pair index of the tree parent (roots point to themselves)
    parent_edge : (R,) int64, edge id to the parent (-1 at roots)
    branch : (R,) int64, pair index of the child of the root on the path (the root itself
        for roots)
    members : (m,) int64, the graph vertices searched (all n for full trees)
    local : (n,) int64, position of each vertex in ``members``, -1 outside
    index : (S, m) int64, pair index of (row, members[c]), -1 where unreached
    """

    def __init__(self, g: CycleGraph, sources, limit=np.inf):
        S, n = len(sources), g.n
        if np.isfinite(limit) and S * n > WHOLE_GRAPH_ENTRIES:
            # truncated trees: search only the vertices within ``limit`` of some source (every
            # vertex of a shortest path no longer than ``limit`` is one of them), so the dense
            # (S, m) arrays cover the chunk's balls instead of the whole graph; distances and
            # predecessors are those of the whole graph
            near = csgraph.dijkstra(g.adj, directed=True, indices=sources, limit=limit,
                                    min_only=True)
            self.members = np.flatnonzero(np.isfinite(near))
            self.local = np.full(n, -1, np.int64)
            self.local[self.members] = np.arange(len(self.members))
            adj = g.adj[self.members][:, self.members]
            dist, pred = csgraph.dijkstra(adj, directed=True, indices=self.local[sources],
                                          limit=limit, return_predecessors=True)
        else:
            # full trees, or a few truncated ones on a small graph: one search on the whole
            # graph is cheaper than finding the balls and their subgraph first (the same trees)
            self.members = self.local = np.arange(n, dtype=np.int64)
            dist, pred = csgraph.dijkstra(g.adj, directed=True, indices=sources, limit=limit,
                                          return_predecessors=True)
        # one pass over the dense (S, m) arrays: the flat positions of the reached pairs
        width = dist.shape[1]
        flat = np.flatnonzero(np.isfinite(dist))
        self.row = flat // width
        col = flat - self.row * width
        self.vertex = self.members[col]
        self.dist = np.take(dist, flat)
        self.index = np.full(dist.shape, -1, np.int64)
        pidx = np.arange(len(flat))
        self.index.reshape(-1)[flat] = pidx
        pv = np.take(pred, flat).astype(np.int64)
        is_root = pv < 0
        pidx[~is_root] = np.take(self.index, self.row[~is_root] * width + pv[~is_root])
        self.parent = pidx
        self.parent_edge = np.full(len(self.row), -1, np.int64)
        # keys (vertex, parent) increase along each row: numpy's binary search reuses the
        # previous position for increasing keys, several times faster than (parent, vertex)
        self.parent_edge[~is_root] = g.edge_id(self.vertex[~is_root], self.members[pv[~is_root]])
        # branch label: jump to the child of the root (children of the root are fixpoints)
        self.branch = pointer_jump(np.where(is_root[pidx], np.arange(len(pidx)), pidx))

    def pair_index(self, vertices):
        """(S, len(vertices)) int64 pair index of every (row, vertex), -1 where unreached."""
        lv = self.local[vertices]
        return np.where(lv >= 0, self.index[:, lv], -1)

    def path_xor(self, edge_values):
        """XOR of ``edge_values`` (uint64 per edge id, (E,) or (E, c)) along every tree path
        to the root, (R,) or (R, c)."""
        acc = np.zeros((len(self.parent),) + np.shape(edge_values)[1:], np.uint64)
        has = self.parent_edge >= 0
        acc[has] = np.take(edge_values, self.parent_edge[has], axis=0)
        return path_to_root_reduce(self.parent, acc, op="xor")

    def candidates(self, g: CycleGraph, w_lo=-np.inf, w_hi=np.inf):
        """The Horton candidates of these trees with w_lo < weight <= w_hi.

        Returns (i, j, e, weight): pair indices of the endpoints x < y of edge e in the same
        row, and the candidate weight d(v, x) + w(e) + d(v, y); only non-tree edges whose
        endpoints lie in different branches. The weight filter runs before the branch tests,
        so those touch the band only.
        """
        x = self.vertex
        lo = g.up_ptr[x]
        cnt = g.up_ptr[x + 1] - lo
        total = int(cnt.sum())
        owner = np.repeat(np.arange(len(x)), cnt)
        pos = np.arange(total) + np.repeat(lo - (np.cumsum(cnt) - cnt), cnt)  # into g.up_*
        # the pair of the other end in the same row (flat index into the dense (S, m) table);
        # no separate d(v, x) + w(e) <= w_hi filter: the weight test below implies it, and on
        # trees truncated at w_hi / 2 it hardly removes anything
        # (np.take: the same gathers as indexing, faster on these long index arrays)
        ly = np.take(self.local, np.take(g.up_hi, pos))
        width = self.index.shape[1]
        j = np.take(self.index, np.repeat(self.row * width, cnt) + ly)  # flat (S, m) index
        ok = (ly >= 0) & (j >= 0)  # ly = -1 (not searched) read some entry: masked
        i, j, pos = select(ok, owner, j, pos)
        w = np.take(self.dist, i) + np.take(g.up_weight, pos) + np.take(self.dist, j)
        ok = (w > w_lo) & (w <= w_hi)
        i, j, pos, w = select(ok, i, j, pos, w)
        ok = ((np.take(self.parent, j) != i) & (np.take(self.parent, i) != j)
              & (np.take(self.branch, i) != np.take(self.branch, j)))
        i, j, pos, w = select(ok, i, j, pos, w)
        return i, j, np.take(g.up_eid, pos), w

    def labelled_candidates(self, g: CycleGraph, label):
        """The candidates of :meth:`candidates` whose class ``phi(C)`` is not zero, in the same
        order, with that class; for full trees (every vertex of a source's component reached).

        ``label`` (E,) uint64 r-bit edge labels; the class of candidate (v, e = (x, y)) is
        ``par_v[x] ^ par_v[y] ^ label[e]`` with ``par_v`` the XOR of labels along tree paths.
        The class is computed first on the dense (sources x edges) grid, so the other tests
        and the weights only touch the few candidates of non-zero class.

        Returns (i, j, e, weight, cls) as in :meth:`candidates`, plus cls (K,) uint64.
        """
        # par_v on the dense (sources, members) grid: 0 where unreached, which only matters for
        # edges outside a source's component, never candidates of it (masked below)
        par = np.zeros(self.index.shape, np.uint64)
        par[self.row, self.local[self.vertex]] = self.path_xor(label)
        up = g.up_eid  # edges grouped by their smaller endpoint: the order of candidates()
        x, y = self.local[g.edges[up, 0]], self.local[g.edges[up, 1]]
        if (x < 0).any() or (y < 0).any():
            raise ValueError("labelled_candidates needs full trees")
        # (np.take: the same gathers as fancy indexing, several times faster here)
        cls = np.take(par, x, axis=1) ^ np.take(par, y, axis=1) ^ np.take(label, up)
        flat = np.flatnonzero(cls)  # row-major, as np.nonzero
        width = self.index.shape[1]
        rows, cols = flat // len(up), flat % len(up)
        i = np.take(self.index, rows * width + np.take(x, cols))
        j = np.take(self.index, rows * width + np.take(y, cols))
        seen = i >= 0  # the edge lies in the source's component
        flat, cols, i, j = select(seen, flat, cols, i, j)
        e, cls = np.take(up, cols), np.take(cls, flat)
        ok = ((np.take(self.parent, j) != i) & (np.take(self.parent, i) != j)
              & (np.take(self.branch, i) != np.take(self.branch, j)))
        i, j, e, cls = select(ok, i, j, e, cls)
        return i, j, e, np.take(self.dist, i) + np.take(g.weights, e) + np.take(self.dist, j), cls

    def cycles(self, i, j, e=None):
        """Vertex sequences of the candidates closed by edges (x_i, y_j).

        Returns (flat (sum L,) int64, lengths (K,) int64): each cycle starts at the source and
        runs source -> ... -> x -> y -> ... -> (child of the source). With the closing edge ids
        ``e`` (K,) also the edge ids (sum L,) int64 (the edge from each vertex to the next),
        read off the trees: source -> x are the parent edges of the vertices after the source,
        then e, then y -> source the parent edges of y ... (child of the source).
        """
        K = len(i)
        if K == 0:
            empty = np.zeros(0, np.int64)
            return (empty, empty) if e is None else (empty, empty, empty)

        def climb(start):
            steps = [start]
            cur = start
            while True:
                nxt = self.parent[cur]
                if np.array_equal(nxt, cur):
                    return np.stack(steps, axis=1)
                steps.append(nxt)
                cur = nxt

        px, py = climb(i), climb(j)  # (K, hops + 1), padded with the root once reached
        root = px[:, -1:]
        left = px[:, ::-1]
        keep = np.concatenate([np.ones((K, 1), bool), left != root, py != root], axis=1)
        full = np.concatenate([root, left, py], axis=1)
        flat, lengths = self.vertex[full[keep]], keep.sum(axis=1)
        if e is None:
            return flat, lengths
        ed = np.concatenate([self.parent_edge[left], np.asarray(e, np.int64)[:, None],
                             self.parent_edge[py]], axis=1)
        return flat, lengths, ed[np.concatenate([left != root, np.ones((K, 1), bool), py != root],
                                                axis=1)]


# --------------------------------------------------------------------------------------------
# GF(2) elimination on Python-int bitsets


class GF2Echelon:
    """GF(2) rows in echelon form keyed by their pivot (highest set bit).

    A row is kept as (value, low) meaning the bitset ``value << low`` with ``value`` odd: the
    local cycles have ~3 set bits within a few hundred coordinates, so storing the span only
    keeps the memory linear in the number of rows (a plain int would cost pivot / 8 bytes).
    """

    def __init__(self):
        self.rows = {}

    def insert(self, value: int, low: int = 0) -> bool:
        """Reduce the row ``value << low`` and keep it if independent; True when kept."""
        rows = self.rows
        while value:
            p = low + value.bit_length() - 1
            r = rows.get(p)
            if r is None:
                rows[p] = (value, low)
                return True
            rv, rl = r
            if rl >= low:
                value ^= rv << (rl - low)
            else:
                value = (value << (low - rl)) ^ rv
                low = rl
            if value and not value & 1:  # renormalise: drop trailing zeros
                tz = (value & -value).bit_length() - 1
                value >>= tz
                low += tz
        return False

    def coordinate_labels(self, dim):
        """(dim,) uint64 r-bit labels of the coordinates (r = dim - rank <= 64): bit t is the
        t-th GF(2) cocycle, a functional that vanishes on every row, equals 1 on the t-th free
        (non-pivot) coordinate and 0 on the other free ones. The r cocycles map the quotient
        of the coordinate space by the rows' span isomorphically onto GF(2)^r."""
        if dim - len(self.rows) > 64:
            raise ValueError("at most 64 cocycles fit in a uint64 label")
        return np.array(self._labels(dim), dtype=np.uint64)

    def cocycle_labels(self, dim):
        """The labels of :meth:`coordinate_labels` as Python ints, for any number of cocycles
        (bit t of coordinate j: the t-th cocycle's value on it)."""
        return self._labels(dim)

    def labelled(self, dim):
        """(dim,) bool: the coordinates whose label (:meth:`coordinate_labels`, any number of
        cocycles) is not zero. A cycle outside the rows' span uses at least one of them."""
        return np.array([x != 0 for x in self._labels(dim)], dtype=bool)

    def _labels(self, dim):
        """The labels of :meth:`coordinate_labels` as Python ints (any width)."""
        label = [0] * dim
        pivots = sorted(self.rows)
        free = sorted(set(range(dim)) - set(pivots))
        for t, f in enumerate(free):
            label[f] = 1 << t
        # a row with pivot p only has bits below p, already labelled in increasing order; its
        # pivot's label makes the XOR over the row vanish in every bit plane
        for p in pivots:
            value, low = self.rows[p]
            acc = 0
            value ^= 1 << (p - low)
            while value:
                lowest = value & -value
                acc ^= label[low + lowest.bit_length() - 1]
                value ^= lowest
            label[p] = acc
        return label


def _ragged_take(flat, lengths, take, *more):
    """Segments ``take`` (indices or mask) of ragged arrays sharing ``lengths``.

    Returns (flat', lengths', *more'), each flat array restricted to the chosen segments.
    """
    starts = np.cumsum(lengths) - lengths
    sub = lengths[take]
    at = np.repeat(starts[take] - (np.cumsum(sub) - sub), sub) + np.arange(int(sub.sum()))
    return (flat[at], sub) + tuple(m[at] for m in more)


def _short_chord(g, flat, eids, lengths):
    """(K,) bool: the cycle has a chord (an edge between two non-consecutive vertices) lighter
    than both arcs it splits the cycle into; then it is the sum of two strictly lighter cycles.
    """
    bad = np.zeros(len(lengths), bool)
    starts = np.cumsum(lengths) - lengths
    for L in np.unique(lengths):
        if L < 4:
            continue
        sel = np.flatnonzero(lengths == L)
        at = starts[sel][:, None] + np.arange(L)
        verts = flat[at]
        cum = np.zeros((len(sel), L + 1))
        np.cumsum(g.weights[eids[at]], axis=1, out=cum[:, 1:])
        p, q = np.triu_indices(L, 2)
        far = (q - p) <= L - 2  # (0, L-1) are neighbours across the wrap
        p, q = p[far], q[far]
        chord = g.find_edge(verts[:, p], verts[:, q])
        arc = cum[:, q] - cum[:, p]
        shorter = np.minimum(arc, cum[:, L:] - arc) * (1 - _SLACK)
        bad[sel] = np.any((chord >= 0) & (g.weights[chord] < shorter), axis=1)
    return bad


def _sum_of_lighter_triangles(g, flat, lengths, weights):
    """(K,) bool: the candidate is a triangle (a, b, c) with a common neighbour d whose three
    triangles abd, bcd, cad are all lighter (by :data:`_TRIANGLE_MARGIN`). abc is their GF(2)
    sum, and greedy has spanned every cycle lighter than abc when it reaches it, so it would
    reject abc: skipping it changes nothing but the time. In a dense kNN graph (large k) most
    of the ~n k^2 triangles are such sums, while the basis has only ~n k cycles.

    Uses a dense (n + 1, n + 1) float32 weight matrix (0 = no edge; row n pads the neighbour
    table), so callers keep n <= :data:`DENSE_MAX_VERTICES`.
    """
    out = np.zeros(len(lengths), bool)
    tri = np.flatnonzero(lengths == 3)
    if len(tri) == 0:
        return out
    n = g.n
    adj = g.adj.tocsr()
    dense = np.zeros((n + 1, n + 1), np.float32)
    rows = np.repeat(np.arange(n), np.diff(adj.indptr))
    dense[rows, adj.indices] = adj.data
    deg = np.diff(adj.indptr)
    nbr = np.full((n + 1, max(int(deg.max()), 1)), n, np.int64)
    nbr[rows, np.arange(len(rows)) - np.repeat(adj.indptr[:-1], deg)] = adj.indices
    starts = (np.cumsum(lengths) - lengths)[tri]
    per = max(1, CHUNK_ENTRIES // nbr.shape[1])
    for s0 in range(0, len(tri), per):
        at = starts[s0:s0 + per]
        a, b, c = flat[at], flat[at + 1], flat[at + 2]
        d = nbr[a]
        wad, wbd, wcd = dense[a[:, None], d], dense[b[:, None], d], dense[c[:, None], d]
        w = (weights[tri[s0:s0 + per]] * (1 - _TRIANGLE_MARGIN)).astype(np.float32)[:, None]
        wab, wbc, wca = (dense[p, q][:, None] for p, q in ((a, b), (b, c), (c, a)))
        lighter = ((wad > 0) & (wbd > 0) & (wcd > 0) & (wab + wbd + wad < w)
                   & (wbc + wcd + wbd < w) & (wca + wad + wcd < w))
        out[tri[s0:s0 + per]] = lighter.any(axis=1)
    return out


def edge_ids_of_cycles(g, flat, lengths):
    """Edge ids (sum L,) joining each vertex to the next one of its (closed) cycle."""
    ends = np.cumsum(lengths)
    nxt = np.empty_like(flat)
    nxt[:-1] = flat[1:]
    nxt[ends - 1] = flat[ends - lengths]
    return g.edge_id(flat, nxt)


# --------------------------------------------------------------------------------------------
# the two phases


def _chunks(items, per_chunk):
    per_chunk = max(1, int(per_chunk))
    for s in range(0, len(items), per_chunk):
        yield items[s:s + per_chunk]


def _local_band(g, w_lo, w_hi, hashes, report, sources):
    """Phase-1 candidates with w_lo < weight <= w_hi from the given sources (int64, in
    ``g.order``'s order), de-duplicated, sorted by weight.

    Returns (weights (K,), flat vertex sequences, lengths (K,), flat edge ids).
    """
    h1, h2 = hashes
    limit = 0.5 * w_hi * (1 + _SLACK)
    parts = []
    per = max(1, CHUNK_ENTRIES // max(g.n, 1))
    n_chunks = -(-len(sources) // per)
    for c, src in enumerate(_chunks(sources, per)):
        f = ShortestPathForests(g, src, limit)
        i, j, e, w = f.candidates(g, w_lo, w_hi * (1 + _SLACK))
        a1 = f.path_xor(h1)
        a2 = f.path_xor(h2)
        k1 = a1[i] ^ a1[j] ^ h1[e]
        k2 = a2[i] ^ a2[j] ^ h2[e]
        # one representative (the lightest) per distinct cycle of this chunk
        o = np.lexsort((w, k2, k1))
        first = np.ones(len(o), bool)
        first[1:] = (k1[o][1:] != k1[o][:-1]) | (k2[o][1:] != k2[o][:-1])
        o = o[first]
        flat, lengths, eids = f.cycles(i[o], j[o], e[o])
        # a cycle with a chord shorter than both of its arcs is the sum of two lighter cycles:
        # greedy would reject it, so it is dropped before the (costly) elimination
        keep = ~_short_chord(g, flat, eids, lengths)
        flat, lengths, eids = _ragged_take(flat, lengths, keep, eids)
        o = o[keep]
        parts.append((w[o], k1[o], k2[o], flat, lengths, eids))
        if report:
            report("cycles: local", (c + 1) / n_chunks)
    w = np.concatenate([p[0] for p in parts])
    k1 = np.concatenate([p[1] for p in parts])
    k2 = np.concatenate([p[2] for p in parts])
    flat = np.concatenate([p[3] for p in parts])
    lengths = np.concatenate([p[4] for p in parts])
    eids = np.concatenate([p[5] for p in parts])
    # across chunks: keep the lightest copy of each cycle, then sort by weight
    o = np.lexsort((w, k2, k1))
    first = np.ones(len(o), bool)
    first[1:] = (k1[o][1:] != k1[o][:-1]) | (k2[o][1:] != k2[o][:-1])
    keep = o[first]
    keep = keep[np.argsort(w[keep], kind="stable")]
    flat, lengths, eids = _ragged_take(flat, lengths, keep, eids)
    return w[keep], flat, lengths, eids


def vertex_cover(g, edge_ids):
    """A small set of vertices (int64) touching every edge of ``edge_ids``: each edge picks
    its endpoint with more such edges, so hubs cover many at once."""
    ends = g.edges[edge_ids]
    deg = np.bincount(ends.reshape(-1), minlength=g.n)
    order = np.argsort(-deg, kind="stable")
    pos = np.empty(g.n, np.int64)
    pos[order] = np.arange(g.n)
    better = np.where(pos[ends[:, 0]] <= pos[ends[:, 1]], ends[:, 0], ends[:, 1])
    return np.unique(better)


def _global_phase(g, basis: GF2Echelon, report, info):
    """The remaining r = dim - rank basis cycles (phase 2): a list of r vertex sequences."""
    coord_label = basis.coordinate_labels(g.dim)
    r = g.dim - len(basis.rows)
    label = np.zeros(len(g.edges), np.uint64)
    label[g.coord_edge] = coord_label
    return lightest_independent_classes(g, label, r, report, info)


def lightest_independent_classes(g: CycleGraph, label, r, report=None, info=None):
    """Phase 2 on given cocycles: the r lightest cycles with GF(2)-independent classes.

    label : (E,) uint64, r-bit edge labels: bit t is the t-th GF(2) cocycle, vanishing on a
        subspace of the cycle space of codimension r and independent modulo it. A cycle's
        class is the XOR of its edges' labels.

    Returns a list of r vertex sequences (L,) int64, lightest first: the greedy of the cycle
    matroid on the quotient, i.e. the last r cycles of a minimum basis whose other cycles
    span that subspace (module docstring, phase 2).
    """
    info = {} if info is None else info
    sources = vertex_cover(g, np.flatnonzero(label != 0))
    sources = sources[np.argsort(g.rank[sources], kind="stable")]
    info["global_sources"] = len(sources)
    per = max(1, CHUNK_ENTRIES // max(len(g.edges), g.n, 1))
    n_chunks = -(-len(sources) // per)
    found = []  # (weight, class, vertex sequence) of the per-chunk greedy survivors
    for c, src in enumerate(_chunks(sources, per)):
        f = ShortestPathForests(g, src)
        i, j, e, w, cls = f.labelled_candidates(g, label)
        # lightest candidate of every class, then a greedy within the chunk: what the chunk
        # itself spans by lighter cycles can never enter the global greedy either
        o = np.lexsort((e, w, cls))
        first = np.ones(len(o), bool)
        first[1:] = cls[o][1:] != cls[o][:-1]
        o = o[first]
        o = o[np.argsort(w[o], kind="stable")]
        local = GF2Echelon()
        keep = []
        for t in o:
            if local.insert(int(cls[t])):
                keep.append(t)
                if len(keep) == r:
                    break
        keep = np.asarray(keep, np.int64)
        flat, lengths = f.cycles(i[keep], j[keep])
        starts = np.cumsum(lengths) - lengths
        for t, s0, L in zip(keep, starts, lengths):
            cyc = flat[s0:s0 + L]
            found.append((float(w[t]), int(cls[t]), cyc))
        if report:
            report("cycles: global", (c + 1) / n_chunks)
    found.sort(key=lambda item: item[0])
    classes = GF2Echelon()
    chosen = []
    for w, cls, cyc in found:
        if classes.insert(cls):
            chosen.append(cyc)
            if len(chosen) == r:
                break
    if len(chosen) != r:  # pragma: no cover - would be a bug, the cycle space is spanned
        raise TorusMeshError(f"internal: minimum cycle basis found {len(chosen)} of {r} "
                             "global cycles")
    return chosen


def _coordinate_rows(coords, lengths):
    """The GF(2) rows of cycles given by their edges' T0 coordinates.

    coords : (sum L,) int64 coordinate of every edge of every cycle (-1 on T0 edges)
    lengths : (K,) int64 edges per cycle

    Returns (rows, lows): two lists of K Python ints, the row of cycle t being the bitset
    ``rows[t] << lows[t]`` (``lows[t]`` its lowest coordinate, so ``rows[t]`` is odd).
    """
    K = len(lengths)
    if K == 0:
        return [], []
    starts = np.cumsum(lengths) - lengths
    valid = coords >= 0
    low = np.minimum.reduceat(np.where(valid, coords, np.iinfo(np.int64).max), starts)
    high = np.maximum.reduceat(coords, starts)
    shift = coords - np.repeat(low, lengths)
    narrow = (high - low) < 64  # most local cycles: the row fits in one uint64
    bit = np.where(valid & np.repeat(narrow, lengths), np.uint64(1) << np.minimum(
        np.maximum(shift, 0), 63).astype(np.uint64), np.uint64(0))
    rows = np.bitwise_or.reduceat(bit, starts).tolist()
    cl = coords.tolist()
    for t in np.flatnonzero(~narrow).tolist():
        row = 0
        for b in cl[starts[t]:starts[t] + lengths[t]]:
            if b >= 0:
                row |= 1 << (b - int(low[t]))
        rows[t] = row
    return rows, low.tolist()


def _traversal_signs(g, flat, eids):
    """(sum L,) int8: +1 where a cycle runs along its edge ``eids[i]`` from
    ``g.edges[e, 0]`` (the vertex ``flat[i]``), else -1."""
    return np.where(g.edges[eids, 0] == flat, 1, -1).astype(np.int8)


def make_cycles(g, flat, lengths, eids) -> list[Cycle]:
    """Cycle objects of ragged vertex sequences (flat, lengths) with their edge ids."""
    flat = np.asarray(flat, np.int64)
    eids = np.asarray(eids, np.int64)
    signs = _traversal_signs(g, flat, eids)
    ends = np.cumsum(lengths)[:-1]
    starts = np.concatenate([[0], ends]).astype(np.int64)
    weights = np.add.reduceat(g.weights[eids], starts) if len(flat) else np.zeros(0)
    return [Cycle(vertices=v, edges=e, signs=s, weight=float(w)) for v, e, s, w in
            zip(np.split(flat, ends), np.split(eids, ends), np.split(signs, ends), weights)]


def ragged_cycle_incidence(g, flat, lengths, eids):
    """``cycle_incidence(make_cycles(g, flat, lengths, eids), E)`` and the cycles' weights,
    without a :class:`Cycle` object per cycle (hundreds of hole cycles at 2,000 points).

    Returns (incidence (C, E) float64 csr_matrix, weights (C,) float64): the same rows (edge
    ids sorted within each) and the same sums as the Cycle objects hold.
    """
    flat = np.asarray(flat, np.int64)
    eids = np.asarray(eids, np.int64)
    if len(lengths) == 0:
        return sp.csr_matrix((0, len(g.edges))), np.zeros(0)
    indptr = np.concatenate([[0], np.cumsum(lengths)]).astype(np.int64)
    inc = sp.csr_matrix((_traversal_signs(g, flat, eids).astype(np.float64), eids, indptr),
                        shape=(len(lengths), len(g.edges)))
    inc.sum_duplicates()  # as cycle_incidence
    return inc, np.add.reduceat(g.weights[eids], indptr[:-1])


def minimum_cycle_basis(n: int, edges: np.ndarray, weights: np.ndarray, progress=None, *,
                        local_weight: float | None = None, max_deficit: int = MAX_DEFICIT,
                        stats: dict | None = None) -> list[Cycle]:
    """Exact minimum cycle basis over GF(2) of an undirected weighted graph.

    Parameters
    ----------
    n : number of vertices
    edges : (E, 2) int, ``edges[:, 0] < edges[:, 1]``, no duplicate pairs
    weights : (E,) float, > 0
    progress : optional callable(stage: str, fraction: float), called per chunk of sources
    local_weight : first phase-1 threshold W (default LOCAL_WEIGHT_FACTOR x median weight);
        changes only the running time, never the basis weights
    max_deficit : phase 1 goes on (growing W) while more basis cycles than this are missing
    stats : optional dict, filled with counts and per-phase seconds (for diagnostics)

    Returns
    -------
    list of E - n + c :class:`Cycle` (c = number of connected components), sorted by
    increasing weight. Edge ids index ``edges``.

    Raises InputError for malformed input.
    """
    t_start = time.perf_counter()
    n, edges, weights = _check_input(n, edges, weights)
    if isinstance(max_deficit, bool) or not 0 <= int(max_deficit) <= MAX_DEFICIT:
        raise InputError(f"max_deficit must be in 0..{MAX_DEFICIT}, got {max_deficit}")
    info = stats if stats is not None else {}
    if len(edges) == 0:
        return []
    g = CycleGraph(n, edges, weights)
    info.update(n_vertices=n, n_edges=len(edges), n_components=int(g.n_components),
                dimension=int(g.dim))
    if g.dim == 0:
        return []
    rng = np.random.default_rng(0x70A5)
    hashes = tuple(rng.integers(0, np.iinfo(np.uint64).max, len(edges), dtype=np.uint64,
                                endpoint=True) for _ in range(2))
    median = float(np.median(weights))
    w_hi = float(local_weight) if local_weight is not None else LOCAL_WEIGHT_FACTOR * median
    if not w_hi > 0:
        raise InputError(f"local_weight must be > 0, got {local_weight}")
    # at this threshold every Dijkstra ball is a whole component: all candidates are seen
    w_all = 2.0 * float(weights.sum())
    basis = GF2Echelon()
    cycles = []
    w_lo = -np.inf
    coord = g.coord
    info.update(local_thresholds=[], local_sources=[], local_candidates=0,
                seconds_local_search=0.0, seconds_elimination=0.0)
    sources = g.order
    while True:
        t0 = time.perf_counter()
        band_weights, flat, lengths, eids = _local_band(g, w_lo, w_hi, hashes, progress,
                                                        sources)
        t1 = time.perf_counter()
        # greedy over the band in weight order; a row is the cycle's set of T0 coordinates
        # triangles that are sums of lighter ones never enter: skip them before elimination
        skip = (_sum_of_lighter_triangles(g, flat, lengths, band_weights)
                if g.n <= DENSE_MAX_VERTICES else np.zeros(len(lengths), bool))
        info["local_triangles_skipped"] = info.get("local_triangles_skipped", 0) + int(skip.sum())
        take = np.flatnonzero(~skip)
        if skip.any():
            _, sub_lengths, sub_eids = _ragged_take(flat, lengths, take, eids)
        else:
            sub_lengths, sub_eids = lengths, eids
        rows, lows = _coordinate_rows(coord[sub_eids], sub_lengths)
        accepted = []
        insert = basis.insert
        for t, row, low in zip(take.tolist(), rows, lows):
            if insert(row, low):
                accepted.append(t)
                if len(cycles) + len(accepted) == g.dim:
                    break
        flat, lengths, eids = _ragged_take(flat, lengths, np.asarray(accepted, np.int64), eids)
        cycles += make_cycles(g, flat, lengths, eids)
        info["local_thresholds"].append(w_hi)
        info["local_sources"].append(len(sources))
        info["local_candidates"] += len(band_weights)
        info["seconds_local_search"] += t1 - t0
        info["seconds_elimination"] += time.perf_counter() - t1
        deficit = g.dim - len(cycles)
        if deficit <= max_deficit or w_hi >= w_all:
            break
        w_lo, w_hi = w_hi, min(w_hi * LOCAL_WEIGHT_GROWTH, w_all)
        # the next band only needs sources covering the edges that carry a cocycle of what is
        # still missing (the phase-2 argument, see the module docstring): a cycle outside the
        # accepted span uses such an edge, and its decomposition into candidates can start at
        # that edge's covering endpoint
        t0 = time.perf_counter()
        labelled = np.zeros(len(g.edges), bool)
        labelled[g.coord_edge] = basis.labelled(g.dim)
        sources = vertex_cover(g, np.flatnonzero(labelled))
        sources = sources[np.argsort(g.rank[sources], kind="stable")]
        info["seconds_elimination"] += time.perf_counter() - t0
    info["global_cycles"] = deficit
    t0 = time.perf_counter()
    if deficit:
        found = _global_phase(g, basis, progress, info)
        flat = np.concatenate(found)
        lengths = np.array([len(c) for c in found], np.int64)
        cycles += make_cycles(g, flat, lengths, edge_ids_of_cycles(g, flat, lengths))
    info["seconds_global"] = time.perf_counter() - t0
    cycles.sort(key=lambda c: c.weight)
    info["seconds_total"] = time.perf_counter() - t_start
    return cycles


def cycle_incidence(cycles, n_edges) -> sp.csr_matrix:
    """Signed cycle-edge incidence matrix.

    Parameters
    ----------
    cycles : sequence of :class:`Cycle`
    n_edges : int, number of graph edges E

    Returns
    -------
    (C, E) float64 csr_matrix; row c holds ``signs`` of cycle c at its ``edges`` (+1 where the
    cycle runs along the edge's direction edges[e, 0] -> edges[e, 1], -1 against it).
    """
    cycles = list(cycles)
    lengths = np.array([len(c.edges) for c in cycles], dtype=np.int64)
    indptr = np.concatenate([[0], np.cumsum(lengths)])
    if len(cycles):
        cols = np.concatenate([np.asarray(c.edges, np.int64) for c in cycles])
        vals = np.concatenate([np.asarray(c.signs, np.float64) for c in cycles])
    else:
        cols = np.zeros(0, np.int64)
        vals = np.zeros(0, np.float64)
    if len(cols) and (cols.min() < 0 or cols.max() >= n_edges):
        raise InputError(f"a cycle uses an edge id outside 0..{n_edges - 1}")
    m = sp.csr_matrix((vals, cols, indptr), shape=(len(cycles), int(n_edges)))
    m.sum_duplicates()
    return m
