"""torus-mesh against its peers on the same point clouds: time, peak memory, closed genus-1 output.

Peers (issue #7):

* ``default``  this project, ``torus_core.mesh_torus(points)`` with its defaults (``cycles="auto"``:
  exact up to ``EXACT_MAX_POINTS`` points, else fast): what a user gets
* ``exact``    this project, ``torus_core.mesh_torus(points, cycles="exact")`` (the whole mesh)
* ``fast``     this project, ``torus_core.mesh_torus(points, cycles="fast")``
* ``cells``    this project, ``torus_core.mesh_torus(points, cycles="cells")`` (the span of the
  short cycles from triangles and hole cycles, exact path where unproven)
* ``mcb``      this project's minimum cycle basis alone, ``torus_core.cycles.minimum_cycle_basis``
* ``networkx`` ``networkx.minimum_cycle_basis(G, weight="weight")`` on the same kNN graph
* ``igraph``   ``igraph.Graph.minimum_cycle_basis`` on the same kNN graph (igraph 1.0 ignores
  ``weights=``, so this is the *unweighted* MCB; the script checks that at run time)
* ``gudhi``    ``gudhi.TangentialComplex(intrinsic_dim=2)`` + ``fix_inconsistencies_using_
  perturbation``, its dimension-2 simplices checked with ``torus_core.validate``

The driver is this one script. Every measurement runs in a fresh child process (this file with
``--worker``) under a timeout, so a slow peer cannot hang the run and the peak memory of one run
is not hidden by an earlier, bigger one. Peak memory = the child's ``ru_maxrss`` (peak resident
set of the whole child: interpreter, imports, the cloud, the graph and the measured call).
On each cloud the sizes run in turn, and at each size the methods' runs alternate (the first
run of every method, then the repeats in the same order), so that a change in the machine's
speed during the run falls on all methods alike and the ratio compares like with like.
A method stops growing on a cloud after its first timeout, or when the running-time trend of its
last two sizes predicts more than twice the timeout.

What is timed
-------------
* exact / fast: the ``mesh_torus`` call (kNN graph ... orientation and validation included)
* mcb / networkx / igraph: the cycle-basis call alone; the kNN graph
  (``torus_core.graph.knn_graph(points, torus_core.DEFAULT_K)``) and the peer's graph object are
  built before the clock starts
* gudhi: complex construction + ``compute_tangential_complex`` + perturbation + simplex tree +
  triangle extraction (orientation with ``torus_core.orient_faces`` and validation untimed)

Seconds are the median of 3 runs when the first run took < 30 s (``--repeat-below``), else that
one run.

Usage (run with the peers' venv, see benchmarks/requirements-peers.txt)
-----
    python benchmarks/compare_peers.py                          # all methods, default sizes
    python benchmarks/compare_peers.py --million                # + n = 10^6, fast path, flat6
    python benchmarks/compare_peers.py --methods exact,gudhi --sizes 1000,10000 --clouds flat6
    python benchmarks/compare_peers.py --json out.json --markdown table.md
"""
from __future__ import annotations

import argparse
import json
import math
import os
import platform
import resource
import statistics
import subprocess
import sys
import time
from datetime import datetime, timezone

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

#: method key -> label in the table
METHODS = {
    "default": "torus-mesh defaults (mesh_torus(points))",
    "exact": "torus-mesh exact (mesh_torus cycles=exact)",
    "fast": "torus-mesh fast (mesh_torus cycles=fast)",
    "cells": "torus-mesh cells (mesh_torus cycles=cells)",
    "mcb": "torus-mesh MCB alone (cycles.minimum_cycle_basis)",
    "networkx": "networkx minimum_cycle_basis (weighted)",
    "igraph": "igraph minimum_cycle_basis (unweighted only)",
    "gudhi": "gudhi TangentialComplex(intrinsic_dim=2) + perturbation",
}
CLOUDS = {"flat6": "flat torus in R^6", "clifford": "Clifford torus in R^4"}
DEFAULT_SIZES = [100, 150, 500, 1000, 2000, 5000, 10_000, 100_000]
MILLION = 1_000_000
#: growth exponent of the running time assumed until two sizes have been measured
ASSUMED_EXPONENT = {"default": 1.2, "exact": 1.5, "fast": 1.2, "cells": 1.2, "mcb": 1.5, "networkx": 3.0, "igraph": 3.0,
                    "gudhi": 1.2}
#: a size is tried unless the trend predicts more than this many timeouts (a wrong guess costs
#: at most one timeout, a skipped size that would have finished is a lost row)
SKIP_ABOVE_TIMEOUTS = 2.0
#: runs shorter than this are repeated (median of REPEATS)
REPEAT_BELOW_SECONDS = 30.0
REPEATS = 3
#: gudhi's perturbation: largest translation, in median nearest-neighbour distances
GUDHI_PERTURB_FACTOR = 0.3


# --------------------------------------------------------------------------------------------
# child side: one measurement, printed as one JSON line


def _peak_mib() -> float:
    """Peak resident set of this process so far, MiB (Linux reports ru_maxrss in KiB)."""
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def _cloud(cloud: str, n: int, seed: int):
    """(n, D) float64 points of the named synthetic torus."""
    from torus_core.datasets import clifford_torus, flat_torus

    if cloud == "flat6":
        return flat_torus(n, dim=6, seed=seed)[0]
    if cloud == "clifford":
        return clifford_torus(n, seed=seed)[0]
    raise SystemExit(f"unknown cloud {cloud!r}; choose from {', '.join(CLOUDS)}")


def _closed_genus_one(report) -> bool:
    """Closed, manifold, orientable, connected genus-1 mesh using every vertex.

    Orientation of the given face order (``consistently_oriented``) and the fold test are not
    part of this verdict, so that gudhi's arbitrary face order is judged like our output; they
    are reported in the notes instead.
    """
    return bool(report.closed and report.edge_manifold and report.vertex_manifold
                and report.orientable and report.n_components == 1 and report.genus == 1
                and report.unreferenced_vertices == 0 and report.degenerate_faces == 0
                and report.duplicate_faces == 0)


def _mesh_notes(report) -> list[str]:
    """Short notes on a validated mesh: face count, and what is wrong when it is no torus."""
    notes = [f"F={report.n_faces}"]
    if not _closed_genus_one(report):
        notes.append(f"chi={report.euler_characteristic}, genus={report.genus}, "
                     f"components={report.n_components}")
        if not report.closed:
            notes.append("not closed")
        if not (report.edge_manifold and report.vertex_manifold):
            notes.append("non-manifold")
        if report.unreferenced_vertices:
            notes.append(f"{report.unreferenced_vertices} points unused")
    notes.append(f"folded edges {report.folded_edges}")
    return notes


def _timed(fn):
    """(result, wall seconds, cpu seconds) of fn()."""
    w0, c0 = time.perf_counter(), time.process_time()
    out = fn()
    return out, time.perf_counter() - w0, time.process_time() - c0


def _knn(points):
    from torus_core import DEFAULT_K
    from torus_core.graph import knn_graph

    edges, lengths = knn_graph(points, DEFAULT_K)
    return edges, lengths


def work_mesh(points, mode):
    """This project's whole pipeline, cycles=mode ("exact", "fast", "cells" or "default": no
    option)."""
    import inspect

    from torus_core import TorusMeshError, mesh_torus, validate

    kwargs, notes = {}, []
    if mode == "default":
        pass
    elif "cycles" in inspect.signature(mesh_torus).parameters:
        kwargs["cycles"] = mode
    elif mode == "fast":
        return {"skipped": "this torus_core's mesh_torus has no cycles= option yet (no fast "
                           "path to measure)"}
    else:
        notes.append("mesh_torus has no cycles= option yet: ran its default (exact) path")
    n = len(points)
    pre = _peak_mib()
    w0, c0 = time.perf_counter(), time.process_time()
    try:
        mesh = mesh_torus(points, **kwargs)
    except TorusMeshError as e:  # a failure is a result too: "no", with the reason
        return {"seconds": time.perf_counter() - w0, "cpu": time.process_time() - c0,
                "peak_mib": _peak_mib(), "pre_mib": pre, "torus": "no",
                "notes": notes + [f"raised {type(e).__name__}: {str(e)[:120]}"]}
    wall, cpu = time.perf_counter() - w0, time.process_time() - c0
    peak = _peak_mib()
    report = validate(mesh.vertices, mesh.faces)
    ok = _closed_genus_one(report) and len(mesh.vertices) == n
    notes += _mesh_notes(report)
    notes.append("consistently oriented" if report.consistently_oriented else "NOT oriented")
    diag = mesh.diagnostics
    if "cycles" in kwargs and diag.get("cycles", mode) != mode:
        notes.append(f"ran cycles={diag['cycles']!r}, not {mode!r}")
    elif "cycles" not in kwargs and "cycles" in diag:
        notes.append(f"ran cycles={diag['cycles']!r}")
    if diag.get("subsample_size"):
        notes.append(f"{diag.get('subsample_cycles', 'exact')} path on a "
                     f"{diag['subsample_size']}-point subsample")
    cyc = diag.get("stage_seconds", {}).get("cycles")
    if cyc is not None:
        notes.append(f"cycles stage {cyc:.2f} s")
    return {"seconds": wall, "cpu": cpu, "peak_mib": peak, "pre_mib": pre,
            "torus": "yes" if ok else "no", "notes": notes,
            "stage_seconds": diag.get("stage_seconds", {})}


def _our_basis(n, edges, weights):
    from torus_core.cycles import minimum_cycle_basis

    return minimum_cycle_basis(n, edges, weights)


def work_mcb(points):
    """This project's exact MCB alone on the kNN graph."""
    import numpy as np

    edges, lengths = _knn(points)
    n, E = len(points), len(edges)
    pre = _peak_mib()
    basis, wall, cpu = _timed(lambda: _our_basis(n, edges, lengths))
    peak = _peak_mib()
    size_ok = len(basis) == E - n + 1
    total = float(np.sum([c.weight for c in basis]))
    return {"seconds": wall, "cpu": cpu, "peak_mib": peak, "pre_mib": pre, "torus": "-",
            "notes": [f"E={E}", f"basis {len(basis)} {'=' if size_ok else '!='} E-n+1",
                      f"total weight {total:.6g}"], "exact_ok": size_ok}


def _cycle_weight(cycle_nodes, weight_of):
    """Weight of a networkx cycle given as a node list; None when consecutive nodes are not
    adjacent (networkx does not promise cycle order)."""
    total = 0.0
    L = len(cycle_nodes)
    for i in range(L):
        a, b = cycle_nodes[i], cycle_nodes[(i + 1) % L]
        w = weight_of.get((min(a, b), max(a, b)))
        if w is None:
            return None
        total += w
    return total


def work_networkx(points):
    """networkx's weighted MCB (de Pina / Kavitha et al.) on the same kNN graph; exactness is
    checked against our MCB computed afterwards (untimed, after the peak was read)."""
    import networkx as nx
    import numpy as np

    edges, lengths = _knn(points)
    n, E = len(points), len(edges)
    g = nx.Graph()
    g.add_nodes_from(range(n))
    g.add_weighted_edges_from(zip(edges[:, 0].tolist(), edges[:, 1].tolist(), lengths.tolist()))
    pre = _peak_mib()
    basis, wall, cpu = _timed(lambda: nx.minimum_cycle_basis(g, weight="weight"))
    peak = _peak_mib()
    weight_of = {(int(a), int(b)): float(w) for (a, b), w in zip(edges.tolist(), lengths)}
    theirs = [_cycle_weight(c, weight_of) for c in basis]
    ours = np.sort([c.weight for c in _our_basis(n, edges, lengths)])
    size_ok = len(basis) == E - n + 1
    notes = [f"E={E}", f"basis {len(basis)} {'=' if size_ok else '!='} E-n+1"]
    unordered = sum(w is None for w in theirs)
    if unordered:
        notes.append(f"{unordered} cycles not in traversal order: weight check impossible")
        same = False
    else:
        t = np.sort(theirs)
        same = len(t) == len(ours) and bool(np.allclose(t, ours, rtol=1e-9, atol=0))
        notes.append("sorted cycle weights = ours (exact)" if same else
                     f"total weight {t.sum():.6g} vs ours {ours.sum():.6g}: DIFFERENT")
    return {"seconds": wall, "cpu": cpu, "peak_mib": peak, "pre_mib": pre, "torus": "-",
            "notes": notes, "exact_ok": bool(size_ok and same)}


def _igraph_honours_weights() -> bool:
    """Does igraph's minimum_cycle_basis use weights=? A square 0-1-2-3 with a heavy diagonal
    0-2: the weighted MCB must contain the square (edges 0..3), the unweighted one cannot."""
    import igraph

    g = igraph.Graph(n=4, edges=[(0, 1), (1, 2), (2, 3), (3, 0), (0, 2)])
    basis = g.minimum_cycle_basis(weights=[1.0, 1.0, 1.0, 1.0, 100.0])
    return any(sorted(c) == [0, 1, 2, 3] for c in basis)


def work_igraph(points):
    """igraph's MCB on the same kNN graph. weights= is passed; when igraph ignores it (1.0),
    the exactness check is against our MCB with unit weights (same total number of edges)."""
    import igraph
    import numpy as np

    edges, lengths = _knn(points)
    n, E = len(points), len(edges)
    honours = _igraph_honours_weights()
    g = igraph.Graph(n=n, edges=edges.tolist())  # edge ids = rows of `edges`
    pre = _peak_mib()
    basis, wall, cpu = _timed(lambda: g.minimum_cycle_basis(weights=lengths.tolist()))
    peak = _peak_mib()
    size_ok = len(basis) == E - n + 1
    notes = [f"E={E}", f"basis {len(basis)} {'=' if size_ok else '!='} E-n+1",
             "weights= honoured" if honours else "weights= ignored (checked): unweighted MCB"]
    if honours:
        theirs = np.sort([lengths[list(c)].sum() for c in basis])
        ours = np.sort([c.weight for c in _our_basis(n, edges, lengths)])
    else:
        theirs = np.sort([len(c) for c in basis]).astype(float)
        ours = np.sort([len(c.edges) for c in _our_basis(n, edges, np.ones(E))]).astype(float)
        euclid = float(sum(lengths[list(c)].sum() for c in basis))
        notes.append(f"Euclidean weight {euclid:.6g}")
    same = len(theirs) == len(ours) and bool(np.allclose(theirs, ours, rtol=1e-9, atol=0))
    notes.append(("sorted cycle weights" if honours else "sorted cycle lengths (edges)")
                 + (" = ours (exact)" if same else " DIFFER from ours"))
    return {"seconds": wall, "cpu": cpu, "peak_mib": peak, "pre_mib": pre, "torus": "-",
            "notes": notes, "exact_ok": bool(size_ok and same)}


def work_gudhi(points, time_limit):
    """gudhi's tangential Delaunay complex of the cloud, as a triangle mesh on all points."""
    import gudhi
    import numpy as np
    from scipy.spatial import cKDTree

    from torus_core import NonManifoldError, NonOrientableError, orient_faces, validate

    # perturbation size relative to the sampling density (chosen before the clock starts)
    spacing = float(np.median(cKDTree(points).query(points, 2)[0][:, 1]))
    max_perturb = GUDHI_PERTURB_FACTOR * spacing
    state = {}

    def run():
        try:
            tc = gudhi.TangentialComplex(intrinsic_dim=2, points=points)
        except TypeError:  # gudhi < 3.12 spells it intrisic_dim
            tc = gudhi.TangentialComplex(intrisic_dim=2, points=points)
        tc.compute_tangential_complex()
        state["inconsistent_before"] = tc.num_inconsistent_simplices()
        tc.fix_inconsistencies_using_perturbation(max_perturb, float(time_limit))
        state["inconsistent_after"] = tc.num_inconsistent_simplices()
        st = tc.create_simplex_tree()
        tri = [s for s, _ in st.get_skeleton(2) if len(s) == 3]
        return np.asarray(tri, dtype=np.int64).reshape(-1, 3)

    pre = _peak_mib()
    tri, wall, cpu = _timed(run)
    peak = _peak_mib()
    notes = [f"inconsistent simplices {state['inconsistent_before']}->"
             f"{state['inconsistent_after']} (perturb<={GUDHI_PERTURB_FACTOR:g} h, "
             f"limit {time_limit:g} s)"]
    try:
        oriented, flipped, _ = orient_faces(tri)
        notes.append(f"orientable (orient_faces flipped {int(flipped.sum())})")
    except NonManifoldError:
        oriented = tri
        notes.append("non-manifold: not orientable as a surface")
    except NonOrientableError:
        oriented = tri
        notes.append("NOT orientable")
    report = validate(points, oriented)
    notes += _mesh_notes(report)
    return {"seconds": wall, "cpu": cpu, "peak_mib": peak, "pre_mib": pre,
            "torus": "yes" if _closed_genus_one(report) else "no", "notes": notes}


def worker(method, cloud, n, seed, gudhi_time_limit):
    sys.path.insert(0, ROOT)
    points = _cloud(cloud, n, seed)
    if method in ("default", "exact", "fast", "cells"):
        out = work_mesh(points, method)
    elif method == "mcb":
        out = work_mcb(points)
    elif method == "networkx":
        out = work_networkx(points)
    elif method == "igraph":
        out = work_igraph(points)
    elif method == "gudhi":
        out = work_gudhi(points, gudhi_time_limit)
    else:
        raise SystemExit(f"unknown method {method!r}")
    print(json.dumps(out), flush=True)


# --------------------------------------------------------------------------------------------
# driver side


def run_child(method, cloud, n, seed, timeout, gudhi_time_limit):
    """One measurement in a fresh process; a dict with 'seconds' etc., or with 'failed'."""
    cmd = [sys.executable, os.path.abspath(__file__), "--worker", method, cloud, str(n),
           str(seed), "--gudhi-time-limit", str(gudhi_time_limit)]
    t0 = time.perf_counter()
    try:
        res = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT, timeout=timeout)
    except subprocess.TimeoutExpired:  # subprocess.run has killed the child
        return {"failed": f"timeout: not finished in {timeout:g} s", "timeout": True,
                "seconds": time.perf_counter() - t0}
    lines = res.stdout.strip().splitlines()
    if res.returncode or not lines:
        err = (res.stderr.strip().splitlines() or [f"exit code {res.returncode}"])[-1]
        if res.returncode < 0:
            err = f"killed by signal {-res.returncode} ({err})"
        return {"failed": f"child failed: {err[:160]}"}
    return json.loads(lines[-1])


def measure(methods, cloud, n, args):
    """Median-of-3 (or single) measurements of several methods on one cloud and size; returns
    their row dicts in the order of ``methods``. The runs alternate between the methods
    (first runs of all, then the repeats in turn), so that a change in the machine's speed
    during the measurement (other jobs, a noisy neighbour) falls on all of them alike."""
    timeout = args.million_timeout if n >= MILLION else args.timeout
    runs = {m: [run_child(m, cloud, n, args.seed, timeout, args.gudhi_time_limit)]
            for m in methods}
    again = [m for m in methods if "seconds" in runs[m][0] and "failed" not in runs[m][0]
             and runs[m][0]["seconds"] < args.repeat_below]
    for _ in range(REPEATS - 1):
        for m in again:
            runs[m].append(run_child(m, cloud, n, args.seed, timeout, args.gudhi_time_limit))
    return [_row(m, cloud, n, runs[m]) for m in methods]


def _row(method, cloud, n, runs):
    """The row dict of one method's runs on one cloud and size (medians over the runs that
    did not fail)."""
    first = runs[0]
    ok = [r for r in runs if "failed" not in r and "skipped" not in r]
    row = {"method": method, "cloud": cloud, "n": n, "runs": runs}
    if "skipped" in first:
        row.update(seconds=None, peak_mib=None, torus="-", notes=[first["skipped"]])
    elif not ok:
        row.update(seconds=None, peak_mib=None, torus="-", notes=[first["failed"]],
                   timeout=bool(first.get("timeout")))
    else:
        row.update(seconds=statistics.median(r["seconds"] for r in ok),
                   cpu=statistics.median(r["cpu"] for r in ok),
                   peak_mib=max(r["peak_mib"] for r in ok),
                   call_mib=max(r["peak_mib"] - r["pre_mib"] for r in ok),
                   torus=ok[0]["torus"] if all(r["torus"] == ok[0]["torus"] for r in ok)
                   else "/".join(r["torus"] for r in ok),
                   notes=list(ok[0]["notes"]), n_runs=len(ok))
        if len({r["torus"] for r in ok}) > 1:
            row["notes"].append("verdict differs between runs (notes are from the first)")
        if len(ok) < len(runs):
            row["notes"].append(f"{len(runs) - len(ok)} of {len(runs)} runs failed")
    return row


def predicted_seconds(history, method, n):
    """Running time at size n from the last two measured sizes (log-log slope, clamped to
    [1, 4]) or from the assumed growth exponent."""
    pts = [(m, s) for m, s in history if s]
    if not pts:
        return 0.0
    m1, s1 = pts[-1]
    p = ASSUMED_EXPONENT[method]
    if len(pts) >= 2 and pts[-2][1] >= 1.0:  # below 1 s start-up noise hides the trend
        m0, s0 = pts[-2]
        p = min(max(math.log(s1 / s0) / math.log(m1 / m0), 1.0), 4.0)
    return s1 * (n / m1) ** p


def fmt_row(row) -> str:
    secs = "-" if row["seconds"] is None else (f"{row['seconds']:.3g}" if row["seconds"] < 10
                                               else f"{row['seconds']:.1f}")
    if row["seconds"] is not None and row.get("n_runs", 1) == 1:
        secs += " (1 run)"
    peak = "-" if row["peak_mib"] is None else f"{row['peak_mib']:.0f}"
    notes = list(row["notes"])
    if row.get("cpu") is not None:
        notes.append(f"cpu {row['cpu']:.3g} s")
    if row.get("call_mib") is not None:
        notes.append(f"+{row['call_mib']:.0f} MiB in the call")
    return (f"| {METHODS[row['method']]} | {CLOUDS[row['cloud']]} | {row['n']:,} | {secs} | "
            f"{peak} | {row['torus']} | {'; '.join(notes)} |")


TABLE_HEAD = ("| method | cloud | n | seconds | peak MiB | closed genus-1 on all points | notes |\n"
              "|---|---|---:|---:|---:|:---:|---|")


def ratio_table(rows) -> str:
    """Markdown table: seconds of each torus-mesh method divided by gudhi's on the same cloud and
    size in this run (< 1: faster than gudhi), or an empty string without gudhi rows."""
    gudhi = {(r["cloud"], r["n"]): r["seconds"] for r in rows
             if r["method"] == "gudhi" and r["seconds"]}
    ours = [m for m in METHODS if m in ("default", "exact", "fast", "cells")
            and any(r["method"] == m for r in rows)]
    if not gudhi or not ours:
        return ""
    lines = ["| cloud | n | gudhi s | " + " | ".join(f"{m} s | {m} / gudhi" for m in ours) + " |",
             "|---|---:|---:|" + "---:|---:|" * len(ours)]
    secs = {(r["method"], r["cloud"], r["n"]): r["seconds"] for r in rows}
    for cloud, n in sorted(gudhi, key=lambda key: (list(CLOUDS).index(key[0]), key[1])):
        g = gudhi[(cloud, n)]
        cells = []
        for m in ours:
            s = secs.get((m, cloud, n))
            cells += ["-", "-"] if not s else [f"{s:.3g}", f"{s / g:.2f}"]
        lines.append(f"| {CLOUDS[cloud]} | {n:,} | {g:.3g} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def code_version() -> str:
    """Commit of the torus_core being measured, and whether its files differ from it (read-only
    git; the benchmark measures the working tree, which may hold uncommitted changes)."""
    def git(*cmd):
        res = subprocess.run(["git", *cmd], capture_output=True, text=True, cwd=ROOT)
        # rstrip only: a porcelain line starts with a space, which strip() would eat
        return res.stdout.rstrip() if res.returncode == 0 else None

    try:
        head = git("log", "-1", "--format=%h %ad %s", "--date=iso")
        dirty = git("status", "--porcelain", "--", "torus_core")
    except OSError:
        return "unknown (git not available)"
    if head is None:
        return "unknown (not a git checkout)"
    changed = [line[3:] for line in (dirty or "").splitlines()]
    return head + ("; uncommitted changes in " + ", ".join(changed) if changed else
                   "; torus_core clean")


def environment() -> dict:
    """Date, machine and package versions for the header of the results."""
    def version(mod):
        try:
            return __import__(mod).__version__
        except Exception as e:  # a peer that is not installed is reported, not fatal
            return f"not installed ({type(e).__name__})"

    cpu = "unknown"
    try:
        with open("/proc/cpuinfo") as fh:
            cpu = next(line.split(":", 1)[1].strip() for line in fh
                       if line.startswith("model name"))
    except (OSError, StopIteration):
        pass
    try:
        mem = subprocess.run(["free", "-g"], capture_output=True, text=True).stdout.rstrip()
    except OSError:
        mem = "free not available"
    sys.path.insert(0, ROOT)
    return {"code": code_version(),
            "date_utc": datetime.now(timezone.utc).strftime("%a %b %d %H:%M:%S UTC %Y"),
            "nproc": os.cpu_count(), "cpu": cpu, "free_g": mem,
            "load_average": " ".join(f"{x:.2f}" for x in os.getloadavg()),
            "python": platform.python_version(),
            "versions": {m: version(m) for m in ("torus_core", "numpy", "scipy", "networkx",
                                                  "igraph", "gudhi", "pypardiso")}}


def environment_markdown(env) -> str:
    v = env["versions"]
    return "\n".join([
        f"- date (UTC): {env['date_utc']}",
        f"- machine: {env['nproc']} cores (nproc), CPU: {env['cpu']}, load average at start: "
        f"{env['load_average']}",
        "- memory (free -g):", "", "```", env["free_g"], "```", "",
        f"- python {env['python']}; torus_core {v['torus_core']}, numpy {v['numpy']}, scipy "
        f"{v['scipy']}, networkx {v['networkx']}, igraph {v['igraph']}, gudhi {v['gudhi']}, "
        f"pypardiso {v['pypardiso']} (torus_core's sparse solver above 20,000 points when "
        "installed, else SuperLU)",
        f"- torus_core at commit {env['code']}",
    ])


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--methods", default=",".join(METHODS),
                    help=f"comma-separated, from {','.join(METHODS)} (default: all)")
    ap.add_argument("--clouds", default=",".join(CLOUDS),
                    help="comma-separated, from flat6 (R^6), clifford (R^4) (default: both)")
    ap.add_argument("--sizes", default=",".join(map(str, DEFAULT_SIZES)),
                    help="comma-separated numbers of points")
    ap.add_argument("--million", action="store_true",
                    help="also n = 10^6, for the fast path only")
    ap.add_argument("--timeout", type=float, default=120.0, help="seconds per run (default 120)")
    ap.add_argument("--million-clouds", default="flat6",
                    help="clouds that get the n = 10^6 run (default flat6)")
    ap.add_argument("--million-timeout", type=float, default=900.0,
                    help="seconds for the n = 10^6 fast-path run (default 900)")
    ap.add_argument("--gudhi-time-limit", type=float, default=20.0,
                    help="time limit of gudhi's perturbation step, seconds (default 20)")
    ap.add_argument("--seed", type=int, default=1, help="seed of every cloud (default 1)")
    ap.add_argument("--repeat-below", type=float, default=REPEAT_BELOW_SECONDS,
                    help="repeat a measurement (median of 3) when its first run took less than "
                         f"this many seconds (default {REPEAT_BELOW_SECONDS:g}; a huge value "
                         "repeats every run)")
    ap.add_argument("--json", help="also write all runs as JSON to this file")
    ap.add_argument("--markdown", help="also write the environment and table to this file")
    ap.add_argument("--worker", nargs=4, metavar=("METHOD", "CLOUD", "N", "SEED"),
                    help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.worker:
        method, cloud, n, seed = args.worker
        return worker(method, cloud, int(n), int(seed), args.gudhi_time_limit)

    methods = [m.strip() for m in args.methods.split(",") if m.strip()]
    clouds = [c.strip() for c in args.clouds.split(",") if c.strip()]
    bad = [m for m in methods if m not in METHODS] + [c for c in clouds if c not in CLOUDS]
    if bad:
        ap.error(f"unknown method/cloud {', '.join(bad)}; methods: {', '.join(METHODS)}; "
                 f"clouds: {', '.join(CLOUDS)}")
    sizes = sorted({int(s) for s in args.sizes.split(",") if s.strip()})
    env = environment()
    print(environment_markdown(env), flush=True)
    print(f"\nper-run timeout {args.timeout:g} s; seconds = median of {REPEATS} runs when the "
          f"first took < {args.repeat_below:g} s; peak MiB = ru_maxrss of the child process "
          "that ran the measurement\n", flush=True)
    print(TABLE_HEAD, flush=True)
    rows = []
    for cloud in clouds:
        # size by size, the methods' runs alternating (measure); a method stops growing after
        # its first failure, or when its trend predicts too long a run
        history = {m: [] for m in methods}
        stopped = set()
        million = args.million and "fast" in methods and cloud in args.million_clouds.split(",")
        for n in sizes + ([MILLION] if million else []):
            here, skipped = [], {}
            for method in methods:
                if method in stopped or (n >= MILLION and method != "fast"):
                    continue
                guess = predicted_seconds(history[method], method, n)
                limit = args.million_timeout if n >= MILLION else args.timeout
                if guess > SKIP_ABOVE_TIMEOUTS * limit:
                    skipped[method] = {
                        "method": method, "cloud": cloud, "n": n, "seconds": None,
                        "peak_mib": None, "torus": "-",
                        "notes": [f"not run: predicted ~{guess:.0f} s from the smaller sizes, "
                                  f"> {SKIP_ABOVE_TIMEOUTS:g} x the {limit:g} s limit"]}
                else:
                    here.append(method)
            measured = dict(zip(here, measure(here, cloud, n, args))) if here else {}
            for method in methods:
                row = measured.get(method) or skipped.get(method)
                if row is None:
                    continue
                rows.append(row)
                print(fmt_row(row), flush=True)
                if row["seconds"] is None:
                    stopped.add(method)  # timed out, failed, skipped or predicted too slow
                else:
                    history[method].append((n, row["seconds"]))
    table = "\n".join([TABLE_HEAD] + [fmt_row(r) for r in rows])
    ratios = ratio_table(rows)
    if ratios:
        table += ("\n\nRatio to gudhi (same cloud, same size, same run; seconds as above):\n\n"
                  + ratios)
    env["load_average_end"] = " ".join(f"{x:.2f}" for x in os.getloadavg())
    env["code_end"] = code_version()  # the working tree may have moved during a long run
    footer = (f"load average at the end: {env['load_average_end']}; torus_core at the end: "
              f"{env['code_end']}")
    print("\n" + table)
    print("\n" + footer)
    if args.markdown:
        with open(args.markdown, "w") as fh:
            fh.write(environment_markdown(env) + "\n\n" + table + "\n\n" + footer + "\n")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump({"environment": env, "args": vars(args), "rows": rows}, fh, indent=1)


if __name__ == "__main__":
    main()
