"""The short-cycle span from triangles and hole cycles equals the exact MCB path (issue 15)."""
import itertools

import numpy as np
import pytest

from torus_core import NotATorusError, mesh_torus, validate
from torus_core import cell_span as cell_span_module
from torus_core._chunks import shared_map
from torus_core.cell_span import cell_span, certified_loops, graph_triangles
from torus_core.cycles import CycleGraph, GF2Echelon, cycle_incidence, minimum_cycle_basis
from torus_core.datasets import flat_torus
from torus_core.graph import knn_graph, neighbour_table, tangent_planes
from torus_core.one_forms import (coclosed_representative, harmonic_one_forms, mean_value_weights,
                                  spanning_tree, symmetric_edge_weights)
from torus_core.parameterization import local_affine_smoothing

from _clouds import cloud, double_torus, sphere
from test_core_fast_path import _align


def _windings(mesh, loop):
    du = mesh.uv[np.roll(loop, -1)] - mesh.uv[loop]
    return np.round((du - np.round(du)).sum(axis=0))


@pytest.mark.parametrize("kind,n,seed", [("clifford", 800, 1), ("clifford", 2000, 2),
                                         ("standard", 1500, 3), ("flat6", 1200, 4),
                                         ("flat6", 2000, 5)])
def test_cells_and_exact_give_the_same_mesh(kind, n, seed):
    p, _, c, kw = cloud(kind, n, seed=seed)
    exact = mesh_torus(p, cycles="exact", **kw)
    cells = mesh_torus(p, cycles="cells", **kw)
    assert exact.diagnostics["cycles"] == "exact" and cells.diagnostics["cycles"] == "cells"
    assert {tuple(sorted(f)) for f in cells.faces.tolist()} == \
           {tuple(sorted(f)) for f in exact.faces.tolist()}
    a, err = _align(cells.uv, exact.uv, exact.graph_edges)
    assert abs(round(np.linalg.det(a))) == 1
    assert err < 1e-6
    assert validate(cells.vertices, cells.faces).is_torus
    d = cells.diagnostics
    assert d["residuals"]["closedness_max_abs"] < 1e-9
    assert d["residuals"]["period_max_abs"] < 1e-9
    # the loops are closed graph walks winding once around, together a lattice basis, and
    # about as short as the exact path's (the lightest through a few sources, not all; a
    # basis of the matroid is never lighter, component by component, than the greedy one)
    edges = {tuple(e) for e in cells.graph_edges.tolist()}
    for loop in (cells.toroidal_cycle, cells.poloidal_cycle):
        assert len(set(loop.tolist())) == len(loop)
        assert all((min(x, y), max(x, y)) in edges for x, y in zip(loop, np.roll(loop, -1)))
    w = np.array([_windings(cells, cells.toroidal_cycle), _windings(cells, cells.poloidal_cycle)])
    assert np.array_equal(w, np.eye(2))
    for key in ("toroidal_cycle_length", "poloidal_cycle_length"):
        assert exact.diagnostics[key] * (1 - 1e-12) <= d[key] < 1.03 * exact.diagnostics[key]


@pytest.mark.parametrize("kind,n,seed,k", [("clifford", 1000, 6, 10), ("flat6", 1000, 7, 10),
                                           ("clifford", 600, 8, 24)])
def test_the_cells_span_exactly_the_short_cycles_of_the_mcb(kind, n, seed, k):
    """Both inclusions, on the graph itself: the MCB's C - 2 short cycles lie in the cells'
    span (the cells' closed form vanishes on them) and the cells lie in the MCB's short span
    (the exact path's harmonic forms vanish on them)."""
    p, _, _, kw = cloud(kind, n, seed=seed)
    x = (p - p.mean(0)) / p.std(0) if kw.get("scale") == "standardize" else p
    edges, lengths = knn_graph(x, k)
    span = cell_span(len(x), edges, lengths)
    assert span is not None and span.n_generators >= 2
    basis = minimum_cycle_basis(len(x), edges, lengths)
    short = cycle_incidence(basis[:-2], len(edges))
    assert np.abs(short @ span.omega0).max() < 1e-9
    nbr, eid, _ = neighbour_table(len(x), edges)
    _, _, off = tangent_planes(x, nbr)
    ew = symmetric_edge_weights(eid, mean_value_weights(off, nbr), len(edges))
    tree = spanning_tree(len(x), edges)
    omega, _ = harmonic_one_forms(len(x), edges, ew, short, cycle_incidence(basis[-2:], len(edges)),
                                  tree=tree)
    assert np.abs(span.cells @ omega).max() < 1e-9
    # the certificate: no cycle of non-zero class is lighter than the bound, the MCB's loops
    # included, and the bound clears the heaviest cell
    om, _ = coclosed_representative(len(x), edges, ew, span.omega0)
    found = certified_loops(span, om, tree,
                            smooth=lambda uv: local_affine_smoothing(uv, nbr, off)[0])
    assert found is not None
    assert basis[-2].weight >= found.shortest_loop_bound > 1.3 * span.heaviest_cell
    assert basis[-3].weight <= span.heaviest_cell


def test_graph_triangles_are_all_three_cliques():
    rng = np.random.default_rng(3)
    n = 40
    pairs = np.array([(a, b) for a, b in itertools.combinations(range(n), 2) if rng.random() < 0.2])
    g = CycleGraph(n, pairs, np.ones(len(pairs)))
    tri, tri_e = graph_triangles(g)
    adj = {tuple(e) for e in pairs.tolist()}
    want = {t for t in itertools.combinations(range(n), 3)
            if {(t[0], t[1]), (t[1], t[2]), (t[0], t[2])} <= adj}
    assert {tuple(t) for t in tri.tolist()} == want and len(tri) == len(want)
    assert np.array_equal(pairs[tri_e[:, 0]], tri[:, [0, 1]])
    assert np.array_equal(pairs[tri_e[:, 1]], tri[:, [1, 2]])
    assert np.array_equal(pairs[tri_e[:, 2]], tri[:, [0, 2]])


def test_edge_ids_are_the_edge_lists_indices():
    rng = np.random.default_rng(4)
    n = 60
    pairs = np.array([(a, b) for a, b in itertools.combinations(range(n), 2) if rng.random() < 0.15])
    g = CycleGraph(n, pairs, rng.random(len(pairs)) + 0.5)
    a, b = pairs[:, 0], pairs[:, 1]
    want = np.arange(len(pairs))
    assert np.array_equal(g.edge_id(a, b), want) and np.array_equal(g.edge_id(b, a), want)
    # the binary-search path (any other shape) gives the same ids
    assert np.array_equal(g.edge_id(b[None, :], a[None, :])[0], want)


def test_open_values_are_the_cocycles_values_on_the_labels():
    """An edge's value bit t is the parity of its label's generators under cocycle t."""
    rng = np.random.default_rng(5)
    ng = 150  # three label words
    echelon = GF2Echelon()
    for _ in range(ng - 7):  # sparse relations, as the cells give
        echelon.insert(sum(1 << int(j) for j in rng.choice(ng, 3, replace=False)))
    labels = [sum(1 << int(j) for j in rng.choice(ng, int(rng.integers(0, 5)), replace=False))
              for _ in range(300)]
    bits = np.array([[(x >> (64 * w)) & (2 ** 64 - 1) for w in range(3)] for x in labels],
                    np.uint64)
    coord = echelon.cocycle_labels(ng)
    n_open = ng - len(echelon.rows)
    assert 2 < n_open <= 64
    want = []
    for x in labels:
        gens = [j for j in range(ng) if (x >> j) & 1]
        want.append(sum((sum((coord[j] >> t) & 1 for j in gens) % 2) << t
                        for t in range(n_open)))
    assert 0 < np.count_nonzero(want) < len(want)
    values = cell_span_module._open_values(bits, echelon, ng)
    assert values.tolist() == want
    assert np.array_equal(cell_span_module._open_edges(bits, echelon, ng), np.array(want) != 0)


def test_the_open_holes_passes_find_the_exact_passes_holes(monkeypatch):
    """The searches from the cover off the guessed loop seams accept the same hole cycles as
    the exact passes from the cover of all open edges (on a cloud where they run: a first
    search short enough to leave 16 classes open)."""
    p = flat_torus(2000, dim=6, seed=1)[0]
    edges, lengths = knn_graph(p, 10)
    searches = ((1.6, "generators"),) + cell_span_module.HOLE_SEARCHES[1:]
    fast_info, exact_info = {}, {}
    monkeypatch.setattr(cell_span_module, "HOLE_SEARCHES", searches)
    fast = cell_span(len(p), edges, lengths, stats=fast_info)
    monkeypatch.setattr(cell_span_module, "HOLE_SEARCHES", tuple(
        s for s in searches if s[1] != "open holes"))
    exact = cell_span(len(p), edges, lengths, stats=exact_info)
    assert fast_info["hole_passes"][0] == exact_info["hole_passes"][0] == (125, 16)
    assert len(fast_info["hole_passes"]) == len(exact_info["hole_passes"]) == 3
    # the last pass, exact in both, searched from fewer sources
    assert fast_info["hole_passes"][-1][0] < 0.7 * exact_info["hole_passes"][-1][0]
    assert fast.n_holes == exact.n_holes > 100
    assert np.array_equal(fast.omega0, exact.omega0)
    assert (fast.cells != exact.cells).nnz == 0
    assert fast.loop_trees is not None and exact.loop_trees is None


@pytest.mark.parametrize("make", [lambda: sphere(600, seed=2), lambda: double_torus(1500, seed=1)])
def test_clouds_that_are_not_tori_get_the_exact_paths_refusal(make):
    x = make()
    messages = []
    for mode in ("exact", "cells"):
        with pytest.raises(NotATorusError) as info:
            mesh_torus(x, cycles=mode)
        # the settings tried after the first depend on the time budget, not on the mode
        messages.append(str(info.value).split(" [tried")[0])
    assert messages[0] == messages[1]


def test_auto_uses_the_cells_up_to_the_exact_limit():
    p, _, _, kw = cloud("clifford", 600)
    d = mesh_torus(p).diagnostics
    assert d["cycles"] == "cells"
    assert d["cells"]["triangles"] > 2 * len(p) and d["n_cycles"] == d["n_edges"] - len(p) + 1


@pytest.mark.parametrize("make", [lambda: cloud("clifford", 2000, seed=3)[0],
                                  lambda: flat_torus(2500, dim=6, seed=6)[0],
                                  lambda: cloud("standard", 1800, seed=7)[0]])
def test_a_worker_thread_gives_the_same_span(make):
    """With an executor the loop trees and part of the hole searches run on its thread: the
    holes, the closed form and the trees are those of the one-thread run."""
    from concurrent.futures import ThreadPoolExecutor

    p = make()
    edges, lengths = knn_graph(p, 10)
    alone_info, shared_info = {}, {}
    alone = cell_span(len(p), edges, lengths, stats=alone_info)
    with ThreadPoolExecutor(1) as pool:
        shared = cell_span(len(p), edges, lengths, stats=shared_info, executor=pool)
    assert alone.n_holes == shared.n_holes > 50
    assert alone_info["hole_passes"] == shared_info["hole_passes"]
    assert np.array_equal(alone.omega0, shared.omega0)
    assert (alone.cells != shared.cells).nnz == 0
    assert shared.loop_trees is not None
    if alone.loop_trees is not None:
        assert np.array_equal(alone.loop_trees.parent, shared.loop_trees.parent)


def test_the_worker_shares_the_hole_search_only_on_large_enough_graphs():
    """Below SHARED_HOLE_CHUNK_ENTRIES per chunk the worker builds the loop trees but takes no
    hole-search chunk; above, it is offered them (the span is the same either way: above)."""
    from concurrent.futures import ThreadPoolExecutor

    from torus_core.cell_span import HOLE_CHUNK_SOURCES, SHARED_HOLE_CHUNK_ENTRIES

    class Recording(ThreadPoolExecutor):
        def __init__(self):
            super().__init__(1)
            self.jobs = []

        def submit(self, fn, *args, **kwargs):
            self.jobs.append(getattr(fn, "__name__", "?"))
            return super().submit(fn, *args, **kwargs)

    small = SHARED_HOLE_CHUNK_ENTRIES // HOLE_CHUNK_SOURCES - 500  # 2,000 points
    large = SHARED_HOLE_CHUNK_ENTRIES // HOLE_CHUNK_SOURCES + 500  # 3,000 points
    for n, shared in ((small, False), (large, True)):
        p = flat_torus(n, dim=6, seed=6)[0]
        edges, lengths = knn_graph(p, 10)
        info = {}
        with Recording() as pool:
            span = cell_span(len(p), edges, lengths, stats=info, executor=pool)
        assert span is not None and info["holes"] > 50
        assert pool.jobs[0] == "ShortestPathForests"
        assert ("drain" in pool.jobs) == shared, (n, pool.jobs)


def test_shared_map_keeps_the_order_and_never_waits_for_a_busy_worker():
    import threading
    import time
    from concurrent.futures import ThreadPoolExecutor

    items = list(range(23))
    with ThreadPoolExecutor(1) as pool:
        out = shared_map(lambda x: x * x, items, pool)
        assert out == [x * x for x in items]
        # a worker still busy elsewhere: this thread does every item and returns at once
        release = threading.Event()
        busy = pool.submit(release.wait)
        t0 = time.perf_counter()
        out = shared_map(lambda x: -x, items, pool)
        waited = time.perf_counter() - t0
        release.set()
        busy.result()
    assert out == [-x for x in items] and waited < 1.0


def test_shared_map_stops_the_worker_when_this_thread_fails():
    import threading
    import time
    from concurrent.futures import ThreadPoolExecutor

    done, on_worker = [], threading.Event()

    main = threading.current_thread()

    def work(x):
        if threading.current_thread() is main:
            on_worker.wait(5)  # the worker holds an item: then fail here, as Ctrl-C would
            raise KeyboardInterrupt
        on_worker.set()
        time.sleep(0.02)
        done.append(x)
        return x

    with ThreadPoolExecutor(1) as pool:
        with pytest.raises(KeyboardInterrupt):
            shared_map(work, list(range(200)), pool)
    assert 1 <= len(done) <= 3  # the item it held (and at most the next ones), not all 199


def _reference_elimination(ne, cells, known):
    """The elimination of the module docstring, round by round and slowly: every round
    rescans all cells for those with exactly one unknown edge; every stall joins the unknown
    edges of each stuck cell (union-find) and picks per component the edge in the fewest
    stuck cells, lowest id."""
    known = np.array(known, bool)
    step, by = np.zeros(ne, np.int64), np.full(ne, -1, np.int64)
    gens, t, first_stall, seam_ends = [], 0, None, []
    while True:
        while True:
            frontier = [c for c, cell in enumerate(cells) if sum(not known[e] for e in cell) == 1]
            if not frontier:
                break
            t += 1
            defined = {}
            for c in frontier:  # increasing: a shared edge goes to its lowest cell
                e = next(e for e in cells[c] if not known[e])
                defined.setdefault(e, c)
            for e, c in defined.items():
                known[e], step[e], by[e] = True, t, c
        rest = [e for e in range(ne) if not known[e]]
        if not rest:
            break
        parent = {e: e for e in rest}

        def root(x):
            while parent[x] != x:
                x = parent[x]
            return x

        in_cells = dict.fromkeys(rest, 0)
        for cell in cells:
            free = [e for e in cell if not known[e]]
            assert len(free) != 1
            for e in free:
                in_cells[e] += 1
            for e in free[1:]:
                parent[root(e)] = root(free[0])
        if first_stall is None:
            seam_ends = [e for e in rest if in_cells[e] <= 1]
        best = {}
        for e in rest:
            r = root(e)
            if r not in best or (in_cells[e], e) < (in_cells[best[r]], best[r]):
                best[r] = e
        t += 1
        first_stall = t if first_stall is None else first_stall
        pick = sorted(best.values())
        known[pick], step[pick] = True, t
        gens += pick
    return step, by, gens, t + 1 if first_stall is None else first_stall, seam_ends


def _reference_labels(cells, signs, step, by, gens, values, gf2):
    """Each defined edge's label makes its cell's boundary sum vanish, edges taken by round."""
    lab = np.zeros((len(step),) + values.shape[1:], values.dtype)
    lab[gens] = values
    for e in sorted(np.flatnonzero(by >= 0), key=lambda e: step[e]):
        c = by[e]
        others = [(f, s) for f, s in zip(cells[c], signs[c]) if f != e]
        own = dict(zip(cells[c], signs[c]))[e]
        if gf2:
            lab[e] = np.bitwise_xor.reduce([lab[f] for f, _ in others])
        else:
            lab[e] = -own * sum(s * lab[f] for f, s in others)
    return lab


@pytest.mark.parametrize("kind,n,seed", [("clifford", 1200, 0), ("flat6", 1000, 1),
                                         ("standard", 1000, 2)])
def test_the_elimination_and_its_labels_are_the_reference_ones(kind, n, seed, monkeypatch):
    """Both eliminations of a cell_span call (triangles; triangles and hole cycles), their
    labels (over GF(2) and the integers) and relations equal a slow reference."""
    p, _, _, kw = cloud(kind, n, seed=seed)
    x = (p - p.mean(0)) / p.std(0) if kw.get("scale") == "standardize" else p
    edges, lengths = knn_graph(x, 10)
    seen = []
    for name in ("_eliminate", "_replay", "_relations"):
        def spy(*args, _f=getattr(cell_span_module, name), _name=name, **kwargs):
            out = _f(*args, **kwargs)
            seen.append((_name, args, kwargs, out))
            return out
        monkeypatch.setattr(cell_span_module, name, spy)
    assert cell_span(len(x), edges, lengths) is not None
    assert [s[0] for s in seen] == ["_eliminate", "_replay", "_relations"] * 2
    for (_, (ne, ptr, cell_edge, known), _, elim), (_, rargs, rkw, lab), (_, _, _, rel) in \
            zip(seen[0::3], seen[1::3], seen[2::3]):
        cells = [cell_edge[a:b].tolist() for a, b in zip(ptr[:-1], ptr[1:])]
        signs = [rargs[2][a:b].tolist() for a, b in zip(ptr[:-1], ptr[1:])]
        step, by, gens, first_stall, seam_ends = _reference_elimination(ne, cells, known)
        assert np.array_equal(elim.step, step) and np.array_equal(elim.defined_by, by)
        assert elim.generators.tolist() == gens and elim.first_stall == first_stall
        assert elim.seam_ends.tolist() == seam_ends
        assert len(gens) >= 2 and elim.step.max() > 50  # many rounds, stalls after the first
        # rounds of both kinds: scalar (small frontiers) and vectorised
        per_round = np.bincount(elim.step)[1:]
        assert per_round.min() <= cell_span_module.SCALAR_ROUND < per_round.max()
        gf2 = rkw.get("gf2", False)
        want = _reference_labels(cells, signs, step, by, gens, rargs[6], gf2)
        assert lab.dtype == want.dtype and np.array_equal(lab, want)
        # the relations: the boundary sums of the cells that defined nothing, triangles
        # first, non-zero ones only
        unused = sorted(set(range(len(cells))) - set(by[by >= 0].tolist()),
                        key=lambda c: len(cells[c]) != 3)
        sums = [np.bitwise_xor.reduce([want[f] for f in cells[c]]) if gf2 else
                sum(s * want[f] for f, s in zip(cells[c], signs[c])) for c in unused]
        sums = np.array([s for s in sums if np.any(s != 0)], want.dtype).reshape(-1, *want.shape[1:])
        assert rel.dtype == sums.dtype and np.array_equal(rel, sums)
        # the triangles alone leave the holes open; with the hole cycles, two classes
        assert len(rel) >= len(gens) - 2 if not gf2 else len(gens) > 20
