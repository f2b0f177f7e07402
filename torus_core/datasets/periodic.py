"""Periodic orbits of the CR3BP by differential correction: planar Lyapunov and halo families
about L1/L2, monodromy matrix, stability, and natural-parameter continuation.

Both families are symmetric about the x-z plane, so each orbit is found from a state on that
plane, x0 = (x, 0, z, 0, vy, 0), by asking that the next crossing of y = 0 (half a period
later) be perpendicular: vx = vz = 0 there (single shooting with the state transition matrix,
the period correction entering through the crossing-time sensitivity). First guesses come from
the linearisation (Lyapunov) or Richardson's third-order expansion (halo):

    D. L. Richardson, "Analytic construction of periodic orbits about the collinear points",
    Celestial Mechanics 22 (1980) 241-253.
    K. C. Howell, "Three-dimensional, periodic, 'halo' orbits", Celestial Mechanics 32 (1984)
    53-71 (the corrector with z0 or x0 held fixed).

Branch: "N" (northern, z > 0 at the x-z crossing with the largest |z|) or "S" (southern,
z < 0 there), the naming of Howell (1984) and of the JPL catalogue; the two are mirror images
(z -> -z). A southern L2 halo of Saturn-Enceladus spends most of its time south of Enceladus'
orbital plane (the demo torus: 64 % of its samples, latitudes down to -44 deg seen from
Enceladus, apoapsis at -37 deg) and passes its periapsis at northern latitudes.
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from ..errors import InputError, TorusMeshError
from .cr3bp import (ATOL, RTOL, CR3BPSystem, eom, get_system, jacobi, jacobi_gradient,
                    libration_points, propagate, propagate_with_stm)

__all__ = [
    "PeriodicOrbit", "ConvergenceError", "lyapunov_orbit", "halo_orbit", "correct_symmetric",
    "monodromy", "stability", "continue_family", "richardson_halo_guess", "libration_distance",
]


class ConvergenceError(TorusMeshError):
    """A differential corrector or Newton solve did not converge."""


@dataclass
class PeriodicOrbit:
    """A periodic orbit of the CR3BP.

    Attributes
    ----------
    state0 : (6,) float64, initial state on the x-z plane (x, 0, z, 0, vy, 0)
    period : float, nondimensional period T
    system : CR3BPSystem
    family : "lyapunov" | "halo" | "catalogue" | ...
    libration_point : 1 or 2 (or None)
    branch : "N", "S" or "" (planar)
    jacobi : Jacobi constant of state0
    closure_error : |x(T) - x(0)| (2-norm, 6D) after correction
    monodromy : (6, 6) state transition matrix over one period (None until computed)
    eigenvalues : (6,) complex monodromy eigenvalues (None until computed)
    info : dict of corrector diagnostics
    """

    state0: np.ndarray
    period: float
    system: CR3BPSystem
    family: str = ""
    libration_point: int | None = None
    branch: str = ""
    jacobi: float = float("nan")
    closure_error: float = float("nan")
    monodromy: np.ndarray | None = None
    eigenvalues: np.ndarray | None = None
    info: dict = field(default_factory=dict)

    @property
    def mu(self) -> float:
        return self.system.mu

    @property
    def stability_index(self) -> float:
        """nu = (|lambda_max| + 1/|lambda_max|) / 2 (JPL catalogue convention; 1 = linearly stable)."""
        if self.eigenvalues is None:
            raise InputError("compute the monodromy first (periodic.monodromy(orbit))")
        lam = np.max(np.abs(self.eigenvalues))
        return 0.5 * (lam + 1.0 / lam)

    def center_eigenpair(self, tol=1e-6):
        """(eigenvalue, eigenvector) of the non-trivial complex unit-modulus pair (Im > 0), or None.

        The trivial pair (eigenvalue 1, flow direction and family direction) is excluded by
        asking |lambda - 1| > 1e-3.
        """
        if self.eigenvalues is None:
            monodromy(self)
        w, v = np.linalg.eig(self.monodromy)
        ok = (np.abs(np.abs(w) - 1.0) < tol) & (np.imag(w) > 1e-6) & (np.abs(w - 1.0) > 1e-3)
        if not np.any(ok):
            return None
        i = int(np.flatnonzero(ok)[np.argmax(np.imag(w[ok]))])
        return w[i], v[:, i]

    def sample(self, n=200) -> np.ndarray:
        """(n, 6) states at n uniform times over one period (t = 0 ... T (1 - 1/n))."""
        t = np.arange(n) * (self.period / n)
        return propagate(self.state0, t, self.mu)

    def as_dict(self) -> dict:
        d = {"state0": self.state0.tolist(), "period": self.period, "family": self.family,
             "libration_point": self.libration_point, "branch": self.branch,
             "jacobi": self.jacobi, "closure_error": self.closure_error, "system": self.system.name,
             "mu": self.mu}
        if self.eigenvalues is not None:
            d["stability_index"] = self.stability_index
            d["eigenvalues_abs"] = np.sort(np.abs(self.eigenvalues)).tolist()
        elif "stability_index" in self.info:
            d["stability_index"] = self.info["stability_index"]
        if self.system.time_s:
            d["period_days"] = self.period * self.system.time_s / 86400.0
        return d


# --------------------------------------------------------------------------- first guesses

def libration_distance(mu, point) -> float:
    """gamma: distance of L1 (point=1) or L2 (point=2) from the secondary, in units of the
    primaries' distance (the natural unit of halo amplitudes)."""
    lp = libration_points(mu)[point - 1, 0]
    return abs(lp - (1 - mu))


def _richardson_coefficients(mu, point):
    g = libration_distance(mu, point)
    if point == 1:
        c = [None, None] + [(mu + (-1) ** n * (1 - mu) * g ** (n + 1) / (1 - g) ** (n + 1)) / g ** 3
                            for n in (2, 3, 4)]
    elif point == 2:
        c = [None, None] + [((-1) ** n * mu + (-1) ** n * (1 - mu) * g ** (n + 1) / (1 + g) ** (n + 1))
                            / g ** 3 for n in (2, 3, 4)]
    else:
        raise InputError(f"halo/Lyapunov orbits are implemented about L1 and L2, not L{point}")
    c2, c3, c4 = c[2], c[3], c[4]
    lam = np.sqrt((2 - c2 + np.sqrt((c2 - 2) ** 2 + 4 * (c2 - 1) * (1 + 2 * c2))) / 2)
    k = 2 * lam / (lam ** 2 + 1 - c2)
    return g, c2, c3, c4, lam, k


def linear_lyapunov_guess(system, point, ax) -> tuple[np.ndarray, float]:
    """Linearised planar Lyapunov orbit of x-amplitude ``ax`` (nondimensional): (state0, period)."""
    mu = get_system(system).mu
    g, c2, c3, c4, lam, k = _richardson_coefficients(mu, point)
    xl = libration_points(mu)[point - 1, 0]
    # x = xl - ax cos(lam t), y = k ax sin(lam t): start at the x-axis crossing on the primary side
    return np.array([xl - ax, 0, 0, 0, k * ax * lam, 0]), 2 * np.pi / lam


def richardson_halo_guess(system, point, az, branch="N") -> tuple[np.ndarray, float]:
    """Richardson's third-order halo approximation at the x-z plane crossing with the largest |z|.

    az : out-of-plane amplitude, nondimensional (units of the primaries' distance)
    Returns (state0 (6,), period estimate).
    """
    mu = get_system(system).mu
    g, c2, c3, c4, lam, k = _richardson_coefficients(mu, point)
    d1 = 3 * lam ** 2 / k * (k * (6 * lam ** 2 - 1) - 2 * lam)
    d2 = 8 * lam ** 2 / k * (k * (11 * lam ** 2 - 1) - 2 * lam)
    a21 = 3 * c3 * (k ** 2 - 2) / (4 * (1 + 2 * c2))
    a22 = 3 * c3 / (4 * (1 + 2 * c2))
    a23 = -3 * c3 * lam / (4 * k * d1) * (3 * k ** 3 * lam - 6 * k * (k - lam) + 4)
    a24 = -3 * c3 * lam / (4 * k * d1) * (2 + 3 * k * lam)
    b21 = -3 * c3 * lam / (2 * d1) * (3 * k * lam - 4)
    b22 = 3 * c3 * lam / d1
    d21 = -c3 / (2 * lam ** 2)
    a31 = (-9 * lam / (4 * d2) * (4 * c3 * (k * a23 - b21) + k * c4 * (4 + k ** 2))
           + (9 * lam ** 2 + 1 - c2) / (2 * d2) * (3 * c3 * (2 * a23 - k * b21) + c4 * (2 + 3 * k ** 2)))
    a32 = -1 / d2 * (9 * lam / 4 * (4 * c3 * (k * a24 - b22) + k * c4)
                     + 1.5 * (9 * lam ** 2 + 1 - c2) * (c3 * (k * b22 + d21 - 2 * a24) - c4))
    b31 = 3 / (8 * d2) * (8 * lam * (3 * c3 * (k * b21 - 2 * a23) - c4 * (2 + 3 * k ** 2))
                          + (9 * lam ** 2 + 1 + 2 * c2) * (4 * c3 * (k * a23 - b21) + k * c4 * (4 + k ** 2)))
    b32 = 1 / d2 * (9 * lam * (c3 * (k * b22 + d21 - 2 * a24) - c4)
                    + 3 / 8 * (9 * lam ** 2 + 1 + 2 * c2) * (4 * c3 * (k * a24 - b22) + k * c4))
    d31 = 3 / (64 * lam ** 2) * (4 * c3 * a24 + c4)
    d32 = 3 / (64 * lam ** 2) * (4 * c3 * (a23 - d21) + c4 * (4 + k ** 2))
    den = 2 * lam * (lam * (1 + k ** 2) - 2 * k)
    s1 = (1.5 * c3 * (2 * a21 * (k ** 2 - 2) - a23 * (k ** 2 + 2) - 2 * k * b21)
          - 3 / 8 * c4 * (3 * k ** 4 - 8 * k ** 2 + 8)) / den
    s2 = (1.5 * c3 * (2 * a22 * (k ** 2 - 2) + a24 * (k ** 2 + 2) + 2 * k * b22 + 5 * d21)
          + 3 / 8 * c4 * (12 - k ** 2)) / den
    l1 = -1.5 * c3 * (2 * a21 + a23 + 5 * d21) - 3 / 8 * c4 * (12 - k ** 2) + 2 * lam ** 2 * s1
    l2 = 1.5 * c3 * (a24 - 2 * a22) + 9 / 8 * c4 + 2 * lam ** 2 * s2
    delta = lam ** 2 - c2
    azr = az / g  # Richardson's unit of length is gamma
    ax2 = -(l2 * azr ** 2 + delta) / l1
    if ax2 <= 0:
        raise InputError(f"Richardson's expansion has no halo orbit of Az = {az:g} about L{point} "
                         f"for mu = {mu:g} (try a larger amplitude)")
    axr = np.sqrt(ax2)
    omega = 1 + s1 * axr ** 2 + s2 * azr ** 2
    dm = 1.0 if branch.upper() == "N" else -1.0
    # state at tau1 = 0 (x-z plane crossing with z = dm * Az (1 + ...))
    x = a21 * axr ** 2 + a22 * azr ** 2 - axr + (a23 * axr ** 2 - a24 * azr ** 2) + \
        (a31 * axr ** 3 - a32 * axr * azr ** 2)
    z = dm * azr + dm * d21 * axr * azr * (1 - 3) + dm * (d32 * azr * axr ** 2 - d31 * azr ** 3)
    vy = lam * omega * (k * axr + 2 * (b21 * axr ** 2 - b22 * azr ** 2)
                        + 3 * (b31 * axr ** 3 - b32 * axr * azr ** 2))
    xl = libration_points(mu)[point - 1, 0]
    state = np.array([xl + g * x, 0.0, g * z, 0.0, g * vy, 0.0])
    return state, 2 * np.pi / (lam * omega)


# --------------------------------------------------------------------------- correction

def _half_period_crossing(state, mu, t_guess, rtol, atol, t_min=0.0):
    """Integrate with the STM from the x-z plane to the next y = 0 crossing (half a period).

    The start is on y = 0 itself, so the event asks for the crossing in the direction opposite
    to the initial vy (y first moves away from the plane with the sign of vy). A crossing before
    ``t_min`` (a loop of a poor first guess, not the half period) is skipped by integrating to
    t_min first.
    """
    def crossing(t, y):
        return y[1]

    crossing.terminal = True
    crossing.direction = -1.0 if state[4] > 0 else 1.0
    _, _, sol = propagate_with_stm(state, 3.0 * t_guess, mu, rtol=rtol, atol=atol,
                                   events=crossing)
    t0, phi0 = 0.0, np.eye(6)
    if sol.status == 1 and sol.t_events[0][0] < t_min:
        x1, phi0, _ = propagate_with_stm(state, t_min, mu, rtol=rtol, atol=atol)
        crossing.direction = 0.0
        _, _, sol = propagate_with_stm(x1, 3.0 * t_guess, mu, rtol=rtol, atol=atol,
                                       events=crossing)
        t0 = t_min
    if sol.status != 1 or len(sol.t_events[0]) == 0:
        raise ConvergenceError("the trajectory did not cross the x-z plane again within "
                               f"{3.0 * t_guess:.3g} time units; the first guess is too far off")
    yev = sol.y_events[0][0]
    return t0 + sol.t_events[0][0], yev[:6], yev[6:].reshape(6, 6) @ phi0


def correct_symmetric(state0, system, *, fixed="z", t_guess=None, planar=None, tol=1e-12,
                      max_iter=30, jacobi_target=None, rtol=RTOL,
                      atol=ATOL) -> PeriodicOrbit:
    """Differentially correct an x-z-plane-symmetric periodic orbit.

    Parameters
    ----------
    state0 : (6,) first guess (x, 0, z, 0, vy, 0)
    fixed : what is held: "z" (halo: z0 held, x0 and vy0 corrected; Howell 1984), "x" (x0 held;
        planar orbits: vy0 corrected), or "jacobi" (the Jacobi constant held at
        ``jacobi_target``; x0, vy0 and, for halos, z0 corrected)
    t_guess : approximate half period (default from the linearisation, about pi / 2)
    planar : treat as planar Lyapunov (z = vz = 0); default: z0 == 0

    Returns a :class:`PeriodicOrbit` (without monodromy; call :func:`monodromy`), with
    ``closure_error`` = |x(T) - x(0)| from a full-period integration.
    Raises ConvergenceError when the corrector does not converge.
    """
    sysm = get_system(system)
    mu = sysm.mu
    s = np.array(state0, dtype=np.float64).copy()
    s[[1, 3, 5]] = 0.0
    if planar is None:
        planar = s[2] == 0.0
    t_half = t_guess if t_guess is not None else 1.5
    t_min = 0.5 * t_half  # crossings much earlier than the expected half period are loops
    history = []
    for it in range(max_iter):
        t_half, xf, phi = _half_period_crossing(s, mu, t_half, rtol, atol, t_min=t_min)
        f = eom(xf, mu)
        # residuals at the crossing: vx (and vz) must vanish; the Jacobian columns carry the
        # crossing-time correction dt = -(dy_f / vy_f)
        rows = [3] if planar else [3, 5]
        res = xf[rows].copy()
        if fixed == "jacobi":
            if jacobi_target is None:
                raise InputError("fixed='jacobi' needs jacobi_target")
            idx = [0, 4] if planar else [0, 2, 4]
        elif planar:
            idx = [4]
        elif fixed in ("z", "x"):
            idx = [0, 4] if fixed == "z" else [2, 4]
        else:
            raise InputError(f"fixed must be 'z', 'x' or 'jacobi', not {fixed!r}")
        jac = np.array([[phi[r, c] - f[r] / f[1] * phi[1, c] for c in idx] for r in rows])
        if fixed == "jacobi":
            res = np.r_[res, jacobi(s, mu) - jacobi_target]
            jac = np.vstack([jac, jacobi_gradient(s, mu)[idx]])
        err = float(np.max(np.abs(res)))
        history.append(err)
        if err < tol:
            # family tangent: how the free coordinates move per unit of the held quantity
            tangent = np.zeros(6)
            if fixed == "jacobi":
                e = np.zeros(len(idx))
                e[-1] = 1.0
                tangent[idx] = np.linalg.solve(jac, e)
            else:
                pj = 0 if (planar or fixed == "x") else 2
                col = np.array([phi[r, pj] - f[r] / f[1] * phi[1, pj] for r in rows])
                tangent[pj] = 1.0
                tangent[idx] = np.linalg.solve(jac, -col)
            break
        step = np.linalg.solve(jac, -res)
        # damp huge steps (first guesses far from the family)
        scale = min(1.0, 0.05 / max(np.max(np.abs(step)), 1e-300))
        s[idx] += scale * step
    else:
        raise ConvergenceError(f"differential correction did not converge in {max_iter} "
                               f"iterations (last |vx, vz| at the crossing = {history[-1]:.2e}); "
                               "try a smaller amplitude step or a better first guess")
    period = 2 * t_half
    xT = propagate(s, [period], mu, rtol=rtol, atol=atol)[0]
    return PeriodicOrbit(state0=s, period=period, system=sysm, jacobi=float(jacobi(s, mu)),
                         closure_error=float(np.linalg.norm(xT - s)),
                         info={"iterations": it + 1, "crossing_residuals": history,
                               "fixed": "x" if planar and fixed != "jacobi" else fixed,
                               "half_period_state": xf.copy(), "tangent": tangent})


def lyapunov_orbit(system, point=1, ax=None, *, x0=None, tol=1e-12) -> PeriodicOrbit:
    """Planar Lyapunov orbit about L1/L2.

    ax : x-amplitude from the libration point, nondimensional (default 0.01 of gamma scale)
    x0 : or the x coordinate of the x-axis crossing on the primary side (held fixed)
    """
    sysm = get_system(system)
    g = libration_distance(sysm.mu, point)
    if x0 is None:
        ax = 0.02 * g if ax is None else float(ax)
        guess, T = linear_lyapunov_guess(sysm, point, ax)
    else:
        xl = libration_points(sysm.mu)[point - 1, 0]
        guess, T = linear_lyapunov_guess(sysm, point, xl - float(x0))
    orb = correct_symmetric(guess, sysm, fixed="x", t_guess=T / 2, planar=True, tol=tol)
    return replace(orb, family="lyapunov", libration_point=point, branch="")


def halo_orbit(system, point=2, az=None, branch="S", *, tol=1e-12, max_step=None) -> PeriodicOrbit:
    """Halo orbit about L1/L2 with out-of-plane amplitude ``az`` (nondimensional; z0 at the x-z
    crossing is held fixed at the corrected value of Richardson's guess).

    For amplitudes where Richardson's expansion is poor, the orbit is reached by continuation in
    z0 from a small halo (steps of at most ``max_step``, default 0.25 gamma).
    """
    sysm = get_system(system)
    mu = sysm.mu
    g = libration_distance(mu, point)
    az = 0.2 * g if az is None else float(az)
    branch = branch.upper()
    if branch not in ("N", "S"):
        raise InputError(f"halo branch must be 'N' (northern) or 'S' (southern), not {branch!r}")
    max_step = 0.25 * g if max_step is None else max_step
    # Richardson's guess is good for small halos; larger ones are reached by continuation
    try:
        guess, T = richardson_halo_guess(sysm, point, az, "N")
        orb = correct_symmetric(guess, sysm, fixed="z", t_guess=T / 2, tol=tol, max_iter=12)
    except (ConvergenceError, InputError):
        guess, T = richardson_halo_guess(sysm, point, min(az, 0.3 * g), "N")
        orb = correct_symmetric(guess, sysm, fixed="z", t_guess=T / 2, tol=tol)
    orb = _normalise_halo(orb, branch, tol)
    orb = replace(orb, family="halo", libration_point=point, branch=branch)
    if abs(abs(orb.state0[2]) - az) > 1e-15:
        orb = continue_family(orb, "z", abs(az) * np.sign(orb.state0[2]), max_step=max_step)[-1]
    return orb


def _normalise_halo(orb, branch, tol):
    """Start the orbit at its x-z crossing with the largest |z| and mirror it (z -> -z, a symmetry
    of the CR3BP) so that z > 0 there for the northern and z < 0 for the southern branch
    (Howell 1984 / JPL catalogue naming: the branch is the side of the largest excursion)."""
    other = orb.info["half_period_state"]
    state = orb.state0 if abs(orb.state0[2]) >= abs(other[2]) else other.copy()
    if (state[2] > 0) != (branch == "N"):
        state = state * np.array([1, 1, -1, 1, 1, -1])
    return correct_symmetric(state, orb.system, fixed="z", t_guess=orb.period / 2, tol=tol)


# --------------------------------------------------------------------------- monodromy

def monodromy(orbit: PeriodicOrbit, *, rtol=RTOL, atol=ATOL) -> PeriodicOrbit:
    """Integrate the STM over one period; store ``monodromy`` and ``eigenvalues`` on the orbit."""
    xT, phi, _ = propagate_with_stm(orbit.state0, orbit.period, orbit.mu, rtol=rtol, atol=atol)
    orbit.monodromy = phi
    orbit.eigenvalues = np.linalg.eigvals(phi)
    orbit.closure_error = float(np.linalg.norm(xT - orbit.state0))
    return orbit


def stability(orbit: PeriodicOrbit) -> dict:
    """Stability summary: stability index, eigenvalue moduli, whether a centre pair exists and
    its rotation angle (rad) -- the torus family's starting rotation number."""
    if orbit.eigenvalues is None:
        monodromy(orbit)
    ev = orbit.eigenvalues
    cp = orbit.center_eigenpair()
    return {"stability_index": orbit.stability_index,
            "max_abs_eigenvalue": float(np.max(np.abs(ev))),
            "eigenvalues": [complex(e) for e in ev],
            "has_center_pair": cp is not None,
            "center_angle": float(np.angle(cp[0])) if cp is not None else None,
            "symplectic_check": float(abs(np.prod(ev)) - 1.0)}


# --------------------------------------------------------------------------- continuation

def continue_family(orbit: PeriodicOrbit, parameter="z", target=None, *, steps=None,
                    max_step=None, tol=1e-12) -> list[PeriodicOrbit]:
    """Natural-parameter continuation of a symmetric family in x0 ("x"), z0 ("z", the halo
    amplitude) or the Jacobi constant ("jacobi").

    Goes from ``orbit`` to the orbit whose parameter equals ``target`` in equal steps no larger
    than ``max_step`` (or in ``steps`` steps), with the corrector's family tangent as predictor
    (halo and Lyapunov orbits are so unstable that a constant guess for the other coordinates
    can miss the half-period crossing); a failed correction halves the step (down to 1/64 of
    it). Returns the list of orbits (the last reaches target).
    """
    if parameter not in ("x", "z", "jacobi"):
        raise InputError(f"continuation parameter must be 'x', 'z' or 'jacobi', not "
                         f"{parameter!r}")
    planar = orbit.state0[2] == 0.0
    if planar and parameter == "z":
        raise InputError("a planar Lyapunov family continues in x or jacobi, not z")
    if target is None:
        raise InputError("continue_family needs a target value of the parameter")

    def value_of(o):
        return o.jacobi if parameter == "jacobi" else o.state0[{"x": 0, "z": 2}[parameter]]

    start = value_of(orbit)
    span = target - start
    if max_step is None:
        max_step = abs(span) / (steps or 10)
    n = max(1, int(np.ceil(abs(span) / max_step)) if steps is None else int(steps))
    h = span / n
    family = [orbit]
    value = start
    min_h = abs(h) / 64
    # x0 / z0 are held exactly; the Jacobi constant only to the corrector tolerance
    reached = 10 * tol if parameter == "jacobi" else 1e-15 * max(1.0, abs(target))
    budget = 100 * n + 100
    while abs(target - value) > reached:
        budget -= 1
        if budget < 0:
            raise ConvergenceError(f"continuation in {parameter} did not reach {target} "
                                   f"(stopped at {value})")
        h = np.sign(span) * min(abs(h), abs(target - value))
        prev = family[-1]
        tangent = prev.info.get("tangent")
        if tangent is None or prev.info.get("fixed") != parameter:
            # the orbit came from another corrector: get the tangent for this parameter
            prev = correct_symmetric(prev.state0, prev.system, fixed=parameter,
                                     t_guess=prev.period / 2, planar=planar, tol=tol,
                                     jacobi_target=prev.jacobi)
            prev = replace(prev, family=orbit.family, libration_point=orbit.libration_point,
                           branch=orbit.branch)
            tangent = prev.info["tangent"]
        guess = prev.state0 + h * tangent
        if parameter != "jacobi":
            guess[{"x": 0, "z": 2}[parameter]] = value + h
        try:
            new = correct_symmetric(guess, prev.system, fixed=parameter, t_guess=prev.period / 2,
                                    planar=planar, tol=tol, jacobi_target=value + h)
        except ConvergenceError:
            h /= 2
            if abs(h) < min_h:
                raise
            continue
        new = replace(new, family=orbit.family, libration_point=orbit.libration_point,
                      branch=orbit.branch)
        family.append(new)
        value = value_of(new)
    return family
