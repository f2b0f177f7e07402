"""The short-cycle span without the minimum cycle basis: triangles, hole cycles, a certificate.

The closedness equations of the exact path (paper Eq. 11) only use the *span* S of the C - 2
short cycles of the minimum cycle basis (MCB), and its two loops. This module builds a
2-complex K on the kNN graph whose 2-cells are

* every triangle of the graph (3-cliques, enumerated vectorised), and
* a few *hole cycles*: short cycles around the places where the triangles leave a gap
  (chordless 4- to 8-cycles at k = 10; none at large k),

computes its first homology, and returns the closed form and the two loops when it can prove
that span(cells) = S. Otherwise it returns None and the caller runs the exact MCB.

Homology by elimination along a spanning tree
---------------------------------------------
A cycle is determined by its edges outside the shortest-path tree T0, so H1(K) =
C1 / (span T0 + span of the cell boundaries). Starting from the tree edges ("known"), a cell
with exactly one unknown edge defines that edge's *label* (the class of its fundamental
cycle), so that the cell's boundary sums to zero. When no cell has exactly one unknown edge,
one unknown edge per stuck component is declared a *generator* (preferring an edge in the
fewest stuck cells). Every label is then an integer combination of the g generators, and
H1(K) = Z^g / (relations), the relations being the boundary sums of the cells that defined no
label. Over GF(2) and over the reals the same labels, mod 2 or as reals, give the homology;
both ranks are required.

1. Triangles only, over GF(2) (labels as bit words). At k = 10 about one generator in 15
   points stays open: the holes. Hole cycles are the lightest Horton candidates of non-zero
   class, accepted greedily over GF(2): from the generators' edges (truncated searches, growing
   weight limits) and, last, from a vertex cover of the edges that carry a cocycle of what is
   still missing (every cycle of an open class uses one, so this pass misses nothing within
   its limit). Most of those edges are the two loop classes' seams, which no hole uses: the
   exact passes first search from a cover of the edges that carry a cocycle vanishing on two
   guessed loop classes (any two spanning a complement of the holes' span will do; a wrong
   guess only costs time: the passes from the cover of all open edges follow).
2. Triangles and holes, with integer labels: about two generators are left; the null space of
   the relations (rank g - 2 over GF(2) and the reals) in a basis of its period lattice gives
   ``omega0``, a closed form with integer periods on every cycle.

Certificate (why the result is the exact path's)
-----------------------------------------------
Let omega be the co-closed representative of omega0 (same periods). A cycle C of class
p != 0 has |l . p| <= sum_C |l . sigma(e)| for every direction l, sigma being omega minus an
exact form (the differential of its high-frequency part, which does not change periods). That
gives a lower bound B on the weight of every cycle of non-zero class
(:func:`_shortest_loop_bound`; outlier edges are paid for by their total excess). If every cell
is lighter than B:

* every cycle lighter than B has class 0, i.e. lies in span(cells) (over GF(2) and the reals);
  the MCB's greedy prefix of weight < B spans every cycle of weight < B, the cells included, so
  it spans exactly span(cells): the MCB's C - 2 short cycles span the cells' span, and its two
  loops weigh at least B. The closedness equations of both paths are the same.
* The loops: the lightest pair of GF(2)-independent classes among the Horton candidates of
  a few spread sources (:data:`LOOP_SOURCES`), required to generate Z^2. When B is too weak
  for the loop test below (uneven or thin clouds), the exact lightest pair instead: phase 2 of
  :mod:`torus_core.cycles` with the integer jumps of omega across its level lines as cocycles;
  then B is the lighter loop's weight.

The exact path's loop test (:func:`torus_core.homology.loop_candidates`) must take the same
pair first: B >= ``GAP_RATIO`` times the heaviest cell (which bounds the MCB's heaviest short
cycle from above) and the jump to the loops the largest (``second / B < B / heaviest``), or,
with the exact loops, neither loop hole-like (the ambiguous branch then tries this pair
first). Anything else returns None: the exact path decides, with its own messages.

Cost: the triangles (about n k^2 / 6) at large k, a few vectorised elimination rounds, the
hole search (truncated trees from a few hundred sources at 5,000 points), one Laplacian
solve (the pipeline's), 16 full trees for the loops (built once: the guess of the loop
classes uses them too). With an executor (the pipeline's cells path gives one worker thread)
the loop trees are built on its thread while this one eliminates, the two threads share
the hole searches' chunks on graphs large enough for it (:data:`SHARED_HOLE_CHUNK_ENTRIES`),
and the lower bound of :func:`certified_loops` runs there beside the loop search. The results
do not depend on which thread computed what.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass
from fractions import Fraction

import numpy as np
import scipy.sparse as sp
from scipy.sparse import csgraph

from ._chunks import Later, shared_map
from ._select import select
from ._tree import path_to_root_reduce
from .cycles import (CHUNK_ENTRIES, CycleGraph, GF2Echelon, ShortestPathForests,
                     cycle_incidence, edge_ids_of_cycles, lightest_independent_classes,
                     make_cycles, ragged_cycle_incidence, vertex_cover)
from .homology import GAP_RATIO, HOLE_LIKE
from .parameterization import integrate_one_forms, wrap

__all__ = ["HOLE_SEARCHES", "MAX_GENERATORS", "MAX_FINAL_GENERATORS", "LOOP_SOURCES",
           "Loops", "certified_loops", "CellSpan",
           "graph_triangles", "cell_span"]

#: The hole searches, in order while holes are open: (weight limit in heaviest triangles,
#: sources): the smaller ends of the generator edges, then a vertex cover of the edges carrying
#: a cocycle of an open class (exact within the limit), first of those carrying one that
#: vanishes on two guessed loop classes (:func:`_open_hole_cover`: exact for the holes when the
#: guess is right, about 5x fewer sources).
#: The first search reaches 2.5 heaviest triangles: it leaves 0 or 1 of about 350 classes open
#: at 5,000 points (at 1.6 it left 10-35, and the second pass from both ends of the generators
#: that closed them cost as much as the first). The exact searches grow their limit: the last
#: open class is often a light quadrilateral far from its generator (about 1.1 heaviest
#: triangles), found at 1.6 in trees of a third of the volume; an exact search finds the same
#: cycles as one with a larger limit up to its own.
HOLE_SEARCHES = ((2.5, "generators"), (1.6, "open holes"), (3.0, "open holes"),
                 (1.6, "open classes"), (3.0, "open classes"), (4.0, "open classes"))
#: Sources per chunk of the hole search's truncated trees (the sources are in the graph's
#: bandwidth order, so a chunk's balls overlap; its dense arrays are sources x their union).
HOLE_CHUNK_SOURCES = 40
#: The executor's worker takes a share of the hole search's chunks when a chunk's dense
#: arrays (sources x graph vertices) have at least this many entries. With smaller ones, most
#: numpy calls of a chunk hold the GIL, and the two threads slow each other down. At 2,000
#: points (80,000 entries) sharing gave the same wall time for 5-10 % more CPU; at 5,000
#: (200,000) it saved 0-7 % of the wall time (fresh processes, medians of 8-14 runs).
SHARED_HOLE_CHUNK_ENTRIES = 100_000
#: Sources of the loop search (full shortest-path trees) on a k = 10 graph, spread along it.
LOOP_SOURCES = 16
#: More generators than this (a very holey or noisy graph): leave it to the exact MCB.
MAX_GENERATORS = 1500
#: With the hole cycles as cells, at most this many generators (two, plus stalls).
MAX_FINAL_GENERATORS = 64
#: Elimination rounds with at most this many frontier cells run in plain Python.
SCALAR_ROUND = 32
#: (np.iinfo builds an object per call: the elimination's rounds took it hundreds of times)
_INT64_MAX = int(np.iinfo(np.int64).max)


@dataclass(frozen=True)
class CellSpan:
    """The cells of K and their closed form.

    omega0 : (E, 2) float64, a closed one-form: zero sum around every cell, integer periods
        around every cycle, those of a lattice basis (not yet those of the loops)
    cells : (C, E) float64 sparse signed cell-edge incidence (triangles, then holes)
    heaviest_cell : float, the largest cell weight
    n_triangles, n_holes, n_generators : int (generators of the elimination with the holes)
    cell_lengths : (C,) int64 edges per cell
    graph : the :class:`torus_core.cycles.CycleGraph` they live on
    loop_trees : the full shortest-path trees of the loop search's sources
        (:class:`torus_core.cycles.ShortestPathForests`) when the hole search or the
        executor's thread built them, else None (the loop search builds them)
    """

    omega0: np.ndarray
    cells: sp.csr_matrix
    heaviest_cell: float
    n_triangles: int
    n_holes: int
    n_generators: int
    cell_lengths: np.ndarray
    graph: CycleGraph
    loop_trees: ShortestPathForests | None = None


@dataclass(frozen=True)
class Loops:
    """Two loops whose classes form a basis of the period lattice.

    cycles : [Cycle, Cycle], lightest first (:class:`torus_core.cycles.Cycle`)
    classes : (2, 2) int64, their periods under the span's closed form
    shortest_loop_bound : float, no cycle of non-zero class is lighter than this
    """

    cycles: list
    classes: np.ndarray
    shortest_loop_bound: float


class _Clock:
    """Adds the seconds since the previous call to ``info[key]``."""

    def __init__(self, info):
        self.info, self.t = info, time.perf_counter()

    def __call__(self, key):
        now = time.perf_counter()
        self.info[key] = self.info.get(key, 0.0) + now - self.t
        self.t = now


def graph_triangles(g: CycleGraph):
    """All triangles a < b < c of the graph.

    Returns (vertices (T, 3) int64, edge ids (T, 3) int64 of ab, bc, ac).
    """
    e = g.edges
    a, b = e[:, 0], e[:, 1]
    # for every edge (a, b): the neighbours c > b of a (the rest of a's sorted row after b),
    # then is (b, c) an edge?
    after_b = g.adjacency_position(a, b) + 1
    cnt = g.adj.indptr[a + 1] - after_b
    owner = np.repeat(np.arange(len(e)), cnt)
    at = np.repeat(after_b - (np.cumsum(cnt) - cnt), cnt) + np.arange(int(cnt.sum()))
    c = g.adj.indices[at].astype(np.int64)
    bc = g.find_edge(b[owner], c)
    hit = bc >= 0
    owner, c, bc = select(hit, owner, c, bc)
    ac = g.edge_id(a[owner], c)
    return (np.stack([a[owner], b[owner], c], axis=1),
            np.stack([owner, bc, ac], axis=1).astype(np.int64))


def _segment_positions(ptr, rows):
    """Flat positions (int64) of the segments ``rows`` of a CSR pointer array, in order."""
    lens = ptr[rows + 1] - ptr[rows]
    return np.repeat(ptr[rows] - (np.cumsum(lens) - lens), lens) + np.arange(int(lens.sum()))


def _padded(ptr, values, fill):
    """The segments of a CSR pointer array ``ptr`` (C + 1,) as the rows of a (C, L) table of
    ``values``, L the longest segment, padded with ``fill``. The replay's rounds are small
    and many, so plain 2-D takes of a few rows replace ragged gathers (fewer numpy calls)."""
    lens = np.diff(ptr)
    if np.all(lens == lens[0]):
        return values.reshape(len(lens), -1)
    table = np.full((len(lens), int(lens.max())), fill, values.dtype)
    table[np.repeat(np.arange(len(lens)), lens),
          np.arange(len(values)) - np.repeat(ptr[:-1], lens)] = values
    return table


@dataclass(frozen=True)
class Elimination:
    """The order in which :func:`_eliminate` defined the edges' labels."""

    step: np.ndarray
    defined_by: np.ndarray
    generators: np.ndarray
    first_stall: int
    seam_ends: np.ndarray


def _eliminate(ne, ptr, cell_edge, known):
    """Elimination order of the edges (see the module docstring).

    Returns (step (E,) int64: the round that defined each edge's label, 0 for T0 edges;
    defined_by (E,) int64: the cell that defined it, -1 for T0 edges and generators;
    generators (g,) int64 edge ids, in order; first_stall: the round of the first generators,
    so every edge of an earlier round has the label 0; seam_ends: the unknown edges in at
    most one stuck cell at the first stall, on the boundaries of the holes), an
    :class:`Elimination`.

    A round takes the frontier cells (exactly one unknown edge; a cell lists an edge once)
    in increasing order; each defines its unknown edge unless a lower frontier cell of the
    round did. Every cell keeps the count and the sum of the ids of its unknown edges, so a
    frontier cell's sum is its unknown edge. Most rounds after the first stall are tiny (a
    seam advancing a cell or two): a round of at most :data:`SCALAR_ROUND` cells or edges
    runs in plain Python on memoryviews of the same arrays (a numpy call costs more than
    such a round), larger ones vectorised.
    """
    nc = len(ptr) - 1
    known = np.array(known, bool)  # a copy, C-contiguous
    # 32-bit indices where they fit: half the memory traffic of the transpose and the stalls'
    # graphs (and what csgraph converts to anyway)
    itype = np.int32 if max(ne + nc, len(cell_edge)) < 2 ** 31 else np.int64
    # the cells of every edge: the transpose of the cell-edge incidence (linear)
    by_edge = sp.csc_matrix((np.ones(len(cell_edge), np.int8), cell_edge.astype(itype),
                             ptr.astype(itype)), shape=(ne, nc)).tocsr()
    e_ptr = by_edge.indptr.astype(np.int64)
    e_len = np.diff(e_ptr)
    cells_of_edge = by_edge.indices.astype(np.int64)  # (ufunc.at wants intp indices)
    # per cell: how many of its edges are unknown (low bits) and the sum of their ids
    # (high bits), in one segmented sum (in place: fresh memory costs more than the sums)
    shift = int(np.diff(ptr).max()).bit_length() if nc else 1
    packed = np.left_shift(cell_edge, shift, dtype=np.int64)
    packed += 1
    packed[known[cell_edge]] = 0
    packed = np.add.reduceat(packed, ptr[:-1]) if len(cell_edge) else np.zeros(nc, np.int64)
    unk, id_sum = packed & ((1 << shift) - 1), packed >> shift
    step = np.zeros(ne, np.int64)
    defined_by = np.full(ne, -1, np.int64)
    first_at = np.full(ne, _INT64_MAX)  # scratch of the vectorised rounds
    # the same memory for the scalar rounds (a memoryview's items are plain Python ints)
    known_m, unk_m, sum_m, step_m, by_m, e_ptr_m, cells_m = (
        memoryview(a) for a in (known, unk, id_sum, step, defined_by, e_ptr, cells_of_edge))
    generators = []
    t = 0
    first_stall = None
    seam_ends = np.zeros(0, np.int64)
    frontier = np.flatnonzero(unk == 1)

    def settle(new):
        # only the cells of the new edges change: O(their size) per round, not O(cells);
        # returns the next frontier, sorted
        if len(new) <= SCALAR_ROUND:
            once = []
            for e in new:
                for c in cells_m[e_ptr_m[e]:e_ptr_m[e + 1]]:
                    left = unk_m[c] - 1
                    unk_m[c] = left
                    sum_m[c] -= e
                    if left == 1:
                        once.append(c)
            return sorted({c for c in once if unk_m[c] == 1})
        new = np.asarray(new, np.int64)
        cells = cells_of_edge[_segment_positions(e_ptr, new)]
        np.subtract.at(unk, cells, 1)
        np.subtract.at(id_sum, cells, np.repeat(new, e_len[new]))
        return np.unique(cells[unk[cells] == 1])

    while True:
        while len(frontier):
            t += 1
            # every frontier cell has exactly one unknown edge; a shared one is defined by
            # the first (lowest) of its cells
            if len(frontier) <= SCALAR_ROUND:
                new = []
                for c in (frontier.tolist() if isinstance(frontier, np.ndarray) else frontier):
                    e = sum_m[c]
                    if not known_m[e]:  # else a lower cell defined it this round
                        known_m[e] = True
                        step_m[e] = t
                        by_m[e] = c
                        new.append(e)
            else:
                frontier = np.asarray(frontier, np.int64)
                free = id_sum[frontier]  # the unknown edges of the frontier, cell by cell
                at = np.arange(len(free))
                np.minimum.at(first_at, free, at)
                first = at[first_at[free] == at]  # a shared edge's first frontier cell
                first_at[free] = _INT64_MAX
                new = free[first]  # distinct
                known[new] = True
                step[new] = t
                defined_by[new] = frontier[first]
            frontier = settle(new)
        rest = np.flatnonzero(~known)
        if not len(rest):
            break
        # stuck: one generator per connected component of (unknown edges, stuck cells); no
        # frontier, so every cell of an unknown edge is stuck (two or more unknown edges)
        in_cells = e_len[rest]
        lonely = rest[in_cells == 0]  # in no cell at all: each is a generator
        if first_stall is None:  # seams end on the holes' boundaries (or in no cell)
            seam_ends = rest[in_cells <= 1]
        pick = lonely
        cand = rest[in_cells > 0]
        if len(cand):
            # the components of the bipartite graph (unknown edges, stuck cells): node i the
            # i-th such edge, its row listing its cells, node len(cand) + j the j-th stuck
            # cell (undirected: one direction suffices); only which edges share a component
            # matters
            stuck = np.flatnonzero(unk >= 2)
            node = np.empty(nc, itype)
            node[stuck] = np.arange(len(cand), len(cand) + len(stuck))
            indptr = np.zeros(len(cand) + len(stuck) + 1, itype)
            np.cumsum(e_len[cand], out=indptr[1:len(cand) + 1])
            indptr[len(cand) + 1:] = indptr[len(cand)]
            link = sp.csr_matrix((np.ones(int(indptr[-1])),
                                  node[cells_of_edge[_segment_positions(e_ptr, cand)]], indptr),
                                 shape=(len(indptr) - 1,) * 2)
            n_comp, comp = csgraph.connected_components(link, directed=False)
            # per component (each has an edge: a stuck cell has two) the edge in the fewest
            # stuck cells (a seam's end), lowest id: the least key cells * E + id
            best = np.full(n_comp, _INT64_MAX)
            np.minimum.at(best, comp[:len(cand)], e_len[cand] * ne + cand)
            pick = np.sort(np.concatenate([lonely, best % ne]))
        t += 1
        first_stall = t if first_stall is None else first_stall
        known[pick] = True
        step[pick] = t
        generators += pick.tolist()
        if len(generators) > MAX_GENERATORS:
            return None
        frontier = settle(pick.tolist() if len(pick) <= SCALAR_ROUND else pick)
    return Elimination(step, defined_by, np.asarray(generators, np.int64),
                       t + 1 if first_stall is None else first_stall, seam_ends)


def _replay(ptr, cell_edge, cell_sign, step, defined_by, generators, values, gf2=False):
    """Labels of all edges by replaying the elimination order.

    values : (g, c) the generators' labels: an identity (integer labels: each edge's class
        in Z^g), or uint64 bit words (``gf2=True``: labels over GF(2), XOR instead of sums).
    A label defined by cell c makes c's boundary sum vanish:
    lab[e] = -sign_c(e) * sum_{f in c, f != e} sign_c(f) lab[f] (over GF(2): the XOR).
    Returns (E, c) labels, 0 on the tree edges.
    """
    ne = len(step)
    lab = np.zeros((ne + 1,) + values.shape[1:], values.dtype)  # row ne: the pad edge, 0
    lab[generators] = values
    # an edge defined before the first generator has the label 0, as every edge it depends on
    first = int(step[generators].min()) if len(generators) else int(step.max()) + 1
    defined = np.flatnonzero((defined_by >= 0) & (step > first))
    if len(defined):
        key = step[defined]  # round by round, then id (a stable sort; radix on 16 bits)
        order = defined[np.argsort(key.astype(np.uint16) if step.max() < 2 ** 16 else key,
                                   kind="stable")]
        cells = defined_by[order]
        # the edges and signs of each defining cell as rows (padded with the pad edge)
        lens = ptr[cells + 1] - ptr[cells]
        if np.all(lens == lens[0]):  # e.g. all triangles: one gather
            at = ptr[cells, None] + np.arange(lens[0])
            table = cell_edge[at]
            signs = None if gf2 else cell_sign[at]
        else:
            at = _segment_positions(ptr, cells)
            sub_ptr = np.concatenate([[0], np.cumsum(lens)])
            table = _padded(sub_ptr, cell_edge[at], ne)
            signs = None if gf2 else _padded(sub_ptr, cell_sign[at], 0)
        # the other edges of each row (its own label is still 0 when it is defined), as
        # columns: (L - 1, N)
        mine = table == order[:, None]  # exactly once per row
        others = table[~mine].reshape(len(order), -1).T.copy()
        if not gf2:
            own = signs[mine]  # the defining cell's sign of the edge, row by row
            coef = (-own[:, None] * signs[~mine].reshape(len(order), -1)).T.copy()
        bounds = np.searchsorted(step[order], np.arange(1, int(step.max()) + 2)).tolist()
        # the widest row of each round: the rounds of triangles gather two columns
        width = np.maximum.reduceat(lens, np.minimum(bounds[:-1], len(order) - 1)).tolist()
        for b0, b1, w in zip(bounds[:-1], bounds[1:], width):
            if b0 == b1:
                continue
            if gf2:
                acc = np.take(lab, others[0, b0:b1], axis=0)
                for j in range(1, w - 1):
                    acc ^= np.take(lab, others[j, b0:b1], axis=0)
            else:
                acc = coef[0, b0:b1, None] * np.take(lab, others[0, b0:b1], axis=0)
                for j in range(1, w - 1):
                    acc += coef[j, b0:b1, None] * np.take(lab, others[j, b0:b1], axis=0)
            lab[order[b0:b1]] = acc
    return lab[:ne]


def _scale_rows(a, s):
    """a[i] *= s[i] in place for a (F, c): column by column (a broadcast over short rows
    loops row by row)."""
    for j in range(a.shape[1]):
        a[:, j] *= s


def _cell_sums(ptr, cell_edge, cell_sign, lab, cells, gf2=False):
    """(len(cells), c) boundary sums (GF(2): XORs) of the labels around the given cells."""
    lens = ptr[cells + 1] - ptr[cells]
    if len(cells) and np.all(lens == lens[0]):  # e.g. triangles: a gather per corner,
        at = ptr[cells]  # summed in place (fresh memory costs more than the arithmetic)
        out = np.take(lab, cell_edge[at], axis=0)
        if not gf2:
            _scale_rows(out, cell_sign[at])
        term = np.empty_like(out)
        for i in range(1, int(lens[0])):
            np.take(lab, cell_edge[at + i], axis=0, out=term)
            if gf2:
                out ^= term
            else:
                _scale_rows(term, cell_sign[at + i])
                out += term
        return out
    at = _segment_positions(ptr, cells)
    if not len(at):
        return np.zeros((len(cells),) + lab.shape[1:], lab.dtype)
    starts = np.cumsum(lens) - lens
    terms = np.take(lab, cell_edge[at], axis=0)
    if gf2:
        return np.bitwise_xor.reduceat(terms, starts, axis=0)
    _scale_rows(terms, cell_sign[at])
    return np.add.reduceat(terms, starts, axis=0)


def _any_column(a):
    """(F,) bool: the rows of a (F, c) with a non-zero entry (column by column: a reduction
    along short rows is slow)."""
    out = a[:, 0] != 0
    for j in range(1, a.shape[1]):
        out |= a[:, j] != 0
    return out


def _relations(ptr, cell_edge, cell_sign, lab, defined_by, gf2=False):
    """The non-zero boundary sums (R, c) of the cells that defined no label: the relations
    between the generators (the triangles' first, then the other cells', in cell order)."""
    unused = np.ones(len(ptr) - 1, bool)
    unused[defined_by[defined_by >= 0]] = False
    # a cell whose edges all have the label 0 (most: every edge defined before the first
    # stall) sums to 0; the gathers of the labels, the costly part, skip it
    hot = _any_column(lab)[cell_edge]
    unused &= np.logical_or.reduceat(hot, ptr[:-1]) if len(hot) else False
    tri = np.diff(ptr) == 3
    sums = _cell_sums(ptr, cell_edge, cell_sign, lab, np.flatnonzero(unused & tri), gf2)
    if not tri.all():
        sums = np.concatenate([sums, _cell_sums(ptr, cell_edge, cell_sign, lab,
                                                np.flatnonzero(unused & ~tri), gf2)])
    return sums[_any_column(sums)]


def _words_to_int(words):
    """A row of uint64 bit words as one Python int (bit j of word t is bit 64 t + j)."""
    return int.from_bytes(np.ascontiguousarray(words, dtype="<u8").tobytes(), "little")


def _gf2_rank_and_null(rows, g):
    """Rank over GF(2) of the integer rows (R, g) and a basis (g, g - rank) uint8 of the
    vectors x with rows @ x = 0 mod 2."""
    a = (np.asarray(rows, np.int64) & 1).astype(np.uint8).reshape(-1, g)
    piv_cols = []
    r = 0
    for c in range(g):
        if r == len(a):
            break
        hit = np.flatnonzero(a[r:, c]) + r
        if not len(hit):
            continue
        p = hit[0]
        if p != r:
            a[[r, p]] = a[[p, r]]
        others = np.flatnonzero(a[:, c])
        a[others[others != r]] ^= a[r]
        piv_cols.append(c)
        r += 1
    pivots = set(piv_cols)
    free = [c for c in range(g) if c not in pivots]
    null = np.zeros((g, len(free)), np.uint8)
    for t, f in enumerate(free):
        null[f, t] = 1
        for i, c in enumerate(piv_cols):
            null[c, t] = a[i, f]
    return r, null


def _real_null(rows, g):
    """Rank over the reals of the integer rows (R, g) and an orthonormal basis (g, g - rank)
    of their null space."""
    a = np.asarray(rows, np.float64).reshape(-1, g)
    if len(a) == 0:
        return 0, np.eye(g)
    _, s, vt = np.linalg.svd(a, full_matrices=True)
    tol = max(a.shape) * np.finfo(float).eps * (s[0] if len(s) else 0.0) * 1e3
    rank = int(np.sum(s > tol))
    return rank, vt[rank:].T


def _lightest_per_class(w, cls):
    """Indices of the lightest entry of every distinct class row of ``cls`` (K, words)."""
    if len(w) == 0:
        return np.zeros(0, np.int64)
    o = np.lexsort((w,) + tuple(cls[:, t] for t in range(cls.shape[1] - 1, -1, -1)))
    c = np.take(cls, o, axis=0)
    first = np.ones(len(o), bool)
    first[1:] = np.any(c[1:] != c[:-1], axis=1)
    return o[first]


def _open_edges(bits, echelon: GF2Echelon, ng):
    """(E,) bool: the edges whose label pairs to 1 with some GF(2) cocycle vanishing on the
    echelon's rows (:meth:`torus_core.cycles.GF2Echelon.cocycle_labels`)."""
    values = _open_values(bits, echelon, ng)
    if values is not None:
        return values != 0
    out = np.zeros(len(bits), bool)
    for rows, parity in _cocycle_parities(bits, echelon, ng):
        out[rows] = np.any(parity, axis=1)
    return out


def _cocycle_parities(bits, echelon: GF2Echelon, ng):
    """Chunks (edge ids (R,), values (R, n_open) bool) of the edges with a non-zero label: their
    values under the cocycles of :meth:`torus_core.cycles.GF2Echelon.cocycle_labels`."""
    coord = echelon.cocycle_labels(ng)  # an r-bit int per generator
    n_open = ng - len(echelon.rows)
    if n_open == 0:
        return
    # the cocycles' values on the generators as a (ng, n_open) 0/1 matrix; an edge's value is
    # the parity of its label's dot product with it: one float matmul (exact: sums <= ng)
    mask = np.array([[(c >> t) & 1 for t in range(n_open)] for c in coord], np.float32)
    rows = np.flatnonzero(np.any(bits != 0, axis=1))  # label 0: no cocycle sees the edge
    per = max(1, CHUNK_ENTRIES // max(ng, 1))
    for s0 in range(0, len(rows), per):
        r = rows[s0:s0 + per]
        unpacked = np.unpackbits(bits[r].view(np.uint8), axis=1, bitorder="little")[:, :ng]
        dots = unpacked.astype(np.float32) @ mask
        yield r, np.fmod(dots, 2.0) != 0


def _loop_sources(g: CycleGraph):
    """The loop search's sources (int64, spread along the graph's bandwidth order):
    :data:`LOOP_SOURCES` on a k = 10 graph, fewer on denser graphs."""
    n_sources = int(np.clip(LOOP_SOURCES * 6 * g.n / max(len(g.edges), 1), 4, LOOP_SOURCES))
    return np.unique(g.order[np.linspace(0, len(g.order) - 1, n_sources).astype(np.int64)])


def _open_values(bits, echelon: GF2Echelon, ng):
    """(E,) uint64: every edge's class in the quotient of the generators by the echelon's rows,
    as the bits of its values under the cocycles of
    :meth:`torus_core.cycles.GF2Echelon.cocycle_labels` (0: no cocycle sees the edge), or None
    with more than 64 open classes.

    An edge's value is the XOR of its label's generators' values: per byte of the label one
    lookup in a table of the 256 XORs of that byte's eight generators."""
    if ng - len(echelon.rows) > 64:
        return None
    coord = np.zeros(bits.shape[1] * 64, np.uint64)
    coord[:ng] = np.array(echelon.cocycle_labels(ng), np.uint64)
    table = np.zeros((len(coord) // 8, 256), np.uint64)
    for b in range(8):  # table[p, m] = XOR of coord[8 p + b] over the set bits b of m
        table[:, 1 << b:2 << b] = table[:, :1 << b] ^ coord[b::8, None]
    by_byte = np.ascontiguousarray(bits, dtype="<u8").view(np.uint8)  # (E, 8 words)
    out = np.zeros(len(bits), np.uint64)
    for p in range(by_byte.shape[1]):
        out ^= np.take(table[p], by_byte[:, p])
    return out


def _open_hole_cover(g: CycleGraph, trees: ShortestPathForests, bits, echelon: GF2Echelon, ng,
                     loop_edges=None):
    """A vertex cover (int64) of the edges that carry a cocycle vanishing on two guessed loop
    classes, and two edges (2,) int64 whose classes span them; (None, None) with more than 64
    open classes or no guess.

    The open classes are the holes' span H (codimension 2) and the loops'. For any two classes
    a, b spanning a complement L of H, the cocycles vanishing on L see every class outside L,
    so every cycle of a class in H uses one of their edges: a search from this cover is exact
    for the hole classes, and it skips the loop classes' seams (most of the open edges). The
    guess: the last two classes of the lightest basis of the open classes among the
    fundamental cycles of the full ``trees`` (loops are long, a hole's cycle from the nearest
    source short). A wrong guess only costs time: the exact passes without it follow.
    ``loop_edges`` from an earlier call (fewer open classes since): their classes' images
    still span a complement of the holes' span, no new guess needed.
    """
    values = _open_values(bits, echelon, ng)
    d = ng - len(echelon.rows)
    if values is None or d < 3:
        return None, None
    if loop_edges is None or len(np.unique(values[loop_edges])) != 2 or \
            not np.all(values[loop_edges]):
        loop_edges = _guess_loop_edges(g, trees, values, d)
        if loop_edges is None:
            return None, None
    a, b = (int(v) for v in values[loop_edges])
    seen = np.flatnonzero(~np.isin(values, np.array([0, a, b, a ^ b], np.uint64)))
    return vertex_cover(g, seen), loop_edges


def _guess_loop_edges(g: CycleGraph, trees: ShortestPathForests, values, d):
    """Two edges (2,) int64 whose classes (``values`` (E,) uint64, :func:`_open_values`, d open
    classes) span the guessed loop classes of :func:`_open_hole_cover`, or None."""
    i, j, e, w, cls = trees.labelled_candidates(g, values)
    o = np.lexsort((w, cls))  # the lightest fundamental cycle of every class
    first = np.ones(len(o), bool)
    first[1:] = cls[o][1:] != cls[o][:-1]
    o = o[first]
    basis, picked = GF2Echelon(), []
    for t in o[np.argsort(w[o], kind="stable")].tolist():
        if basis.insert(int(cls[t])):
            picked.append(cls[t])
            if len(picked) == d:
                break
    if len(picked) != d:
        return None
    # any complement of H serves; the one holding most open edges skips most seams: per
    # loop part (a or b, in the basis `picked`), the edge value with that part on most edges
    vals, first_edge, counts = np.unique(values, return_index=True, return_counts=True)
    part = np.array([c >> (d - 2) for c in _coordinates(picked, vals.tolist())])
    out = []
    for p in (1, 2):
        mine = np.flatnonzero(part == p)
        if not len(mine):
            return None
        out.append(first_edge[mine[np.argmax(counts[mine])]])
    return np.array(out, np.int64)


def _coordinates(basis, values):
    """The coordinates (ints, bit k: basis[k]) of each of ``values`` in a GF(2) basis (ints as
    bit vectors; the values in their span). The basis is reduced once for all values."""
    rows = {}  # pivot -> (vector, combination)
    for k, v in enumerate(int(b) for b in basis):
        c = 1 << k
        while v:
            r = rows.get(v.bit_length())
            if r is None:
                rows[v.bit_length()] = (v, c)
                break
            v, c = v ^ r[0], c ^ r[1]
    out = []
    for value in values:
        coord = 0
        while value:
            v, c = rows[value.bit_length()]
            value, coord = value ^ v, coord ^ c
        out.append(coord)
    return out


def _hole_cycles(g: CycleGraph, sources, limit_weight, bits, echelon: GF2Echelon, need,
                 executor=None):
    """Hole cycles: the lightest Horton candidates of non-zero GF(2) class (``bits`` (E, w)
    uint64 edge labels) from ``sources`` up to ``limit_weight``, accepted greedily into
    ``echelon`` (which holds the relations) until its rank is ``need``. With an ``executor``
    (one worker) its thread searches chunks of sources too (the same holes).

    Returns a list of (weight, vertex sequence (L,) int64, edge ids (L,) int64)."""
    # small chunks: the dense (sources, members) arrays of a chunk grow with both; the
    # candidates, and so the holes, do not depend on the chunking
    per = max(1, min(HOLE_CHUNK_SOURCES, CHUNK_ENTRIES // max(g.n, 1)))
    chunks = [sources[s0:s0 + per] for s0 in range(0, len(sources), per)]
    # the worker's share pays only with long numpy kernels (which release the GIL)
    share = executor if per * g.n >= SHARED_HOLE_CHUNK_ENTRIES else None
    parts = shared_map(lambda chunk: _hole_candidates(g, chunk, limit_weight, bits), chunks,
                       share)
    if not parts:
        return []
    w = np.concatenate([p[0] for p in parts])
    cls = np.concatenate([p[1] for p in parts])
    keep = _lightest_per_class(w, cls)
    keep = keep[np.argsort(w[keep], kind="stable")]
    lengths = np.concatenate([p[3] for p in parts])
    starts = np.cumsum(lengths) - lengths
    flat = np.concatenate([p[2] for p in parts])
    eids = np.concatenate([p[4] for p in parts])
    holes = []
    for t in keep.tolist():
        if len(echelon.rows) == need:
            break
        if echelon.insert(_words_to_int(cls[t])):
            sl = slice(starts[t], starts[t] + lengths[t])
            holes.append((float(w[t]), flat[sl], eids[sl]))
    return holes


def _hole_candidates(g: CycleGraph, sources, limit_weight, bits):
    """The lightest Horton candidate of every non-zero class among the truncated trees of
    ``sources`` up to ``limit_weight``: (weights (K,), classes (K, w) uint64, vertex sequences
    flat (sum L,) int64, lengths (K,) int64, edge ids (sum L,) int64)."""
    f = ShortestPathForests(g, sources, 0.5 * limit_weight * (1 + 1e-9))
    i, j, e, w = f.candidates(g, -np.inf, limit_weight * (1 + 1e-9))
    par = f.path_xor(bits)  # all words in one pass over the trees
    cls = np.take(par, i, axis=0) ^ np.take(par, j, axis=0) ^ np.take(bits, e, axis=0)
    nz = np.any(cls != 0, axis=1)
    i, j, e, w, cls = select(nz, i, j, e, w, cls)
    # only the lightest candidate of each class can enter the greedy
    keep = _lightest_per_class(w, cls)
    i, j, e, w, cls = (np.take(a, keep, axis=0) for a in (i, j, e, w, cls))
    flat, lengths, eids = f.cycles(i, j, e)
    return w, cls, flat, lengths, eids


def _ext_gcd(a, b):
    """(g, s, t) with g = gcd(a, b) = s a + t b >= 0 (Python ints)."""
    s0, s1, t0, t1 = 1, 0, 0, 1
    while b:
        q, a, b = a // b, b, a % b
        s0, s1 = s1, s0 - q * s1
        t0, t1 = t1, t0 - q * t1
    return (a, s0, t0) if a >= 0 else (-a, -s0, -t0)


def _integer_lattice_basis(vectors):
    """A basis (2, 2) of the lattice spanned by integer 2-vectors (Hermite form, Python ints)."""
    u0, u1, d = 0, 0, 0
    for v0, v1 in vectors:
        g, s, t = _ext_gcd(u0, v0)
        if g == 0:
            d = math.gcd(d, v1)
            continue
        d = math.gcd(d, (v0 // g) * u1 - (u0 // g) * v1)
        u0, u1 = g, s * u1 + t * v1
    return np.array([[u0, u1], [0, d]], dtype=object)


def _lattice_basis(rows, tol=1e-7, max_denominator=10_000):
    """A basis (2, 2) float64 of the lattice generated by the rows (g, 2) (the periods of the
    generators' fundamental cycles), or None when the rows do not look like a lattice.

    The rows' coordinates in a pair of independent rows are rational; with their common
    denominator q they become integer vectors, whose Hermite basis divided by q is the answer.
    """
    norms = np.linalg.norm(rows, axis=1)
    big = np.flatnonzero(norms > tol * max(norms.max(), 1e-300))
    if len(big) < 2:
        return None
    r = rows[big]
    a = 0
    b = next((j for j in range(1, len(r))
              if abs(np.linalg.det(r[[a, j]])) > 1e-6 * norms[big[a]] * norms[big[j]]), None)
    if b is None:
        return None
    pair = r[[a, b]]
    coef = r @ np.linalg.inv(pair)
    fr = [[Fraction(float(x)).limit_denominator(max_denominator) for x in c] for c in coef]
    if max(abs(float(f) - x) for fc, c in zip(fr, coef) for f, x in zip(fc, c)) > 1e-6:
        return None
    q = 1
    for fc in fr:
        for f in fc:
            q = q * f.denominator // math.gcd(q, f.denominator)
    h = _integer_lattice_basis([(int(f0 * q), int(f1 * q)) for f0, f1 in fr])
    basis = (h.astype(np.float64) / q) @ pair
    if abs(np.linalg.det(basis)) < 1e-12 * norms.max() ** 2:
        return None
    check = r @ np.linalg.inv(basis)
    if np.abs(check - np.round(check)).max() > 1e-6:
        return None
    return basis


def _short_loops(g: CycleGraph, kappa, f: ShortestPathForests):
    """Two short loops whose classes form a basis of Z^2, from the Horton candidates of the full
    trees ``f`` of a few well spread sources (:func:`_loop_sources`).

    kappa : (E, 2) int64, an integer closed form. A candidate's class is its period
    (par_v[x] + kappa(x -> y) - par_v[y], par_v the sum along v's tree).
    Returns ([Cycle, Cycle] lightest first, (2, 2) int64 classes) or (None, None).
    """
    i, j, e, w, cls = _winding_candidates(f, g, kappa)
    if not len(w):
        return None, None
    # the greedy of the minimum cycle basis (GF(2)): the lightest loop, then the lightest one
    # independent of it modulo 2; the two must generate Z^2
    o = np.argsort(w, kind="stable")
    first = o[0]
    odd = cls[o] & 1
    second = o[np.any(odd != (cls[first] & 1), axis=1)]
    if not len(second) or abs(cls[first, 0] * cls[second[0], 1]
                              - cls[first, 1] * cls[second[0], 0]) != 1:
        return None, None
    pick = np.array([first, second[0]])
    flat, lengths, eids = f.cycles(i[pick], j[pick], e[pick])
    loops = make_cycles(g, flat, lengths, eids)
    return loops, cls[pick]


def _winding_candidates(f: ShortestPathForests, g: CycleGraph, kappa):
    """The Horton candidates of the full trees ``f`` (:meth:`ShortestPathForests.candidates`,
    same order) whose period is not zero, and those periods.

    kappa : (E, 2) int64, an integer closed form (a cycle's period is its sum).
    The periods come first, on the dense (sources, edges) grid: a few whole-array integer
    operations, after which the candidate tests touch the winding (source, edge) pairs only,
    about a third of the candidates.
    Returns (i, j, e, weight, periods (K, 2) int64).
    """
    has = f.parent_edge >= 0
    pe = f.parent_edge[has]
    down = np.where(g.edges[pe, 1] == f.vertex[has], 1, -1)  # parent -> child along e
    # int32 pairs: a path sum is at most 2 n max|kappa| << 2^31; a pair viewed as one int64
    # is zero exactly when both periods are
    step = np.zeros((len(f.parent), 2), np.int32)
    step[has] = np.take(kappa, pe, axis=0) * down[:, None]
    par = path_to_root_reduce(f.parent, step, op="sum")
    n_rows = f.index.shape[0]
    dense = np.zeros((n_rows, g.n, 2), np.int32)
    dense[f.row, f.vertex] = par  # full trees: every vertex of the source's component
    up = g.up_eid  # the order of candidates(): by the smaller endpoint x, then edge
    x, y, k_up = g.edges[up, 0], g.up_hi, kappa[up].astype(np.int32)
    winding = np.empty((n_rows, len(up)), bool)
    per = max(1, CHUNK_ENTRIES // max(n_rows, 1))
    for c0 in range(0, len(up), per):
        sl = slice(c0, c0 + per)
        period = np.take(dense, x[sl], axis=1) + k_up[sl] - np.take(dense, y[sl], axis=1)
        winding[:, sl] = period.view(np.int64)[..., 0] != 0
    rows, cols = np.nonzero(winding)  # row-major, as the pairs of candidates()
    width = f.index.shape[1]
    i, j = np.take(f.index, rows * width + x[cols]), np.take(f.index, rows * width + y[cols])
    e = up[cols]
    i, j, e = select((i >= 0) & (j >= 0), i, j, e)
    i, j, e = select((f.parent[j] != i) & (f.parent[i] != j) & (f.branch[i] != f.branch[j]),
                     i, j, e)
    cls = (np.take(par, i, axis=0).astype(np.int64) + np.take(kappa, e, axis=0)
           - np.take(par, j, axis=0))
    return i, j, e, f.dist[i] + g.weights[e] + f.dist[j], cls


def _largest_first(x, m):
    """The indices of the m largest entries of ``x`` (1-D), largest first, ties by index:
    ``np.argsort(-x, kind="stable")[:m]`` without sorting all of ``x``."""
    if m >= len(x):
        return np.argsort(-x, kind="stable")
    threshold = np.partition(x, len(x) - m)[len(x) - m]  # the m-th largest value
    top = np.flatnonzero(x >= threshold)  # every tie of it too, in index order
    return top[np.argsort(-x[top], kind="stable")[:m]]


def _shortest_loop_bound(sigma, lengths, box=6, directions=8):
    """A lower bound on the weight of every cycle of non-zero class.

    sigma (E, 2) is a closed form with integer periods, so a cycle C of class p != 0 in Z^2
    has, for any direction l, |l . p| = |sum_C l . sigma| <= sum_C a_e with a_e =
    |l . sigma(e)|. For any lambda, sum_C a_e <= lambda w(C) + X(lambda), X(lambda) the total
    excess sum_e max(0, a_e - lambda w_e) over *all* edges (a few outliers), so
    w(C) >= (|l . p| - X(lambda)) / lambda. The bound is the least over p of the best such
    value over l and lambda; p outside the box |p|_inf <= box is covered by the axis
    directions (the value grows with |l . p|), which is checked.
    """
    unit = float(np.median(lengths))  # in median edge lengths: no under- or overflow
    lengths = lengths / unit
    ang = np.pi * np.arange(directions) / directions
    dirs = np.stack([np.cos(ang), np.sin(ang)], axis=1)  # (m, 2), the axes at 0 and m/2
    r = np.arange(-box, box + 1)
    p = np.stack(np.meshgrid(r, r), axis=-1).reshape(-1, 2)
    # one of p, -p (the same |l . p| for every l): the upper half-plane
    p = p[(p[:, 1] > 0) | ((p[:, 1] == 0) & (p[:, 0] > 0))]
    best = np.zeros(len(p))
    outside = np.inf
    for t, d in enumerate(dirs):
        # two products and a sum, not a BLAS matrix-vector product: no thread wake-ups
        # (which cost more than the product on a loaded machine), the same bits every run
        a = np.abs(sigma[:, 0] * d[0] + sigma[:, 1] * d[1])
        ratio = a / lengths
        o = _largest_first(ratio, max(64, len(a) // 20))
        lam = ratio[o]  # candidate lambdas, decreasing; the excess uses the edges above
        excess = np.concatenate([[0.0], np.cumsum(a[o])[:-1]]) - lam * np.concatenate(
            [[0.0], np.cumsum(lengths[o])[:-1]])
        lam_ok = lam > 0
        lam, excess = lam[lam_ok], excess[lam_ok]
        if not len(lam):  # sigma vanishes along d: no bound from this direction
            continue

        def value(target):
            return np.max((np.asarray(target)[:, None] - excess[None, :]) / lam[None, :], axis=1)

        target, where = np.unique(np.abs(p @ d), return_inverse=True)  # repeats on the axes
        best = np.maximum(best, value(target)[where])
        if t in (0, directions // 2):
            outside = min(outside, float(value(np.array([box + 1.0]))[0]))
    return unit * float(min(best.min(), outside))


def cell_span(n, edges, weights, stats=None, executor=None) -> CellSpan | None:
    """The short-cycle span of the kNN graph from triangles and hole cycles, certified.

    Parameters
    ----------
    n : number of vertices; edges : (E, 2) int64 with edges[:, 0] < edges[:, 1];
    weights : (E,) float64 > 0 edge lengths
    stats : optional dict, filled with counts and seconds (and the reason when None is
        returned)
    executor : optional ``concurrent.futures.Executor`` with one worker: its thread builds the
        loop search's trees (while this one finds the triangles and eliminates) and shares
        the hole searches. The result is the same with or without it.

    Returns :class:`CellSpan`, or None when the cells' first Betti number is not 2 over GF(2)
    and the reals (then the exact minimum cycle basis must decide). The loops and the rest of
    the certificate come from :func:`certified_loops`.
    """
    info = stats if stats is not None else {}
    clock = _Clock(info)
    e = np.asarray(edges, np.int64)
    w = np.asarray(weights, np.float64)
    ne = len(e)
    g = CycleGraph(n, e, w)
    if g.n_components != 1 or g.dim < 3:
        info["reason"] = "the graph is not connected or has too few cycles"
        return None
    # the full trees of the loop sources, shared by the guess of the loop classes and the
    # loop search: they need only the graph
    loop_trees = Later(executor, ShortestPathForests, g, _loop_sources(g))
    tri, tri_e = graph_triangles(g)
    n_tri = len(tri)
    info["triangles"] = n_tri
    if n_tri == 0:
        info["reason"] = "no triangles"
        return None
    heaviest = float(w[tri_e].sum(axis=1).max())
    ptr = np.arange(0, 3 * n_tri + 1, 3, dtype=np.int64)
    cell_edge = tri_e.reshape(-1)
    cell_sign = np.tile(np.array([1, 1, -1], np.int64), n_tri)
    tree_edges = g.coord < 0  # the shortest-path tree T0
    clock("seconds_triangles")
    # 1. the triangles' homology over GF(2), then the hole cycles that complete it
    elim = _eliminate(ne, ptr, cell_edge, tree_edges)
    step, defined_by, gens = elim.step, elim.defined_by, elim.generators
    ng = len(gens)
    info["generators"] = ng
    if ng > MAX_GENERATORS or ng < 2:
        info["reason"] = f"{ng} generators"
        return None
    words = -(-ng // 64)
    unit = np.zeros((ng, words), np.uint64)
    unit[np.arange(ng), np.arange(ng) // 64] = np.left_shift(np.uint64(1),
                                                             (np.arange(ng) % 64).astype(np.uint64))
    bits = _replay(ptr, cell_edge, cell_sign, step, defined_by, gens, unit, gf2=True)
    echelon = GF2Echelon()
    for row in _relations(ptr, cell_edge, cell_sign, bits, defined_by, gf2=True):
        echelon.insert(_words_to_int(row))
    clock("seconds_elimination")
    holes = []
    loop_edges = None  # two edges whose classes span the guessed loop classes
    if len(echelon.rows) < ng - 2:
        # a seam of the elimination often ends at a hole, so first search from the
        # generators' edges (their smaller ends); the later passes use a vertex cover of the
        # edges carrying a cocycle of what is still missing (every cycle of an open class
        # uses such an edge: an exact search)
        cover, cover_rank = None, -1
        for factor, where in HOLE_SEARCHES:
            if where == "generators":
                sources = np.unique(e[gens, 0])
            elif where == "open holes":
                # the cover of the edges that carry a cocycle vanishing on two loop classes
                # (exact when they are loops: below); skipped when it cannot help
                sources, loop_edges = _open_hole_cover(g, loop_trees.result(), bits, echelon,
                                                       ng, loop_edges)
                if sources is None or len(sources) == 0:
                    continue
            else:  # "open classes": the cover changes only when holes were accepted
                if cover_rank != len(echelon.rows):
                    cover = vertex_cover(g, np.flatnonzero(_open_edges(bits, echelon, ng)))
                    cover_rank = len(echelon.rows)
                sources = cover
            sources = sources[np.argsort(g.rank[sources], kind="stable")]
            holes += _hole_cycles(g, sources, factor * heaviest, bits, echelon, ng - 2,
                                  executor)
            info.setdefault("hole_passes", []).append((len(sources), ng - 2 - len(echelon.rows)))
            if len(echelon.rows) == ng - 2:
                break
    info["holes"] = len(holes)
    clock("seconds_holes")
    if len(echelon.rows) != ng - 2:
        info["reason"] = (f"first Betti number of the triangles and hole cycles "
                          f"{ng - len(echelon.rows)}, not 2")
        return None
    none = [np.zeros(0, np.int64)]
    hole_inc, hole_weights = ragged_cycle_incidence(
        g, np.concatenate([h[1] for h in holes] or none),
        np.array([len(h[1]) for h in holes], np.int64), np.concatenate([h[2] for h in holes] or none))
    if holes:
        heaviest = max(heaviest, float(hole_weights.max()))
    # 2. triangles + holes: integer homology, now with (about) two generators
    ptr2 = np.concatenate([ptr, 3 * n_tri + hole_inc.indptr[1:]])
    cell_edge2 = np.concatenate([cell_edge, hole_inc.indices.astype(np.int64)])
    cell_sign2 = np.concatenate([cell_sign, hole_inc.data.astype(np.int64)])
    # the edges defined before the first stall have the label 0 with or without the holes
    elim2 = _eliminate(ne, ptr2, cell_edge2, step < elim.first_stall) if holes else elim
    step, defined_by, gens = elim2.step, elim2.defined_by, elim2.generators
    ng = len(gens)
    info["generators_with_holes"] = ng
    if not 2 <= ng <= MAX_FINAL_GENERATORS:
        info["reason"] = f"{ng} generators with the hole cycles"
        return None
    lab = _replay(ptr2, cell_edge2, cell_sign2, step, defined_by, gens, np.eye(ng, dtype=np.int64))
    rel = _relations(ptr2, cell_edge2, cell_sign2, lab, defined_by)
    r_gf2, _ = _gf2_rank_and_null(rel, ng)
    r_real, null_r = _real_null(rel, ng)
    if r_gf2 != ng - 2 or r_real != ng - 2:
        info["reason"] = f"ranks over GF(2) {r_gf2} and the reals {r_real}, need {ng - 2}"
        return None
    # an integral normalisation: the generators' periods (the rows of the null basis) span a
    # lattice; in a basis of it every cycle has integer periods
    basis = _lattice_basis(null_r)
    if basis is None:
        info["reason"] = "the period lattice has no basis among the generators"
        return None
    omega0 = lab.astype(np.float64) @ (null_r @ np.linalg.inv(basis))
    cells = sp.csr_matrix((cell_sign2.astype(np.float64), cell_edge2, ptr2),
                          shape=(len(ptr2) - 1, ne))
    info["heaviest_cell"] = heaviest
    clock("seconds_ranks")
    return CellSpan(omega0=omega0, cells=cells, heaviest_cell=heaviest, n_triangles=n_tri,
                    n_holes=len(holes), n_generators=ng, cell_lengths=np.diff(ptr2),
                    graph=g, loop_trees=loop_trees.result() if loop_trees.computed else None)


def _clear_gap(shortest, second, heaviest):
    """The exact path's loop test holds for the paper's pair: the loops are GAP_RATIO longer
    than every short cycle and that is the largest jump (``shortest`` a lower bound on the
    lighter loop, ``second`` an upper bound on the heavier one)."""
    return shortest >= GAP_RATIO * heaviest and second / shortest < shortest / heaviest


def certified_loops(span: CellSpan, omega, tree, smooth=None, hole_score=None,
                    stats=None, executor=None) -> Loops | None:
    """The two loops, and the certificate that the cells span the MCB's short cycles.

    Parameters
    ----------
    span : :class:`CellSpan`; omega : (E, 2) float64 closed form in the class of
        ``span.omega0`` (e.g. its co-closed representative: same periods, smaller values)
    tree : a spanning tree (parent, order, tree_edge) of :func:`torus_core.one_forms.spanning_tree`
    smooth : optional callable uv (n, 2) in [0, 1) -> smoothed uv (same periods), e.g.
        :func:`torus_core.parameterization.local_affine_smoothing`; it sharpens the lower
        bound on the loops' weight
    hole_score : optional callable vertices (L,) -> :func:`torus_core.homology.hole_likeness`
        of a cycle; with it, loops whose lengths differ a lot (a thin torus) are accepted when
        neither is hole-like, as the exact path's loop test does
    stats : optional dict (counts, and the reason when None is returned)
    executor : optional ``concurrent.futures.Executor``, one worker: the smoothing and the
        lower bound run on its thread while this one searches the loops (the same result)

    Returns :class:`Loops`, or None when the certificate of the module docstring fails.
    """
    info = stats if stats is not None else {}
    g = span.graph
    e, w = g.edges, g.weights
    heaviest = span.heaviest_cell
    # the integer jumps of omega across the level lines of its integral uv: the same periods,
    # exact integer sums for the loop search and the cocycles of the exact loops
    uv = np.mod(integrate_one_forms(tree[0], tree[2], e, omega), 1.0)
    jump = omega - (uv[e[:, 1]] - uv[e[:, 0]])
    kappa = np.round(jump)
    if np.abs(jump - kappa).max() > 1e-6:
        info["reason"] = "omega's periods are not integers"
        return None
    kappa = kappa.astype(np.int64)


    def lower_bound():
        # the bound needs a closed form with small edge values relative to the edge lengths:
        # omega minus the differential of its high-frequency part (same periods)
        sigma = omega
        if smooth is not None:
            noise = wrap(uv - smooth(uv))
            sigma = omega - (noise[e[:, 1]] - noise[e[:, 0]])
        return _shortest_loop_bound(sigma, w)

    bound = Later(executor, lower_bound)
    trees = span.loop_trees if span.loop_trees is not None else \
        ShortestPathForests(g, _loop_sources(g))
    loops, classes = _short_loops(g, kappa, trees)
    if loops is None:
        info["reason"] = "no pair of loops found that generates the period lattice"
        return None
    bound = bound.result()
    info.update(loop_weights=[loops[0].weight, loops[1].weight], shortest_loop_bound=bound)
    if not _clear_gap(bound, loops[1].weight, heaviest):
        # the bound is too weak (uneven sampling): the exact lightest loops instead, phase 2
        # of the MCB with the integer jumps of omega across its level lines as cocycles
        # (small support; their classes are omega's periods)
        bit = kappa & 1
        found = lightest_independent_classes(g, (bit[:, 0] | (bit[:, 1] << 1)).astype(np.uint64),
                                             2, None, info)
        flat = np.concatenate(found)
        lens = np.array([len(c) for c in found], np.int64)
        loops = sorted(make_cycles(g, flat, lens, edge_ids_of_cycles(g, flat, lens)),
                       key=lambda c: c.weight)
        inc = cycle_incidence(loops, len(e))
        classes = np.round(inc @ omega).astype(np.int64)
        if abs(classes[0, 0] * classes[1, 1] - classes[0, 1] * classes[1, 0]) != 1:
            info["reason"] = "the lightest loops do not generate the period lattice"
            return None
        bound = loops[0].weight  # exact: no cycle of non-zero class is lighter
        info.update(loop_weights=[loops[0].weight, loops[1].weight], shortest_loop_bound=bound,
                    exact_loops=True)
        # the exact path takes this pair first also when the heavier loop's jump is the
        # largest (a thin torus), as long as neither loop lies flat like a hole
        flat_hole = hole_score is None or any(hole_score(c.vertices) >= HOLE_LIKE for c in loops)
        if not (_clear_gap(bound, loops[1].weight, heaviest)
                or (bound >= GAP_RATIO * heaviest and not flat_hole)):
            info["reason"] = (f"loops {loops[0].weight:.4g}, {loops[1].weight:.4g} not clearly "
                              f"longer than the heaviest cell {heaviest:.4g}")
            return None
    return Loops(cycles=loops, classes=classes, shortest_loop_bound=bound)
