"""Benchmarks and accuracy figures of torus_core.datasets (larger runs than the unit tests).

    python benchmarks/bench_datasets.py            # everything (~3-5 min on 2 cores)
    python benchmarks/bench_datasets.py --quick    # skip the from-scratch GMOS solves
    python benchmarks/bench_datasets.py --json out.json

Reports: libration points vs published values, Howell's (1984) halo, closure errors and
stability of halo orbits, GMOS solve times and invariance errors, Jacobi drift of generated
trajectories, sampling and meshing times for Saturn-Enceladus, Earth-Moon and standard-map tori
(both sampling modes, 3000-4000 points), and the README's main command end to end
(`torus-mesh demo`: generate, mesh, write PLY + JSON report; target < 120 s).
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time

import numpy as np

import torus_core
from torus_core.datasets import (cr3bp, default, periodic, qp_torus, standard_map)

RESULTS = {}


def record(section, **values):
    RESULTS.setdefault(section, []).append(values)
    print(f"  {section}: " + ", ".join(f"{k}={_fmt(v)}" for k, v in values.items()), flush=True)


def _fmt(v):
    if isinstance(v, float):
        return f"{v:.3g}" if abs(v) >= 1e-3 or v == 0 else f"{v:.2e}"
    return str(v)


def timed(fn, *a, **k):
    t0 = time.perf_counter()
    out = fn(*a, **k)
    return out, time.perf_counter() - t0


def bench_accuracy():
    print("accuracy")
    lp = cr3bp.libration_points(0.012150584269940356)
    record("earth-moon L1/L2 vs MBD.jl/TPAT (mu=0.012150584269940356)",
           dL1=float(lp[0, 0] - 0.8369151323643023), dL2=float(lp[1, 0] - 1.1556821602923404))
    lpj = cr3bp.libration_points(1.215058560962404e-2)
    record("earth-moon L1/L2 vs JPL catalogue (8 decimals)",
           L1=round(float(lpj[0, 0]), 8), L2=round(float(lpj[1, 0]), 8))
    orb, dt = timed(periodic.correct_symmetric, [0.7240, 0, 0.04, 0, 0.1975, 0], 0.04,
                    fixed="z", t_guess=1.3)
    record("Howell 1984 halo (mu=0.04, z0=0.04)", x0=float(orb.state0[0]),
           vy0=float(orb.state0[4]), half_period=float(orb.period / 2),
           d_half_period=float(orb.period / 2 - 1.300177), jacobi=float(orb.jacobi),
           closure=orb.closure_error, seconds=dt)
    for name, point, zf in (("saturn-enceladus", 2, 0.75), ("earth-moon", 2, 0.4),
                            ("earth-moon", 1, 0.3), ("jupiter-europa", 2, 0.5)):
        s = cr3bp.SYSTEMS[name]
        g = periodic.libration_distance(s.mu, point)
        o, dt = timed(periodic.halo_orbit, s, point, zf * g, "S")
        periodic.monodromy(o)
        st = periodic.stability(o)
        pts = o.sample(1000)
        c = cr3bp.jacobi(pts, s.mu)
        record(f"{name} L{point} southern halo z0={zf} gamma", seconds=dt,
               period_days=float(o.period * s.time_s / 86400), closure=o.closure_error,
               stability_index=float(st["stability_index"]),
               center_angle=st["center_angle"],
               jacobi_drift=float(np.max(np.abs(c - c[0]) / abs(c[0]))))


def bench_gmos():
    print("GMOS invariant circles (from scratch)")
    c, dt = timed(default.compute_default_circle)
    record("saturn-enceladus default spec (25 nodes)", seconds=dt, rho=c.rho,
           invariance_error=c.invariance_error, amplitude_km=c.amplitude * c.system.length_km,
           steps=c.info["continuation_steps"])
    s = cr3bp.SYSTEMS["earth-moon"]
    o = periodic.halo_orbit(s, 2, 0.4 * periodic.libration_distance(s.mu, 2), "S")
    periodic.monodromy(o)
    size = qp_torus.orbit_size(o)
    em, dt = timed(qp_torus.invariant_circle, o, 0.25 * size, n_nodes=25)
    record("earth-moon L2S z0=0.4 gamma, A=0.25 size (25 nodes)", seconds=dt, rho=em.rho,
           invariance_error=em.invariance_error, amplitude_km=em.amplitude * s.length_km,
           steps=em.info["continuation_steps"])
    return em


def _mesh(points, label, **meta):
    t0 = time.perf_counter()
    try:
        mesh = torus_core.mesh_torus(points)
        rep = torus_core.validate(mesh.vertices, mesh.faces)
        ok, genus = rep.is_torus, rep.genus
    except torus_core.TorusMeshError as e:
        ok, genus = f"{type(e).__name__}: {e}"[:80], None
    record(label, n=len(points), mesh_seconds=time.perf_counter() - t0, is_torus=ok,
           genus=genus, **meta)


def bench_meshing(em_circle):
    print("sampling + meshing")
    se = default.default_circle()
    for n in (3000, 4000):
        for mode in ("trajectory", "stroboscopic"):
            smp, dt = timed(qp_torus.sample_torus, se, n, sampling=mode)
            _mesh(smp.points, f"saturn-enceladus {mode}", gen_seconds=dt,
                  jacobi_drift=smp.metadata["jacobi_relative_drift_max"],
                  strands=smp.metadata["n_strands"], n_raw=smp.metadata["n_raw"])
    if em_circle is not None:
        for mode in ("trajectory", "stroboscopic"):
            smp, dt = timed(qp_torus.sample_torus, em_circle, 3000, sampling=mode)
            _mesh(smp.points, f"earth-moon {mode}", gen_seconds=dt,
                  jacobi_drift=smp.metadata["jacobi_relative_drift_max"])
    for amps in standard_map.REGULAR_AMPLITUDES:
        (pts, _, info), dt = timed(standard_map.standard_map_torus, 3000, amplitudes=amps)
        _mesh(pts, f"standard map {amps}", gen_seconds=dt,
              drift=info["classification"]["frequency_drift"])


def bench_demo():
    print("README main command: torus-mesh demo")
    with tempfile.TemporaryDirectory() as d:
        t0 = time.perf_counter()
        proc = subprocess.run([sys.executable, "-m", "torus_core.cli", "demo", "--out", d],
                              capture_output=True, text=True, env=dict(os.environ))
        dt = time.perf_counter() - t0
        files = sorted(os.listdir(d))
    record("torus-mesh demo", seconds=dt, exit=proc.returncode, files=",".join(files),
           under_two_minutes=dt < 120)
    if proc.returncode:
        print(proc.stderr[-2000:])


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="skip the from-scratch GMOS solves")
    ap.add_argument("--json", help="write the results as JSON here")
    args = ap.parse_args(argv)
    bench_accuracy()
    em = None if args.quick else bench_gmos()
    bench_meshing(em)
    bench_demo()
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(RESULTS, fh, indent=1, default=str)
    return 0


if __name__ == "__main__":
    sys.exit(main())
