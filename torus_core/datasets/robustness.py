"""The robustness grid: realistic torus clouds a user could bring, each with its true angles.

Issue 11's acceptance grid, as data (``benchmarks/robustness.py`` runs it; tests can reuse it):

* ``cr3bp``: Earth-Moon and Saturn-Enceladus southern L2 quasi-halo tori (halo z0 = 0.75 gamma),
  circle RMS radius 0.02 ... 0.3 of the halo's RMS size, trajectory or stroboscopic sampling,
  2,000 / 5,000 / 10,000 points. Seeds move the sampling phase theta0.
* ``noise``: a standard torus (R = 2, r = 1, 2,000 points, uniform in area) plus isotropic
  Gaussian noise of 0, 0.1, 0.2, 0.3 times the clean cloud's median nearest-neighbour spacing.
  The noisy points are the cloud; their angles are those of their closest points on the true
  torus (phi = atan2(y, x), theta = atan2(z, hypot(x, y) - R)): tangential noise of 0.3 x
  spacing swaps the order of close pairs relative to their pre-noise angles for any method,
  so those angles cannot be the truth for the noisy points.
* ``sparse``: a standard torus sampled uniformly in angle with 400 points, a torus of revolution
  in a random 3-plane of R^4 with 1,500, standard-map tori (both regular amplitudes) with 500.
* ``thin``: flat tori (cos a, sin a, rho cos b, rho sin b) with aspect rho = 1 ... 0.02.
* ``units``: CR3BP tori in km and km/s (spreads differing ~10^6-10^7).
* ``duplicates``: one row repeated 1e-12 away; 5 % of the rows repeated 1e-9 (relative) away.
* ``column``: a standard torus with a fourth, near-constant column (1e-9 noise).
* ``stride``: a 2,000-point regular-stride subsample of a 5,000-point stroboscopic grid.

Level "offgrid" (:func:`robustness_grid`) holds cells the grid never uses, same families and
rules: CR3BP tori at fractions 0.04, 0.07, 0.15, 0.25 with 3,000 / 7,000 points, noise 0.05 ...
0.25 x spacing at 1,500 / 3,000 points, thin tori rho 0.7 ... 0.07 at 3,000 / 7,000, sparse
standard (500), 4D revolution (1,800) and standard-map (700, both amplitudes) tori, mixed units at 0.15 and a
1,500-point stride subsample. Run it with seeds the grid does not use (the benchmark's
``--first-seed``).

Resolvability (the issue's "about 9 points around the thinner loop"), defined numerically by
:func:`points_around_thinner_loop`: m = L_thin / sqrt(A / N), with A the surface area and L_thin
the length of the shortest closed loop among the angle classes (1, 0), (0, 1), (1, 1), (1, -1),
both estimated from the points and their true angles. On an n1 x n2 angle grid of a flat torus
with equal spacings, m = min(n1, n2). A cloud is resolvable when m >= RESOLVABLE_POINTS_AROUND = 9
and its generator does not flag it (``info["unresolvable"]``, a reason; none does so far).

Folds are judged against the true angles by :func:`torus_core.validation.count_parameter_folds`
(a triangle folds when its signed area in the true-angle plane, unwrapped around its first
vertex, does not have the majority's sign).
"""
from __future__ import annotations

import zlib
from dataclasses import dataclass, field

import numpy as np
from scipy.spatial import cKDTree

from ..parameterization import wrapped_differences
from ..errors import InputError

__all__ = ["GridCell", "GridCloud", "robustness_grid", "make_cloud", "cr3bp_circle",
           "points_around_thinner_loop", "RESOLVABLE_POINTS_AROUND",
           "CR3BP_SYSTEMS", "CR3BP_FRACTIONS", "SAMPLINGS"]

#: A cloud is "resolvable" when its thinner loop has at least this many points around it.
RESOLVABLE_POINTS_AROUND = 9.0
CR3BP_SYSTEMS = ("earth-moon", "saturn-enceladus")
CR3BP_FRACTIONS = (0.02, 0.03, 0.05, 0.1, 0.2, 0.3)
SAMPLINGS = ("trajectory", "stroboscopic")
#: halo z0 of the grid's tori, in units of gamma (the CLI's default)
HALO_Z0_GAMMA = 0.75
TWO_PI = 2 * np.pi
GOLDEN = (np.sqrt(5) - 1) / 2


@dataclass(frozen=True)
class GridCell:
    """One cell of the grid: a family and its parameters; ``seeds`` clouds are drawn from it.

    name : unique, e.g. "cr3bp earth-moon a=0.05 trajectory n=2000"
    family : "cr3bp", "noise", "sparse", "thin", "units", "duplicates", "column" or "stride"
    params : the family's parameters (see :func:`make_cloud`)
    quick : part of the quick subset
    """

    name: str
    family: str
    params: tuple  # sorted (key, value) pairs, so that cells are hashable
    quick: bool = False

    @property
    def p(self) -> dict:
        return dict(self.params)


@dataclass
class GridCloud:
    """A generated cloud: points (N, D) float64, true angles (N, 2) float64 in [0, 2 pi),
    D column names, and how it was made (``info``: JSON-ready)."""

    points: np.ndarray
    angles: np.ndarray
    columns: list
    info: dict = field(default_factory=dict)


def _cell(family, quick=False, **params):
    keys = " ".join(f"{k}={v}" for k, v in params.items())
    return GridCell(f"{family} {keys}", family, tuple(sorted(params.items())), quick)


#: the off-grid check's parameters: values between the grid's and sizes it does not use
OFFGRID_FRACTIONS = (0.04, 0.07, 0.15, 0.25)
OFFGRID_CR3BP_SIZES = (3000, 7000)


def robustness_grid(level="full") -> list[GridCell]:
    """The grid's cells: ``level`` "full" (all of them), "quick" (a few-minute subset) or
    "offgrid" (47 cells at parameter values between the grid's and sizes it does not use,
    so that passing the grid cannot come from tuning to its cells; disjoint from "full")."""
    if level not in ("full", "quick", "offgrid"):
        raise InputError(f"level must be 'full', 'quick' or 'offgrid', not {level!r}")
    if level == "offgrid":
        return _offgrid_cells()
    cells = []
    for system in CR3BP_SYSTEMS:
        for a in CR3BP_FRACTIONS:
            for s in SAMPLINGS:
                for n in (2000, 5000, 10000):
                    quick = n == 2000 and a in (0.03, 0.1, 0.3)
                    cells.append(_cell("cr3bp", quick, system=system, a=a, sampling=s, n=n))
    for f in (0.0, 0.1, 0.2, 0.3):
        cells.append(_cell("noise", f in (0.0, 0.3), sigma=f, n=2000))
    cells += [_cell("sparse", True, shape="standard", n=400),
              _cell("sparse", True, shape="revolution4d", n=1500),
              _cell("sparse", True, shape="standard-map", amplitudes=0, n=500),
              _cell("sparse", False, shape="standard-map", amplitudes=1, n=500)]
    for rho in (1.0, 0.5, 0.2, 0.1, 0.05, 0.02):
        for n in (2000, 10000):
            cells.append(_cell("thin", n == 2000 and rho in (0.1, 0.02), rho=rho, n=n))
    for system in CR3BP_SYSTEMS:
        cells.append(_cell("units", system == "earth-moon", system=system, a=0.2,
                           sampling="stroboscopic", n=3000))
    cells += [_cell("duplicates", True, kind="one-row-1e-12", n=1500),
              _cell("duplicates", False, kind="5pct-1e-9", n=1500),
              _cell("column", True, n=1500)]
    for system in CR3BP_SYSTEMS:
        cells.append(_cell("stride", system == "earth-moon", system=system, a=0.2, n=2000))
    return cells if level == "full" else [c for c in cells if c.quick]


def _offgrid_cells() -> list[GridCell]:
    cells = []
    for system in CR3BP_SYSTEMS:
        for a in OFFGRID_FRACTIONS:
            for s in SAMPLINGS:
                for n in OFFGRID_CR3BP_SIZES:
                    cells.append(_cell("cr3bp", system=system, a=a, sampling=s, n=n))
    for f, n in ((0.05, 1500), (0.15, 3000), (0.25, 1500), (0.25, 3000)):
        cells.append(_cell("noise", sigma=f, n=n))
    for rho, n in ((0.7, 3000), (0.3, 7000), (0.15, 3000), (0.07, 7000), (0.07, 3000)):
        cells.append(_cell("thin", rho=rho, n=n))
    cells += [_cell("sparse", shape="standard", n=500),
              _cell("sparse", shape="revolution4d", n=1800),
              _cell("sparse", shape="standard-map", amplitudes=0, n=700),
              _cell("sparse", shape="standard-map", amplitudes=1, n=700)]
    cells.append(_cell("units", system="saturn-enceladus", a=0.15, sampling="stroboscopic",
                       n=2500))
    # every 3.33-th row (the grid's stride is 2.5)
    cells.append(_cell("stride", system="earth-moon", a=0.15, n=1500))
    return cells


# --------------------------------------------------------------------------- generators

def cr3bp_circle(system, fraction):
    """The grid's invariant circle: southern L2 halo (z0 = 0.75 gamma) of ``system``, circle RMS
    radius ``fraction`` of the halo's RMS size, 25 nodes, Jacobi constant held."""
    from .periodic import halo_orbit, libration_distance, monodromy
    from .cr3bp import get_system
    from .qp_torus import invariant_circle, orbit_size

    sysm = get_system(system)
    orbit = halo_orbit(sysm, 2, HALO_Z0_GAMMA * libration_distance(sysm.mu, 2), "S")
    monodromy(orbit)
    return invariant_circle(orbit, fraction * orbit_size(orbit), n_nodes=25)


def _nn_spacing(points):
    return float(np.median(cKDTree(points).query(points, 2)[0][:, 1]))


def _standard(n, rng, sampling="area"):
    from .synthetic import standard_torus

    pts, ang, cols = standard_torus(n, R=2.0, r=1.0, sampling=sampling, seed=rng)
    return pts, ang, cols


def make_cloud(cell: GridCell, seed: int, circle=None) -> GridCloud:
    """Generate the cloud of ``cell`` for ``seed``.

    circle : for the CR3BP families, the solved :class:`~torus_core.datasets.qp_torus.
        InvariantCircle` of (system, a) (default: solved here by :func:`cr3bp_circle`, 1-15 s)
    """
    p = cell.p
    fam = cell.family
    # the noise levels of one seed perturb the same clean torus
    key = f"noise n={p['n']}" if fam == "noise" else cell.name
    rng = np.random.default_rng([int(seed), zlib.crc32(key.encode())])
    info = {"cell": cell.name, "seed": int(seed)}
    if fam in ("cr3bp", "units", "stride"):
        from .qp_torus import sample_torus

        circle = circle if circle is not None else cr3bp_circle(p["system"], p["a"])
        theta0 = float(np.mod(seed * GOLDEN * TWO_PI, TWO_PI))
        sampling = "stroboscopic" if fam in ("units", "stride") else p["sampling"]
        n = 5000 if fam == "stride" else p["n"]
        units = "km" if fam == "units" else "nondimensional"
        s = sample_torus(circle, n, sampling=sampling, theta0=theta0, units=units)
        pts, ang, cols = s.points, s.angles, list(s.columns)
        if fam == "stride":
            keep = np.unique(np.round(np.arange(p["n"]) * len(pts) / p["n"]).astype(np.int64))
            pts, ang = pts[keep], ang[keep]
            info["stride"] = f"every {len(s.points) / p['n']:.2f}-th row of {len(s.points)}"
        info.update(theta0=theta0, n_strands=s.metadata["n_strands"],
                    samples_per_strand=s.metadata["samples_per_strand"],
                    spacing_ratio_across_over_along=s.metadata["spacing_ratio_across_over_along"],
                    invariance_error=circle.invariance_error)
    elif fam == "noise":
        pts, ang, cols = _standard(p["n"], rng)
        sigma = p["sigma"] * _nn_spacing(pts)
        if sigma:
            pts = pts + rng.normal(scale=sigma, size=pts.shape)
            # the truth of a noisy point: the angles of its closest point on the torus (R = 2)
            ang = np.column_stack([np.arctan2(pts[:, 1], pts[:, 0]),
                                   np.arctan2(pts[:, 2], np.hypot(pts[:, 0], pts[:, 1]) - 2.0)])
        info["noise_sigma"] = sigma
    elif fam == "sparse":
        if p["shape"] == "standard":
            pts, ang, cols = _standard(p["n"], rng, sampling="angle")
        elif p["shape"] == "revolution4d":
            pts3, ang, _ = _standard(p["n"], rng, sampling="angle")
            frame, _ = np.linalg.qr(np.random.default_rng(7).normal(size=(4, 3)))
            pts, cols = pts3 @ frame.T, ["x1", "x2", "x3", "x4"]
        else:
            from .standard_map import REGULAR_AMPLITUDES, standard_map_torus

            pts, cols, smi = standard_map_torus(p["n"], amplitudes=REGULAR_AMPLITUDES[
                p["amplitudes"]], transient=int(seed) * 997, require_regular=False)
            verdict = smi["classification"]
            nu = np.asarray(verdict["frequencies"], dtype=np.float64)
            # at 500 points the classifier's resonance test (the resonant angle turns < 4
            # times) is conservative: it calls both regular tori "near-resonant" while the
            # points still cover their torus (m ~ 15); recorded, not used as a verdict
            info["classification"] = verdict["message"]
            # a regular orbit is the rotation n -> n nu on its torus: these are its angles (up
            # to a constant shift and a lattice change of basis, which fold counts ignore)
            ang = np.mod(TWO_PI * np.outer(np.arange(p["n"]), nu), TWO_PI)
            info["frequencies"] = nu.tolist()
    elif fam == "thin":
        from .synthetic import flat_torus

        pts, ang, cols = flat_torus(p["n"], dim=4, radii=[1.0, p["rho"]], seed=rng)
    elif fam == "duplicates":
        pts, ang, cols = _standard(p["n"], rng)
        if p["kind"] == "one-row-1e-12":
            src = np.array([int(rng.integers(len(pts)))])
            copies = pts[src] + 1e-12
        else:
            src = rng.choice(len(pts), size=len(pts) // 20, replace=False)
            copies = pts[src] * (1 + 1e-9 * rng.normal(size=(len(src), pts.shape[1])))
        pts, ang = np.vstack([pts, copies]), np.vstack([ang, ang[src]])
        info["near_duplicates"] = int(len(src))
    elif fam == "column":
        pts, ang, cols = _standard(p["n"], rng)
        pts = np.column_stack([pts, 1.0 + 1e-9 * rng.normal(size=len(pts))])
        cols = cols + ["w"]
    else:
        raise InputError(f"unknown grid family {fam!r}")
    pts = np.ascontiguousarray(pts, dtype=np.float64)
    ang = np.mod(np.asarray(ang, dtype=np.float64), TWO_PI)
    info["n_points"] = int(len(pts))
    return GridCloud(pts, ang, list(cols), info)


# --------------------------------------------------------------------------- judging

def _jacobians(x, th, centre, idx):
    """(M, 2, D) least-squares dx/dtheta at the points ``centre`` (M,) from their neighbours
    ``idx`` (M, k):
    rows of the fit dx ~ J dth + quadratic terms (without them the curvature of the long
    direction leaks into the short one's derivative on thin tori); ``ok`` (N,) False where the
    neighbours are too few lines of a grid for the quadratic fit."""
    n, k = idx.shape
    pairs = np.column_stack([np.repeat(centre, k), idx.ravel()])
    dth = TWO_PI * wrapped_differences(th / TWO_PI, pairs).reshape(n, k, 2)
    dx = x[idx] - x[centre][:, None, :]  # (M, k, D)
    quad = np.concatenate([dth, dth[..., :1] ** 2, dth[..., :1] * dth[..., 1:],
                           dth[..., 1:] ** 2], axis=-1)  # (N, k, 5)
    ok = np.linalg.cond(np.einsum("nka,nkb->nab", quad, quad)) < 1e12
    jt = np.zeros((n, 2, x.shape[1]))
    if ok.any():
        jt[ok] = (np.linalg.pinv(quad[ok]) @ dx[ok])[:, :2]
    if (~ok).any():
        jt[~ok] = np.linalg.pinv(dth[~ok]) @ dx[~ok]
    return jt, ok


def points_around_thinner_loop(points, angles, k=16) -> float:
    """m = L_thin / sqrt(A / N): about how many sample spacings fit around the thinner loop.

    points : (N, D), angles : (N, 2) true angles. At every point the Jacobian dx/dtheta is
    fitted (least squares, with quadratic terms) on its k nearest neighbours in the periodic
    angle square (in space where those lie on too few grid lines; a linear fit where both
    do); the angle area each point stands for is ~ its k-th angle-neighbour distance squared
    (normalised to (2 pi)^2 in total), so non-uniform samplings are weighted correctly. Then
    A = sum w |J^T J|^(1/2) and the loop of class c has length sum w |J c| / (2 pi); L_thin is
    the shortest of the classes (1, 0), (0, 1), (1, 1), (1, -1).
    """
    x = np.asarray(points, dtype=np.float64)
    th = np.mod(np.asarray(angles, dtype=np.float64), TWO_PI)
    n = len(x)
    dist, idx = cKDTree(th, boxsize=TWO_PI * (1 + 1e-12)).query(th, k + 1)
    jt, ok = _jacobians(x, th, np.arange(n), idx[:, 1:])
    if not ok.all():
        bad = np.flatnonzero(~ok)
        near = cKDTree(x).query(x[bad], k + 1)[1][:, 1:]
        jt_space, ok_space = _jacobians(x, th, bad, near)
        jt[bad] = np.where(ok_space[:, None, None], jt_space, jt[bad])
    w = dist[:, -1] ** 2
    w = w * (TWO_PI ** 2 / w.sum())
    gram = np.einsum("nad,nbd->nab", jt, jt)
    area = float(np.sum(w * np.sqrt(np.maximum(np.linalg.det(gram), 0.0))))
    lengths = [float(np.sum(w * np.linalg.norm(np.einsum("a,nad->nd", np.asarray(c, float), jt),
                                                axis=1)) / TWO_PI)
               for c in ((1, 0), (0, 1), (1, 1), (1, -1))]
    return min(lengths) / np.sqrt(area / n)
