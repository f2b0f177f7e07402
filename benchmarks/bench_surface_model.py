"""Acceptance numbers and timings of the surface model (torus_core.surface_model, frequencies).

    PYTHONPATH=. python benchmarks/bench_surface_model.py [--quick] [--sizes 3000,10000]
        [--systems earth-moon,saturn-enceladus] [--timing 10000,100000]

For each CR3BP torus (generator: Earth-Moon L2 southern halo z0 = 0.067, amplitude 0.25 of the
orbit size, 25 nodes; Saturn-Enceladus: the demo torus), trajectory sampling, N points, it meshes
the cloud, fits the models and prints: the median relative Jacobi deviation of 1000 random
(u, v) samples, smooth vs linear; the distance of the smooth samples to the true torus (the
invariant circle flowed, torus_core.datasets.torus_truth) over the torus size; the rotation
number and omega_1 against the generator's GMOS values; and the phase test: the state at
random phases theta flowed for s vs the state at theta + omega s (s = T/4, T/2, T).
--timing: fit and evaluation time of the phase model at 10^4 and 10^5 points (the points'
generator angles stand in for a mesh's (u, v): meshing 10^5 points is not what is timed).
"""
from __future__ import annotations

import argparse
import time

import numpy as np


def make_circle(system):
    from torus_core.datasets import default, periodic, qp_torus
    from torus_core.datasets.cr3bp import SYSTEMS

    if system == "saturn-enceladus":
        return default.default_circle()
    sysm = SYSTEMS["earth-moon"]
    orbit = periodic.halo_orbit(sysm, 2, 0.067, "S")
    periodic.monodromy(orbit)
    return qp_torus.invariant_circle(orbit, 0.25 * qp_torus.orbit_size(orbit), n_nodes=25)


def acceptance(circle, truth, n, seed=0, n_phase=40):
    import torus_core as tc
    from torus_core.datasets import qp_torus
    from torus_core.datasets.cr3bp import jacobi, propagate
    from torus_core.mesh_model import fit_models

    s = qp_torus.sample_torus(circle, n, sampling="trajectory")
    mesh = tc.mesh_torus(s.points, columns=s.columns)
    mesh.data, mesh.time_column = {"t": s.time[mesh.input_index]}, "t"
    t0 = time.perf_counter()
    fit_models(mesh)
    fit_s = time.perf_counter() - t0
    c0 = float(np.mean(circle.jacobi))
    q = np.random.default_rng(seed).random((1000, 2))
    smooth, linear = mesh.evaluate(q), mesh.evaluate(q, model="linear")
    jd = {k: float(np.median(np.abs(jacobi(x, circle.mu) - c0) / abs(c0)))
          for k, x in (("smooth", smooth), ("linear", linear))}
    dist = truth.distance(smooth, truth.nearest_grid_angles(smooth)) / truth.size
    f = mesh.models["phase"].frequencies
    th = 2 * np.pi * np.random.default_rng(seed + 1).random((n_phase, 2))
    x0 = mesh.evaluate(th, phases=True)
    phase_err = {}
    for frac in (0.25, 0.5, 1.0):
        sft = frac * f.period
        flowed = propagate(x0, [sft], circle.mu)[:, 0]
        moved = mesh.evaluate(th + f.omega * sft, phases=True)
        phase_err[frac] = float(np.max(np.linalg.norm(flowed - moved, axis=1)) / truth.size)
    return {"n": len(s.points), "fit_s": fit_s, "jacobi_smooth": jd["smooth"],
            "jacobi_linear": jd["linear"], "ratio": jd["linear"] / jd["smooth"],
            "dist_median": float(np.median(dist)), "dist_max": float(np.max(dist)),
            "rho_err": abs(f.rotation_number - circle.rho / (2 * np.pi)),
            "omega1_err": abs(f.omega[0] - 2 * np.pi / circle.period),
            "periods": f.diagnostics["time_span_periods"], "phase_err": phase_err,
            "degrees": mesh.models["phase"].surface.degrees}


def timing(circle, n):
    from torus_core.datasets import qp_torus
    from torus_core.frequencies import fit_phase_model

    s = qp_torus.sample_torus(circle, n, sampling="trajectory", thin=False)
    uv = s.angles / (2 * np.pi)
    t0 = time.perf_counter()
    pm = fit_phase_model(s.points, uv, s.time, s.columns)
    fit = time.perf_counter() - t0
    q = np.random.default_rng(0).random((n, 2))
    t0 = time.perf_counter()
    pm.evaluate_uv(q)
    ev = time.perf_counter() - t0
    return len(s.points), fit, ev, pm.surface.degrees


def main(argv=None):
    from torus_core.datasets.torus_truth import true_torus

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", default="3000,10000")
    ap.add_argument("--systems", default="earth-moon,saturn-enceladus")
    ap.add_argument("--timing", default="10000,100000")
    ap.add_argument("--quick", action="store_true", help="3000 points, no timing")
    a = ap.parse_args(argv)
    sizes = [3000] if a.quick else [int(x) for x in a.sizes.split(",") if x]
    for system in a.systems.split(","):
        circle = make_circle(system)
        truth = true_torus(circle)
        print(f"== {system}: T = {circle.period:.12f}, rho = {circle.rho / 2 / np.pi:.12f} "
              f"turns, torus size {truth.size:.4g}", flush=True)
        for n in sizes:
            r = acceptance(circle, truth, n)
            print(f"N={r['n']:6d} fit {r['fit_s']:5.1f} s degrees {r['degrees']} | Jacobi median "
                  f"smooth {r['jacobi_smooth']:.2e} linear {r['jacobi_linear']:.2e} "
                  f"(x{r['ratio']:.0f}) | distance/size median {r['dist_median']:.1e} max "
                  f"{r['dist_max']:.1e} | rho err {r['rho_err']:.1e} omega1 err "
                  f"{r['omega1_err']:.1e} ({r['periods']:.0f} periods) | phases flowed "
                  + " ".join(f"{k}T:{v:.1e}" for k, v in r["phase_err"].items()), flush=True)
        if not a.quick:
            for n in [int(x) for x in a.timing.split(",") if x]:
                m, fit, ev, deg = timing(circle, n)
                print(f"timing N={m}: phase-model fit {fit:.1f} s (degrees {deg}), evaluation of "
                      f"{m} states {ev:.2f} s", flush=True)


if __name__ == "__main__":
    main()
