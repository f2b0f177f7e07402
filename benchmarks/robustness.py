"""Robustness benchmark (issue 11, point 6): does a user's own torus cloud mesh with defaults?

Runs ``mesh_torus(points)`` with default settings on every cloud of the robustness grid
(:mod:`torus_core.datasets.robustness`: CR3BP quasi-halo tori, noisy, sparse, thin, mixed-unit,
near-duplicate, near-constant-column and regular-stride clouds; several seeds per cell) and
judges each result:

* valid: closed, edge- and vertex-manifold, consistently oriented, connected, genus 1, every
  input point used (a vertex, or a reported merged duplicate of one);
* zero folds: no triangle folds over in the plane of the TRUE torus angles
  (``validation.count_parameter_folds``);
* time: wall seconds of the ``mesh_torus`` call.

With ``--peers``, gudhi's TangentialComplex(intrinsic_dim=2) +
fix_inconsistencies_using_perturbation(0.05 x the cloud's RMS radius, 60 s) meshes the same
clouds, judged the same way (closed manifold, chi 0, connected, orientable, all points). Peer
results do not depend on this project's code and are cached.

Every cloud, circle and mesh runs in a worker process (per-job timeout); generated clouds are
cached under ``--cache`` (default ``.robustness-cache/``, not committed) so reruns are fast.
The Markdown table goes into its own section of benchmarks/RESULTS.md (``--label`` names the
section; only that section is replaced).

    nice python benchmarks/robustness.py --quick --jobs 2 --label baseline
    nice python benchmarks/robustness.py --full --jobs 2 --peers --label latest
    nice python benchmarks/robustness.py --offgrid --seeds 2 --first-seed 100 --jobs 2 \
        --label offgrid
"""
from __future__ import annotations

import argparse
import json
import os
import re
import statistics
import subprocess
import sys
import time
from collections import Counter
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
RESULTS = ROOT / "benchmarks" / "RESULTS.md"
#: gudhi's perturbation bound, as a fraction of the cloud's RMS radius (gudhi's own example uses
#: 0.05 on clouds of unit size), and its time limit
PEER_PERTURB = 0.05
PEER_TIME_LIMIT = 60.0


# --------------------------------------------------------------------------------------------
# worker side (one job per process, prints one JSON line)

def all_cells():
    """Every cell of the grid and of the off-grid check (disjoint names), by name."""
    from torus_core.datasets.robustness import robustness_grid

    return {c.name: c for level in ("full", "offgrid") for c in robustness_grid(level)}


def _circle_path(cache, system, a):
    return Path(cache) / "circles" / f"{system}_a{a}.npz"


def cloud_path(cache, cell_name, seed):
    safe = re.sub(r"[^A-Za-z0-9.=-]+", "_", cell_name)
    return Path(cache) / "clouds" / f"{safe}_s{seed}.npz"


def _save_npz(path, **arrays):
    """Write atomically: a killed worker never leaves half a cache file."""
    import numpy as np

    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".tmp-{os.getpid()}-{path.name}")
    with open(tmp, "wb") as fh:
        np.savez(fh, **arrays)
    os.replace(tmp, path)


def _load_circle(cache, system, a):
    import numpy as np

    from torus_core.datasets.cr3bp import get_system
    from torus_core.datasets.qp_torus import InvariantCircle

    with np.load(_circle_path(cache, system, a)) as z:
        return InvariantCircle(z["nodes"], float(z["rho"]), float(z["period"]),
                               get_system(system), None, residual=float(z["residual"]),
                               invariance_error=float(z["invariance_error"]))


def work_circle(cache, system, a):
    from torus_core.datasets.robustness import cr3bp_circle

    t0 = time.perf_counter()
    c = cr3bp_circle(system, a)
    _save_npz(_circle_path(cache, system, a), nodes=c.nodes, rho=c.rho, period=c.period,
              residual=c.residual, invariance_error=c.invariance_error)
    return {"seconds": time.perf_counter() - t0, "invariance_error": c.invariance_error}


def work_cloud(cache, cell_name, seed):
    import numpy as np

    from torus_core.datasets.robustness import make_cloud, points_around_thinner_loop

    cell = all_cells()[cell_name]
    p = cell.p
    circle = _load_circle(cache, p["system"], p["a"]) if "system" in p else None
    t0 = time.perf_counter()
    cloud = make_cloud(cell, seed, circle=circle)
    info = dict(cloud.info, generation_seconds=time.perf_counter() - t0,
                points_around_thinner_loop=points_around_thinner_loop(cloud.points,
                                                                       cloud.angles))
    _save_npz(cloud_path(cache, cell_name, seed), points=cloud.points, angles=cloud.angles,
              columns=np.array(cloud.columns), info=np.array(json.dumps(info)))
    return info


def load_cloud(cache, cell_name, seed):
    import numpy as np

    with np.load(cloud_path(cache, cell_name, seed)) as z:
        return z["points"], z["angles"], [str(c) for c in z["columns"]], json.loads(str(z["info"]))


def _judge(points, angles, faces, vertex_rows, merged, oriented_given=True):
    """Verdict on a mesh of ``points``: faces index the vertices, ``vertex_rows`` their input rows."""
    from torus_core.validation import count_parameter_folds, validate

    vertices = points[vertex_rows]
    rep = validate(vertices, faces)
    all_points = rep.unreferenced_vertices == 0 and len(vertex_rows) + merged == len(points)
    valid = bool(rep.closed and rep.edge_manifold and rep.vertex_manifold
                 and (rep.consistently_oriented if oriented_given else rep.orientable)
                 and rep.n_components == 1 and rep.genus == 1 and rep.euler_characteristic == 0
                 and rep.degenerate_faces == 0 and rep.duplicate_faces == 0 and all_points)
    folds = count_parameter_folds(faces, angles[vertex_rows]) if len(faces) else -1
    why = []
    if not valid:
        if not rep.closed:
            why.append("not closed")
        if not (rep.edge_manifold and rep.vertex_manifold):
            why.append("non-manifold")
        if rep.euler_characteristic != 0 or rep.genus != 1:
            why.append(f"chi {rep.euler_characteristic}")
        if rep.n_components != 1:
            why.append(f"{rep.n_components} components")
        if not all_points:
            why.append(f"{len(points) - len(vertex_rows) - merged + rep.unreferenced_vertices}"
                       " points unused")
        if oriented_given and not rep.consistently_oriented:
            why.append("not oriented")
    return {"valid": valid, "folds": int(folds), "faces": int(rep.n_faces),
            "invalid_because": ", ".join(why) or None}


def work_mesh(cache, cell_name, seed):
    import numpy as np

    import torus_core
    from torus_core.errors import TorusMeshError

    points, angles, _, _ = load_cloud(cache, cell_name, seed)
    t0 = time.perf_counter()
    try:
        mesh = torus_core.mesh_torus(points)
    except TorusMeshError as e:
        return {"seconds": time.perf_counter() - t0, "refused": f"{type(e).__name__}: {e}"}
    seconds = time.perf_counter() - t0
    merged = int(mesh.diagnostics.get("merged_duplicates", 0))
    out = _judge(points, angles, mesh.faces, np.asarray(mesh.input_index), merged)
    out.update(seconds=seconds, k=mesh.diagnostics.get("k"),
               scale=str(mesh.diagnostics.get("scale", mesh.diagnostics.get("scale_choice",
                                                                              ""))) or None,
               attempts=mesh.diagnostics.get("attempts"))
    return out


def work_peer(cache, cell_name, seed, time_limit):
    import gudhi
    import numpy as np

    from torus_core import NonManifoldError, NonOrientableError, orient_faces

    points, angles, _, _ = load_cloud(cache, cell_name, seed)
    radius = float(np.sqrt(np.mean(np.sum((points - points.mean(0)) ** 2, axis=1))))
    t0 = time.perf_counter()
    tc = gudhi.TangentialComplex(intrinsic_dim=2, points=points)
    tc.compute_tangential_complex()
    tc.fix_inconsistencies_using_perturbation(PEER_PERTURB * radius, float(time_limit))
    st = tc.create_simplex_tree()
    tri = np.asarray([s for s, _ in st.get_skeleton(2) if len(s) == 3],
                     dtype=np.int64).reshape(-1, 3)
    seconds = time.perf_counter() - t0
    try:
        tri = orient_faces(tri)[0]
        orientable = True
    except (NonManifoldError, NonOrientableError):
        orientable = False
    out = _judge(points, angles, tri, np.arange(len(points)), 0, oriented_given=orientable)
    if not orientable:
        out["valid"] = False
        out["invalid_because"] = ", ".join(filter(None, [out["invalid_because"],
                                                         "not orientable"]))
    out["seconds"] = seconds
    return out


def worker_main(argv):
    kind, cache = argv[0], argv[1]
    sys.path.insert(0, str(ROOT))
    if kind == "circle":
        out = work_circle(cache, argv[2], float(argv[3]))
    elif kind == "cloud":
        out = work_cloud(cache, argv[2], int(argv[3]))
    elif kind == "mesh":
        out = work_mesh(cache, argv[2], int(argv[3]))
    elif kind == "peer":
        out = work_peer(cache, argv[2], int(argv[3]), float(argv[4]))
    else:
        raise SystemExit(f"unknown worker kind {kind!r}")
    print(json.dumps(out), flush=True)
    return 0


# --------------------------------------------------------------------------------------------
# driver side

def run_job(args, timeout):
    """One worker process; its JSON dict, or {"failed": ...} (timeout, crash)."""
    cmd = [sys.executable, str(Path(__file__).resolve()), "--worker", *map(str, args)]
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(
        filter(None, [str(ROOT), os.environ.get("PYTHONPATH")])))
    t0 = time.perf_counter()
    try:
        res = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT, timeout=timeout,
                             env=env)
    except subprocess.TimeoutExpired:
        return {"failed": f"timeout ({timeout:g} s)", "seconds": time.perf_counter() - t0}
    lines = res.stdout.strip().splitlines()
    if res.returncode or not lines:
        err = (res.stderr.strip().splitlines() or [f"exit code {res.returncode}"])[-1]
        return {"failed": f"crash: {err[:200]}"}
    return json.loads(lines[-1])


def run_all(jobs, n_jobs, what):
    """Run [(key, args, timeout)] on n_jobs worker processes; {key: result}."""
    out = {}
    if not jobs:
        return out
    t0 = time.perf_counter()
    with ThreadPoolExecutor(max(1, n_jobs)) as pool:
        futures = {pool.submit(run_job, a, t): key for key, a, t in jobs}
        for i, fut in enumerate(futures):
            out[futures[fut]] = fut.result()
            print(f"  {what} {i + 1}/{len(jobs)} ({time.perf_counter() - t0:.0f} s)",
                  file=sys.stderr, flush=True)
    return out


def _reason(text):
    """A refusal message with its numbers masked, cut at its first clause: groups like cases."""
    text = re.sub(r"-?\d[\d.,]*(e[-+]?\d+)?", "#", text)
    return re.split(r"[;(]", text)[0].strip()[:90]


def code_version():
    def git(*cmd):
        r = subprocess.run(["git", *cmd], capture_output=True, text=True, cwd=ROOT)
        return r.stdout.strip()

    dirty = " (uncommitted changes)" if git("status", "--porcelain", "--", "torus_core") else ""
    return f"{git('rev-parse', '--short', 'HEAD')} on {git('rev-parse', '--abbrev-ref', 'HEAD')}" \
        + dirty


def summarise(cells, seeds, clouds, meshes, peers):
    from torus_core.datasets.robustness import RESOLVABLE_POINTS_AROUND

    rows = []
    for cell in cells:
        infos = [clouds.get((cell.name, s), {}) for s in seeds]
        ms = [i.get("points_around_thinner_loop") for i in infos if "failed" not in i]
        m = min(ms) if ms and all(v is not None for v in ms) else None
        flagged = sorted({i["unresolvable"] for i in infos if i.get("unresolvable")})
        res = [meshes.get((cell.name, s), {"failed": "not run"}) for s in seeds]
        valid = sum(bool(r.get("valid")) for r in res)
        zero = sum(bool(r.get("valid")) and r.get("folds") == 0 for r in res)
        times = [r["seconds"] for r in res if "seconds" in r and "failed" not in r]
        reasons = Counter()
        for r in res:
            if "refused" in r:
                reasons[_reason(r["refused"])] += 1
            elif "failed" in r:
                reasons[_reason(r["failed"])] += 1
            elif not r.get("valid"):
                reasons[f"invalid mesh: {r.get('invalid_because')}"] += 1
            elif r.get("folds"):
                reasons[f"{r['folds']} folded triangles"] += 1
        row = {"cell": cell.name, "family": cell.family, "m": m,
               "resolvable": m is not None and m >= RESOLVABLE_POINTS_AROUND and not flagged,
               "unresolvable_because": flagged,
               "n_seeds": len(seeds), "valid": valid, "zero_fold": zero,
               "median_seconds": statistics.median(times) if times else None,
               "reasons": dict(reasons)}
        if peers is not None:
            pr = [peers.get((cell.name, s)) for s in seeds]
            pr = [p for p in pr if p is not None]
            row["peer_runs"] = len(pr)
            row["peer_valid"] = sum(bool(p.get("valid")) for p in pr)
            row["peer_zero_fold"] = sum(bool(p.get("valid")) and p.get("folds") == 0 for p in pr)
            pt = [p["seconds"] for p in pr if "seconds" in p and "failed" not in p]
            row["peer_median_seconds"] = statistics.median(pt) if pt else None
            pw = Counter(p.get("invalid_because") or p.get("failed")
                         or f"{p['folds']} folded triangles" for p in pr
                         if not (p.get("valid") and p.get("folds") == 0))
            row["peer_reasons"] = dict(pw)
        rows.append(row)
    return rows


def _fmt_s(v):
    return "-" if v is None else (f"{v:.1f}" if v < 100 else f"{v:.0f}")


def markdown(rows, label, argv, elapsed, peers, code, when):
    res = [r for r in rows if r["resolvable"]]
    ok = [r for r in res if r["zero_fold"] == r["n_seeds"]]
    clouds = sum(r["n_seeds"] for r in rows)
    lines = [f"## Robustness grid: {label}", "",
             f"`python benchmarks/robustness.py {' '.join(argv)}` -- code {code}, "
             f"{when}, {elapsed / 60:.0f} min. "
             "Default settings (`mesh_torus(points)`). *valid*: closed, manifold, oriented, "
             "connected genus-1 mesh using every input point; *0-fold*: valid and no triangle "
             "folded against the true angles; *m*: points around the thinner loop (smallest "
             "over the seeds; resolvable when m >= 9, see docs/benchmarks.md); times are "
             "medians of the `mesh_torus` call on a shared 2-core machine.", "",
             f"**Resolvable cells meshed valid and fold-free on every seed: {len(ok)} / "
             f"{len(res)}**; clouds valid: {sum(r['valid'] for r in rows)} / {clouds}, "
             f"valid and fold-free: {sum(r['zero_fold'] for r in rows)} / {clouds}"
             + (f"; gudhi valid: {sum(r.get('peer_valid', 0) for r in rows)} / "
                f"{sum(r.get('peer_runs', 0) for r in rows)} clouds" if peers else "") + ".", ""]
    head = "| cell | m | valid | 0-fold | median s | refusals / failures |"
    sep = "|---|---:|---:|---:|---:|---|"
    if peers:
        head += " gudhi valid | gudhi 0-fold | gudhi s | gudhi failures |"
        sep += "---:|---:|---:|---|"
    lines += [head, sep]
    for r in rows:
        m = ("-" if r["m"] is None else f"{r['m']:.1f}") + ("" if r["resolvable"] else " (u)")
        why = "; ".join(f"{n}x {k}" for k, n in r["reasons"].items()) or ""
        line = (f"| {r['cell']} | {m} | {r['valid']}/{r['n_seeds']} | "
                f"{r['zero_fold']}/{r['n_seeds']} | {_fmt_s(r['median_seconds'])} | "
                f"{why.replace('|', '/')} |")
        if peers:
            pw = "; ".join(f"{n}x {k}" for k, n in r.get("peer_reasons", {}).items())
            line += (f" {r.get('peer_valid', 0)}/{r.get('peer_runs', 0)} | "
                     f"{r.get('peer_zero_fold', 0)}/{r.get('peer_runs', 0)} | "
                     f"{_fmt_s(r.get('peer_median_seconds'))} | {pw.replace('|', '/')} |")
        lines.append(line)
    lines += ["", "(u): unresolvable cell (m < 9, or flagged by its generator): an honest "
              "refusal is the expected outcome."]
    flagged = [r for r in rows if r.get("unresolvable_because")]
    for r in flagged:
        lines.append(f"- {r['cell']}: {'; '.join(r['unresolvable_because'])}")
    return "\n".join(lines) + "\n"


def comparison(cache, before, after):
    """Markdown table: per cell of both runs, valid / 0-fold counts and median times."""
    runs = []
    for label in (before, after):
        path = Path(cache) / f"results-{label}.json"
        if not path.exists():
            return f"(no results for '{label}' in {cache} to compare)\n"
        runs.append({r["cell"]: r for r in json.loads(path.read_text())["rows"]})
    a, b = runs
    lines = [f"Before ({before}) / after ({after}), cells of both runs:", "",
             "| cell | m | valid | 0-fold | median s | time ratio |", "|---|---:|---:|---:|---:|---:|"]
    for name, rb in b.items():
        ra = a.get(name)
        if ra is None:
            continue
        ta, tb = ra["median_seconds"], rb["median_seconds"]
        ratio = f"{tb / ta:.2f}" if ta and tb else "-"
        m = "-" if rb["m"] is None else f"{rb['m']:.1f}" + ("" if rb["resolvable"] else " (u)")
        lines.append(f"| {name} | {m} | {ra['valid']}/{ra['n_seeds']} -> {rb['valid']}/"
                     f"{rb['n_seeds']} | {ra['zero_fold']}/{ra['n_seeds']} -> {rb['zero_fold']}/"
                     f"{rb['n_seeds']} | {_fmt_s(ta)} -> {_fmt_s(tb)} | {ratio} |")
    return "\n".join(lines) + "\n"


def write_section(text, label, path=RESULTS):
    """Replace (or append) this label's section of RESULTS.md, leaving the rest untouched."""
    start, end = f"<!-- robustness:{label} start -->", f"<!-- robustness:{label} end -->"
    block = f"{start}\n{text}{end}\n"
    old = path.read_text() if path.exists() else ""
    if start in old and end in old:
        a, b = old.index(start), old.index(end) + len(end)
        new = old[:a] + block.rstrip("\n") + old[b:]
    else:
        new = old.rstrip("\n") + "\n\n" + block
    tmp = path.with_name(f".tmp-{path.name}")
    tmp.write_text(new)
    os.replace(tmp, path)


def parse_args(argv):
    """The driver's command line (everything but ``--worker``)."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    lv = ap.add_mutually_exclusive_group()
    lv.add_argument("--quick", action="store_const", dest="level", const="quick",
                    help="a few-minute subset (default)")
    lv.add_argument("--full", action="store_const", dest="level", const="full",
                    help="the whole grid")
    lv.add_argument("--offgrid", action="store_const", dest="level", const="offgrid",
                    help="the off-grid check: parameter values and sizes the grid does not "
                         "use (run it with --first-seed beyond the grid's seeds)")
    ap.add_argument("--seeds", type=int, help="seeds per cell (default 3 full, else 2)")
    ap.add_argument("--first-seed", type=int, default=0,
                    help="seeds are first-seed, first-seed + 1, ... (default 0)")
    ap.add_argument("--jobs", type=int, default=1, help="worker processes (default 1)")
    ap.add_argument("--timeout", type=float, default=300.0,
                    help="per-cloud meshing timeout, seconds (default 300)")
    ap.add_argument("--peers", action="store_true", help="also run gudhi on the same clouds")
    ap.add_argument("--peer-seeds", type=int, default=1,
                    help="seeds per cell for gudhi (default 1: it takes ~1 min per cloud)")
    ap.add_argument("--peer-time-limit", type=float, default=PEER_TIME_LIMIT,
                    help="gudhi perturbation time limit, seconds (default 60)")
    ap.add_argument("--cells", default="", help="only cells whose name contains this text")
    ap.add_argument("--cache", default=str(ROOT / ".robustness-cache"),
                    help="folder for generated clouds and peer results (not committed)")
    ap.add_argument("--label", default="latest", help="RESULTS.md section name")
    ap.add_argument("--no-write", action="store_true", help="print the table only")
    ap.add_argument("--rerender", action="store_true",
                    help="rebuild the table of --label from its saved results (and the peer "
                         "cache) without running anything")
    ap.add_argument("--compare", metavar="LABEL",
                    help="add a before/after table against the results of an earlier --label")
    return ap.parse_args(argv)


def run_seeds(args):
    """The seeds of a run: ``--seeds`` of them (default 3 for the full grid, else 2) from
    ``--first-seed`` on."""
    count = args.seeds or (3 if args.level == "full" else 2)
    return list(range(args.first_seed, args.first_seed + count))


def main(argv=None):
    argv = sys.argv[1:] if argv is None else argv
    if argv[:1] == ["--worker"]:
        return worker_main(argv[1:])
    args = parse_args(argv)
    level = args.level or "quick"
    sys.path.insert(0, str(ROOT))
    from torus_core.datasets.robustness import robustness_grid

    cells = [c for c in robustness_grid(level) if args.cells in c.name]
    seeds = run_seeds(args)
    cache = Path(args.cache)
    t0 = time.perf_counter()
    if args.rerender:
        saved = json.loads((cache / f"results-{args.label}.json").read_text())
        return render(args, cache, saved["argv"], saved["elapsed"],
                      {(c, s): v for c, s, v in saved["clouds"]},
                      {(c, s): v for c, s, v in saved["meshes"]}, saved.get("code"),
                      saved.get("when"))

    need = sorted({(c.p["system"], c.p["a"]) for c in cells if "system" in c.p})
    circles = run_all([(k, ["circle", cache, *k], 1800) for k in need
                       if not _circle_path(cache, *k).exists()], args.jobs, "circle")
    for k, r in circles.items():
        if "failed" in r:
            print(f"circle {k}: {r['failed']}", file=sys.stderr)
    clouds = {}
    todo = []
    for c in cells:
        for s in seeds:
            path = cloud_path(cache, c.name, s)
            if path.exists():
                clouds[(c.name, s)] = load_cloud(cache, c.name, s)[3]
            else:
                todo.append(((c.name, s), ["cloud", cache, c.name, s], 1800))
    clouds.update(run_all(todo, args.jobs, "cloud"))
    have = [(c.name, s) for c in cells for s in seeds if "failed" not in clouds[(c.name, s)]]
    meshes = run_all([(k, ["mesh", cache, *k], args.timeout) for k in have], args.jobs, "mesh")
    for k in set(clouds) - set(have):
        meshes[k] = {"failed": f"cloud not generated: {clouds[k]['failed']}"}
    elapsed = time.perf_counter() - t0
    return render(args, cache, argv, elapsed, clouds, meshes, code_version(),
                  time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()))


def _peer_path(cache, key, time_limit):
    return Path(cache) / "peers" / (cloud_path(cache, *key).stem + f"_t{time_limit:g}.json")


def render(args, cache, argv, elapsed, clouds, meshes, code, when):
    """Run (or read from the cache) the peers, summarise, save and write the table."""
    level = args.level or "quick"
    names = {k[0] for k in meshes}
    cells = [c for c in all_cells().values() if c.name in names]
    seeds = sorted({k[1] for k in meshes})
    peers = None
    if args.peers:
        peers, todo = {}, []
        for c in cells:
            for s in seeds[:args.peer_seeds]:
                key = (c.name, s)
                path = _peer_path(cache, key, args.peer_time_limit)
                if path.exists():
                    peers[key] = json.loads(path.read_text())
                elif "failed" not in clouds.get(key, {"failed": "no cloud"}) \
                        and not args.rerender:
                    todo.append((key, ["peer", cache, c.name, s, args.peer_time_limit],
                                 args.peer_time_limit * 3 + 120))
        fresh = run_all(todo, args.jobs, "gudhi")
        for key, r in fresh.items():
            path = _peer_path(cache, key, args.peer_time_limit)
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_text(json.dumps(r))
        peers.update(fresh)
    rows = summarise(cells, seeds, clouds, meshes, peers)
    raw = {"argv": argv, "code": code, "elapsed": elapsed, "level": level, "when": when,
           "rows": rows,
           "meshes": [[k[0], k[1], v] for k, v in meshes.items()],
           "clouds": [[k[0], k[1], v] for k, v in clouds.items()]}
    cache.mkdir(parents=True, exist_ok=True)
    (cache / f"results-{args.label}.json").write_text(json.dumps(raw, indent=1, default=str))
    text = markdown(rows, args.label, argv, elapsed, peers is not None, code, when)
    if args.compare:
        text += "\n" + comparison(cache, args.compare, args.label)
    print(text)
    if not args.no_write:
        write_section(text, args.label)
        print(f"wrote section '{args.label}' of {RESULTS.relative_to(ROOT)}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
