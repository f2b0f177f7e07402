"""The denoised positions of noisy clouds (torus_core.denoise): accurate along the surface."""
import numpy as np
import pytest
from scipy.spatial import cKDTree

from torus_core.datasets import standard_torus
from torus_core.denoise import WIDE_MAX_TURN, denoised_points

SEEDS = (0, 1, 2)


def _closest_on_torus(p, R=2.0, r=1.0):
    """(N, 3) closest points on the standard torus (R, r) to the points p (N, 3)."""
    phi = np.arctan2(p[:, 1], p[:, 0])
    theta = np.arctan2(p[:, 2], np.hypot(p[:, 0], p[:, 1]) - R)
    return np.column_stack([(R + r * np.cos(theta)) * np.cos(phi),
                            (R + r * np.cos(theta)) * np.sin(phi), r * np.sin(theta)])


def _noisy(seed, sigma, n=2000, R=2.0, r=1.0):
    p, _, _ = standard_torus(n, R=R, r=r, sampling="area", seed=seed)
    spacing = np.median(cKDTree(p).query(p, 2)[0][:, 1])
    return p + np.random.default_rng(seed).normal(scale=sigma * spacing, size=p.shape), spacing


def _normal_errors(seed):
    """Per point (offset from the surface above 0.15 spacings): the tangential error of its
    denoised position (closest point of the foot against that of the noisy point) over its
    offset, i.e. the error of the normal it was projected along; new code and quadrics only."""
    x, spacing = _noisy(seed, 0.3)
    truth = _closest_on_torus(x)
    offset = np.linalg.norm(x - truth, axis=1)
    far = offset > 0.15 * spacing
    out = []
    for wide in (None, 0):
        f = denoised_points(x) if wide is None else denoised_points(x, wide=0)
        along = np.linalg.norm(_closest_on_torus(f) - truth, axis=1)
        out.append(along[far] / offset[far])
    return out


def test_wide_fit_cuts_the_normal_error_by_a_third_on_noise_of_0_3_spacings():
    # the folds against the closest-point angles come from pairs closer along the surface than
    # (offset x normal error); measured over seeds 0-19: median 0.019 -> 0.013
    new, old = (np.concatenate(v) for v in zip(*(_normal_errors(s) for s in SEEDS)))
    assert np.median(new) < 0.0145 < 0.017 < np.median(old)
    assert np.quantile(new, 0.9) < 0.8 * np.quantile(old, 0.9)


@pytest.mark.parametrize("seed", SEEDS)
def test_wide_fit_puts_points_closer_to_the_surface(seed):
    # the denoised points' distance to the true surface: median 0.07 -> 0.04 spacings
    x, spacing = _noisy(seed, 0.3)
    new, old = (np.linalg.norm(f - _closest_on_torus(f), axis=1) / spacing
                for f in (denoised_points(x), denoised_points(x, wide=0)))
    assert np.median(new) < 0.05 < 0.06 < np.median(old)
    assert np.quantile(new, 0.99) < np.quantile(old, 0.99) < 0.3


@pytest.mark.parametrize("seed", SEEDS)
def test_thin_tube_keeps_the_quadric_feet(seed):
    # a tube about 15 points around: the wide neighbourhood reaches around it (beyond
    # WIDE_MAX_TURN), so no wide fit; all points keep their quadric feet, none is mixed
    x, _ = _noisy(seed, 0.2, R=1.0, r=0.1)
    np.testing.assert_array_equal(denoised_points(x), denoised_points(x, wide=0))
    assert WIDE_MAX_TURN < np.pi
