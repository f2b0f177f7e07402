"""Blender operator "Sample States on Surface" (plugin_blender.sample_states)."""
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent / "blender"))
from blender_support import addon, flat_cloud, scene  # noqa: E402,F401


def test_sample_states_operator_makes_a_cloud_with_float64_file(scene, tmp_path):
    import bpy

    import torus_core as tc
    from plugin_blender import attributes
    from torus_core.mesh_model import fit_models, sample_parameters, sample_states

    points, columns = flat_cloud(600, seed=1)
    mesh = fit_models(tc.mesh_torus(points, columns=columns))
    path = tmp_path / "torus.npz"
    tc.write_mesh(path, mesh)
    out = tmp_path / "states.npz"
    assert bpy.ops.object.torus_sample_states(filepath=str(path), mode='GRID', grid_u=6,
                                              grid_v=5, output=str(out)) == {'FINISHED'}
    obj = bpy.context.active_object
    assert obj.name.startswith("torus States") and len(obj.data.vertices) == 30
    cols, names = attributes.coordinate_columns(obj)
    assert cols == columns + ["u", "v"]
    stored, scols = tc.read_points(out)
    expect, _ = sample_states(mesh, sample_parameters(grid=(6, 5)))
    assert scols == cols and np.array_equal(stored, expect)  # float64, exactly the core's
    got = attributes.read_float_columns(obj.data, names)
    assert np.allclose(got, expect, rtol=1e-6, atol=1e-6)  # float32 attributes
    # the states lie on the flat torus: (x, y), (z, vx), (vy, vz) are unit circles
    for a in (0, 2, 4):
        assert np.allclose(np.hypot(stored[:, a], stored[:, a + 1]), 1.0, atol=1e-4)


def test_sample_states_operator_reports_errors(scene, tmp_path):
    import bpy

    missing = tmp_path / "none.npz"
    n_objects = len(bpy.data.objects)
    try:
        result = bpy.ops.object.torus_sample_states(filepath=str(missing))
    except RuntimeError as e:  # bpy raises the operator's ERROR report
        assert "no such file" in str(e)
    else:
        assert result == {'CANCELLED'}
    assert len(bpy.data.objects) == n_objects
