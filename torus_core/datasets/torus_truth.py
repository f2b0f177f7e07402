"""Ground truth of a generated CR3BP torus: the invariant circle flowed, as a spectral surface.

The torus of an invariant circle u(theta) (stroboscopic time T, rotation number rho) is
X(a, b) = phi_{a T}(u(2 pi (b - a rho / 2 pi))) in the turns (a, b) of the generator's angles
(theta_0, theta_1) / 2 pi. It is sampled on a uniform n_a x n_b grid (one propagation per a)
and interpolated by its 2D FFT, which converges geometrically for these analytic tori. Used to
measure how far modelled states are from the true torus (independently of torus_core's meshing
and surface models).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .cr3bp import propagate

__all__ = ["TrueTorus", "true_torus"]


@dataclass
class TrueTorus:
    """Trigonometric interpolant of the true torus.

    coefficients : (n_a, n_b, 6) complex, 2D FFT of the grid divided by its size
    size : RMS distance of the grid states from their mean (6D, nondimensional): "torus size"
    """

    coefficients: np.ndarray
    size: float

    def _waves(self, ab):
        na, nb = self.coefficients.shape[:2]
        ka, kb = np.fft.fftfreq(na, 1.0 / na), np.fft.fftfreq(nb, 1.0 / nb)
        ea = np.exp(2j * np.pi * ab[:, :1] * ka)  # (M, na)
        eb = np.exp(2j * np.pi * ab[:, 1:] * kb)  # (M, nb)
        return ka, kb, ea, eb

    def evaluate(self, ab, derivative=None) -> np.ndarray:
        """(M, 6) states at (M, 2) turns (a, b); ``derivative`` 0 or 1: d/da or d/db."""
        ab = np.asarray(ab, dtype=np.float64).reshape(-1, 2)
        ka, kb, ea, eb = self._waves(ab)
        if derivative == 0:
            ea = ea * (2j * np.pi * ka)
        elif derivative == 1:
            eb = eb * (2j * np.pi * kb)
        return np.real(np.einsum("ma,mb,abd->md", ea, eb, self.coefficients))

    def distance(self, states, guess_ab, iterations=8) -> np.ndarray:
        """(M,) 6D distance of ``states`` to the torus, by Gauss-Newton from ``guess_ab``."""
        x = np.asarray(states, dtype=np.float64)
        q = np.array(guess_ab, dtype=np.float64).reshape(-1, 2)
        for _ in range(iterations):
            r = self.evaluate(q) - x
            ja, jb = self.evaluate(q, 0), self.evaluate(q, 1)
            g = np.stack([np.stack([np.sum(ja * ja, 1), np.sum(ja * jb, 1)], -1),
                          np.stack([np.sum(ja * jb, 1), np.sum(jb * jb, 1)], -1)], -2)
            b = -np.stack([np.sum(ja * r, 1), np.sum(jb * r, 1)], -1)
            q = q + np.clip(np.linalg.solve(g, b[..., None])[..., 0], -0.02, 0.02)
        return np.linalg.norm(self.evaluate(q) - x, axis=1)

    def nearest_grid_angles(self, states, n=(96, 48)) -> np.ndarray:
        """(M, 2) turns of the nearest point of an n[0] x n[1] grid (a start for distance)."""
        from scipy.spatial import cKDTree

        a, b = np.meshgrid(np.arange(n[0]) / n[0], np.arange(n[1]) / n[1], indexing="ij")
        ab = np.column_stack([a.ravel(), b.ravel()])
        _, i = cKDTree(self.evaluate(ab)).query(np.asarray(states, dtype=np.float64))
        return ab[i]


def true_torus(circle, n_a=96, n_b=32) -> TrueTorus:
    """The torus of ``circle`` (an :class:`~torus_core.datasets.qp_torus.InvariantCircle`)
    on an n_a x n_b grid of its angles (n_a propagations of n_b states, DOP853 1e-12)."""
    turns = circle.rho / (2 * np.pi)
    grid = np.empty((n_a, n_b, 6))
    b = np.arange(n_b) / n_b
    for i in range(n_a):
        a = i / n_a
        start = circle.evaluate(2 * np.pi * (b - a * turns))
        grid[i] = start if i == 0 else propagate(start, [a * circle.period], circle.mu)[:, 0]
    flat = grid.reshape(-1, 6)
    size = float(np.sqrt(np.mean(np.sum((flat - flat.mean(0)) ** 2, 1))))
    return TrueTorus(np.fft.fft2(grid, axes=(0, 1)) / (n_a * n_b), size)
