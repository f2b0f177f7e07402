"""Exact states, the typed per-object record, undo, and refusals that leave nothing behind.

Blender attributes are float32; CR3BP states need ~1e-12. ``input_index`` (INT POINT) and the
source file's path and SHA-256 on ``obj.torus_mesh`` keep the exact rows reachable, and
``object.torus_export_states`` writes them bit for bit.
"""
import hashlib
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent / "blender"))
from blender_support import (addon, flat_cloud, new_objects_since,  # noqa: E402,F401
                             point_values, scene, write_csv)


def _int_attr(mesh, name):
    return point_values(mesh, name, 'INT')


def _precise_cloud(n=600):
    """A 6D flat torus whose values need all 17 digits: float32 cannot hold any of them.
    The last row repeats row 7, so the mesh merges it and has one vertex fewer."""
    points, columns = flat_cloud(n)
    points = points * (1 + np.pi * 1e-9) + 1e-13 * np.arange(1, 7)
    points = np.vstack([points, points[7:8]])
    assert np.all(points.astype(np.float32).astype(np.float64) != points)
    return points, columns


@pytest.fixture(scope="module")
def imported(addon, tmp_path_factory):
    """The precise cloud written as CSV, imported and meshed once; returns (cloud name, mesh
    name, csv path, the file's rows as float64 parsed by numpy)."""
    import bpy

    bpy.ops.wm.read_factory_settings(use_empty=True)
    tmp = tmp_path_factory.mktemp("states")
    points, columns = _precise_cloud()
    path = write_csv(tmp / "orbit.csv", points, columns)
    rows = np.loadtxt(path, delimiter=",", skiprows=1)
    assert bpy.ops.import_scene.highdim_cloud(filepath=str(path)) == {'FINISHED'}
    cloud = bpy.context.active_object.name
    assert bpy.ops.object.torus_mesh() == {'FINISHED'}
    blend = tmp / "meshed.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(blend))
    return blend, cloud, bpy.context.active_object.name, path, rows


@pytest.fixture
def objects(imported):
    import bpy

    blend, cloud, mesh, path, rows = imported
    bpy.ops.wm.open_mainfile(filepath=str(blend))
    return bpy.data.objects[cloud], bpy.data.objects[mesh], path, rows


def test_typed_record_input_index_and_checksum(objects):
    cloud, mesh_obj, path, rows = objects
    sha = hashlib.sha256(path.read_bytes()).hexdigest()
    for obj, role in ((cloud, 'CLOUD'), (mesh_obj, 'MESH')):
        data = obj.torus_mesh
        assert data.role == role
        assert Path(data.source_path) == path.resolve() and data.source_sha256 == sha
        assert data.source_rows == 601
        assert [c.name for c in data.columns] == ["x", "y", "z", "vx", "vy", "vz"]
        # no loose custom properties: the record is the only one, on the object
        assert set(obj.keys()) <= {"torus_mesh"} and list(obj.data.keys()) == []
    np.testing.assert_array_equal(_int_attr(cloud.data, "input_index"), np.arange(601))
    index = _int_attr(mesh_obj.data, "input_index")
    assert len(index) == 600 and sorted(index.tolist()) == [i for i in range(601) if i != 600]
    # each mesh vertex's x attribute is its source row's x, as float32
    x = np.empty(600, np.float32)
    mesh_obj.data.attributes["x"].data.foreach_get("value", x)
    np.testing.assert_array_equal(x, rows[index, 0].astype(np.float32))
    assert mesh_obj.torus_mesh.k == 10 and mesh_obj.torus_mesh.merged_duplicates == 1
    assert mesh_obj.torus_mesh.toroidal_cycle_length >= 3


def _select(obj, mask):
    obj.data.vertices.foreach_set("select", np.asarray(mask, dtype=bool))
    obj.data.update()


@pytest.mark.parametrize("suffix", [".csv", ".npz"])
def test_export_states_writes_the_exact_rows_bit_for_bit(objects, tmp_path, suffix):
    import bpy

    _, mesh_obj, _, rows = objects
    index = _int_attr(mesh_obj.data, "input_index")
    mask = np.zeros(600, bool)
    mask[::7] = True
    _select(mesh_obj, mask)
    bpy.context.view_layer.objects.active = mesh_obj
    out = tmp_path / f"states{suffix}"
    assert bpy.ops.object.torus_export_states(filepath=str(out)) == {'FINISHED'}
    if suffix == ".csv":
        written = np.loadtxt(out, delimiter=",", skiprows=1)
        assert out.read_text().splitlines()[0] == "x,y,z,vx,vy,vz"
    else:
        with np.load(out) as z:
            written = z["points"]
            assert list(z["columns"]) == ["x", "y", "z", "vx", "vy", "vz"]
    expected = rows[np.unique(index[mask])]
    assert written.dtype == np.float64 and written.shape == (int(mask.sum()), 6)
    np.testing.assert_array_equal(written.view(np.uint64), expected.view(np.uint64))


def test_export_from_the_cloud_with_row_index_column(objects, tmp_path):
    import bpy

    cloud, _, _, rows = objects
    cloud.hide_set(False)
    mask = np.zeros(601, bool)
    mask[[3, 600, 599]] = True
    _select(cloud, mask)
    bpy.context.view_layer.objects.active = cloud
    out = tmp_path / "s.csv"
    bpy.ops.object.torus_export_states(filepath=str(out), include_index=True)
    written = np.loadtxt(out, delimiter=",", skiprows=1)
    np.testing.assert_array_equal(written[:, 0], [3, 599, 600])
    np.testing.assert_array_equal(written[:, 1:].view(np.uint64),
                                  rows[[3, 599, 600]].view(np.uint64))


def test_export_refuses_without_selection_or_with_a_changed_file(objects, tmp_path):
    import bpy

    _, mesh_obj, path, _ = objects
    bpy.context.view_layer.objects.active = mesh_obj
    out = tmp_path / "s.csv"
    _select(mesh_obj, np.zeros(600, bool))
    with pytest.raises(RuntimeError, match="no vertex of .* is selected"):
        bpy.ops.object.torus_export_states(filepath=str(out))
    _select(mesh_obj, np.ones(600, bool))
    original = path.read_bytes()
    try:
        path.write_bytes(original.replace(b"\n", b"\r\n", 1))  # same numbers, other bytes
        with pytest.raises(RuntimeError, match="changed since it was imported"):
            bpy.ops.object.torus_export_states(filepath=str(out))
        path.unlink()
        with pytest.raises(RuntimeError, match="source file is gone"):
            bpy.ops.object.torus_export_states(filepath=str(out))
    finally:
        path.write_bytes(original)
    assert not out.exists()
    # the source file itself is never overwritten
    with pytest.raises(RuntimeError, match="refusing to overwrite the input"):
        bpy.ops.object.torus_export_states(filepath=str(path))
    assert path.read_bytes() == original


def test_a_failure_after_the_object_exists_leaves_nothing_behind(scene, tmp_path, monkeypatch):
    import bpy
    from plugin_blender import projection_nodes

    points, columns = flat_cloud(600)
    bpy.ops.import_scene.highdim_cloud(filepath=str(write_csv(tmp_path / "c.csv", points,
                                                              columns)))
    cloud = bpy.context.active_object
    before = [o.name for o in bpy.data.objects]
    n_meshes = len(bpy.data.meshes)
    real = projection_nodes.set_projection

    def broken(obj, *args, **kwargs):
        if obj is not cloud:  # the new mesh object is already linked when this runs
            raise RuntimeError("simulated bug")
        return real(obj, *args, **kwargs)

    monkeypatch.setattr(projection_nodes, "set_projection", broken)
    with pytest.raises(RuntimeError) as info:
        bpy.ops.object.torus_mesh()
    assert "meshing failed unexpectedly (RuntimeError: simulated bug)" in str(info.value)
    assert new_objects_since(before) == [] and len(bpy.data.meshes) == n_meshes
    assert not cloud.hide_get()


def test_undo_after_meshing_restores_the_scene(scene, tmp_path):
    import bpy

    points, columns = flat_cloud(600)
    bpy.ops.import_scene.highdim_cloud(filepath=str(write_csv(tmp_path / "c.csv", points,
                                                              columns)))
    bpy.ops.ed.undo_push(message="imported")
    names, n_meshes = sorted(o.name for o in bpy.data.objects), len(bpy.data.meshes)
    # undo=True: the operator pushes its undo step as when run from the UI
    assert bpy.ops.object.torus_mesh('EXEC_DEFAULT', True) == {'FINISHED'}
    assert len(bpy.data.objects) == 2 and bpy.data.objects["c"].hide_get()
    assert bpy.ops.ed.undo() == {'FINISHED'}
    assert sorted(o.name for o in bpy.data.objects) == names
    assert len(bpy.data.meshes) == n_meshes
    cloud = bpy.data.objects["c"]
    assert not cloud.hide_get() and not cloud.hide_render
    assert cloud.torus_mesh.role == 'CLOUD' and len(cloud.torus_mesh.columns) == 6
    assert bpy.ops.ed.redo() == {'FINISHED'}
    assert len(bpy.data.objects) == 2 and bpy.data.objects["c Torus"].torus_mesh.role == 'MESH'


def test_what_a_blender_user_expects_of_the_operators(addon):
    import bpy
    import torus_core.io

    for name in ("IMPORT_SCENE_OT_highdim_cloud", "OBJECT_OT_torus_mesh"):
        # undoable, repeatable (F9 redo panel), with operator presets
        assert {'REGISTER', 'UNDO', 'PRESET'} <= set(getattr(bpy.types, name).bl_options)
    for name in ("set_projection", "pca_projection", "apply_projection"):
        assert {'REGISTER', 'UNDO'} <= set(getattr(bpy.types, f"OBJECT_OT_torus_{name}")
                                           .bl_options)
    props = bpy.ops.import_scene.highdim_cloud.get_rna_type().properties
    # the file browser shows exactly the formats torus_core reads
    assert props["filter_glob"].default == ";".join("*" + s for s in torus_core.io.POINT_SUFFIXES)
    # a preset or the remembered last options never carry a file path
    for prop in ("filepath", "files", "directory"):
        assert props[prop].is_skip_save and props[prop].is_skip_preset
    for prop in ("delimiter", "header", "scaling"):
        assert not props[prop].is_skip_save and not props[prop].is_skip_preset
    mesh_props = bpy.ops.object.torus_mesh.get_rna_type().properties
    assert not any(mesh_props[p].is_skip_save for p in ("k", "scaling", "triangulation"))
    assert bpy.types.IO_FH_highdim_cloud.bl_file_extensions == \
        ";".join(torus_core.io.POINT_SUFFIXES)


def test_export_in_edit_mode_uses_the_edit_selection(objects, tmp_path):
    import bpy

    _, mesh_obj, _, rows = objects
    _select(mesh_obj, np.zeros(600, bool))
    bpy.context.view_layer.objects.active = mesh_obj
    mesh_obj.select_set(True)
    bpy.ops.object.mode_set(mode='EDIT')
    try:
        bpy.ops.mesh.select_all(action='SELECT')  # only in the edit mesh until synced
        out = tmp_path / "all.npz"
        assert bpy.ops.object.torus_export_states(filepath=str(out)) == {'FINISHED'}
    finally:
        bpy.ops.object.mode_set(mode='OBJECT')
    with np.load(out) as z:
        written = z["points"]
    # every vertex: the 600 distinct rows (row 600 repeats row 7 and was merged into it)
    np.testing.assert_array_equal(written.view(np.uint64), rows[:600].view(np.uint64))
