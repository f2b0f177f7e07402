"""Quasi-periodic CR3BP tori: GMOS invariant circles, sampling, the demo cloud, and meshing
Saturn-Enceladus and Earth-Moon tori (both sampling modes) with the pipeline."""
import json
import re

import numpy as np
import pytest

import torus_core
from torus_core.datasets import cr3bp, default, periodic, qp_torus, sampling
from torus_core.errors import InputError, NotATorusError


@pytest.fixture(scope="module")
def em_circle():
    """Earth-Moon southern L2 halo (z0 = 0.4 gamma) torus, solved from scratch (15 nodes)."""
    sysm = cr3bp.SYSTEMS["earth-moon"]
    g = periodic.libration_distance(sysm.mu, 2)
    orbit = periodic.halo_orbit(sysm, 2, 0.4 * g, "S")
    periodic.monodromy(orbit)
    size = qp_torus.orbit_size(orbit)
    return qp_torus.invariant_circle(orbit, 0.25 * size, n_nodes=15)


@pytest.fixture(scope="module")
def se_circle():
    """The demo's Saturn-Enceladus southern L2 halo torus (shipped seed, re-checked)."""
    return default.default_circle()


def test_small_circle_rotates_with_the_centre_eigenvalue_angle(small_halo):
    orbit = small_halo
    lam, _ = orbit.center_eigenpair()
    size = qp_torus.orbit_size(orbit)
    c1 = qp_torus.invariant_circle(orbit, 0.002 * size, n_nodes=11)
    c2 = qp_torus.invariant_circle(orbit, 0.004 * size, n_nodes=11)
    alpha = np.angle(lam)
    # rho(A) = alpha + O(A^2): doubling the amplitude quadruples the offset
    d1, d2 = c1.rho - alpha, c2.rho - alpha
    assert abs(d1) < 1e-4
    assert d2 / d1 == pytest.approx(4.0, rel=0.05)
    assert c1.invariance_error < 1e-9 and c2.invariance_error < 1e-9
    assert c1.amplitude == pytest.approx(0.002 * size, rel=1e-9)


def test_em_circle_is_invariant_between_its_nodes(em_circle):
    c = em_circle
    assert c.n_nodes == 15 and c.info["hold"] == "jacobi"
    # independent check at random angles (not the nodes, not the midpoints)
    th = np.random.default_rng(1).uniform(0, 2 * np.pi, 7)
    end = cr3bp.propagate(c.evaluate(th), [c.period], c.mu)[:, 0]
    err = np.max(np.linalg.norm(end - c.evaluate(th + c.rho), axis=1))
    assert err < 1e-7
    assert c.invariance_error < 1e-7 and c.residual < 1e-9
    # the whole circle sits on the halo's Jacobi constant (the family held it)
    assert np.ptp(c.jacobi) < 1e-10
    assert np.mean(c.jacobi) == pytest.approx(c.orbit.jacobi, abs=1e-10)
    assert c.fourier_decay() < 1e-6
    assert 0 < c.rho < np.pi


def test_halo_tori_are_too_unstable_for_one_long_integration(em_circle):
    c = em_circle
    th = np.array([0.3])
    start = c.evaluate(th)
    one = cr3bp.propagate(start, [c.period], c.mu)[0, 0]
    err1 = np.linalg.norm(one - c.evaluate(th + c.rho)[0])
    six = cr3bp.propagate(start, [6 * c.period], c.mu)[0, 0]
    err6 = np.linalg.norm(six - c.evaluate(th + 6 * c.rho)[0])
    # the one-period error (~ invariance error) is amplified by the unstable eigenvalue
    assert err1 < 1e-7
    assert err6 > 1e3 * err1


def test_orbit_without_centre_pair_is_rejected():
    orbit = periodic.halo_orbit("earth-moon", 2, 0.02, "S")
    periodic.monodromy(orbit)
    orbit.monodromy = np.diag([1000.0, 1e-3, 5.0, 0.2, 1.0, 1.0])  # no complex pair
    orbit.eigenvalues = np.diag(orbit.monodromy).astype(complex)
    with pytest.raises(NotATorusError, match="centre eigenvalue pair"):
        qp_torus.invariant_circle(orbit, 1e-4)


@pytest.fixture(scope="module")
def small_halo():
    """A small Saturn-Enceladus southern L2 halo (z0 = 0.002) with its monodromy matrix."""
    orbit = periodic.halo_orbit("saturn-enceladus", 2, 0.002, "S")
    return periodic.monodromy(orbit)


def test_newton_convergence_rule_is_scale_aware():
    rule = qp_torus.newton_convergence
    # the false failure: the step stalls at 1.43e-11 with the residual at 1.82e-13
    assert rule(1.43e-11, 1.82e-13, 2.1e-13, 1.0) == "residual"
    assert rule(1.43e-11, 1.82e-13, 2.1e-13, 1.0, tol=1e-11) is not None
    # still converging quadratically: the residual fell 1000-fold, go on
    assert rule(1.43e-11, 1.82e-13, 1.9e-10, 1.0) is None
    # residual far above the integration accuracy: not converged, whatever the step
    assert rule(1.43e-11, 1e-6, 1e-6, 1.0) is None
    # a small step counts relative to the solution's size
    assert rule(5e-12, 1e-6, 1e-6, 1.0) == "step"
    assert rule(2e-11, 1e-6, 1e-6, 1.0) is None
    assert rule(2e-11, 1e-6, 1e-6, 3.0) == "step"
    # the residual floor scales too: 1e-10 per unit of solution size
    assert rule(1e-9, 2.5e-10, 3e-10, 3.0) == "residual"
    assert rule(1e-9, 2.5e-10, 3e-10, 1.0) is None


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_newton_accepts_a_circle_solved_to_the_integration_noise(small_halo, seed, monkeypatch):
    """The generator's false failure (issue 11, point 5), made deterministic: with the flow map
    evaluated to 3e-13 (rounding noise of the integrator on another machine), the Newton step
    stays ~1e-8, far above the step tolerance, while the residual is at the noise floor."""
    real = qp_torus.propagate_with_stm
    rng = np.random.default_rng(seed)

    def noisy(u, t, mu, **kw):
        xf, phi, sol = real(u, t, mu, **kw)
        return xf + rng.normal(scale=3e-13, size=xf.shape), phi, sol

    monkeypatch.setattr(qp_torus, "propagate_with_stm", noisy)
    size = qp_torus.orbit_size(small_halo)
    c = qp_torus.invariant_circle(small_halo, 0.004 * size, n_nodes=11)
    residuals, steps = np.array(c.info["history"]).T
    assert c.info["converged_by"] == "residual" and c.info["iterations"] < 8
    assert steps[-1] > 100 * 1e-11  # a step-only test would never have stopped
    assert residuals[-1] < 1e-11
    # the accepted circle is invariant (measured with the noise-free integrator)
    monkeypatch.undo()
    assert qp_torus.invariance_error(c) < 1e-9
    assert c.amplitude == pytest.approx(0.004 * size, rel=1e-6)


def test_newton_refuses_a_real_non_convergence_with_numbers(small_halo):
    lam, vec = small_halo.center_eigenpair()
    n = 11
    th = 2 * np.pi * np.arange(n) / n
    size = qp_torus.orbit_size(small_halo)
    amp = 0.02 * size  # a linear guess this large needs several iterations
    eps = amp / np.sqrt(np.sum(np.abs(vec[:3]) ** 2) / 2)
    guess = small_halo.state0 + eps * np.real(np.exp(1j * th)[:, None] * vec[None, :])
    with pytest.raises(periodic.ConvergenceError, match="did not converge in 2 iterations") as e:
        qp_torus.solve_invariant_circle(guess, float(np.angle(lam)), small_halo.period,
                                        small_halo.system, amplitude=amp, hold="jacobi",
                                        jacobi_target=small_halo.jacobi, max_iter=2)
    # the message gives the residual reached and the floor it needed, relative to the
    # solution's scale (max(1, |nodes|, rho, T) = T here)
    m = re.search(r"node residual (\S+) \(converged needs <= (\S+), the integration accuracy\)",
                  str(e.value))
    assert m, str(e.value)
    reached, needed = float(m.group(1)), float(m.group(2))
    assert needed == pytest.approx(1e-10 * small_halo.period, rel=0.05)
    assert reached > 100 * needed


@pytest.mark.parametrize("mode", ["trajectory", "stroboscopic"])
def test_samples_conserve_jacobi_and_follow_the_torus_angles(em_circle, mode):
    c = em_circle
    s = qp_torus.sample_torus(c, 1200, sampling=mode)
    n = len(s.points)
    assert 1100 <= n <= 1250 and s.points.shape == (n, 6)
    assert s.columns == ["x", "y", "z", "vx", "vy", "vz"]
    rel = np.abs(s.jacobi - c.orbit.jacobi) / abs(c.orbit.jacobi)
    assert np.max(rel) < 1e-9
    assert s.metadata["jacobi_relative_drift_max"] < 1e-9
    assert np.allclose(cr3bp.jacobi(s.points, c.mu), s.jacobi, atol=0, rtol=1e-15)
    # samples taken at theta0 = 0 are circle points at their theta1
    at0 = np.flatnonzero(s.angles[:, 0] == 0.0)
    assert len(at0) > 3
    assert np.max(np.linalg.norm(s.points[at0] - c.evaluate(s.angles[at0, 1]), axis=1)) < 1e-12
    assert "restarted on the invariant circle" in s.metadata["construction"]
    if mode == "trajectory":
        # one long trajectory: arc j covers the times [j T, (j + 1) T)
        local = s.time - s.strand * c.period
        assert local.min() > -1e-12 and local.max() < c.period
        assert np.allclose(local, s.angles[:, 0] * c.period / (2 * np.pi), atol=1e-9)


def test_trajectory_arcs_restart_where_the_previous_arc_ends(em_circle):
    c = em_circle
    s = qp_torus.sample_torus(c, 800, sampling="trajectory", thin=False)
    m = s.metadata["n_strands"]
    starts = c.evaluate(np.arange(m) * c.rho)
    ends = cr3bp.propagate(starts, [c.period], c.mu)[:, 0]
    jump = np.linalg.norm(ends[:-1] - starts[1:], axis=1)
    assert np.max(jump) < 1e-7
    assert np.max(jump) <= 10 * s.metadata["restart_jump_max"]


def test_dimensional_units(em_circle):
    c = em_circle
    a = qp_torus.sample_torus(c, 300, sampling="stroboscopic")
    b = qp_torus.sample_torus(c, 300, sampling="stroboscopic", units="km")
    sysm = cr3bp.SYSTEMS["earth-moon"]
    assert np.allclose(b.points[:, :3], a.points[:, :3] * sysm.length_km)
    assert np.allclose(b.points[:, 3:], a.points[:, 3:] * sysm.length_km / sysm.time_s)
    assert np.allclose(b.time, a.time * sysm.time_s)
    assert b.metadata["units"]["position"] == "km"
    with pytest.raises(InputError):
        qp_torus.sample_torus(c, 300, units="miles")


def test_farthest_point_thinning_is_near_uniform():
    x = np.random.default_rng(2).normal(size=(3000, 3))
    keep = sampling.farthest_point_thinning(x, 200)
    assert len(np.unique(keep)) == 200
    kept = x[keep]
    d = np.linalg.norm(kept[:, None] - kept[None], axis=-1)
    np.fill_diagonal(d, np.inf)
    sep = d.min()
    cover = np.max(np.min(np.linalg.norm(x[:, None] - kept[None], axis=-1), axis=1))
    # farthest-point sampling: every point is within the covering radius of a kept one, and
    # kept points are at least that far apart
    assert sep >= cover - 1e-12


def test_three_gap_strand_counts():
    golden = (np.sqrt(5) - 1) / 2
    assert sampling.gap_ratio(golden, 13) == pytest.approx((1 + np.sqrt(5)) / 2, rel=1e-9)
    m, r = sampling.even_strand_count(golden, 20)
    assert m in (13, 21) and r < 1.7
    assert sampling.gap_ratio(0.25 + 1e-4, 8) > 100  # near 1/4: strands bunch in 4 groups


def test_default_cloud_from_the_shipped_seed(se_circle):
    c = se_circle
    assert "shipped seed" in c.info["source"]
    # the seed is a genuine invariant circle: re-measured between its nodes here
    assert c.invariance_error < 1e-9
    assert np.ptp(c.jacobi) < 1e-12
    pts, cols, meta = default.default_cloud(2000)
    assert cols == ["x", "y", "z", "vx", "vy", "vz"]
    assert 1950 <= len(pts) <= 2100
    assert meta["system"]["name"] == "saturn-enceladus" and meta["spec"]["branch"] == "S"
    assert meta["jacobi_relative_drift_max"] < 1e-9
    assert meta["jacobi_range"][1] - meta["jacobi_range"][0] < 1e-10
    json.dumps(meta)  # JSON-ready (the demo writes it into report.json)
    # a southern L2 halo torus: around L2 (x ~ 1.004), reaching below Enceladus' orbit plane
    lx = cr3bp.libration_points(cr3bp.SYSTEMS["saturn-enceladus"])[1, 0]
    assert abs(np.mean(pts[:, 0]) - lx) < 1e-3
    assert pts[:, 2].min() < -0.6 * abs(pts[:, 2]).max()


@pytest.mark.parametrize("mode", ["trajectory", "stroboscopic"])
@pytest.mark.parametrize("which", ["saturn-enceladus", "earth-moon"])
def test_cr3bp_tori_mesh_into_closed_oriented_genus_one_meshes(which, mode, em_circle, se_circle):
    circle = em_circle if which == "earth-moon" else se_circle
    s = qp_torus.sample_torus(circle, 1500, sampling=mode)
    mesh = torus_core.mesh_torus(s.points, k=10)
    rep = torus_core.validate(mesh.vertices, mesh.faces)
    assert rep.closed and rep.consistently_oriented
    assert rep.genus == 1 and rep.euler_characteristic == 0 and rep.n_components == 1
    assert rep.unreferenced_vertices == 0 and mesh.n_vertices == len(s.points)
    assert rep.is_torus
    assert np.array_equal(mesh.vertices, s.points)


def test_generate_cr3bp_saturn_enceladus_small_amplitude(tmp_path):
    """`torus-mesh generate cr3bp --system saturn-enceladus --amplitude-fraction 0.05` writes a
    torus instead of a false "did not converge" (issue 11, point 5; the whole amplitude range
    is run by benchmarks/robustness.py)."""
    from torus_core.cli import main

    out = tmp_path / "se.npz"
    assert main(["generate", "cr3bp", "--system", "saturn-enceladus", "--amplitude-fraction",
                 "0.05", "--sampling", "stroboscopic", "--n", "300", "--nodes", "15",
                 "-o", str(out)]) == 0
    with np.load(out) as z:
        meta = json.loads(str(z["metadata"]))
        assert z["points"].shape[1] == 6 and len(z["points"]) > 250
        assert z["angles"].shape == (len(z["points"]), 2)
    assert meta["torus"]["invariance_error"] < 1e-9 and meta["torus"]["node_residual"] < 1e-10
    assert meta["system"]["name"] == "saturn-enceladus"
