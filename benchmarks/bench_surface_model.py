"""Acceptance numbers and timings of the surface model (torus_core.surface_model, frequencies).

    PYTHONPATH=. python benchmarks/bench_surface_model.py [--quick] [--sizes 3000,10000]
        [--systems earth-moon,saturn-enceladus] [--timing 10000,100000]

For each CR3BP torus (generator: Earth-Moon L2 southern halo z0 = 0.067, amplitude 0.25 of the
orbit size, 25 nodes; Saturn-Enceladus: the demo torus), trajectory sampling, N points, it meshes
the cloud and fits the models twice: with the time column (phase model) and without it (a plain
x..vz CSV: the orthogonal-distance Fourier fit in the mesh's (u, v)). It prints for each: the
median relative Jacobi deviation of 1000 random (u, v) samples, smooth vs linear; the distance of
the smooth samples to the true torus (the invariant circle flowed,
torus_core.datasets.torus_truth) over the torus size; the fit time; and with the time column the
rotation number and omega_1 against the generator's GMOS values and the phase test: the state at
random phases theta flowed for s vs the state at theta + omega s (s = T/4, T/2, T).
--timing: fit and evaluation time of both models at 10^4 and 10^5 points; meshing 10^5 points is
not what is timed, so the points' generator angles stand in for a mesh's (u, v) (for the (u, v)
model smoothly distorted by 0.03 turn and jittered by 1e-3 turn, like harmonic (u, v)).
"""
from __future__ import annotations

import argparse
import dataclasses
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


def _states_scores(mesh, circle, truth, seed):
    from torus_core.datasets.cr3bp import jacobi

    c0 = float(np.mean(circle.jacobi))
    q = np.random.default_rng(seed).random((1000, 2))
    smooth, linear = mesh.evaluate(q), mesh.evaluate(q, model="linear")
    jd = {k: float(np.median(np.abs(jacobi(x, circle.mu) - c0) / abs(c0)))
          for k, x in (("smooth", smooth), ("linear", linear))}
    dist = truth.distance(smooth, truth.nearest_grid_angles(smooth)) / truth.size
    return {"jacobi_smooth": jd["smooth"], "jacobi_linear": jd["linear"],
            "ratio": jd["linear"] / jd["smooth"], "dist_median": float(np.median(dist)),
            "dist_max": float(np.max(dist))}


def acceptance(circle, truth, n, seed=0, n_phase=40):
    import torus_core as tc
    from torus_core.datasets import qp_torus
    from torus_core.datasets.cr3bp import propagate
    from torus_core.mesh_model import fit_models

    s = qp_torus.sample_torus(circle, n, sampling="trajectory")
    mesh = tc.mesh_torus(s.points, columns=s.columns)
    plain = dataclasses.replace(mesh, diagnostics=dict(mesh.diagnostics))  # no time column
    t0 = time.perf_counter()
    fit_models(plain)
    uv_fit_s = time.perf_counter() - t0
    mesh.data, mesh.time_column = {"t": s.time[mesh.input_index]}, "t"
    t0 = time.perf_counter()
    fit_models(mesh)
    fit_s = time.perf_counter() - t0
    f = mesh.models["phase"].frequencies
    th = 2 * np.pi * np.random.default_rng(seed + 1).random((n_phase, 2))
    x0 = mesh.evaluate(th, phases=True)
    phase_err = {}
    for frac in (0.25, 0.5, 1.0):
        sft = frac * f.period
        flowed = propagate(x0, [sft], circle.mu)[:, 0]
        moved = mesh.evaluate(th + f.omega * sft, phases=True)
        phase_err[frac] = float(np.max(np.linalg.norm(flowed - moved, axis=1)) / truth.size)
    return {"n": len(s.points), "time": dict(_states_scores(mesh, circle, truth, seed),
                                             fit_s=fit_s,
                                             degrees=mesh.models["phase"].surface.degrees),
            "uv": dict(_states_scores(plain, circle, truth, seed), fit_s=uv_fit_s,
                       degrees=plain.models["smooth"].degrees),
            "rho_err": abs(f.rotation_number - circle.rho / (2 * np.pi)),
            "omega1_err": abs(f.omega[0] - 2 * np.pi / circle.period),
            "periods": f.diagnostics["time_span_periods"], "phase_err": phase_err}


def timing(circle, n):
    from torus_core.datasets import qp_torus
    from torus_core.frequencies import fit_phase_model
    from torus_core.surface_model import fit_fourier_surface

    s = qp_torus.sample_torus(circle, n, sampling="trajectory", thin=False)
    uv = s.angles / (2 * np.pi)
    q = np.random.default_rng(0).random((n, 2))
    t0 = time.perf_counter()
    pm = fit_phase_model(s.points, uv, s.time, s.columns)
    fit = time.perf_counter() - t0
    t0 = time.perf_counter()
    pm.evaluate_uv(q)
    ev = time.perf_counter() - t0
    rng = np.random.default_rng(1)
    noisy = uv + 0.03 * np.sin(2 * np.pi * uv[:, ::-1]) + rng.normal(0, 1e-3, uv.shape)
    t0 = time.perf_counter()
    surface, _ = fit_fourier_surface(s.points, noisy, s.columns)
    uv_fit = time.perf_counter() - t0
    t0 = time.perf_counter()
    surface.evaluate(q)
    uv_ev = time.perf_counter() - t0
    return {"n": len(s.points), "phase_fit": fit, "phase_eval": ev,
            "phase_degrees": pm.surface.degrees, "uv_fit": uv_fit, "uv_eval": uv_ev,
            "uv_degrees": surface.degrees,
            "uv_residual": surface.diagnostics["residual_rms_relative"]}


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
            for kind, label in (("time", "time column   "), ("uv", "no time column")):
                m = r[kind]
                print(f"N={r['n']:6d} {label} fit {m['fit_s']:5.1f} s degrees {m['degrees']} | "
                      f"Jacobi median smooth {m['jacobi_smooth']:.2e} linear "
                      f"{m['jacobi_linear']:.2e} (x{m['ratio']:.0f}) | distance/size median "
                      f"{m['dist_median']:.1e} max {m['dist_max']:.1e}", flush=True)
            print(f"N={r['n']:6d} rho err {r['rho_err']:.1e} omega1 err {r['omega1_err']:.1e} "
                  f"({r['periods']:.0f} periods) | phases flowed "
                  + " ".join(f"{k}T:{v:.1e}" for k, v in r["phase_err"].items()), flush=True)
        if not a.quick:
            for n in [int(x) for x in a.timing.split(",") if x]:
                t = timing(circle, n)
                print(f"timing N={t['n']}: phase model fit {t['phase_fit']:.1f} s (degrees "
                      f"{t['phase_degrees']}), evaluation of {t['n']} states "
                      f"{t['phase_eval']:.2f} s | (u, v) model fit {t['uv_fit']:.1f} s "
                      f"(degrees {t['uv_degrees']}, residual {t['uv_residual']:.1e}), "
                      f"evaluation {t['uv_eval']:.2f} s", flush=True)


if __name__ == "__main__":
    main()
