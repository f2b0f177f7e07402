"""Base frequencies, rotation number and dynamical phases of a torus sampled along a trajectory.

A quasi-periodic trajectory on a 2-torus is a straight line in suitable angles:
theta(t) = theta_0 + omega t. The mesh's (u, v) are another parameterization of the same torus,
so along time their lift L(t) (the unwrapped (u, v)) satisfies

    L(t) + h(u(t), v(t)) = phi_0 + nu t        (nu: turns per unit time, in the (u, v) basis)

with h doubly periodic: the slope of a lift is the frequency whatever the parameterization. That
equation is linear in (phi_0, nu, Fourier coefficients of h), so one least-squares solve gives
the frequencies with the periodic remainder fitted jointly (:func:`fit_frequencies`).

The frequency vector is then written in a unimodular basis: theta / 2 pi = Q (u, v) + periodic
with Q in GL(2, Z), theta_1 along the longer (toroidal) cycle, omega_1 = 2 pi / T (T: the
stroboscopic period) and omega_2 = rho omega_1 with the rotation number rho in [0, 1/2] turns
(the orientation of theta_2 is a convention; it is chosen so).

:func:`fit_phase_model` then fits the states as a Fourier series in the dynamical phases,
X(theta) with theta_i = theta_0 + omega t_i exactly, and refines omega by variable projection
(Gauss-Newton on omega with the coefficients re-solved), which makes omega as accurate as the
states themselves. ``evaluate`` gives the state at chosen phases; the flow moves the phases
linearly.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .errors import InputError
from .surface_model import (FourierSurface, fourier_design, gram_factor,
                            least_squares_coefficients, model_arrays, model_from_arrays,
                            select_degrees, solve_with_gram, surface_values)

__all__ = ["FrequencyFit", "PhaseModel", "unwrap_along_time", "fit_frequencies",
           "frequency_basis", "fit_phase_model", "phase_model_arrays",
           "phase_model_from_arrays"]

_TWO_PI = 2.0 * np.pi


@dataclass
class FrequencyFit:
    """Frequencies of the linear flow on the torus.

    Attributes
    ----------
    omega : (2,) float64, (omega_1, omega_2) in rad per unit of the time column
    omega_sigma : (2,) float64, 1-sigma uncertainty of omega (least-squares estimate)
    rotation_number : omega_2 / omega_1 in turns, in [0, 1/2]
    rotation_number_sigma : its 1-sigma uncertainty (turns)
    period : 2 pi / omega_1, the stroboscopic period (time units)
    basis : (2, 2) int64, unimodular Q with theta / 2 pi = Q (u, v) + periodic
    nu_uv : (2,) float64, frequency in turns per time in the mesh's (u, v) basis
    phase0 : (2,) float64, theta at t = 0 (rad)
    diagnostics : dict (time span in periods, fit residuals, method)
    """

    omega: np.ndarray
    omega_sigma: np.ndarray
    rotation_number: float
    rotation_number_sigma: float
    period: float
    basis: np.ndarray
    nu_uv: np.ndarray
    phase0: np.ndarray
    diagnostics: dict = field(default_factory=dict)

    def phases(self, t) -> np.ndarray:
        """(M, 2) theta(t) = theta_0 + omega t (rad, not wrapped)."""
        t = np.asarray(t, dtype=np.float64).reshape(-1, 1)
        return self.phase0[None, :] + t * self.omega[None, :]

    def as_dict(self) -> dict:
        return {"omega": self.omega.tolist(), "omega_sigma": self.omega_sigma.tolist(),
                "rotation_number_turns": self.rotation_number,
                "rotation_number_sigma_turns": self.rotation_number_sigma,
                "rotation_number_rad": _TWO_PI * self.rotation_number,
                "period": self.period, "basis_theta_from_uv": self.basis.tolist(),
                "nu_uv_turns_per_time": self.nu_uv.tolist(), "phase0": self.phase0.tolist(),
                "diagnostics": self.diagnostics}

    @classmethod
    def from_dict(cls, d) -> "FrequencyFit":
        return cls(np.asarray(d["omega"], float), np.asarray(d["omega_sigma"], float),
                   float(d["rotation_number_turns"]), float(d["rotation_number_sigma_turns"]),
                   float(d["period"]), np.asarray(d["basis_theta_from_uv"], np.int64),
                   np.asarray(d["nu_uv_turns_per_time"], float), np.asarray(d["phase0"], float),
                   dict(d.get("diagnostics", {})))


def unwrap_along_time(uv, t, max_jump: float = 0.3,
                      max_outliers: float = 0.01) -> tuple[np.ndarray, np.ndarray]:
    """Order the points by time and unwrap their (u, v) into a continuous lift.

    uv : (N, 2) in turns; t : (N,). Returns (order (M,) int64, lift (M, 2) float64 in the time
    order). Steps are unwrapped against the median rate of the shortest time gaps. A sample
    whose (u, v) jumps away and back (by more than ``max_jump`` turns beyond that prediction,
    while its neighbours in time agree) has a misplaced parameter: it is left out of ``order`` (at
    most ``max_outliers`` of the points). Raises InputError when times repeat or other jumps
    remain: the time column is then not one trajectory sampled densely enough (e.g.
    stroboscopic sampling, whose times restart on every circle).
    """
    t = np.asarray(t, dtype=np.float64)
    uv = np.asarray(uv, dtype=np.float64)
    if len(t) != len(uv):
        raise InputError(f"{len(t)} times for {len(uv)} points")
    if not np.all(np.isfinite(t)):
        raise InputError("the time column has NaN or infinite values")
    order = np.argsort(t, kind="stable")
    if np.any(np.diff(t[order]) <= 0):
        raise InputError("the time column repeats values: it is not one trajectory (is the cloud "
                         "stroboscopic? frequencies need points along one trajectory)")

    # unwrap against a rough linear prediction (median rate over the shortest time gaps), so
    # samples far apart in time (a thinned trajectory) are still unwrapped correctly
    dt = np.diff(t[order])
    d0 = np.diff(uv[order], axis=0)
    d0 -= np.round(d0)
    short = dt <= np.median(dt)
    rate = np.median(d0[short] / dt[short, None], axis=0)

    def deviations(idx):
        d = np.diff(uv[idx], axis=0) - rate * np.diff(t[idx])[:, None]
        return d - np.round(d)

    j = np.max(np.abs(deviations(order)), axis=1)
    # isolated misplaced parameters: a jump away and straight back, neighbours in agreement
    inner = np.flatnonzero((j[:-1] > max_jump) & (j[1:] > max_jump)) + 1
    if len(inner):
        pair = deviations(np.column_stack([order[inner - 1], order[inner + 1]]).ravel())[::2]
        inner = inner[np.max(np.abs(pair), axis=1) <= max_jump]
        if 0 < len(inner) <= max_outliers * len(order):
            order = np.delete(order, inner)
            j = np.max(np.abs(deviations(order)), axis=1)
    worst = float(np.max(j)) if len(j) else 0.0
    if worst > max_jump:
        raise InputError(f"consecutive samples in time move by {worst:.2f} turns in (u, v) "
                         "more than the mean flow predicts: the time column is not one "
                         "trajectory sampled densely enough")
    step = deviations(order) + rate * np.diff(t[order])[:, None]
    lift = np.vstack([uv[order][:1], uv[order][:1] + np.cumsum(step, axis=0)])
    return order, lift


def frequency_basis(nu_uv, longitudinal: int) -> tuple[np.ndarray, float]:
    """Unimodular Q (theta / 2 pi = Q (u, v)) and the rotation number in [0, 1/2] turns.

    nu_uv : (2,) turns per time in the (u, v) basis; longitudinal : 0 or 1, the coordinate that
    winds once around the longer cycle (theta_1 follows it).
    """
    a, b = int(longitudinal), 1 - int(longitudinal)
    sa = 1 if nu_uv[a] > 0 else -1
    r = nu_uv[b] / abs(nu_uv[a])
    # rho = s_b r - n in [0, 1/2] for s_b = +-1 and an integer n
    frac = r - np.floor(r)
    sb, n = (1, int(np.floor(r))) if frac <= 0.5 else (-1, -int(np.floor(r)) - 1)
    q = np.zeros((2, 2), np.int64)
    q[0, a] = sa
    q[1, b] = sb
    q[1, a] = -n * sa
    return q, float(sb * r - n)


def _longitudinal_coordinate(uv, toroidal_cycle) -> int | None:
    """Which of u, v advances by one turn around the toroidal cycle (None if unknown)."""
    if toroidal_cycle is None or len(toroidal_cycle) < 3:
        return None
    loop = np.asarray(toroidal_cycle, np.int64)
    d = uv[np.roll(loop, -1)] - uv[loop]
    d -= np.round(d)
    wind = np.round(d.sum(0)).astype(int)
    if sorted(np.abs(wind).tolist()) != [0, 1]:
        return None
    return int(np.argmax(np.abs(wind)))


def fit_frequencies(uv, t, toroidal_cycle=None, degrees=None) -> FrequencyFit:
    """Frequencies from (u, v) and time by one linear least-squares solve (see module doc).

    uv : (N, 2) in turns; t : (N,) times of one trajectory; toroidal_cycle : vertex indices of
    the longer cycle (decides which coordinate is longitudinal; default: the faster one);
    degrees : (Ku, Kv) of the periodic remainder h (default: ~ N / 40 coefficients, at most 8).
    """
    order, lift = unwrap_along_time(uv, t)
    ts = np.asarray(t, np.float64)[order]
    q = np.asarray(uv, np.float64)[order]
    n = len(ts)
    if degrees is None:
        k = int(max(1, min(8, (np.sqrt(n / 40.0) - 1) / 2)))
        degrees = (k, k)
    t_mid, t_half = 0.5 * (ts[0] + ts[-1]), max(0.5 * (ts[-1] - ts[0]), 1e-300)
    tau = (ts - t_mid) / t_half  # scaled time for conditioning
    design = np.hstack([np.ones((n, 1)), tau[:, None], -fourier_design(q, *degrees)[:, 1:]])
    coef, *_ = np.linalg.lstsq(design, lift, rcond=None)
    res = lift - design @ coef
    dof = max(n - design.shape[1], 1)
    cov = np.linalg.pinv(design.T @ design)[1, 1]
    nu = coef[1] / t_half
    nu_sigma = np.sqrt(np.sum(res ** 2, 0) / dof * cov) / t_half
    phi0 = coef[0] - coef[1] * t_mid / t_half
    lon = _longitudinal_coordinate(np.asarray(uv, np.float64), toroidal_cycle)
    if lon is None:
        lon = int(np.argmax(np.abs(nu)))
    basis, rho = frequency_basis(nu, lon)
    kappa = basis @ nu  # turns per time in the theta basis
    k_sigma = np.sqrt((np.abs(basis) @ nu_sigma ** 2))
    span = (ts[-1] - ts[0]) * abs(kappa[0])
    return FrequencyFit(
        omega=_TWO_PI * kappa, omega_sigma=_TWO_PI * k_sigma, rotation_number=rho,
        rotation_number_sigma=float(np.hypot(k_sigma[1], rho * k_sigma[0]) / abs(kappa[0])),
        period=float(1.0 / abs(kappa[0])), basis=basis, nu_uv=nu,
        phase0=_TWO_PI * (basis @ phi0),
        diagnostics={"method": "lift least squares", "time_span_periods": float(span),
                     "misplaced_parameters_left_out": int(len(uv) - n),
                     "remainder_degrees": list(degrees), "lift_residual_rms":
                     float(np.sqrt(np.mean(np.sum(res ** 2, 1))))})


@dataclass
class PhaseModel:
    """States as a function of the dynamical phases, and the conjugacy from (u, v).

    Attributes
    ----------
    frequencies : FrequencyFit (omega refined by :func:`fit_phase_model`)
    surface : FourierSurface in theta / 2 pi (turns), theta = (theta_1, theta_2)
    conjugacy : FourierSurface (2 columns): the periodic h(u, v) with
        theta / 2 pi = Q ((u, v) + h(u, v)) + theta_0-offset (see :meth:`phases_of_uv`)
    """

    frequencies: FrequencyFit
    surface: FourierSurface
    conjugacy: FourierSurface

    def evaluate(self, theta) -> np.ndarray:
        """(M, D) states at phases theta (M, 2) in rad."""
        th = np.asarray(theta, dtype=np.float64).reshape(-1, 2)
        return self.surface.evaluate(th / _TWO_PI)

    def phases_of_uv(self, uv) -> np.ndarray:
        """(M, 2) dynamical phases (rad, in [0, 2 pi)) of mesh parameters (u, v)."""
        uv = np.asarray(uv, dtype=np.float64).reshape(-1, 2)
        phi = uv + self.conjugacy.evaluate(uv)
        return np.mod(_TWO_PI * (phi @ self.frequencies.basis.T.astype(np.float64)), _TWO_PI)

    def evaluate_uv(self, uv) -> np.ndarray:
        """(M, D) states at mesh parameters (u, v): X(theta(u, v))."""
        return self.evaluate(self.phases_of_uv(uv))


def fit_phase_model(points, uv, t, columns=None, toroidal_cycle=None, *, degrees=None,
                    iterations: int = 6, max_fraction: float = 0.6, ridge: float = 1e-14,
                    seed: int = 0, max_search_points: int = 8000) -> PhaseModel:
    """Fourier series of the states in the dynamical phases theta_i = theta_0 + omega t_i.

    points : (N, D) float64; uv : (N, 2) turns; t : (N,) times of one trajectory.
    omega starts from :func:`fit_frequencies` and is refined by ``iterations`` Gauss-Newton steps
    of the variable-projection problem min_omega min_c |X_c(theta_0 + omega t) - x|; degrees are
    chosen by held-out error unless given. Above ``max_search_points`` points, the degree
    search and omega use a random subset of that size; the final coefficients use all points.
    """
    x = np.asarray(points, dtype=np.float64)
    uv = np.asarray(uv, dtype=np.float64)
    t = np.asarray(t, dtype=np.float64)
    freq = fit_frequencies(uv, t, toroidal_cycle)
    cols = list(columns) if columns is not None else [f"dim_{i}" for i in range(x.shape[1])]
    spread = np.std(x, axis=0)
    metric = 1.0 / np.where(spread > 0, spread, 1.0)
    t_mid = 0.5 * (t.min() + t.max())
    kappa = freq.omega / _TWO_PI  # turns per time
    theta_mid = (freq.phase0 / _TWO_PI) + kappa * t_mid
    t_all = t - t_mid
    sub = np.sort(np.random.default_rng(seed).choice(len(x), max_search_points, replace=False)) \
        if len(x) > max_search_points else slice(None)
    tc, xs = t_all[sub], x[sub]

    def phases(k, times=tc):
        return theta_mid[None, :] + times[:, None] * k[None, :]

    th = phases(kappa)
    # stage 0 at small fixed degrees (the lift estimate of omega is only good to ~1e-4), then
    # alternate: degrees by held-out error at the current phases, Gauss-Newton on omega; better
    # phases make higher degrees pay, which sharpen omega further
    deg, tried, history = ((6, 3) if degrees is None else tuple(degrees)), {}, []
    for stage in range(5 if degrees is None else 1):
        if degrees is None and stage:
            new_deg, _, more = select_degrees(th, xs, metric, deg, max_fraction, ridge, seed)
            tried.update(more)
            if new_deg == deg and stage > 1:
                break
            deg = new_deg
        kappa, jp, rms = _gauss_newton_omega(kappa, phases, tc, xs, metric, deg, ridge,
                                             iterations, t.max() - t.min())
        th = phases(kappa)
        history.append(rms)
    c_sub = least_squares_coefficients(th, xs, *deg, ridge)
    rs = ((surface_values(c_sub, deg, th) - xs) * metric).ravel()
    th = phases(kappa, t_all)
    coef = least_squares_coefficients(th, x, *deg, ridge)
    res = surface_values(coef, deg, th) - x
    dof = max(rs.size - coef.size - 2, 1)
    cov = np.linalg.pinv(jp.T @ jp) * (rs @ rs) / dof
    k_sigma = np.sqrt(np.diag(cov))
    rho = float(kappa[1] / kappa[0])
    rho_sigma = float(np.hypot(k_sigma[1], rho * k_sigma[0]) / abs(kappa[0]))
    freq = FrequencyFit(
        omega=_TWO_PI * kappa, omega_sigma=_TWO_PI * k_sigma, rotation_number=rho,
        rotation_number_sigma=rho_sigma, period=float(1.0 / abs(kappa[0])), basis=freq.basis,
        nu_uv=np.linalg.solve(freq.basis.astype(float), kappa),
        phase0=_TWO_PI * (theta_mid - kappa * t_mid),
        diagnostics=dict(freq.diagnostics, method="variable projection on the phase model",
                         lift_estimate_omega=freq.omega.tolist(),
                         state_residual_rms_scaled_history=history))
    surface = FourierSurface(deg, coef, cols, metric,
                             {"degrees": list(deg), "degrees_tried": tried,
                              "residual_rms": float(np.sqrt(np.mean(np.sum(res ** 2, 1)))),
                              "residual_max": float(np.max(np.linalg.norm(res, axis=1)))})
    # conjugacy h(u, v): phi = Q^-1 theta / 2 pi is the phase in the (u, v) basis; h = phi - lift
    qinv = np.linalg.inv(freq.basis.astype(float))
    order, lift = unwrap_along_time(uv, t)
    phi = th[order] @ qinv.T
    h = phi - lift
    h -= np.round(np.mean(h, axis=0))  # any integer offset: h is a function on the torus
    kh = int(max(1, min(10, (np.sqrt(len(x) / 20.0) - 1) / 2)))
    hc = least_squares_coefficients(uv[order], h, kh, kh, ridge)
    hres = surface_values(hc, (kh, kh), uv[order]) - h
    conj = FourierSurface((kh, kh), hc, ["h_u", "h_v"], np.ones(2),
                          {"residual_rms_turns": float(np.sqrt(np.mean(np.sum(hres ** 2, 1))))})
    return PhaseModel(freq, surface, conj)


def _gauss_newton_omega(kappa, phases, tc, x, metric, deg, ridge, iterations, span):
    """Damped Gauss-Newton on kappa: a step that raises the residual is quartered (at most 4
    times). Returns (kappa, projected Jacobian, scaled RMS residual)."""
    step, jp, r = _omega_step(phases(kappa), tc, x, metric, deg, ridge)
    rn = float(np.sum(r * r))
    tries = 0
    for _ in range(int(iterations) * 2):
        if np.all(np.abs(step * span) < 1e-12):
            break
        trial = kappa + step
        s2, jp2, r2 = _omega_step(phases(trial), tc, x, metric, deg, ridge)
        rn2 = float(np.sum(r2 * r2))
        if rn2 <= rn:
            kappa, step, jp, rn, tries = trial, s2, jp2, rn2, 0
        else:
            tries += 1
            if tries > 4:
                break
            step = step / 4
    return kappa, jp, float(np.sqrt(rn / len(x)))


def _omega_step(th, tc, x, metric, deg, ridge):
    """One Gauss-Newton step of the variable-projection problem in kappa = omega / 2 pi.

    d r / d kappa_a = dX/dtheta_a (t - t_mid), minus the part the coefficients absorb (its
    projection on the Fourier basis). One Gram matrix serves the states and both Jacobian
    columns. Returns (step (2,), projected Jacobian (N D, 2), scaled residual (N, D))."""
    import scipy.linalg as sla

    factor = gram_factor(th, deg, ridge)
    coef = solve_with_gram(factor, th, deg, x)
    val, du, dv = surface_values(coef, deg, th, tangents=True)
    r = (val - x) * metric
    w = metric * tc[:, None]
    both = np.hstack([du * w, dv * w])
    cj = solve_with_gram(factor, th, deg, both)
    jp = both - surface_values(cj, deg, th)
    d = x.shape[1]
    jp = np.column_stack([jp[:, :d].ravel(), jp[:, d:].ravel()])
    step = sla.lstsq(jp, -r.ravel())[0]
    return step, jp, r


def phase_model_arrays(model: PhaseModel) -> dict:
    """NPZ arrays of a phase model (the two Fourier series, the frequencies as JSON)."""
    import json

    out = model_arrays("phase", model.surface)
    out.update(model_arrays("conjugacy", model.conjugacy))
    out["model__frequencies"] = np.array(json.dumps(model.frequencies.as_dict()))
    return out


def phase_model_from_arrays(arrays) -> PhaseModel | None:
    """The phase model stored by :func:`phase_model_arrays`, or None when there is none."""
    import json

    if "model__frequencies" not in arrays:
        return None
    models = model_from_arrays(arrays)
    return PhaseModel(FrequencyFit.from_dict(json.loads(str(arrays["model__frequencies"]))),
                      models["phase"], models["conjugacy"])
