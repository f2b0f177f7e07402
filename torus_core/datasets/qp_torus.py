"""Quasi-periodic 2-tori of the CR3BP around periodic orbits, by the invariant-circle (GMOS)
method, and point clouds sampled on them.

A 2-torus u(theta0, theta1) carrying quasi-periodic motion with frequencies (2 pi / T, rho / T)
meets the stroboscopic section "time T later" in an invariant circle u(theta) = u(0, theta):

    phi_T(u(theta)) = u(theta + rho)            (invariance of the circle)

(G. Gomez and J. M. Mondelo, "The dynamics around the collinear equilibrium points of the
RTBP", Physica D 157 (2001) 283-321; Z. P. Olikara and D. J. Scheeres, "Numerical method for
computing quasi-periodic orbits and their stability in the restricted three-body problem",
1st IAA-AAS Conference on Dynamics and Control of Space Systems, 2012; Z. P. Olikara, PhD
thesis, University of Colorado, 2016.) The circle is discretised by N (odd) nodes u_j = u(2 pi j/N)
and trigonometric interpolation; the unknowns are the 6N node states and the rotation number rho
(and the stroboscopic time T when the Jacobi constant is held instead of T). Newton (Gauss-Newton,
least squares) solves

    phi_T(U) - R(rho) U = 0                     (6N equations, R = Fourier rotation by rho)
    <U - U~, d/dtheta U~> = 0                   (latitudinal phase)
    <U - U~, d/dtheta0 U~> = 0                  (longitudinal phase)
    A(U) = A*                                   (amplitude: RMS distance of the node positions
                                                 from their mean, nondimensional)
    [mean C(U) = C*]                            (when the Jacobi constant is held)

with the node STMs integrated alongside (DOP853, 1e-12). The torus family is continued in the
amplitude A* from a small circle along the centre eigenvector of the periodic orbit's monodromy
matrix (its eigenvalue e^{i alpha} gives the starting rotation number rho = alpha).

Halo-type tori are strongly unstable (monodromy eigenvalues ~10^2-10^3), so a single long
integration leaves the torus after a few periods. Trajectories are therefore produced as
one-period arcs, each restarted on the invariant circle at the point where the previous arc
should have ended: arc j starts at u(theta_0 + j rho). The restart jump is the invariance error.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..errors import InputError, NotATorusError
from .cr3bp import (RTOL, CR3BPSystem, eom, get_system, jacobi, jacobi_gradient, propagate,
                    propagate_with_stm)
from .periodic import ConvergenceError, PeriodicOrbit, halo_orbit, libration_distance, monodromy
from .sampling import even_strand_count, farthest_point_thinning, gap_ratio, metric_weights

__all__ = [
    "InvariantCircle", "TorusSample", "invariant_circle", "solve_invariant_circle",
    "continue_invariant_circle", "quasi_periodic_torus", "sample_torus", "invariance_error",
    "interpolation_matrix", "rotation_matrix", "orbit_size", "newton_convergence",
    "RESIDUAL_FLOOR", "STAGNATION_FACTOR",
]

STATE_COLUMNS = ["x", "y", "z", "vx", "vy", "vz"]


# --------------------------------------------------------------------------- Fourier helpers

def _dirichlet(s, n):
    """Trigonometric interpolation kernel of n (odd) equispaced nodes and its derivative."""
    k = np.arange(1, (n - 1) // 2 + 1)
    ks = np.multiply.outer(s, k)
    d = (1.0 + 2.0 * np.cos(ks).sum(-1)) / n
    dd = (-2.0 * (k * np.sin(ks)).sum(-1)) / n
    return d, dd


def interpolation_matrix(n, thetas) -> tuple[np.ndarray, np.ndarray]:
    """E (M, n), dE (M, n): u(theta_m) = E @ U and du/dtheta(theta_m) = dE @ U for node values U."""
    nodes = 2 * np.pi * np.arange(n) / n
    s = np.subtract.outer(np.asarray(thetas, dtype=np.float64), nodes)
    return _dirichlet(s, n)


def rotation_matrix(n, rho) -> tuple[np.ndarray, np.ndarray]:
    """R (n, n) and dR/drho: (R U)_j = u(theta_j + rho)."""
    nodes = 2 * np.pi * np.arange(n) / n
    return interpolation_matrix(n, nodes + rho)


# --------------------------------------------------------------------------- data classes

@dataclass
class InvariantCircle:
    """An invariant circle of the stroboscopic map phi_T of a quasi-periodic CR3BP torus.

    Attributes
    ----------
    nodes : (N, 6) float64, u(2 pi j / N), N odd
    rho : rotation number, rad (u(theta) maps to u(theta + rho) after time T)
    period : stroboscopic time T (nondimensional)
    system : CR3BPSystem
    orbit : the periodic orbit the family started from (or None)
    residual : max |phi_T(u_j) - u(theta_j + rho)| at the nodes after the Newton solve
    invariance_error : the same between the nodes (at theta_j + pi / N), see :func:`invariance_error`
    info : solver diagnostics (iterations, amplitude, held quantity, ...)
    """

    nodes: np.ndarray
    rho: float
    period: float
    system: CR3BPSystem
    orbit: PeriodicOrbit | None = None
    residual: float = float("nan")
    invariance_error: float = float("nan")
    info: dict = field(default_factory=dict)

    @property
    def n_nodes(self) -> int:
        return len(self.nodes)

    @property
    def mu(self) -> float:
        return self.system.mu

    @property
    def amplitude(self) -> float:
        """RMS distance of the node positions from their mean (nondimensional)."""
        return float(_amplitude(self.nodes)[0])

    @property
    def frequencies(self) -> tuple[float, float]:
        """(omega0, omega1) = (2 pi / T, rho / T), rad per nondimensional time."""
        return 2 * np.pi / self.period, self.rho / self.period

    @property
    def jacobi(self) -> np.ndarray:
        """(N,) Jacobi constants of the nodes."""
        return jacobi(self.nodes, self.mu)

    def evaluate(self, thetas) -> np.ndarray:
        """(M, 6) circle states at angles ``thetas`` (rad), by trigonometric interpolation."""
        e, _ = interpolation_matrix(self.n_nodes, np.atleast_1d(thetas))
        return e @ self.nodes

    def fourier_decay(self) -> float:
        """|highest harmonic| / |first harmonic| of the node states: small means N is enough."""
        c = np.fft.rfft(self.nodes - self.nodes.mean(0), axis=0)
        mags = np.linalg.norm(c, axis=1)
        return float(mags[-1] / max(mags[1], 1e-300))

    def resampled(self, n) -> "InvariantCircle":
        """The same circle on n (odd) nodes (Fourier interpolation); not re-solved."""
        n = _odd(n)
        thetas = 2 * np.pi * np.arange(n) / n
        return InvariantCircle(self.evaluate(thetas), self.rho, self.period, self.system,
                               self.orbit, info=dict(self.info))

    def as_dict(self) -> dict:
        d = {"n_nodes": self.n_nodes, "rotation_number_rad": self.rho,
             "rotation_number_turns": self.rho / (2 * np.pi), "stroboscopic_period": self.period,
             "amplitude": self.amplitude, "node_residual": self.residual,
             "invariance_error": self.invariance_error, "fourier_decay": self.fourier_decay(),
             "jacobi_mean": float(np.mean(self.jacobi)),
             "jacobi_spread": float(np.ptp(self.jacobi))}
        if self.system.length_km:
            d["amplitude_km"] = self.amplitude * self.system.length_km
            d["stroboscopic_period_days"] = self.period * self.system.time_s / 86400
        return d


@dataclass
class TorusSample:
    """Points sampled on a quasi-periodic torus.

    Attributes
    ----------
    points : (N, 6) float64 states x, y, z, vx, vy, vz (nondimensional rotating frame, or km and
        km/s when ``units == "km"``)
    columns : the 6 column names
    jacobi : (N,) Jacobi constant of each sample (nondimensional)
    time : (N,) time of each sample (nondimensional; seconds when ``units == "km"``)
    strand : (N,) int64, which one-period arc (trajectory) or circle angle (stroboscopic)
    angles : (N, 2) float64 torus angles (theta0, theta1) in [0, 2 pi): the flow is linear in them
    metadata : dict (how the cloud was made; see the keys)
    """

    points: np.ndarray
    columns: list
    jacobi: np.ndarray
    time: np.ndarray
    strand: np.ndarray
    angles: np.ndarray
    metadata: dict


def _odd(n):
    n = int(n)
    return n if n % 2 else n + 1


def _amplitude(nodes):
    """RMS position distance from the mean and its gradient w.r.t. the nodes (N, 6)."""
    d = nodes[:, :3] - nodes[:, :3].mean(0)
    a = np.sqrt(np.mean(np.sum(d * d, axis=1)))
    g = np.zeros_like(nodes)
    g[:, :3] = d / (len(nodes) * max(a, 1e-300))
    return a, g


# --------------------------------------------------------------------------- Newton solve

#: Node residual (relative to the solution scale) at which the invariance equations are solved to
#: the accuracy of their own evaluation: phi_T comes from DOP853 at rtol = atol = RTOL = 1e-12, so
#: the residual phi_T(U) - R U of an exact circle is not 0 but ~1e-13-1e-12; 100 RTOL leaves room
#: for the one-period amplification of the integration error.
RESIDUAL_FLOOR = 100 * RTOL

#: Newton is "still converging" while each iteration cuts the residual by more than this factor;
#: a residual at RESIDUAL_FLOOR that no longer drops so fast is integration noise.
STAGNATION_FACTOR = 0.1


def newton_convergence(step, residual, previous_residual, scale, tol=1e-11) -> str | None:
    """Scale-aware convergence test of the invariant-circle Newton iteration.

    step : max |Newton step| over the node components, rho (and T)
    residual : max |phi_T(u_j) - u(theta_j + rho)| over the node components, before that step
    previous_residual : the same one iteration earlier (inf at the first iteration)
    scale : the solution's size, max(1, max |node component|, |rho|, T)
    tol : requested step accuracy relative to ``scale``

    Returns "step" when the step is below ``tol * scale`` (Newton reached the requested
    accuracy); "residual" when the residual is at the integration accuracy
    (``RESIDUAL_FLOOR * scale``) and no longer falls by a factor 1 / STAGNATION_FACTOR per
    iteration: the equations are then solved as well as they can be evaluated, and the step --
    integration noise amplified by the Jacobian's pseudo-inverse, 1e-11 to 1e-8 on halo tori --
    carries no information; None otherwise (not converged).
    """
    if step <= tol * scale:
        return "step"
    if residual <= RESIDUAL_FLOOR * scale and residual > STAGNATION_FACTOR * previous_residual:
        return "residual"
    return None


def _lstsq(a, b):
    """Least-squares solution of a small dense system, with BLAS/LAPACK held to one thread when
    threadpoolctl is available (threaded LAPACK on ~150 x 150 matrices is slower, and much
    slower on a busy machine)."""
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:
        return np.linalg.lstsq(a, b, rcond=None)[0]
    with threadpool_limits(limits=1):
        return np.linalg.lstsq(a, b, rcond=None)[0]


def solve_invariant_circle(nodes, rho, period, system, *, amplitude, reference=None,
                           hold="period", jacobi_target=None, tol=1e-11, max_iter=20,
                           orbit=None, check=True) -> InvariantCircle:
    """Newton (least-squares) solve of the invariance equations for given amplitude.

    Parameters
    ----------
    nodes : (N, 6) first guess, N odd; rho, period : first guesses (period is held when
        hold == "period")
    amplitude : target RMS node-position radius (nondimensional)
    reference : (N, 6) previous circle for the phase conditions (default: the guess)
    hold : "jacobi" (mean Jacobi constant fixed at ``jacobi_target``; the stroboscopic time T
        is then an unknown, starting from the periodic orbit's period) or "period" (T fixed)
    tol : requested accuracy of the Newton step relative to the solution's scale; the
        iteration also stops when the node residual stagnates at the integration accuracy
        (see :func:`newton_convergence`; that iterate, the one of smallest residual, is returned)
    check : measure the invariance error between the nodes (one more integration)

    Raises ConvergenceError when Newton does not converge in ``max_iter`` iterations.
    """
    sysm = get_system(system)
    mu = sysm.mu
    u = np.array(nodes, dtype=np.float64)
    n = len(u)
    if n % 2 == 0 or n < 5:
        raise InputError(f"an invariant circle needs an odd number (>= 5) of nodes, got {n}")
    if hold not in ("period", "jacobi"):
        raise InputError(f"hold must be 'period' or 'jacobi', not {hold!r}")
    if hold == "jacobi" and jacobi_target is None:
        raise InputError("hold='jacobi' needs jacobi_target")
    if max_iter < 1:
        raise InputError(f"max_iter must be at least 1, got {max_iter}")
    ref = u.copy() if reference is None else np.asarray(reference, dtype=np.float64)
    _, dref_mat = interpolation_matrix(n, 2 * np.pi * np.arange(n) / n)
    dref = dref_mat @ ref  # d u~ / d theta at the nodes
    eye6 = np.eye(6)
    t_free = hold == "jacobi"
    history = []
    best = None  # (residual, nodes, rho, period) of the iterate with the smallest residual
    converged_by = None
    for it in range(max_iter):
        xf, phi, _ = propagate_with_stm(u, period, mu)
        r, dr = rotation_matrix(n, rho)
        res_inv = (xf - r @ u).ravel()
        # phase conditions, normalised so their rows have unit gradient norm
        g_lat = dref.ravel()
        flow = eom(ref, mu)
        d_theta0 = (period / (2 * np.pi)) * (flow - (rho / period) * dref)
        g_lon = d_theta0.ravel()
        g_lat /= np.linalg.norm(g_lat)
        g_lon /= np.linalg.norm(g_lon)
        du = (u - ref).ravel()
        amp, g_amp = _amplitude(u)
        rows = [res_inv, [g_lat @ du], [g_lon @ du], [amp - amplitude]]
        # Jacobian: columns = 6N node components, rho, (T)
        ncol = 6 * n + 1 + int(t_free)
        jac = np.zeros((6 * n + 3 + int(t_free), ncol))
        jac[:6 * n, :6 * n] = -np.kron(r, eye6)
        for j in range(n):
            jac[6 * j:6 * j + 6, 6 * j:6 * j + 6] += phi[j]
        jac[:6 * n, 6 * n] = -(dr @ u).ravel()
        jac[6 * n, :6 * n] = g_lat
        jac[6 * n + 1, :6 * n] = g_lon
        jac[6 * n + 2, :6 * n] = g_amp.ravel()
        if t_free:
            cj = jacobi(u, mu)
            rows.append([np.mean(cj) - jacobi_target])
            jac[:6 * n, 6 * n + 1] = eom(xf, mu).ravel()
            jac[6 * n + 3, :6 * n] = jacobi_gradient(u, mu).ravel() / n
        f = np.concatenate([np.ravel(x) for x in rows])
        residual = float(np.max(np.abs(res_inv)))
        if best is None or residual < best[0]:
            best = (residual, u, rho, period)
        step = _lstsq(jac, -f)
        # trust region: halo tori are so unstable (|lambda| ~ 1e2-1e3 per period) that a full
        # Gauss-Newton step from a rough guess can overshoot far out of the linear regime; cap
        # the node change at a quarter of the circle's radius
        size = float(np.max(np.abs(step[:6 * n])))
        cap = 0.25 * amplitude
        if size > cap:
            step = step * (cap / size)
        u = u + step[:6 * n].reshape(n, 6)
        rho = rho + step[6 * n]
        if t_free:
            period = period + step[6 * n + 1]
        size = float(np.max(np.abs(step)))
        history.append((residual, size))
        scale = max(1.0, float(np.max(np.abs(u))), abs(float(rho)), abs(float(period)))
        previous = history[-2][0] if len(history) > 1 else np.inf
        converged_by = newton_convergence(size, residual, previous, scale, tol)
        if converged_by == "residual":
            _, u, rho, period = best  # the step is noise: keep the best-solved iterate
            break
        if converged_by == "step":
            break
        # residuals at the integration accuracy fluctuate by orders of magnitude: only a
        # growth above that floor is divergence
        if it >= 4 and residual > max(10 * min(h[0] for h in history),
                                      RESIDUAL_FLOOR * scale):
            raise ConvergenceError("invariant-circle Newton diverges (node residuals "
                                   f"{[f'{h[0]:.1e}' for h in history]}); reduce the amplitude "
                                   "step")
    else:
        raise ConvergenceError(
            f"invariant-circle Newton did not converge in {max_iter} iterations: node residual "
            f"{history[-1][0]:.2e} (converged needs <= {RESIDUAL_FLOOR * scale:.1e}, the "
            f"integration accuracy) and last step {history[-1][1]:.2e} (needs <= "
            f"{tol * scale:.1e}); reduce the amplitude step or add nodes")
    xf = propagate(u, [period], mu)[:, 0]
    r, _ = rotation_matrix(n, rho)
    residual = float(np.max(np.linalg.norm(xf - r @ u, axis=1)))
    circle = InvariantCircle(u, float(rho), float(period), sysm, orbit, residual=residual,
                             info={"iterations": it + 1, "hold": hold, "history": history,
                                   "converged_by": converged_by, "amplitude_target": amplitude})
    if check:
        circle.invariance_error = invariance_error(circle)
    return circle


def invariance_error(circle: InvariantCircle, n_check=None) -> float:
    """max_m |phi_T(u(theta_m)) - u(theta_m + rho)| over angles between the nodes.

    theta_m = 2 pi m / N + pi / N (midpoints, where interpolation error is largest); the states
    are integrated with DOP853 at 1e-12. Nondimensional, 6D 2-norm.
    """
    n = circle.n_nodes
    m = n if n_check is None else int(n_check)
    thetas = 2 * np.pi * (np.arange(m) + 0.5) / m
    start = circle.evaluate(thetas)
    end = propagate(start, [circle.period], circle.mu)[:, 0]
    return float(np.max(np.linalg.norm(end - circle.evaluate(thetas + circle.rho), axis=1)))


# --------------------------------------------------------------------------- families

def invariant_circle(orbit: PeriodicOrbit, amplitude, *, n_nodes=25, hold="jacobi",
                     steps=None, start_amplitude=None, tol=1e-11, progress=None) -> InvariantCircle:
    """Invariant circle of amplitude ``amplitude`` (nondimensional RMS position radius) on the
    torus family around ``orbit``: a small circle along the centre eigenvector of the monodromy
    matrix, then natural-parameter continuation in the amplitude (secant predictor).

    hold : "jacobi" (default: the family of tori at the orbit's Jacobi constant; T and rho
        are unknowns) or "period" (T = the orbit's period held; the energy varies)

    Raises NotATorusError when the orbit has no complex unit-modulus (centre) eigenvalue pair.
    """
    if orbit.eigenvalues is None:
        monodromy(orbit)
    pair = orbit.center_eigenpair()
    if pair is None:
        mods = np.sort(np.abs(orbit.eigenvalues))
        raise NotATorusError("the periodic orbit has no centre eigenvalue pair on the unit "
                             f"circle (|eigenvalues| = {np.array2string(mods, precision=4)}), so "
                             "no quasi-periodic torus family surrounds it; choose another orbit")
    lam, vec = pair
    n = _odd(n_nodes)
    alpha = float(np.angle(lam))
    a0 = amplitude if start_amplitude is None else float(start_amplitude)
    # the linear guess is good to O(eps^2): start small (0.5 % of the orbit size) and continue
    a0 = min(a0, amplitude, 0.005 * orbit_size(orbit))
    pos = vec[:3]
    eps = a0 / np.sqrt(np.sum(np.abs(pos) ** 2) / 2)
    thetas = 2 * np.pi * np.arange(n) / n
    guess = orbit.state0 + eps * np.real(np.exp(1j * thetas)[:, None] * vec[None, :])
    c_target = orbit.jacobi
    circle = solve_invariant_circle(guess, alpha, orbit.period, orbit.system, amplitude=a0,
                                    hold=hold, jacobi_target=c_target, tol=tol, orbit=orbit,
                                    check=amplitude <= a0 * (1 + 1e-12))
    if amplitude > a0 * (1 + 1e-12):
        circle = continue_invariant_circle(circle, amplitude, steps=steps, hold=hold,
                                           jacobi_target=c_target, tol=tol, progress=progress)
    return circle


def orbit_size(orbit: PeriodicOrbit) -> float:
    """RMS distance of the orbit's positions from their mean (nondimensional; 64 samples over one
    period): the unit of ``--amplitude-fraction``."""
    pts = orbit.sample(64)[:, :3]
    return float(np.sqrt(np.mean(np.sum((pts - pts.mean(0)) ** 2, axis=1))))


def continue_invariant_circle(circle: InvariantCircle, amplitude, *, steps=None, hold="jacobi",
                              jacobi_target=None, tol=1e-11, progress=None,
                              max_ratio=2.5) -> InvariantCircle:
    """Continue a circle in amplitude to ``amplitude`` (natural parameter, secant predictor).

    Step control: the amplitude grows by a ratio of at most ``max_ratio`` per step (or in
    ``steps`` equal ratios); a step whose Newton solve needed more than 6 iterations shrinks the
    next ratio to its square root, a failed step is retried at the geometric mean (at most 6
    times in a row). The invariance error between nodes is measured on the final circle only.
    """
    a_start = circle.amplitude
    if amplitude <= a_start:
        raise InputError(f"continuation goes to larger amplitudes: {amplitude:g} <= {a_start:g}")
    ratio = (amplitude / a_start) ** (1.0 / steps) if steps else max_ratio
    history = [circle]
    failures = 0
    if jacobi_target is None:
        jacobi_target = float(np.mean(circle.jacobi))
    while history[-1].amplitude < amplitude * (1 - 1e-9):
        prev = history[-1]
        a = min(amplitude, prev.amplitude * ratio)
        if len(history) >= 2:
            q = history[-2]
            f = (a - prev.amplitude) / (prev.amplitude - q.amplitude)
            guess = prev.nodes + f * (prev.nodes - q.nodes)
            rho = prev.rho + f * (prev.rho - q.rho)
            period = prev.period + f * (prev.period - q.period)
        else:
            # scale the deviation from the centre
            c = prev.nodes.mean(0)
            guess = c + (prev.nodes - c) * (a / prev.amplitude)
            rho, period = prev.rho, prev.period
        try:
            new = solve_invariant_circle(guess, rho, period, prev.system, amplitude=a,
                                         reference=prev.nodes, hold=hold,
                                         jacobi_target=jacobi_target, tol=tol, orbit=prev.orbit,
                                         check=False)
        except ConvergenceError:
            failures += 1
            if failures > 6:
                raise
            ratio = np.sqrt(a / prev.amplitude)
            continue
        failures = 0
        history.append(new)
        if new.info["iterations"] > 6:
            ratio = np.sqrt(ratio)
        if progress:
            progress("torus continuation", new.amplitude / amplitude)
    out = history[-1]
    out.invariance_error = invariance_error(out)
    out.info["continuation_steps"] = len(history) - 1
    out.info["continuation_amplitudes"] = [h.amplitude for h in history]
    out.info["continuation_rotation_numbers"] = [h.rho for h in history]
    return out


def quasi_periodic_torus(system="saturn-enceladus", *, family="halo", point=2, branch="S",
                         orbit_amplitude=None, amplitude=None, n_nodes=25, hold="jacobi",
                         orbit: PeriodicOrbit | None = None, progress=None) -> InvariantCircle:
    """Invariant circle of a quasi-periodic torus around a halo (or given) periodic orbit.

    orbit_amplitude : halo z0 (nondimensional; default 0.75 gamma, gamma = distance of the
        libration point from the secondary)
    amplitude : torus circle RMS position radius (nondimensional; default 30 % of the orbit's
        RMS size, a torus fat enough to mesh from a few thousand points)
    """
    if orbit is None:
        sysm = get_system(system)
        g = libration_distance(sysm.mu, point)
        if family != "halo":
            raise InputError(f"built-in torus families start from halo orbits, not {family!r} "
                             "(give orbit= for others, e.g. from a JPL catalogue file)")
        az = 0.75 * g if orbit_amplitude is None else float(orbit_amplitude)
        orbit = halo_orbit(sysm, point, az, branch)
    monodromy(orbit)
    if amplitude is None:
        amplitude = 0.3 * orbit_size(orbit)
    return invariant_circle(orbit, float(amplitude), n_nodes=n_nodes, hold=hold,
                            progress=progress)


# --------------------------------------------------------------------------- sampling

def _geometry(circle, weights, n_theta=33, n_time=48):
    """Mean lengths on the torus in the weighted metric: along-flow arc per period, the circle
    circumference across the flow, and the theta0 / theta1 grid lengths."""
    thetas = 2 * np.pi * np.arange(n_theta) / n_theta
    t = np.arange(n_time) * circle.period / n_time
    start = circle.evaluate(thetas)
    traj = propagate(start, t, circle.mu)  # (n_theta, n_time, 6)
    w = weights
    flow = eom(traj, circle.mu) * w
    speed = np.linalg.norm(flow, axis=-1)
    # d/dtheta1 at fixed time: spectral derivative along the circle (periodic in theta1)
    k = np.fft.fftfreq(n_theta, 1.0 / n_theta)
    d1 = np.real(np.fft.ifft(1j * k[:, None, None] * np.fft.fft(traj, axis=0), axis=0)) * w
    fhat = flow / np.maximum(speed, 1e-300)[..., None]
    d1_perp = d1 - np.sum(d1 * fhat, axis=-1)[..., None] * fhat
    w0, w1 = circle.frequencies
    d0 = (flow - w1 * d1) / w0  # d/dtheta0 at fixed theta1
    return {"arc_length": float(np.mean(speed) * circle.period),
            "perp_circumference": float(np.mean(np.linalg.norm(d1_perp, axis=-1)) * 2 * np.pi),
            "theta1_circumference": float(np.mean(np.linalg.norm(d1, axis=-1)) * 2 * np.pi),
            "theta0_circumference": float(np.mean(np.linalg.norm(d0, axis=-1)) * 2 * np.pi)}


def _strand_count(rotation, m_min, m_max):
    """Smallest m in [m_min, m_max] whose starting angles {j rho} have gap ratio <= 1.6, else
    <= 2.2, else the most even one there; returns (m, gap ratio)."""
    ms = np.arange(max(2, int(m_min)), max(3, int(m_max)) + 1)
    ratios = np.array([gap_ratio(rotation, m) for m in ms])
    for limit in (1.6, 2.2):
        ok = np.flatnonzero(ratios <= limit)
        if len(ok):
            return int(ms[ok[0]]), float(ratios[ok[0]])
    i = int(np.argmin(ratios))
    return int(ms[i]), float(ratios[i])


def sample_torus(circle: InvariantCircle, n_points=3000, *, sampling="trajectory", aspect=1.0,
                 theta0=0.0, weights=None, thin="auto", max_raw=60000,
                 units="nondimensional") -> TorusSample:
    """Sample a point cloud on the torus of ``circle``.

    The target spacing s = sqrt(area / n_points) comes from the torus geometry in the metric of
    ``weights`` (mean flow speed, circle circumference across the flow, measured on a coarse
    33 x 48 grid of the torus): consecutive samples are s / sqrt(aspect) apart along the
    trajectory and strands s * sqrt(aspect) apart across it, so the neighbour graph sees a
    surface, not curves.

    sampling :
        "trajectory" -- points at uniform time steps dt = T / n along one quasi-periodic
            trajectory made of M one-period arcs, arc j restarted on the invariant circle at
            u(theta0 + j rho) (the paper's kind of data). The strands' starting angles
            {j rho mod 2 pi} are evenly spread only for some M (three-gap theorem: near the
            continued-fraction denominators of rho / 2 pi), so M is the smallest count >= 0.75
            times the target with gap ratio <= 1.6 (else <= 2.2); when that makes more points
            than asked, the cloud is thinned back to n_points (farthest-point, see ``thin``).
        "stroboscopic" -- the invariant circle at n stroboscopic phases t_k = k T / n, each
            sampled at M equally spaced angles: a grid in the torus angles with steps ~ s.
    aspect : (cross-strand spacing) / (along-strand spacing), default 1
    weights : (6,) metric column weights (for spacing and thinning); default ones
    thin : "auto" (trajectory: thin when the even strand count overshoots; stroboscopic: never),
        False (never: M is moved only near the target and the count is ~n_points), or a factor
        f >= 1 (sample ~f * n_points points, then thin to n_points)
    max_raw : cap on the points integrated before thinning
    units : "nondimensional" or "km" (positions km, velocities km/s, time s)
    """
    if sampling not in ("trajectory", "stroboscopic"):
        raise InputError(f"sampling must be 'trajectory' or 'stroboscopic', not {sampling!r}")
    if units not in ("nondimensional", "km"):
        raise InputError(f"units must be 'nondimensional' or 'km', not {units!r}")
    n_points = int(n_points)
    if n_points < 50:
        raise InputError(f"need at least 50 points, got {n_points}")
    if not aspect > 0:
        raise InputError(f"aspect must be positive, got {aspect}")
    if thin not in ("auto", False, None) and not (isinstance(thin, (int, float)) and thin >= 1):
        raise InputError(f"thin must be 'auto', False or a factor >= 1, not {thin!r}")
    factor = float(thin) if isinstance(thin, (int, float)) and not isinstance(thin, bool) else 1.0
    w = metric_weights(weights, 6)
    geo = _geometry(circle, w)
    period, rho = circle.period, circle.rho
    turns = rho / (2 * np.pi)
    if sampling == "trajectory":
        area = geo["perp_circumference"] * geo["arc_length"]
        spacing = np.sqrt(area / n_points)
        s_cross, s_along = spacing * np.sqrt(aspect), spacing / np.sqrt(aspect)
        n_per = max(4, int(round(geo["arc_length"] / s_along)))
        m_target = geo["perp_circumference"] / s_cross
        if thin in (False, None):
            m, ratio = even_strand_count(turns, m_target)
            n_per = max(4, int(round(n_points / m)))
        else:
            # strands up to 25 % sparser than the target spacing are accepted when their
            # starting angles are even; more strands than needed are thinned away afterwards
            m_lo = max(2, int(np.ceil(0.75 * np.sqrt(factor) * m_target)))
            m, ratio = _strand_count(turns, m_lo, max(m_lo, max_raw // n_per))
            n_per = max(n_per, int(np.ceil(n_points * factor / m)))
        starts = np.mod(theta0 + np.arange(m) * rho, 2 * np.pi)
        cross = geo["perp_circumference"] / m
        how = (f"{m} one-period arcs restarted on the invariant circle at theta0 + j*rho "
               f"(gap ratio {ratio:.2f}), {n_per} samples per arc (dt = T/{n_per})")
    else:
        area = geo["theta1_circumference"] * geo["theta0_circumference"]
        spacing = np.sqrt(area / (n_points * factor))
        m = max(4, int(round(geo["theta1_circumference"] / (spacing * np.sqrt(aspect)))))
        n_per = max(4, int(round(geo["theta0_circumference"] / (spacing / np.sqrt(aspect)))))
        ratio = 1.0
        starts = theta0 + 2 * np.pi * np.arange(m) / m
        cross = geo["theta1_circumference"] / m
        how = (f"invariant circle at {n_per} stroboscopic phases t_k = k T/{n_per}, "
               f"{m} equally spaced angles each")
    along = (geo["arc_length"] if sampling == "trajectory" else geo["theta0_circumference"]) / n_per
    t_local = np.arange(n_per) * (period / n_per)
    traj = propagate(circle.evaluate(starts), t_local, circle.mu)  # (m, n_per, 6)
    pts = traj.reshape(-1, 6)
    cj = jacobi(traj, circle.mu)  # (m, n_per)
    drift = float(np.max(np.abs(cj - cj[:, :1]) / np.abs(cj[:, :1])))
    strand = np.repeat(np.arange(m), n_per)
    tl = np.tile(t_local, m)
    th0 = np.mod(2 * np.pi * tl / period, 2 * np.pi)
    th1 = np.mod(np.repeat(starts, n_per) + rho * tl / period, 2 * np.pi)
    time = strand * period + tl if sampling == "trajectory" else tl.copy()
    n_raw = len(pts)
    thinned = thin not in (False, None) and n_raw > 1.02 * n_points
    if thinned:
        keep = np.sort(farthest_point_thinning(pts, n_points, weights=w))
        pts, cj, time, strand = pts[keep], cj.ravel()[keep], time[keep], strand[keep]
        angles = np.column_stack([th0[keep], th1[keep]])
    else:
        cj = cj.ravel()
        angles = np.column_stack([th0, th1])
    sysm = circle.system
    if units == "km":
        pts = sysm.to_dimensional(pts)
        time = time * sysm.time_s
    meta = {
        "generator": "torus_core.datasets.qp_torus.sample_torus",
        "system": sysm.as_dict(),
        "torus": circle.as_dict(),
        "periodic_orbit": circle.orbit.as_dict() if circle.orbit is not None else None,
        "sampling": sampling,
        "construction": ("trajectories are one-period arcs restarted on the invariant circle "
                         "(halo tori are too unstable for one long integration); " + how),
        "n_strands": int(m), "samples_per_strand": int(n_per), "dt": period / n_per,
        "strand_gap_ratio": ratio,
        "target_spacing": float(spacing),
        "spacing_across_strands": cross, "spacing_along_strands": along,
        "spacing_ratio_across_over_along": cross / along,
        "step_rule": ("dt = T/n and the strand count M make the along-strand spacing "
                      "(mean speed * dt) and the cross-strand spacing (circle circumference "
                      "across the flow / M) both ~ sqrt(torus area / n_points) in the metric of "
                      "`weights`; M is the smallest count >= that with evenly spread starting "
                      "angles j*rho (three-gap theorem)" if sampling == "trajectory" else
                      "grid steps in theta0 and theta1 both ~ sqrt(torus area / n_points)"),
        "thinning": (f"farthest-point in the metric of `weights`, {n_raw} -> {len(pts)} points"
                     if thinned else None),
        "n_raw": int(n_raw),
        "metric_weights": w.tolist(),
        "integrator": "scipy DOP853, rtol = atol = 1e-12",
        "jacobi_relative_drift_max": drift,
        "restart_jump_max": max(circle.residual, circle.invariance_error),
        "units": {"position": "km" if units == "km" else "nondimensional (primaries' distance)",
                  "velocity": "km/s" if units == "km" else "nondimensional",
                  "time": "s" if units == "km" else "nondimensional (1/mean motion)"},
        "n_points": int(len(pts)),
        "columns": list(STATE_COLUMNS),
    }
    return TorusSample(points=pts, columns=list(STATE_COLUMNS), jacobi=cj, time=time,
                       strand=strand.astype(np.int64), angles=angles, metadata=meta)
