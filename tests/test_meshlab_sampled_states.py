"""MeshLab filter generate_sampled_states (plugin_meshlab.filters), run in a spawned worker:
pymeshlab must never be imported in the pytest process (it breaks a later import of bpy)."""
import concurrent.futures as cf
import multiprocessing

import numpy as np


def _case(path, expect_path):
    import pymeshlab

    import plugin_meshlab as pm
    from plugin_meshlab.filters import generate_sampled_states

    ms = pymeshlab.MeshSet()
    before = ms.mesh_number()
    info = generate_sampled_states(ms, count=40, seed=3, mesh_path=path)
    m = ms.current_mesh()
    cols = info["columns"]
    attrs = np.column_stack([m.vertex_custom_scalar_attribute_array(a)
                             for a in info["attributes"]])
    return (ms.mesh_number() - before, m.vertex_number(), cols, attrs, m.vertex_matrix().copy(),
            pm.layer_columns(ms)[0])


def test_sampled_states_become_a_new_layer_with_float64_attributes(tmp_path):
    import torus_core as tc
    from torus_core.datasets.synthetic import standard_torus
    from torus_core.mesh_model import fit_models, sample_parameters, sample_states

    pts, _, cols = standard_torus(700, seed=6)
    mesh = fit_models(tc.mesh_torus(pts, columns=cols))
    path = tmp_path / "torus.npz"
    tc.write_mesh(path, mesh)
    expect, names = sample_states(mesh, sample_parameters(random=40, seed=3))
    with cf.ProcessPoolExecutor(1, mp_context=multiprocessing.get_context("spawn")) as pool:
        added, n, got_cols, attrs, verts, layer_cols = pool.submit(
            _case, str(path), None).result(timeout=300)
    assert added == 1 and n == 40
    assert got_cols == names == ["x", "y", "z", "u", "v"] and layer_cols == names
    assert np.array_equal(attrs, expect)  # double precision, exactly the core's states
    assert np.allclose(verts, expect[:, :3])
    # on the torus of revolution R = 2, r = 1
    rad = np.hypot(np.hypot(expect[:, 0], expect[:, 1]) - 2.0, expect[:, 2])
    assert np.max(np.abs(rad - 1.0)) < 1e-2  # no time column: the (u, v) Fourier model
