"""Robustness of the default settings (issue 11): families of realistic clouds, several seeds
each, meshed with ``mesh_torus(points)`` and nothing else; folds are counted against the true
angles of the generator. Heavy grids (10^4 points, all amplitudes) live in
benchmarks/robustness.py."""
import numpy as np
import pytest
from scipy.spatial import cKDTree

from torus_core import (DisconnectedGraphError, InputError, NotATorusError, UnderSampledError,
                        mesh_torus, validate)
from torus_core.attempts import Attempt, candidates
from torus_core.coarse import subsample
from torus_core.datasets import clifford_torus, flat_torus, standard_torus
from torus_core.graph import DUPLICATE_TOLERANCE, auto_scale, knn_graph, neighbour_table
from torus_core.homology import POINTS_AROUND_NEEDED, hole_likeness, thin_loop_estimate
from torus_core.one_forms import graph_laplacian, solve_laplacian
from torus_core.validation import count_parameter_folds

from _clouds import sphere

KM = [1.0, 1.0, 1.0, 1e-7, 1e-7, 1e-7]  # positions ~1, velocities ~1e-7: spreads 10^7 apart
SEEDS = (0, 1, 2)


def assert_good_torus(mesh, points, angles):
    """Closed, oriented, genus 1 on all distinct points, no fold against the true angles."""
    report = validate(mesh.vertices, mesh.faces)
    assert report.is_torus, report.summary()
    assert mesh.n_vertices + mesh.diagnostics["merged_duplicates"] == len(points)
    np.testing.assert_array_equal(mesh.vertices, np.asarray(points)[mesh.input_index])
    assert count_parameter_folds(mesh.faces, angles[mesh.input_index]) == 0


# --------------------------------------------------------------------------- scale="auto"

@pytest.mark.parametrize("seed", SEEDS)
def test_auto_scale_finds_unit_groups_and_is_invariant(seed):
    p, _, _ = flat_torus(500, dim=6, seed=seed)
    rng = np.random.default_rng(seed)
    pos, vel = 10.0 ** rng.uniform(-3, 5, 2)
    if abs(np.log10(pos / vel)) < 3:
        vel = pos * 1e-5
    q = p * np.r_[[pos] * 3, [vel] * 3]
    choice = auto_scale(q)
    assert sorted(map(sorted, choice.groups)) == [[0, 1, 2], [3, 4, 5]]
    assert choice.noise == []
    scaled = q * choice.factors
    # a change of units of either group gives the same cloud up to one common factor
    again = q * np.r_[[7.0] * 3, [0.5] * 3]
    scaled2 = again * auto_scale(again).factors
    ratio = scaled2 / scaled
    np.testing.assert_allclose(ratio, ratio[0, 0], rtol=1e-9)
    sd = scaled.std(axis=0)
    assert sd.max() / sd.min() < 3  # the unit groups now have comparable spreads


@pytest.mark.parametrize("seed", SEEDS)
def test_auto_scale_leaves_one_unit_clouds_and_noise_columns_alone(seed):
    # a thin torus: z spread ~40 times smaller than x, y, but the same unit
    p, _, _ = standard_torus(800, R=1.0, r=0.05, sampling="area", seed=seed)
    assert np.all(auto_scale(p).factors == 1.0)
    p, _, _ = standard_torus(800, sampling="area", seed=seed)
    # noise of 1e-6 on a constant column: its own unit group, but noise, not a coordinate
    noisy = np.c_[p, 5.0 + 1e-6 * np.random.default_rng(seed).normal(size=len(p))]
    choice = auto_scale(noisy)
    assert choice.noise == [3] and np.all(choice.factors == choice.factors[0])
    assert "noise column(s) dim_3 left unscaled" in choice.description
    # 1e-9: below NUMERICAL_SPREAD of the others, numerically constant
    noisy[:, 3] = 5.0 + 1e-9 * np.random.default_rng(seed).normal(size=len(p))
    choice = auto_scale(noisy)
    assert choice.noise == [3] and np.all(choice.factors == choice.factors[0])
    assert "numerically constant column(s) dim_3" in choice.description


@pytest.mark.parametrize("seed", SEEDS)
def test_mixed_units_mesh_with_defaults(seed):
    p, a, _ = flat_torus(700, dim=6, scale=KM, seed=seed)
    mesh = mesh_torus(p)
    assert_good_torus(mesh, p, a)
    assert mesh.diagnostics["scale"].startswith("auto: per-unit-group scaling")
    f = np.array(mesh.diagnostics["scale_factors"])
    assert 1e6 < f[3] / f[0] < 1e8


def test_cr3bp_km_cloud_meshes_with_defaults(em_km):
    for points, angles in em_km:
        mesh = mesh_torus(points)
        assert_good_torus(mesh, points, angles)
        assert "per-unit-group" in mesh.diagnostics["scale"]


def test_scale_none_still_available_and_reported():
    p, a, _ = clifford_torus(500, seed=3)
    mesh = mesh_torus(p, scale="none")
    assert mesh.diagnostics["scale"] == "none"
    with pytest.raises(InputError, match="auto"):
        mesh_torus(p, scale="bogus")


# --------------------------------------------------------------------------- duplicates, columns

@pytest.mark.parametrize("seed", SEEDS)
def test_near_duplicates_are_merged_within_the_stated_tolerance(seed):
    p, a, _ = clifford_torus(700, seed=seed)
    rng = np.random.default_rng(seed)
    rows = rng.choice(len(p), 6, replace=False)
    near = p[rows] + 1e-12 * rng.normal(size=(6, 4))  # far inside the tolerance
    far = p[rows[:2]] + 1e-2 * rng.normal(size=(2, 4))  # outside it: real points
    q = np.r_[p, near, p[rows[:1]], far]
    ang = np.r_[a, a[rows], a[rows[:1]], a[rows[:2]]]
    mesh = mesh_torus(q)
    assert mesh.diagnostics["merged_duplicates"] == 7
    assert 0 < mesh.diagnostics["duplicate_radius"] < 1e-4
    assert set(mesh.input_index) >= set(range(len(p)))  # the first of each pair is kept
    assert mesh.n_vertices == len(p) + 2
    report = validate(mesh.vertices, mesh.faces)
    assert report.is_torus
    assert count_parameter_folds(mesh.faces, ang[mesh.input_index]) <= 4  # the 2 far extras
    assert DUPLICATE_TOLERANCE <= 1e-5


@pytest.mark.parametrize("seed", SEEDS)
def test_near_constant_column_does_not_fold(seed):
    p, a, _ = standard_torus(900, sampling="area", seed=seed)
    q = np.c_[p, 5.0 + 1e-9 * np.random.default_rng(seed).normal(size=len(p))]
    mesh = mesh_torus(q)
    assert_good_torus(mesh, q, a)


@pytest.mark.parametrize("seed", SEEDS)
def test_numerically_constant_column_is_left_unscaled(seed):
    # 1e-12 x (a smooth function of the point + round-off noise): no geometry at double
    # precision; scaled up to the others' spread it would be a fourth, noisy coordinate
    p, a, _ = standard_torus(1500, sampling="area", seed=seed)
    rng = np.random.default_rng(seed)
    w = 3.0 + 1e-12 * (np.sin(p[:, 0]) * p[:, 2] + 0.3 * rng.normal(size=len(p)))
    q = np.c_[p, w]
    choice = auto_scale(q, ["x", "y", "z", "w"])
    assert 3 in choice.noise and np.all(choice.factors == choice.factors[0])
    assert "numerically constant column(s) w" in choice.description
    mesh = mesh_torus(q, columns=["x", "y", "z", "w"])
    assert_good_torus(mesh, q, a)
    assert "numerically constant column(s) w" in mesh.diagnostics["scale"]


@pytest.fixture(scope="module")
def em_circle_02():
    from torus_core.datasets.robustness import cr3bp_circle

    return cr3bp_circle("earth-moon", 0.2)


@pytest.mark.parametrize("theta0", (0.0, 2.4, 4.8))
def test_cr3bp_cloud_with_its_jacobi_column(em_circle_02, theta0):
    # the generator's jacobi column: spread ~1e-12 (integration round-off on a conserved
    # quantity); was scaled by 2e11 and refused
    from torus_core.datasets import sample_torus

    s = sample_torus(em_circle_02, 3000, sampling="trajectory", theta0=theta0)
    q = np.c_[s.points, s.jacobi]
    assert 0 < np.ptp(s.jacobi) < 1e-10
    mesh = mesh_torus(q, columns=list(s.columns) + ["jacobi"])
    assert_good_torus(mesh, q, s.angles)
    assert "numerically constant column(s) jacobi" in mesh.diagnostics["scale"]
    assert mesh.diagnostics["scale_factors"][-1] == mesh.diagnostics["scale_factors"][0]


@pytest.mark.parametrize("seed", SEEDS)
def test_fold_test_is_scale_invariant(seed):
    p, a, _ = standard_torus(600, sampling="area", seed=seed)
    mesh = mesh_torus(p)
    rng = np.random.default_rng(seed)
    # changes of units: of everything, or of z alone by orders of magnitude (its own unit)
    for factors in (np.r_[1.0, 1.0, 1e-6], np.r_[1e4, 1e4, 1e4], np.r_[1, 1, 10.0 ** rng.uniform(3, 6)]):
        assert validate(mesh.vertices * factors, mesh.faces).folded_edges == 0
    # a noise column blown up to the others' spread would fold; the auto metric leaves it alone
    q = np.c_[p[mesh.input_index], 1e-9 * rng.normal(size=mesh.n_vertices)]
    assert validate(q, mesh.faces).folded_edges == 0


# --------------------------------------------------------------------------- noise

def _noise_cloud(sigma, seed):
    from torus_core.datasets.robustness import make_cloud, robustness_grid

    cell = {c.p["sigma"]: c for c in robustness_grid() if c.family == "noise"}[sigma]
    return make_cloud(cell, seed)


@pytest.mark.parametrize("sigma", (0.1, 0.2, 0.3))
@pytest.mark.parametrize("seed", SEEDS)
def test_noisy_standard_torus_meshes_on_the_noisy_points(sigma, seed):
    # Gaussian noise of sigma x the median spacing; the truth of a noisy point is the angles
    # of its closest point on the torus (make_cloud's noise family)
    cloud = _noise_cloud(sigma, seed)
    p = cloud.points
    closest = np.column_stack([np.arctan2(p[:, 1], p[:, 0]),
                               np.arctan2(p[:, 2], np.hypot(p[:, 0], p[:, 1]) - 2.0)])
    np.testing.assert_allclose(np.cos(cloud.angles - closest), 1.0, atol=1e-12)
    mesh = mesh_torus(p)
    assert mesh.diagnostics["noise"]["denoised"]
    assert mesh.diagnostics["noise"]["residual_over_spacing"] > 0.5 * sigma
    # the vertices are the noisy input points, unmoved, and all of them
    np.testing.assert_array_equal(mesh.vertices, p[mesh.input_index])
    assert mesh.n_vertices == len(p)
    r = validate(mesh.vertices, mesh.faces)
    assert r.closed and r.vertex_manifold and r.consistently_oriented and r.genus == 1
    assert r.unreferenced_vertices == 0 and r.n_components == 1
    # validate() (and so 'torus-mesh check') judges the spikes as the pipeline did: no folds
    assert r.folded_edges == 0 and r.is_torus
    # zero folds against the closest-point angles (at 0.3 x spacing seed 2 folded one
    # triangle, at a pair 0.026 spacings apart, before the wide fits of torus_core.denoise)
    assert count_parameter_folds(mesh.faces, closest[mesh.input_index]) == 0


@pytest.mark.parametrize("seed", SEEDS)
def test_clean_clouds_are_not_denoised(seed):
    from torus_core.denoise import estimate_noise

    for p in (standard_torus(2000, sampling="area", seed=seed)[0],
              standard_torus(400, sampling="angle", seed=seed)[0],
              standard_torus(2000, R=1.0, r=0.05, sampling="area", seed=seed)[0],
              clifford_torus(800, seed=seed)[0]):
        assert not estimate_noise(p).noisy
    # noise at 0.05 x spacing is measured as noise
    p, _, _ = standard_torus(2000, sampling="area", seed=seed)
    spacing = np.median(cKDTree(p).query(p, 2)[0][:, 1])
    noisy = p + np.random.default_rng(seed).normal(scale=0.05 * spacing, size=p.shape)
    assert estimate_noise(noisy).noisy


@pytest.mark.parametrize("seed", SEEDS)
def test_the_noise_test_skips_the_second_fit_only_where_the_first_says_clean(seed):
    from torus_core.denoise import NOISE_RESIDUAL, estimate_noise

    p, _, _ = standard_torus(2000, sampling="area", seed=seed)
    spacing = np.median(cKDTree(p).query(p, 2)[0][:, 1])
    clean = estimate_noise(p)
    assert clean.residual <= NOISE_RESIDUAL and clean.growth is None and not clean.noisy
    # a residual above the threshold needs the growth (noise keeps it between 0.7 and 1.15)
    for sigma in (0.05, 0.2):
        q = p + np.random.default_rng(seed).normal(scale=sigma * spacing, size=p.shape)
        est = estimate_noise(q)
        assert est.residual > NOISE_RESIDUAL and est.noisy
        assert 0.7 < est.growth < 1.15


# --------------------------------------------------------------------------- sparse, thin, grids

@pytest.mark.parametrize("seed", SEEDS)
def test_sparse_standard_torus_uniform_in_angle(seed):
    p, a, _ = standard_torus(400, sampling="angle", seed=seed)
    assert_good_torus(mesh_torus(p), p, a)


@pytest.mark.parametrize("seed", (0, 1))
def test_sparse_4d_torus_of_revolution(seed):
    rng = np.random.default_rng(seed)
    a, b = rng.uniform(0, 2 * np.pi, (2, 1500))
    p = np.column_stack([(2 + np.cos(b)) * np.cos(a), (2 + np.cos(b)) * np.sin(a), np.sin(b),
                         np.cos(b)])
    assert_good_torus(mesh_torus(p), p, np.column_stack([a, b]))


@pytest.mark.parametrize("seed", SEEDS)
def test_thin_torus(seed):
    # about 15 points around the thinner loop
    p, a, _ = standard_torus(1500, R=1.0, r=0.15, sampling="area", seed=seed)
    assert_good_torus(mesh_torus(p), p, a)


@pytest.mark.parametrize("seed", (0, 1))
def test_regular_stride_subsample_of_a_grid(seed):
    # every 2.5th point of a 100 x 50 angle grid: rows of 20 points, 4x closer along them
    rng = np.random.default_rng(seed)
    i = np.arange(5000)
    a = 2 * np.pi * (i // 50) / 100 + rng.uniform(0, 1)
    b = 2 * np.pi * (i % 50) / 50
    keep = np.unique((np.arange(2000) * 2.5).astype(int))
    p = np.column_stack([(2 + np.cos(b)) * np.cos(a), (2 + np.cos(b)) * np.sin(a), np.sin(b)])
    with pytest.raises(DisconnectedGraphError):
        mesh_torus(p[keep], k=10)  # the paper's graph alone falls apart into rows
    mesh = mesh_torus(p[keep])
    assert_good_torus(mesh, p[keep], np.column_stack([a, b])[keep])
    assert mesh.diagnostics["attempts"][0]["refused"] and mesh.diagnostics["k"] > 10


# --------------------------------------------------------------------------- attempts, refusals

def test_explicit_k_means_exactly_that_k():
    p, a, _ = clifford_torus(500, seed=4)
    mesh = mesh_torus(p, k=12)
    assert mesh.diagnostics["k"] == 12 and len(mesh.diagnostics["attempts"]) == 1
    assert candidates(7, fast=False) == [Attempt(7)]
    assert {s.k for s in candidates(7, fast=True)} == {7}  # only the subsample grows
    with pytest.raises(NotATorusError) as e:
        mesh_torus(sphere(600), k=10)
    assert "tried" not in str(e.value)


def test_refusal_lists_what_was_tried():
    with pytest.raises(NotATorusError) as e:
        mesh_torus(sphere(600))
    msg = str(e.value)
    assert "sphere" in msg and "tried" in msg and "k=10" in msg and "k=14" in msg


@pytest.mark.parametrize("seed", (0, 1))
def test_under_sampled_thin_torus_is_refused_in_numbers(seed):
    # r / R = 0.02 at 1000 points: about 5 points around the tube
    p, _, _ = standard_torus(1000, R=1.0, r=0.02, sampling="area", seed=seed)
    est = thin_loop_estimate(p)
    assert est is not None and 3 < est.points_around < 7
    assert 2000 < est.points_needed < 8000  # (9 / 4.6)^2 x 1000 = 3,800 expected
    with pytest.raises(UnderSampledError) as e:
        mesh_torus(p)
    msg = str(e.value)
    assert f"needs about {POINTS_AROUND_NEEDED}" in msg and "points around" in msg
    assert "locally three-dimensional" not in msg


def test_refusal_at_the_limit_reads_without_contradiction():
    from torus_core.homology import ThinLoop, under_sampled_error

    msg = str(under_sampled_error(ThinLoop(9.4, 0.3, 1834), 2000))
    # not "about 9 around; needs about 9: about 1,800 points (now 2000)"
    assert "about 9.4 points around" in msg and "at the limit" in msg
    assert "about 3,300 points (12 around)" in msg  # 2000 x (12 / 9.4)^2 = 3,259
    low = str(under_sampled_error(ThinLoop(5.0, 0.3, 6480), 2000))
    assert "about 5 points around" in low and "about 6,500 points" in low


def test_barely_sampled_clouds_try_smaller_neighbourhoods_next():
    from torus_core.attempts import thin_loop_first

    rest = candidates(None, fast=False)[1:]  # after k = 10 was refused
    assert [s.k for s in rest] == [14, 10, 8, 12, 18, 6]
    assert [s.k for s in thin_loop_first(rest)] == [8, 14, 10, 12, 18, 6]


def test_under_sampled_clouds_are_refused_after_fewer_attempts():
    import time

    from torus_core.attempts import MIN_ATTEMPTS, MIN_ATTEMPTS_THIN, run_attempts

    def refuse(setting, calls):
        calls.append(setting)
        time.sleep(0.05)  # equal times: the 3x budget alone would stop after 3
        raise NotATorusError("no loops")

    counts = []
    for plan in (None, lambda e, rest: (rest, MIN_ATTEMPTS_THIN)):
        calls = []
        with pytest.raises(NotATorusError) as e:
            run_attempts(lambda s: refuse(s, calls), candidates(None, fast=False), 1000,
                         replan=plan)
        assert f"tried {len(calls)} settings" in str(e.value)
        counts.append(len(calls))
    assert counts[0] >= MIN_ATTEMPTS and MIN_ATTEMPTS_THIN <= counts[1] <= 3


def test_subsample_floor_keeps_the_thin_loop():
    from torus_core.attempts import subsample_floor

    assert subsample_floor(None, 10000) is None
    assert subsample_floor(30.0, 10000) is None  # 1,111 keep 10 around: the default 1,500 does
    assert subsample_floor(15.0, 10000) == 4444  # (10 / 15)^2 x 10,000
    assert subsample_floor(12.2, 9660) == 9660  # 6,490 would be > 60 %: the whole cloud
    sizes = [a.subsample for a in candidates(None, True, 4444, 10000)]
    assert sizes[:2] == [4444, None]  # then the exact path on every point
    # no floor: the default subsamples, also when the user asks for the fast path on few points
    assert [a.subsample for a in candidates(None, True, None, 800)][:4] == [1500, 3000, 3000, 5000]
    whole = candidates(None, True, 9660, 9660)
    assert whole[0] == Attempt(10) and whole[1] == Attempt(10, 3000)


@pytest.mark.parametrize("seed", (0, 1))
def test_thin_grid_torus_above_the_exact_limit(seed):
    # 6,000 points on a sheared 500 x 12 grid of a flat torus in R^4 with aspect 0.024: 12
    # points around the thin loop. The default 1,500-point subsample keeps about 6 (refused
    # before); the thin-loop estimate now picks a sample that resolves it at the first attempt
    rng = np.random.default_rng(seed)
    i, j = np.meshgrid(np.arange(500), np.arange(12), indexing="ij")
    i, j = i.ravel(), j.ravel()
    ang = np.c_[2 * np.pi * (i + rng.uniform()) / 500,
                2 * np.pi * (j + (i * 0.381966) % 1 + rng.uniform()) / 12]
    rho = 12 / 500
    p = np.c_[np.cos(ang[:, 0]), np.sin(ang[:, 0]), rho * np.cos(ang[:, 1]),
              rho * np.sin(ang[:, 1])]
    order = rng.permutation(len(p))
    p, ang = p[order], ang[order]
    mesh = mesh_torus(p)
    assert_good_torus(mesh, p, ang)
    assert len(mesh.diagnostics["attempts"]) == 1


def test_thin_loop_estimate_is_none_for_well_sampled_and_volume_clouds():
    p, _, _ = standard_torus(1500, sampling="area", seed=0)
    assert thin_loop_estimate(p) is None
    ball = np.random.default_rng(0).normal(size=(1500, 3))
    assert thin_loop_estimate(ball) is None


def test_hole_likeness_tells_a_loop_from_a_hole():
    p, a, _ = standard_torus(3000, sampling="area", seed=5)
    e, _ = knn_graph(p, 10)
    nbr, _, _ = neighbour_table(len(p), e)
    # a loop around the tube (near a = 0) and a ring of points around a spot on the outside
    near = np.flatnonzero(np.abs(np.angle(np.exp(1j * a[:, 0]))) < 0.05)
    loop = near[np.argsort(a[near, 1])]
    centre = np.array([3.0, 0.0, 0.0])
    d = np.linalg.norm(p - centre, axis=1)
    ring = np.flatnonzero((d > 0.3) & (d < 0.4))
    ring = ring[np.argsort(np.arctan2(p[ring, 2], p[ring, 1]))]
    assert hole_likeness(p, nbr, loop) < 0.3
    assert hole_likeness(p, nbr, ring) > 0.8


def test_well_spaced_subsample_and_singular_laplacian():
    p, _, _ = standard_torus(6000, sampling="area", seed=1)
    from scipy.spatial import cKDTree

    def min_gap(idx):
        return cKDTree(p[idx]).query(p[idx], k=2)[0][:, 1].min()

    spaced = subsample(len(p), 800, seed=2, points=p)
    assert len(np.unique(spaced)) == 800
    assert min_gap(spaced) > 3 * min_gap(subsample(len(p), 800, seed=2))
    # a vertex without edges made SuperLU fail with "exactly singular"
    lap = graph_laplacian(4, np.array([[0, 1], [1, 2]]), np.ones(2))
    sol = solve_laplacian(lap, np.array([[1.0], [0.0], [-1.0], [0.0]]))
    f = sol.values
    assert "ridge" in sol.solver
    assert np.all(np.isfinite(f)) and f[3, 0] == 0.0


# --------------------------------------------------------------------------- CR3BP strands

@pytest.fixture(scope="module")
def em_circle():
    from torus_core.datasets import get_system, halo_orbit, invariant_circle, monodromy
    from torus_core.datasets.periodic import libration_distance
    from torus_core.datasets.qp_torus import orbit_size

    system = get_system("earth-moon")
    orbit = halo_orbit(system, 2, 0.75 * libration_distance(system.mu, 2), "S")
    monodromy(orbit)
    return invariant_circle(orbit, 0.1 * orbit_size(orbit))


@pytest.fixture(scope="module")
def em_km(em_circle):
    from torus_core.datasets import sample_torus

    out = []
    for theta0 in (0.3, 2.0):
        s = sample_torus(em_circle, 1500, sampling="stroboscopic", theta0=theta0, units="km")
        out.append((s.points, s.angles))
    return out


@pytest.mark.parametrize("theta0", (0.0, 2.5))
def test_cr3bp_trajectory_strands(em_circle, theta0):
    # Earth-Moon quasi-halo at 10 % amplitude, 3,000 points along strands: refused by the
    # paper's k = 10 graph for these phases, meshed by the automatic attempts
    from torus_core.datasets import sample_torus

    s = sample_torus(em_circle, 3000, sampling="trajectory", theta0=theta0)
    mesh = mesh_torus(s.points)
    assert_good_torus(mesh, s.points, s.angles)
    assert not mesh.diagnostics["noise"]["denoised"]  # a clean cloud runs on its own points
