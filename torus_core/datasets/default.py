"""The built-in demo cloud: a quasi-periodic torus around a southern L2 halo orbit of the
Saturn-Enceladus CR3BP (6D states), the kind of data the paper meshes.

How it is made (all of it by this package, nothing downloaded):

1. Saturn-Enceladus mass parameter from JPL GM values (see ``cr3bp.SYSTEMS``).
2. Southern L2 halo orbit with z0 = DEFAULT_SPEC["halo_z0_gamma"] * gamma (gamma = distance of
   L2 from Enceladus), by Richardson's guess + differential correction (``periodic.halo_orbit``).
3. Invariant circle of the once-per-period stroboscopic map by GMOS (``qp_torus``): 25 nodes,
   T held at the halo period, rotation number solved for, continued in amplitude from the
   centre eigenvector to an RMS circle radius of DEFAULT_SPEC["amplitude_fraction"] times the
   halo's RMS size.
4. Points at uniform time steps along one quasi-periodic trajectory made of one-period arcs
   restarted on the invariant circle (``qp_torus.sample_torus``), DOP853 at 1e-12.

Steps 1-3 take ~10-20 s, so the solved circle ships as a small seed, ``enceladus_seed.py``,
written by ``python -m torus_core.datasets.make_seed``; :func:`default_cloud` checks
the seed's invariance (one integration of its nodes) and only integrates the arcs (~2 s). If the
seed is missing or was made for another mass parameter, the circle is recomputed.
"""
from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from .cr3bp import SYSTEMS
from .periodic import halo_orbit, libration_distance, monodromy
from .qp_torus import (InvariantCircle, invariance_error, invariant_circle, orbit_size,
                       sample_torus)

__all__ = ["DEFAULT_SPEC", "DEFAULT_N_POINTS", "default_circle", "default_cloud", "default_sample",
           "write_seed", "SEED_PATH"]

#: What the demo torus is (changing it requires regenerating the seed).
DEFAULT_SPEC = {
    "system": "saturn-enceladus",
    "libration_point": 2,
    "branch": "S",
    "halo_z0_gamma": -0.75,
    "amplitude_fraction": 0.3,
    "n_nodes": 25,
    "hold": "jacobi",
}

#: Points in the demo cloud: enough strands for the kNN graph to see a surface, few enough for
#: the pipeline to mesh it well inside the two-minute budget.
DEFAULT_N_POINTS = 3000

#: Where the shipped seed module lives (rewritten by ``python -m torus_core.datasets.make_seed``).
SEED_PATH = Path(__file__).with_name("enceladus_seed.py")


def compute_default_circle(progress=None) -> InvariantCircle:
    """Solve the demo torus's invariant circle from scratch (steps 1-3 of the module docstring)."""
    spec = DEFAULT_SPEC
    system = SYSTEMS[spec["system"]]
    g = libration_distance(system.mu, spec["libration_point"])
    orbit = halo_orbit(system, spec["libration_point"], abs(spec["halo_z0_gamma"]) * g,
                       spec["branch"])
    monodromy(orbit)
    amp = spec["amplitude_fraction"] * orbit_size(orbit)
    return invariant_circle(orbit, amp, n_nodes=spec["n_nodes"], hold=spec["hold"],
                            progress=progress)


def write_seed(path=SEED_PATH) -> InvariantCircle:
    """Compute the demo circle and write it as a Python module of numbers (the shipped seed)."""
    t0 = time.perf_counter()
    circle = compute_default_circle()
    elapsed = time.perf_counter() - t0
    circle.info["solve_seconds"] = elapsed
    orbit = circle.orbit
    lines = [
        '"""Invariant circle of the built-in Saturn-Enceladus torus (generated file, do not edit).',
        "",
        "Written by `python -m torus_core.datasets.make_seed` from DEFAULT_SPEC in",
        "torus_core/datasets/default.py: southern L2 halo by differential correction, then the",
        "GMOS invariant circle of its once-per-period stroboscopic map, continued in amplitude.",
        '"""',
        f"SPEC = {DEFAULT_SPEC!r}",
        f"MU = {float(circle.mu)!r}",
        f"PERIOD = {float(circle.period)!r}",
        f"RHO = {float(circle.rho)!r}",
        f"ORBIT_STATE0 = {[float(v) for v in orbit.state0]!r}",
        f"ORBIT_PERIOD = {float(orbit.period)!r}",
        f"ORBIT_JACOBI = {float(orbit.jacobi)!r}",
        f"ORBIT_STABILITY_INDEX = {float(orbit.stability_index)!r}",
        f"ORBIT_CLOSURE_ERROR = {float(orbit.closure_error)!r}",
        f"NODE_RESIDUAL = {float(circle.residual)!r}",
        f"INVARIANCE_ERROR = {float(circle.invariance_error)!r}",
        f"SOLVE_SECONDS = {elapsed:.1f}",
        "NODES = [",
    ]
    lines += [f"    {[float(v) for v in row]!r}," for row in circle.nodes]
    lines += ["]", ""]
    Path(path).write_text("\n".join(lines))
    return circle


def _circle_from_seed():
    try:
        from . import enceladus_seed as seed
    except ImportError:
        return None
    if seed.SPEC != DEFAULT_SPEC or seed.MU != SYSTEMS[DEFAULT_SPEC["system"]].mu:
        return None
    from .periodic import PeriodicOrbit

    system = SYSTEMS[DEFAULT_SPEC["system"]]
    orbit = PeriodicOrbit(state0=np.array(seed.ORBIT_STATE0), period=seed.ORBIT_PERIOD,
                          system=system, family="halo",
                          libration_point=DEFAULT_SPEC["libration_point"],
                          branch=DEFAULT_SPEC["branch"], jacobi=seed.ORBIT_JACOBI,
                          closure_error=getattr(seed, "ORBIT_CLOSURE_ERROR", float("nan")),
                          info={"stability_index": seed.ORBIT_STABILITY_INDEX})
    circle = InvariantCircle(np.array(seed.NODES), seed.RHO, seed.PERIOD, system, orbit,
                             residual=seed.NODE_RESIDUAL,
                             info={"source": "shipped seed torus_core/datasets/enceladus_seed.py",
                                   "solve_seconds": seed.SOLVE_SECONDS,
                                   "orbit_stability_index": seed.ORBIT_STABILITY_INDEX})
    return circle


def default_circle(recompute=False) -> InvariantCircle:
    """The demo torus's invariant circle: from the shipped seed (its invariance error between the
    nodes re-measured here), or solved from scratch when ``recompute`` or the seed is stale."""
    circle = None if recompute else _circle_from_seed()
    if circle is None:
        circle = compute_default_circle()
        circle.info["source"] = "solved at run time (GMOS)"
    else:
        circle.invariance_error = invariance_error(circle)
    return circle


def default_sample(n_points=DEFAULT_N_POINTS, *, sampling="trajectory", units="nondimensional",
                   recompute=False):
    """The demo torus as a :class:`~torus_core.datasets.qp_torus.TorusSample` (points plus the
    per-sample Jacobi constant, time, strand and torus angles)."""
    t0 = time.perf_counter()
    circle = default_circle(recompute=recompute)
    sample = sample_torus(circle, n_points, sampling=sampling, units=units)
    meta = sample.metadata
    meta["name"] = "Saturn-Enceladus southern L2 halo quasi-periodic torus"
    meta["spec"] = dict(DEFAULT_SPEC)
    meta["circle_source"] = circle.info.get("source")
    meta["generation_seconds"] = time.perf_counter() - t0
    return sample


def default_cloud(n_points=DEFAULT_N_POINTS, *, sampling="trajectory", units="nondimensional",
                  recompute=False):
    """The built-in Saturn-Enceladus southern-halo quasi-periodic torus, sampled in 6D.

    Returns
    -------
    points : (about n_points, 6) float64, columns x, y, z, vx, vy, vz (nondimensional rotating
        frame unless units="km"); the count can differ from n_points by a few per cent (whole
        arcs / circles are kept)
    columns : list of 6 str
    metadata : dict (JSON-ready): system, periodic orbit, torus (rotation number, invariance
        error, ...), sampling rule, Jacobi drift, Jacobi range and time span of the samples.
        The per-sample arrays are in :func:`default_sample`.
    """
    sample = default_sample(n_points, sampling=sampling, units=units, recompute=recompute)
    meta = dict(sample.metadata)
    meta["jacobi_range"] = [float(sample.jacobi.min()), float(sample.jacobi.max())]
    meta["time_span"] = [float(sample.time.min()), float(sample.time.max())]
    return sample.points, list(sample.columns), meta
