"""Start-up time of the command line: ``torus-mesh --version`` and ``torus-mesh mesh --help``.

Each run is a fresh interpreter; prints the median of --repeat runs and exits 1 when
``--version`` takes longer than --limit seconds (default 0.4, issue 17). Commands import numpy,
scipy and the stages only when they run, so neither needs them.

    python benchmarks/bench_startup.py --repeat 9
"""
from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import time


def seconds(args, repeat):
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        subprocess.run([sys.executable, "-m", "torus_core.cli", *args], check=True,
                       stdout=subprocess.DEVNULL)
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=7, help="runs per command (median)")
    ap.add_argument("--limit", type=float, default=0.4, help="seconds allowed for --version")
    args = ap.parse_args()
    bare = statistics.median([_python_only() for _ in range(args.repeat)])
    version = seconds(["--version"], args.repeat)
    help_ = seconds(["mesh", "--help"], args.repeat)
    print(f"python -c pass          {bare:.3f} s (the interpreter alone)")
    print(f"torus-mesh --version    {version:.3f} s")
    print(f"torus-mesh mesh --help  {help_:.3f} s (fills in the default k: imports the stages)")
    if version > args.limit:
        print(f"FAIL: --version took {version:.3f} s > {args.limit} s")
        return 1
    return 0


def _python_only():
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-c", "pass"], check=True)
    return time.perf_counter() - t0


if __name__ == "__main__":
    sys.exit(main())
