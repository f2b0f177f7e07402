"""Acceptance of issue 11: on a cloud that meshed at the first attempt before, the default run
takes at most 1.3x as long.

Times the default ``mesh_torus(points)`` of an OLD source tree against this one on the same
clouds, in one run: one long-lived worker process per version (imports and first-call costs
paid once, on a warm-up cloud), the versions interleaved cloud by cloud and repetition by
repetition so that the load of a shared machine hits both alike; medians of ``--reps``.

    git archive 77f3db3 | (mkdir -p /tmp/old && tar -x -C /tmp/old)
    nice python benchmarks/first_attempt_time.py --old /tmp/old

The clouds: three synthetic tori generated here and CR3BP / thin-torus clouds of the
robustness grid's cache (``benchmarks/robustness.py`` makes them; missing ones are skipped).
Prints a Markdown table (old s, new s, ratio, the new run's attempts and path).
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(Path(__file__).resolve().parent))

from robustness import cloud_path  # noqa: E402  (the grid's cache layout)

#: Grid cells (seed 0) that the pre-issue code (77f3db3) meshed with its defaults.
GRID_CLOUDS = ("cr3bp system=earth-moon a=0.3 sampling=stroboscopic n=2000",
               "cr3bp system=saturn-enceladus a=0.2 sampling=trajectory n=2000",
               "cr3bp system=earth-moon a=0.3 sampling=trajectory n=5000",
               "cr3bp system=earth-moon a=0.3 sampling=stroboscopic n=10000",
               "thin rho=1.0 n=10000")

WORKER = r"""
import json, sys, time
import numpy as np
from torus_core import mesh_torus
from torus_core.datasets import flat_torus

mesh_torus(flat_torus(600, dim=4, seed=9)[0])  # warm-up: imports, first-call costs
print("ready", flush=True)
for line in sys.stdin:
    with np.load(line.strip()) as z:
        p = z["points"]
    t0 = time.perf_counter()
    try:
        m = mesh_torus(p)
        out = {"seconds": time.perf_counter() - t0, "ok": True,
               "attempts": len(m.diagnostics.get("attempts", [None])),
               "cycles": m.diagnostics.get("cycles")}
    except Exception as e:  # a refusal: reported, not timed as a success
        out = {"seconds": time.perf_counter() - t0, "ok": False, "error": str(e)[:120]}
    print(json.dumps(out), flush=True)
"""


def synthetic_clouds(folder):
    """(name, path) of the generated clouds, written as .npz under ``folder``."""
    import numpy as np

    from torus_core.datasets import clifford_torus, flat_torus, standard_torus

    made = {"clifford torus R^4, 2000": clifford_torus(2000, seed=1)[0],
            "standard torus R^3, 2000": standard_torus(2000, sampling="area", seed=1)[0],
            "flat torus R^6, 3000": flat_torus(3000, dim=6, seed=1)[0]}
    folder.mkdir(parents=True, exist_ok=True)
    out = []
    for i, (name, points) in enumerate(made.items()):
        path = folder / f"synthetic{i}.npz"
        np.savez(path, points=points)
        out.append((name, path))
    return out


def start(source):
    env = dict(os.environ, PYTHONPATH=str(source))
    w = subprocess.Popen([sys.executable, "-c", WORKER], stdin=subprocess.PIPE,
                         stdout=subprocess.PIPE, text=True, env=env, cwd=str(source))
    assert w.stdout.readline().strip() == "ready"
    return w


def ask(worker, path):
    worker.stdin.write(f"{path}\n")
    worker.stdin.flush()
    return json.loads(worker.stdout.readline())


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--old", required=True, help="source tree of the old code (has torus_core/)")
    ap.add_argument("--reps", type=int, default=3)
    ap.add_argument("--cache", default=str(ROOT / ".robustness-cache"))
    ap.add_argument("--only", default="", help="only clouds whose name contains this text")
    args = ap.parse_args(argv)
    sys.path.insert(0, str(ROOT))
    cache = Path(args.cache)
    clouds = synthetic_clouds(cache / "timing")
    clouds += [(name, cloud_path(cache, name, 0)) for name in GRID_CLOUDS
               if cloud_path(cache, name, 0).exists()]
    clouds = [(name, path) for name, path in clouds if args.only in name]
    old, new = start(Path(args.old).resolve()), start(ROOT)
    times = {name: ([], []) for name, _ in clouds}
    last = {}
    for rep in range(args.reps):
        for name, path in clouds:
            for i, w in enumerate((old, new)):
                r = ask(w, path)
                times[name][i].append(r["seconds"] if r["ok"] else float("nan"))
                if i:
                    last[name] = r
            print(f"  rep {rep + 1}: {name}: old {times[name][0][-1]:.2f} s, new "
                  f"{times[name][1][-1]:.2f} s", file=sys.stderr, flush=True)
    for w in (old, new):
        w.stdin.close()
        w.wait()
    lines = ["| cloud | old s | new s | new / old | new: attempts, path |",
             "|---|---:|---:|---:|---|"]
    for name, _ in clouds:
        a, b = (statistics.median(t) for t in times[name])
        r = last[name]
        how = f"{r.get('attempts')}, {r.get('cycles')}" if r["ok"] else f"refused: {r['error']}"
        lines.append(f"| {name} | {a:.2f} | {b:.2f} | {b / a:.2f} | {how} |")
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())
