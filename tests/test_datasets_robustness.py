"""The robustness grid (torus_core.datasets.robustness): its cells, clouds, true angles and the
resolvability criterion (points around the thinner loop)."""
import numpy as np
import pytest
from scipy.spatial import cKDTree

from torus_core.datasets import robustness
from torus_core.datasets.synthetic import flat_torus


def _cell(name):
    return {c.name: c for c in robustness.robustness_grid("full")}[name]


def test_grid_covers_the_issue_dimensions():
    cells = robustness.robustness_grid("full")
    names = {c.name for c in cells}
    assert len(names) == len(cells)
    cr = [c.p for c in cells if c.family == "cr3bp"]
    assert {(p["system"], p["a"], p["sampling"], p["n"]) for p in cr} == {
        (s, a, m, n) for s in ("earth-moon", "saturn-enceladus")
        for a in (0.02, 0.03, 0.05, 0.1, 0.2, 0.3) for m in ("trajectory", "stroboscopic")
        for n in (2000, 5000, 10000)}
    assert {c.p["sigma"] for c in cells if c.family == "noise"} == {0.0, 0.1, 0.2, 0.3}
    assert {c.p["rho"] for c in cells if c.family == "thin"} >= {1.0, 0.02}
    sparse = {(c.p["shape"], c.p["n"]) for c in cells if c.family == "sparse"}
    assert sparse >= {("standard", 400), ("revolution4d", 1500), ("standard-map", 500)}
    assert {"units", "duplicates", "column", "stride"} <= {c.family for c in cells}
    quick = robustness.robustness_grid("quick")
    assert 0 < len(quick) < len(cells) and {c.family for c in quick} == {c.family for c in cells}


def test_points_around_the_thinner_loop_on_an_angle_grid():
    # 60 x 30 grid of a flat torus with radii 1 and 1/2: equal spacings 2 pi / 60 = pi / 30,
    # so 30 points fit around the thinner loop
    a, b = np.meshgrid(np.arange(60) * 2 * np.pi / 60, np.arange(30) * 2 * np.pi / 30,
                       indexing="ij")
    ang = np.column_stack([a.ravel(), b.ravel()])
    pts = np.column_stack([np.cos(ang[:, 0]), np.sin(ang[:, 0]),
                           0.5 * np.cos(ang[:, 1]), 0.5 * np.sin(ang[:, 1])])
    assert robustness.points_around_thinner_loop(pts, ang) == pytest.approx(30, rel=0.01)


@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize("rho", [0.5, 0.05, 0.02])
def test_points_around_the_thinner_loop_of_thin_random_tori(rho, seed):
    # flat torus with radii 1 and rho, uniform: m = 2 pi rho / sqrt(4 pi^2 rho / N) = sqrt(N rho)
    pts, ang, _ = flat_torus(2000, dim=4, radii=[1.0, rho], seed=seed)
    m = robustness.points_around_thinner_loop(pts, ang)
    assert m == pytest.approx(np.sqrt(2000 * rho), rel=0.03)
    assert (m >= robustness.RESOLVABLE_POINTS_AROUND) == (rho > 0.04)


def test_noise_cells_give_closest_point_angles():
    clean = robustness.make_cloud(_cell("noise sigma=0.0 n=2000"), 1)
    noisy = robustness.make_cloud(_cell("noise sigma=0.3 n=2000"), 1)
    # same seed and size: the same clean torus under both
    r = np.hypot(np.hypot(clean.points[:, 0], clean.points[:, 1]) - 2.0, clean.points[:, 2])
    assert np.allclose(r, 1.0)
    sigma = noisy.info["noise_sigma"]
    spacing = np.median(cKDTree(clean.points).query(clean.points, 2)[0][:, 1])
    assert sigma == pytest.approx(0.3 * spacing, rel=1e-12)
    # the truth of a noisy point is its closest point on the torus: the offset from it is
    # along the normal (no tangential part) and has the normal part of the noise
    a, b = noisy.angles.T
    normal = np.column_stack([np.cos(b) * np.cos(a), np.cos(b) * np.sin(a), np.sin(b)])
    ideal = np.column_stack([(2 + np.cos(b)) * np.cos(a), (2 + np.cos(b)) * np.sin(a), np.sin(b)])
    dev = noisy.points - ideal
    along = np.einsum("ij,ij->i", dev, normal)
    assert np.abs(dev - along[:, None] * normal).max() < 1e-12
    assert np.std(along) == pytest.approx(sigma, rel=0.05)
    # and not the pre-noise angles: those differ by the tangential noise
    assert np.abs(np.angle(np.exp(1j * (noisy.angles - clean.angles)))).max() > 0.3 * sigma


def test_duplicate_and_column_cells():
    one = robustness.make_cloud(_cell("duplicates kind=one-row-1e-12 n=1500"), 0)
    assert one.points.shape == (1501, 3)
    d = np.linalg.norm(one.points[-1] - one.points[:-1], axis=1)
    assert d.min() == pytest.approx(np.sqrt(3) * 1e-12, rel=1e-3)
    assert np.array_equal(one.angles[-1], one.angles[np.argmin(d)])
    col = robustness.make_cloud(_cell("column n=1500"), 0)
    assert col.points.shape == (1500, 4) and np.ptp(col.points[:, 3]) < 1e-7


def test_standard_map_angles_are_torus_coordinates():
    """The frequency angles n nu are coordinates of the orbit's torus: points that are close in
    angle are close in space (wrong frequencies would scramble this)."""
    cloud = robustness.make_cloud(_cell("sparse shape=standard-map amplitudes=0 n=500"), 0)
    x, th = cloud.points, cloud.angles
    near_in_space = cKDTree(x).query(x, 2)[0][:, 1]
    j = cKDTree(th, boxsize=2 * np.pi + 1e-9).query(th, 2)[1][:, 1]
    near_in_angle = np.linalg.norm(x[j] - x, axis=1)
    assert np.median(near_in_angle) < 3 * np.median(near_in_space)
    shuffled = np.random.default_rng(0).permutation(len(x))
    assert np.median(np.linalg.norm(x[shuffled] - x, axis=1)) > 10 * np.median(near_in_angle)


def _benchmark_module():
    from _benchmark_scripts import load_benchmark

    return load_benchmark("robustness")


def test_offgrid_cells_lie_between_the_grid_values():
    grid = robustness.robustness_grid("full")
    off = robustness.robustness_grid("offgrid")
    assert len({c.name for c in off}) == len(off) and 30 <= len(off) <= 60
    assert not {c.name for c in off} & {c.name for c in grid}
    cr = [c.p for c in off if c.family == "cr3bp"]
    # fractions and sizes the grid does not use, in both systems and samplings
    assert sorted((p["system"], p["a"], p["sampling"], p["n"]) for p in cr) == sorted(
        (s, a, m, n) for s in ("earth-moon", "saturn-enceladus") for a in (0.04, 0.07, 0.15, 0.25)
        for m in ("trajectory", "stroboscopic") for n in (3000, 7000))
    assert not {p["a"] for p in cr} & set(robustness.CR3BP_FRACTIONS)
    assert {p["n"] for p in cr} == {3000, 7000}
    for fam in ("noise", "thin", "sparse"):
        on = {c.params for c in grid if c.family == fam}
        assert {c.params for c in off if c.family == fam}.isdisjoint(on), fam
    assert {c.p["sigma"] for c in off if c.family == "noise"} == {0.05, 0.15, 0.25}
    assert {c.p["rho"] for c in off if c.family == "thin"} == {0.7, 0.3, 0.15, 0.07}
    assert {"units", "stride"} <= {c.family for c in off}


@pytest.mark.parametrize("family", ["noise", "thin", "sparse"])
def test_offgrid_cells_build_at_offgrid_seeds(family):
    """The synthetic off-grid cells generate clouds of their size with angles in [0, 2 pi);
    the thin tori's resolvability follows m = sqrt(N rho) (the CR3BP cells share the grid's
    generator with other values: built by the benchmark, not here, the circle solve is slow)."""
    for cell in (c for c in robustness.robustness_grid("offgrid") if c.family == family):
        cloud = robustness.make_cloud(cell, 100)
        p = cell.p
        assert cloud.points.shape == (p["n"], len(cloud.columns)), cell.name
        assert cloud.angles.shape == (p["n"], 2)
        assert cloud.angles.min() >= 0 and cloud.angles.max() < 2 * np.pi
        assert np.isfinite(cloud.points).all() and cloud.info["seed"] == 100
        if family == "thin":
            m = robustness.points_around_thinner_loop(cloud.points, cloud.angles)
            assert m == pytest.approx(np.sqrt(p["n"] * p["rho"]), rel=0.05), cell.name
        if family == "noise":
            other = robustness.make_cloud(cell, 101)
            assert not np.allclose(other.points, cloud.points)


def test_first_seed_picks_the_seeds():
    bench = _benchmark_module()
    assert bench.run_seeds(bench.parse_args(["--offgrid", "--seeds", "2", "--first-seed",
                                             "100"])) == [100, 101]
    # unchanged defaults: 2 seeds quick, 3 full, from 0
    assert bench.run_seeds(bench.parse_args([])) == [0, 1]
    assert bench.run_seeds(bench.parse_args(["--full"])) == [0, 1, 2]
    assert bench.run_seeds(bench.parse_args(["--quick", "--first-seed", "7"])) == [7, 8]
    # the workers find off-grid and grid cells by name
    names = bench.all_cells()
    assert {c.name for c in robustness.robustness_grid("offgrid")} <= set(names)
    assert {c.name for c in robustness.robustness_grid("full")} <= set(names)
