"""The meshed torus as a continuous model: smooth / linear evaluation, frequencies, dynamical
phases, storage, and the sample / frequencies commands (torus_core.surface_model,
torus_core.frequencies, torus_core.mesh_model).

Ground truth comes from the generator: the GMOS invariant circle (its rotation number and
stroboscopic period), the CR3BP Jacobi constant and propagation, and the true torus (the circle
flowed, torus_core.datasets.torus_truth). The 10k-point and timing cases live in
benchmarks/bench_surface_model.py.
"""
import dataclasses
import json

import numpy as np
import pytest

import torus_core as tc
from torus_core.cli import main
from torus_core.datasets import default, periodic, qp_torus
from torus_core.datasets.cr3bp import SYSTEMS, jacobi, propagate
from torus_core.datasets.synthetic import standard_torus
from torus_core.datasets.torus_truth import true_torus
from torus_core.errors import InputError
from torus_core.frequencies import fit_frequencies, frequency_basis
from torus_core.mesh_model import fit_models, split_columns
from torus_core.surface_model import (evaluate_linear, fit_fourier_surface, fourier_adjoint,
                                      fourier_design, fourier_gram, gap_warning,
                                      locate_triangles, parameter_gap_ratio, surface_values)


def _meshed(circle, n):
    s = qp_torus.sample_torus(circle, n, sampling="trajectory")
    mesh = tc.mesh_torus(s.points, columns=s.columns)
    mesh.data, mesh.time_column = {"t": s.time[mesh.input_index]}, "t"
    return s, fit_models(mesh)


@pytest.fixture(scope="module")
def em():
    """Earth-Moon L2 southern halo (z0 = 0.067) torus, amplitude 0.25 of the orbit size, 3000
    points along one trajectory of 31 stroboscopic periods, meshed and modelled."""
    orbit = periodic.halo_orbit(SYSTEMS["earth-moon"], 2, 0.067, "S")
    periodic.monodromy(orbit)
    circle = qp_torus.invariant_circle(orbit, 0.25 * qp_torus.orbit_size(orbit), n_nodes=25)
    s, mesh = _meshed(circle, 3000)
    return circle, s, mesh, true_torus(circle)


@pytest.fixture(scope="module")
def se():
    """The demo's Saturn-Enceladus torus (shipped circle), 3000 trajectory points, modelled."""
    circle = default.default_circle()
    s, mesh = _meshed(circle, 3000)
    return circle, s, mesh, true_torus(circle)


def _without_time_column(mesh):
    """The same mesh as a user's plain x..vz CSV gives it (no time column), modelled."""
    return fit_models(dataclasses.replace(mesh, data={}, time_column=None, models={},
                                          diagnostics=dict(mesh.diagnostics)))


@pytest.fixture(scope="module")
def em_uv(em):
    circle, s, mesh, truth = em
    return circle, s, _without_time_column(mesh), truth


@pytest.fixture(scope="module")
def se_uv(se):
    circle, s, mesh, truth = se
    return circle, s, _without_time_column(mesh), truth


def _median_jacobi_deviation(states, circle):
    c0 = np.mean(circle.jacobi)
    return float(np.median(np.abs(jacobi(states, circle.mu) - c0) / abs(c0)))


# --------------------------------------------------------------------------- CR3BP acceptance

@pytest.mark.parametrize("system", ["em", "se"])
def test_smooth_samples_keep_the_jacobi_constant_far_better_than_linear(system, request):
    circle, _, mesh, *_ = request.getfixturevalue(system)
    q = np.random.default_rng(3).random((1000, 2))
    smooth = _median_jacobi_deviation(mesh.evaluate(q), circle)
    linear = _median_jacobi_deviation(mesh.evaluate(q, model="linear"), circle)
    assert smooth <= 1e-9
    assert linear >= 100 * smooth


@pytest.mark.parametrize("system", ["em_uv", "se_uv"])
def test_without_a_time_column_the_smooth_model_meets_the_same_bounds(system, request):
    """Only the harmonic (u, v) of the mesh (discretisation noise ~1e-3 turn): the
    orthogonal-distance fit still puts the surface on the true torus to ~1e-10 of its size."""
    circle, _, mesh, truth = request.getfixturevalue(system)
    assert mesh.diagnostics["surface_model"]["kind"] == "fourier-uv"
    assert "warning" not in mesh.diagnostics["surface_model"]  # the points cover (u, v)
    q = np.random.default_rng(7).random((1000, 2))
    x = mesh.evaluate(q)
    smooth = _median_jacobi_deviation(x, circle)
    linear = _median_jacobi_deviation(mesh.evaluate(q, model="linear"), circle)
    assert smooth <= 1e-9 and linear >= 100 * smooth
    d = truth.distance(x, truth.nearest_grid_angles(x)) / truth.size
    assert np.median(d) <= 1e-8 and np.max(d) <= 1e-6
    # the refined parameters of the input points sit on the fitted surface
    assert mesh.diagnostics["surface_model"]["residual_rms_relative"] <= 1e-8


@pytest.mark.parametrize("system, theta0, n", [("earth-moon", 1.0, 3000),
                                               ("saturn-enceladus", 2.0, 2000)])
def test_smooth_model_without_time_column_on_other_clouds(system, theta0, n, em, se):
    """Other trajectories (start angle, point count) on the same tori. (With 2500 points the
    Earth-Moon trajectory has too few strands across the torus: the gaps between them are
    flagged, parameter_gap_ratio 2.1, and no model is accurate there.)"""
    circle, _, _, truth = em if system == "earth-moon" else se
    s = qp_torus.sample_torus(circle, n, sampling="trajectory", theta0=theta0)
    mesh = fit_models(tc.mesh_torus(s.points, columns=s.columns))
    assert "warning" not in mesh.diagnostics["surface_model"]
    q = np.random.default_rng(8).random((500, 2))
    x = mesh.evaluate(q)
    assert _median_jacobi_deviation(x, circle) <= 1e-9
    d = truth.distance(x, truth.nearest_grid_angles(x)) / truth.size
    assert np.median(d) <= 1e-8 and np.max(d) <= 1e-6


def test_smooth_samples_lie_on_the_true_torus(em):
    circle, _, mesh, truth = em
    q = np.random.default_rng(4).random((300, 2))
    x = mesh.evaluate(q)
    d = truth.distance(x, truth.nearest_grid_angles(x)) / truth.size
    assert np.median(d) <= 1e-8 and np.max(d) <= 1e-6
    # the linear model is off the torus by the mesh's chordal error
    xl = mesh.evaluate(q, model="linear")
    dl = truth.distance(xl, truth.nearest_grid_angles(xl)) / truth.size
    assert np.median(dl) >= 1e3 * np.median(d)


@pytest.mark.parametrize("system", ["em", "se"])
def test_frequencies_match_the_gmos_rotation_number_and_period(system, request):
    circle, s, mesh, *_ = request.getfixturevalue(system)
    f = mesh.models["phase"].frequencies
    assert f.diagnostics["time_span_periods"] >= 10
    assert abs(f.rotation_number - circle.rho / (2 * np.pi)) <= 1e-6
    assert abs(f.omega[0] - 2 * np.pi / circle.period) <= 1e-6
    assert abs(f.omega[1] - circle.rho / circle.period) <= 1e-6
    # the reported uncertainty is honest: the error is within a few sigma (or both tiny)
    err = abs(f.rotation_number - circle.rho / (2 * np.pi))
    assert err <= max(10 * f.rotation_number_sigma, 1e-10)
    assert abs(round(np.linalg.det(f.basis))) == 1


def test_lift_fit_alone_gets_the_rotation_number_roughly(em):
    """The linear least-squares estimate from the harmonic (u, v) (before the phase model)."""
    circle, _, mesh, _ = em
    f = fit_frequencies(mesh.uv, mesh.data["t"], mesh.toroidal_cycle)
    assert abs(f.rotation_number - circle.rho / (2 * np.pi)) < 1e-3
    assert abs(f.period - circle.period) < 1e-3 * circle.period


def test_flow_moves_the_phases_linearly(em):
    circle, _, mesh, truth = em
    f = mesh.models["phase"].frequencies
    theta = 2 * np.pi * np.random.default_rng(5).random((20, 2))
    x0 = mesh.evaluate(theta, phases=True)
    for frac in (0.25, 0.5, 1.0):
        s = frac * f.period
        flowed = propagate(x0, [s], circle.mu)[:, 0]
        moved = mesh.evaluate(theta + f.omega * s, phases=True)
        assert np.max(np.linalg.norm(flowed - moved, axis=1)) <= 1e-5 * truth.size, frac


def test_phases_of_the_input_points_follow_their_times(em):
    """theta(u_i, v_i) of the conjugacy agrees with theta_0 + omega t_i of the trajectory."""
    _, _, mesh, _ = em
    pm = mesh.models["phase"]
    th = pm.phases_of_uv(mesh.uv)
    lin = np.mod(pm.frequencies.phases(mesh.data["t"]), 2 * np.pi)
    d = np.angle(np.exp(1j * (th - lin)))
    assert np.median(np.abs(d)) < 2e-2


# --------------------------------------------------------------------------- storage, CLI

@pytest.mark.parametrize("suffix", [".npz", ".ply"])
@pytest.mark.parametrize("fixture", ["em", "em_uv"])
def test_models_survive_a_write_read_round_trip(fixture, suffix, tmp_path, request):
    _, _, mesh, _ = request.getfixturevalue(fixture)
    path = tmp_path / f"torus{suffix}"
    tc.write_mesh(path, mesh)
    back = tc.read_mesh(path)
    assert sorted(back.models) == sorted(mesh.models)
    q = np.random.default_rng(6).random((200, 2))
    for kw in ({}, {"model": "linear"}):
        assert np.array_equal(back.evaluate(q, **kw), mesh.evaluate(q, **kw))
    if mesh.time_column is not None:
        assert np.array_equal(back.evaluate(6 * q, phases=True),
                              mesh.evaluate(6 * q, phases=True))
        assert back.time_column == "t" and np.array_equal(back.data["t"], mesh.data["t"])
        if suffix == ".ply":
            props = tc.io.read_ply(path)["properties"]
            assert np.array_equal(props["t"], mesh.data["t"])  # data as a vertex property


def test_sample_and_frequencies_commands(em, tmp_path, capsys):
    circle, _, mesh, _ = em
    path = tmp_path / "torus.npz"
    tc.write_mesh(path, mesh)
    out = tmp_path / "states.csv"
    assert main(["sample", str(path), "--random", "50", "--seed", "2", "-o", str(out)]) == 0
    pts, cols = tc.read_points(out)
    assert cols == mesh.columns + ["u", "v"] and pts.shape == (50, 8)
    assert np.array_equal(pts[:, :6], mesh.evaluate(pts[:, 6:]))
    out2 = tmp_path / "phases.npz"
    assert main(["sample", str(path), "--grid", "4x3", "--phases", "-o", str(out2)]) == 0
    pts2, cols2 = tc.read_points(out2)
    assert cols2[-2:] == ["theta1", "theta2"] and len(pts2) == 12
    assert np.allclose(pts2[:, 6:][::3, 0], 2 * np.pi * np.arange(4) / 4)
    capsys.readouterr()
    assert main(["frequencies", str(path), "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert abs(doc["rotation_number_turns"] - circle.rho / (2 * np.pi)) <= 1e-6


def test_mesh_command_splits_geometry_from_data(tmp_path):
    pts, ang, cols = standard_torus(900, seed=1)
    table = np.column_stack([pts, ang[:, 0], np.arange(900.0)])
    src = tmp_path / "cloud.csv"
    tc.io.write_points(src, table, cols + ["label", "t"])
    out = tmp_path / "m.ply"
    assert main(["mesh", str(src), "--columns", "x,y,z", "--time-column", "t", "-o", str(out),
                 "--quiet"]) == 0
    back = tc.read_mesh(out)
    assert back.columns == ["x", "y", "z"] and back.dimension == 3
    assert sorted(back.data) == ["label", "t"] and back.time_column == "t"
    assert np.array_equal(back.data["label"], ang[back.input_index, 0])


def test_errors_are_one_line(tmp_path, capsys):
    pts, _, cols = standard_torus(400, seed=2)
    mesh = tc.mesh_torus(pts, columns=cols)
    path = tmp_path / "m.npz"
    tc.write_mesh(path, mesh)
    assert main(["frequencies", str(path)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("torus-mesh: error:") and "time column" in err and "\n" not in err
    assert main(["sample", str(path), "--grid", "4by4", "-o", str(tmp_path / "s.csv")]) == 2
    with pytest.raises(InputError, match="time column"):
        mesh.evaluate([[0.1, 0.2]], phases=True)
    with pytest.raises(InputError, match="no column"):
        split_columns(pts, cols, "x,y,w")
    with pytest.raises(InputError, match="time column"):
        split_columns(pts, cols, "x,y,z", time_column="z")


# --------------------------------------------------------------------------- building blocks

def test_fourier_products_match_the_design_matrix():
    """The fast paths (Gram matrix from mode sums, separable evaluation and adjoint) against
    the explicit design matrix."""
    rng = np.random.default_rng(0)
    uv = rng.random((700, 2)) * 3 - 1  # any lift
    for deg in [(3, 2), (0, 4), (6, 5)]:
        m = fourier_design(uv, *deg)
        c = rng.normal(size=(m.shape[1], 4))
        val, du, dv = surface_values(c, deg, uv, tangents=True)
        assert np.allclose(val, m @ c, rtol=0, atol=1e-12)
        assert np.allclose(du, fourier_design(uv, *deg, derivative=0) @ c, rtol=0, atol=1e-10)
        assert np.allclose(dv, fourier_design(uv, *deg, derivative=1) @ c, rtol=0, atol=1e-10)
        assert np.allclose(fourier_adjoint(uv, deg, val), m.T @ val, rtol=1e-12, atol=1e-9)
        assert np.allclose(fourier_gram(uv, deg), m.T @ m, rtol=0, atol=1e-9)


@pytest.mark.parametrize("seed", [3, 4, 5])
def test_orthogonal_fit_removes_parameter_noise_and_distortion(seed):
    """A torus of revolution with (u, v) = its angles, smoothly distorted by 0.04 turn and
    jittered by 5e-4 turn (the size of a mesh's harmonic-map noise). Plain least squares only
    averages the jitter (error ~1e-3); the orthogonal-distance fit climbing in degree puts the
    surface on the torus to ~1e-10, and every point's refined (u, v) on the surface."""
    pts, ang, _ = standard_torus(1500, seed=seed)
    rng = np.random.default_rng(seed)
    a = ang / (2 * np.pi)
    uv = np.mod(a + 0.04 * np.sin(2 * np.pi * a[:, ::-1]) + rng.normal(0, 5e-4, a.shape), 1.0)
    q = rng.random((500, 2))
    errors = []
    for rounds in (0, 1):
        fit, uv2 = fit_fourier_surface(pts, uv, refine=rounds)
        x = fit.evaluate(q)
        # distance of model states to the true torus: | tube radius - 1 |
        errors.append(np.max(np.abs(np.hypot(np.hypot(x[:, 0], x[:, 1]) - 2.0, x[:, 2]) - 1)))
    assert errors[0] > 1e-4
    assert errors[1] < 1e-8
    assert np.max(np.linalg.norm(fit.evaluate(uv2) - pts, axis=1)) < 1e-8
    path = fit.diagnostics["degree_path"]
    assert path[0] == [4, 3] and path[-1] == list(fit.degrees) and len(path) > 2


def test_misplaced_parameters_are_restarted():
    """Ten points whose (u, v) are half a turn off (a fold of the harmonic map) are found far
    from the first fit and restarted from a grid on it: they do not spoil the surface."""
    pts, ang, _ = standard_torus(1500, seed=7)
    uv = np.mod(ang / (2 * np.pi) + np.random.default_rng(3).normal(0, 5e-4, ang.shape), 1.0)
    uv[::150] = np.mod(uv[::150] + [0.5, 0.3], 1.0)
    fit, uv2 = fit_fourier_surface(pts, uv)
    assert fit.diagnostics["parameters_reseeded"] >= 10
    assert fit.diagnostics["residual_max"] < 1e-8
    assert np.max(np.abs(np.angle(np.exp(2j * np.pi * (uv2[::150] - uv[::150]))))) > 1.0


def test_fixed_degrees_are_reached_by_a_climb():
    pts, ang, _ = standard_torus(1200, seed=6)
    uv = np.mod(ang / (2 * np.pi) + np.random.default_rng(1).normal(0, 5e-4, ang.shape), 1.0)
    plain, _ = fit_fourier_surface(pts, uv, degrees=(7, 6), refine=0)
    fit, _ = fit_fourier_surface(pts, uv, degrees=(7, 6))
    assert fit.degrees == (7, 6) and fit.diagnostics["degree_path"][-1] == [7, 6]
    # the jitter, averaged by plain least squares, is gone from the refined parameters (what
    # remains is the noise's low-frequency part frozen into the parameterisation, which these
    # fixed degrees cannot follow; the held-out climb goes higher and reaches ~1e-10)
    assert plain.diagnostics["residual_max"] > 1e-3 > 1e-6 > fit.diagnostics["residual_max"]


def test_gaps_between_trajectory_strands_are_flagged():
    """Few far-apart strands (a thin torus sampled by 10 one-period arcs) leave gaps no model
    can bridge; an even cover does not."""
    rng = np.random.default_rng(2)
    even = rng.random((2000, 2))
    t = rng.random(2000)
    strands = np.column_stack([t, np.mod(rng.integers(0, 10, 2000) / 10 + 0.05 * t, 1.0)])
    assert parameter_gap_ratio(even) < 1.5 and gap_warning(parameter_gap_ratio(even)) is None
    assert parameter_gap_ratio(strands) > 1.9
    assert "gaps" in gap_warning(parameter_gap_ratio(strands))


def test_degrees_are_chosen_by_held_out_error():
    pts, ang, _ = standard_torus(1500, seed=4)
    s, _ = fit_fourier_surface(pts, ang / (2 * np.pi), refine=0)
    assert s.diagnostics["residual_rms"] < 1e-10  # the degree-1 content is found ...
    assert max(s.degrees) <= 8  # ... without a needlessly large basis


def test_linear_model_is_exact_at_vertices_and_inside_its_triangles():
    pts, _, cols = standard_torus(600, seed=5)
    mesh = tc.mesh_torus(pts, columns=cols)
    assert np.allclose(evaluate_linear(mesh.vertices, mesh.faces, mesh.uv, mesh.uv),
                       mesh.vertices, atol=1e-12)
    q = np.random.default_rng(1).random((400, 2))
    _, lam = locate_triangles(mesh.faces, mesh.uv, q)
    assert np.all(lam.min(1) > -1e-9)  # every query inside the triangle found
    assert np.allclose(lam.sum(1), 1.0)


def test_frequency_basis_is_unimodular_and_reduces_the_rotation_number():
    for nu, lon, rho in [((1.0, 0.3), 0, 0.3), ((1.0, -0.3), 0, 0.3), ((1.0, 2.3), 0, 0.3),
                         ((0.2, -1.0), 1, 0.2), ((1.0, 0.8), 0, 0.2)]:
        q, r = frequency_basis(np.array(nu), lon)
        assert r == pytest.approx(rho) and abs(round(np.linalg.det(q))) == 1
        kappa = q @ np.array(nu)
        assert kappa[1] / kappa[0] == pytest.approx(rho)


def test_lift_fit_recovers_a_linear_flow_and_skips_a_misplaced_parameter():
    t = np.sort(np.random.default_rng(2).uniform(0, 40.0, 4000))
    nu = np.array([0.25, 0.25 * 0.3183])
    base = nu * t[:, None]
    uv = np.mod(base + 0.02 * np.sin(2 * np.pi * base[:, ::-1]), 1.0)  # periodic distortion
    uv[1234] = np.mod(uv[1234] + 0.5, 1.0)  # one vertex with a wrong (u, v)
    f = fit_frequencies(uv, t, degrees=(3, 3))
    assert f.diagnostics["misplaced_parameters_left_out"] == 1
    assert f.rotation_number == pytest.approx(0.3183, abs=1e-6)
    assert f.omega[0] == pytest.approx(2 * np.pi * 0.25, rel=1e-6)
    with pytest.raises(InputError, match="repeats"):
        fit_frequencies(uv, np.round(t))  # stroboscopic-like repeated times
