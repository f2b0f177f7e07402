"""Random samples of thin tori at 9.5-10 points around the thin loop (issue 11): the short
cycles that wind around the tube (torus_core.tube_winding), measured against the generators'
true angles; several seeds per family."""
from dataclasses import replace

import numpy as np
import pytest

from torus_core import UnderSampledError, mesh_torus, validate
from torus_core.attempts import (TUBE_WINDING_MIN_AROUND, Attempt, candidates,
                                 with_tube_winding)
from torus_core.cycles import cycle_incidence, minimum_cycle_basis
from torus_core.datasets import flat_torus, standard_torus
from torus_core.datasets.robustness import make_cloud, points_around_thinner_loop, \
    robustness_grid
from torus_core.graph import knn_graph
from torus_core.homology import thin_loop_estimate
from torus_core.one_forms import spanning_tree
from torus_core.parameterization import wrap
from torus_core.topology import mesh_edges
from torus_core.tube_winding import (chart_folded_edges, frame_neighbours, product_frames,
                                     tube_angles, tube_basis, tube_chart_fold_test, tube_frames)
from torus_core.validation import count_parameter_folds

GRID_CELL = "thin rho=0.05 n=2000"  # 10 points around; refused before the tube winding


def grid_cloud(seed):
    cell = next(c for c in robustness_grid("full") if c.name == GRID_CELL)
    c = make_cloud(cell, seed)
    return c.points, c.angles


def rotated_6d(seed):
    """A thin flat torus (rho = 0.05, 2,000 points) in a random 4-plane of R^6."""
    p, a, _ = flat_torus(2000, dim=4, radii=[1.0, 0.05], seed=seed)
    frame, _ = np.linalg.qr(np.random.default_rng(seed + 5).normal(size=(6, 4)))
    return p @ frame.T, a


CLOUDS = {
    "grid thin rho=0.05": grid_cloud,
    "flat R^4 rho=0.1 n=1000": lambda s: flat_torus(1000, dim=4, radii=[1.0, 0.1], seed=s)[:2],
    "standard R^3 r/R=0.05 n=2000": lambda s: standard_torus(2000, R=1.0, r=0.05,
                                                             sampling="area", seed=s)[:2],
    "flat R^4 in R^6 rho=0.05": rotated_6d,
}


@pytest.mark.parametrize("seed", (0, 1, 2))
def test_short_cycles_wind_as_the_true_angles_say(seed):
    p, ang = grid_cloud(seed)
    edges, lengths = knn_graph(p, 10)
    basis = minimum_cycle_basis(len(p), edges, lengths)
    inc = cycle_incidence(basis, len(edges))
    est = thin_loop_estimate(p)
    frames = tube_frames(p, spanning_tree(len(p), edges), frame_neighbours(est.points_around))
    tube = tube_basis(basis, inc, tube_angles(frames, p, edges))
    # the truth: each edge's turn of the thin angle b, summed around every basis cycle
    true_turns = wrap((ang[edges[:, 1], 1] - ang[edges[:, 0], 1]) / (2 * np.pi))
    true_windings = np.rint(inc @ true_turns).astype(np.int64)
    short = np.arange(len(basis)) != tube.toroidal
    # one global sign (the orientation of the frames is a choice)
    sign = 1 if np.array_equal(tube.windings[short], true_windings[short]) else -1
    np.testing.assert_array_equal(tube.windings[short], sign * true_windings[short])
    assert tube.n_winding >= 5  # measured 10-14: the thin loop's copies among short cycles
    assert tube.worst_fraction < 0.15  # measured 0.06-0.08
    assert abs(tube.windings[tube.poloidal]) == 1 and tube.constraints.shape[0] == len(basis) - 2


@pytest.mark.parametrize("family", sorted(CLOUDS))
@pytest.mark.parametrize("seed", (0, 1))
def test_thin_random_tori_mesh_with_defaults(family, seed):
    p, ang = CLOUDS[family](seed)
    assert 9.4 < points_around_thinner_loop(p, ang) < 10.6
    mesh = mesh_torus(p)
    d = mesh.diagnostics
    assert d["cycles"] == "tube winding" and d["attempts"][-1].get("tube_winding")
    assert len(d["attempts"]) == 2  # the default, refused; then the tube winding
    report = validate(mesh.vertices, mesh.faces)
    assert report.closed and report.vertex_manifold and report.consistently_oriented
    assert report.genus == 1 and report.euler_characteristic == 0
    assert report.unreferenced_vertices == 0 and mesh.n_vertices == len(p)
    assert d["validation"]["folded_edges"] == 0  # in the unrolled tube
    assert count_parameter_folds(mesh.faces, ang[mesh.input_index]) == 0
    # judged again from the vertices alone (dihedral folds or not), as torus-mesh check does
    assert mesh.validate().is_torus


def test_chart_fold_test_finds_swapped_vertices():
    p, ang = CLOUDS["flat R^4 rho=0.1 n=1000"](3)
    mesh = mesh_torus(p)
    edges, _ = knn_graph(p, 10)
    frames = tube_frames(p, spanning_tree(len(p), edges), 100)
    test = tube_chart_fold_test(frames, p)
    e = mesh_edges(mesh.faces)
    assert test(mesh.faces, e.h1, e.h2).sum() == 0
    # swap two neighbours' positions: the same faces now fold, in truth and in the chart
    a, b = mesh.faces[0, :2]
    q, truth = p.copy(), ang.copy()
    q[[a, b]], truth[[a, b]] = p[[b, a]], ang[[b, a]]
    frames = tube_frames(q, spanning_tree(len(q), edges), 100)
    assert count_parameter_folds(mesh.faces, truth) > 0
    folded = tube_chart_fold_test(frames, q)(mesh.faces, e.h1, e.h2)
    assert folded.sum() > 0
    # the verdict does not depend on the frames' orientations: without the tree's propagation
    # (what torus-mesh check recomputes from a mesh alone) it is the same, edge by edge
    unoriented = tube_chart_fold_test(tube_frames(q, None, 100), q)(mesh.faces, e.h1, e.h2)
    assert np.array_equal(folded, unoriented)
    assert chart_folded_edges(q, mesh.faces, 100) == folded.sum()


@pytest.mark.parametrize("seed", (0, 1, 2))
def test_standard_map_torus_at_500_points_meshes_by_its_product_frame(seed):
    # amplitudes (0.03, 0.06): 15.6 points around the thinner loop, but the k = 10 graph's
    # holes are as long as that loop (4 edges); not a tube at any neighbourhood's scale
    cell = next(c for c in robustness_grid("full")
                if c.name == "sparse shape=standard-map amplitudes=0 n=500")
    c = make_cloud(cell, seed)
    assert thin_loop_estimate(c.points) is None and product_frames(c.points) is not None
    mesh = mesh_torus(c.points)
    d = mesh.diagnostics
    assert d["cycles"] == "tube winding" and d["tube_winding"]["frames"] == "product"
    assert d["tube_winding"]["winding_short_cycles"] >= 3  # measured 4-6
    report = validate(mesh.vertices, mesh.faces)
    assert report.closed and report.consistently_oriented and report.genus == 1
    assert report.unreferenced_vertices == 0 and d["validation"]["folded_edges"] == 0
    assert count_parameter_folds(mesh.faces, c.angles[mesh.input_index]) == 0


def test_product_frames_only_for_product_like_clouds():
    assert product_frames(standard_torus(800, seed=0)[0]) is None  # R^3
    assert product_frames(flat_torus(800, dim=4, radii=[1.0, 0.1], seed=0)[0]) is not None
    ball = np.random.default_rng(0).normal(size=(800, 4))  # no annulus in either plane
    assert product_frames(ball) is None


@pytest.mark.parametrize("seed", (0, 2))
def test_under_sampled_thin_tori_are_still_refused_in_numbers(seed):
    # rho = 0.1 at 600 points: 7.7 around (the tube winding meshes some such clouds, not all)
    p, _, _ = flat_torus(600, dim=4, radii=[1.0, 0.1], seed=seed)
    assert thin_loop_estimate(p).points_around < TUBE_WINDING_MIN_AROUND
    with pytest.raises(UnderSampledError) as e:
        mesh_torus(p)
    assert "points around" in str(e.value) and "tube winding" not in str(e.value)


def test_tube_winding_comes_only_after_a_refusal_and_in_its_range():
    first = candidates(None, fast=False)
    assert first[0] == Attempt(10) and not any(s.tube_winding for s in first)
    rest = first[1:]
    assert with_tube_winding(rest, 10.0, 2000)[0] == Attempt(10, tube_winding=True)
    assert with_tube_winding(rest, 10.0, 2000)[1:] == rest
    for around, n in ((None, 2000), (8.0, 2000), (30.0, 2000), (10.0, 50000)):
        assert with_tube_winding(rest, around, n) == rest
    assert with_tube_winding(rest, None, 500, product_like=True)[0].tube_winding
    assert with_tube_winding(rest, 30.0, 500, product_like=True) == rest  # a tube decides
    assert Attempt(10, tube_winding=True).label() == "k=10 tube winding"


def test_check_and_validate_judge_a_tube_mesh_as_it_was_made(tmp_path, capsys):
    # the standard-map torus at 500 points: a correct mesh (no folds against the true angles)
    # whose faces bend by more than the dihedral test's 90 degrees across dozens of edges
    from torus_core.cli import main
    from torus_core.io import write_mesh
    from torus_core.validation import as_judged_when_meshed

    cell = next(c for c in robustness_grid("full")
                if c.name == "sparse shape=standard-map amplitudes=0 n=500")
    c = make_cloud(cell, 0)
    mesh = mesh_torus(c.points)
    dihedral = validate(mesh.vertices, mesh.faces)
    assert dihedral.folded_edges > 5 and not dihedral.is_torus  # measured 38
    assert count_parameter_folds(mesh.faces, c.angles[mesh.input_index]) == 0
    assert mesh.validate().is_torus and mesh.validate().folded_edges == 0
    # another mesh's diagnostics do not excuse folds
    assert as_judged_when_meshed(dihedral, {"cycles": "cells"}, mesh.vertices,
                                 mesh.faces) == (dihedral, None)
    path = tmp_path / "sm.npz"
    write_mesh(path, mesh)
    capsys.readouterr()
    assert main(["check", str(path)]) == 0
    out = capsys.readouterr().out
    assert f"folded edges (dihedral side test): {dihedral.folded_edges}" in out
    assert "judged in the unrolled tube" in out
    # a damaged mesh is not excused by the diagnostics it carries
    bad = mesh.faces.copy()
    bad[0] = bad[0, ::-1]
    assert not as_judged_when_meshed(validate(mesh.vertices, bad), mesh.diagnostics,
                                     mesh.vertices, bad)[0].is_torus
    # nor are moved vertices: the chart's fold test is run again on the vertices as they are
    # (the stored diagnostics still say 0 folds)
    moved = mesh.vertices.copy()
    far = int(np.argmax(np.linalg.norm(moved - moved[0], axis=1)))
    moved[[0, far]] = moved[[far, 0]]
    judged, note = as_judged_when_meshed(validate(moved, mesh.faces), mesh.diagnostics, moved,
                                         mesh.faces)
    assert mesh.diagnostics["validation"]["folded_edges"] == 0
    assert judged.folded_edges > 0 and not judged.is_torus and "edge(s) fold" in note
    moved_mesh = replace(mesh, vertices=moved)
    assert not moved_mesh.validate().is_torus
    write_mesh(tmp_path / "moved.npz", moved_mesh)
    capsys.readouterr()
    assert main(["check", str(tmp_path / "moved.npz")]) == 1
