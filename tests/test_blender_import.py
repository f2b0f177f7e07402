"""File > Import > High-Dimensional Point Cloud: bpy.ops.import_scene.highdim_cloud."""
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent / "blender"))
from blender_support import (addon, flat_cloud, new_objects_since,  # noqa: E402,F401
                             point_values as _float_attr, scene, write_csv)


def test_six_column_csv_gives_six_named_float_point_attributes(scene, tmp_path):
    import bpy

    points, columns = flat_cloud(300)
    path = write_csv(tmp_path / "orbit.csv", points, columns)
    before = path.read_bytes()
    assert bpy.ops.import_scene.highdim_cloud(filepath=str(path)) == {'FINISHED'}
    obj = bpy.context.active_object
    assert obj.name == "orbit" and obj.type == 'MESH' and obj.select_get()
    mesh = obj.data
    assert len(mesh.vertices) == 300
    assert len(mesh.edges) == 0 and len(mesh.polygons) == 0  # vertices only
    for j, name in enumerate(["x", "y", "z", "vx", "vy", "vz"]):
        np.testing.assert_array_equal(_float_attr(mesh, name), points[:, j].astype(np.float32))
    co = np.empty(300 * 3, np.float32)
    mesh.vertices.foreach_get("co", co)
    np.testing.assert_array_equal(co.reshape(-1, 3), points[:, :3].astype(np.float32))
    assert path.read_bytes() == before  # the input file is never modified


def test_file_without_header_names_columns_dim_i(scene, tmp_path):
    import bpy

    points, _ = flat_cloud(100)
    path = write_csv(tmp_path / "plain.txt", points[:, :4], delimiter=" ")
    bpy.ops.import_scene.highdim_cloud(filepath=str(path), header='NO', delimiter='WHITESPACE')
    mesh = bpy.context.active_object.data
    for j in range(4):
        np.testing.assert_array_equal(_float_attr(mesh, f"dim_{j}"),
                                      points[:, j].astype(np.float32))
    assert "dim_4" not in mesh.attributes


def test_header_yes_and_semicolon_delimiter(scene, tmp_path):
    import bpy

    path = tmp_path / "semi.csv"
    path.write_text("a;b;c\n1;2;3\n4;5;6\n7;8;9.5\n")
    bpy.ops.import_scene.highdim_cloud(filepath=str(path), delimiter='SEMICOLON', header='YES')
    mesh = bpy.context.active_object.data
    np.testing.assert_array_equal(_float_attr(mesh, "c"), [3, 6, 9.5])
    # header=NO on the same file: the first row is data and is not a number -> error
    with pytest.raises(RuntimeError, match="not a number"):
        bpy.ops.import_scene.highdim_cloud(filepath=str(path), delimiter='SEMICOLON',
                                           header='NO')


def test_npz_with_columns_npy_and_ply(scene, tmp_path):
    import bpy

    points, columns = flat_cloud(120)
    np.savez(tmp_path / "c.npz", points=points, columns=np.array(columns))
    np.save(tmp_path / "c.npy", points)
    bpy.ops.import_scene.highdim_cloud(filepath=str(tmp_path / "c.npz"))
    np.testing.assert_array_equal(_float_attr(bpy.context.active_object.data, "vy"),
                                  points[:, 4].astype(np.float32))
    bpy.ops.import_scene.highdim_cloud(filepath=str(tmp_path / "c.npy"))
    np.testing.assert_array_equal(_float_attr(bpy.context.active_object.data, "dim_5"),
                                  points[:, 5].astype(np.float32))
    # an ASCII PLY with extra scalar vertex properties, written by hand
    rows = "\n".join(" ".join(f"{v:.9g}" for v in r) for r in points[:, :5])
    (tmp_path / "c.ply").write_text(
        "ply\nformat ascii 1.0\nelement vertex 120\nproperty float x\nproperty float y\n"
        "property float z\nproperty double w1\nproperty double w2\nend_header\n" + rows + "\n")
    bpy.ops.import_scene.highdim_cloud(filepath=str(tmp_path / "c.ply"))
    mesh = bpy.context.active_object.data
    np.testing.assert_allclose(_float_attr(mesh, "w2"), points[:, 4], rtol=1e-6, atol=1e-7)
    assert [a for a in ("x", "y", "z", "w1", "w2") if a in mesh.attributes] == \
        ["x", "y", "z", "w1", "w2"]


def test_scaling_options_record_how_to_get_back_to_the_file(scene, tmp_path):
    import bpy

    points, columns = flat_cloud(200)
    points = points * np.array([1, 2, 3, 1e3, 1e3, 1e3]) + 5.0
    path = write_csv(tmp_path / "s.csv", points, columns)
    bpy.ops.import_scene.highdim_cloud(filepath=str(path), scaling='STANDARDIZE')
    mesh = bpy.context.active_object.data
    vz = _float_attr(mesh, "vz").astype(np.float64)
    assert abs(vz.mean()) < 1e-5 and abs(vz.std() - 1) < 1e-5
    record = bpy.context.active_object.torus_mesh
    assert record.scaling == 'STANDARDIZE'
    column = record.columns["vz"]
    assert column.attribute == "vz"
    back = vz / column.factor + column.offset
    np.testing.assert_allclose(back, points[:, 5], rtol=1e-6)
    bpy.ops.import_scene.highdim_cloud(filepath=str(path), scaling='FACTOR', scale_factor=0.5)
    np.testing.assert_allclose(_float_attr(bpy.context.active_object.data, "y"),
                               points[:, 1] * 0.5, rtol=1e-6)


def test_column_named_like_a_builtin_attribute_is_kept_under_another_name(scene, tmp_path):
    import bpy

    path = tmp_path / "odd.csv"
    path.write_text("position,material_index,t\n1,2,3\n4,5,6\n")
    bpy.ops.import_scene.highdim_cloud(filepath=str(path))
    mesh = bpy.context.active_object.data
    from plugin_blender.attributes import coordinate_columns

    columns, names = coordinate_columns(bpy.context.active_object)
    assert columns == ["position", "material_index", "t"]
    assert names == ["col_0_position", "col_1_material_index", "t"]
    np.testing.assert_array_equal(_float_attr(mesh, "col_1_material_index"), [2, 5])


@pytest.mark.parametrize("content, message", [
    ("x,y,z\n1,2\n", "data row 1 (file line 2): 2 values where the header has 3"),
    ("x,y\n1,2\n3,4\n", "2 column"),
    ("x,y,z\n1,2,nan\n4,5,6\n", "NaN"),
    (b"\x89PNG\r\n\x1a\n\x00\x00binary", "not a text file"),
])
def test_bad_file_is_one_error_line_and_no_new_object(scene, tmp_path, content, message):
    import bpy

    path = tmp_path / "bad.csv"
    path.write_bytes(content if isinstance(content, bytes) else content.encode())
    before = [o.name for o in bpy.data.objects]
    n_meshes = len(bpy.data.meshes)
    with pytest.raises(RuntimeError) as info:
        bpy.ops.import_scene.highdim_cloud(filepath=str(path))
    text = str(info.value)
    assert text.startswith("Error: ") and message in text
    assert "Traceback" not in text and text.strip().count("\n") == 0
    assert new_objects_since(before) == [] and len(bpy.data.meshes) == n_meshes


def test_missing_file_is_an_error(scene, tmp_path):
    import bpy

    before = [o.name for o in bpy.data.objects]
    with pytest.raises(RuntimeError, match="no such file"):
        bpy.ops.import_scene.highdim_cloud(filepath=str(tmp_path / "nothing.csv"))
    assert new_objects_since(before) == []


def test_operator_options_drag_and_drop_and_menu(addon):
    import bpy

    rna = bpy.ops.import_scene.highdim_cloud.get_rna_type()
    assert rna.identifier == "IMPORT_SCENE_OT_highdim_cloud"
    assert {'REGISTER', 'UNDO'} <= set(bpy.types.IMPORT_SCENE_OT_highdim_cloud.bl_options)
    props = rna.properties
    assert props["filepath"].is_skip_save and props["filepath"].subtype == 'FILE_PATH'
    assert {e.identifier for e in props["header"].enum_items} == {'AUTO', 'YES', 'NO'}
    assert {'AUTO', 'COMMA', 'TAB', 'SEMICOLON', 'WHITESPACE'} == \
        {e.identifier for e in props["delimiter"].enum_items}
    assert {'NONE', 'STANDARDIZE', 'FACTOR'} == {e.identifier for e in props["scaling"].enum_items}
    handler = bpy.types.IO_FH_highdim_cloud
    assert issubclass(handler, bpy.types.FileHandler)
    assert handler.bl_import_operator == "import_scene.highdim_cloud"
    assert set(handler.bl_file_extensions.split(";")) >= {".csv", ".txt", ".npy", ".npz", ".ply"}
    from plugin_blender import ui

    assert ui.menu_import in bpy.types.TOPBAR_MT_file_import._dyn_ui_initialize()
    assert ui.IMPORT_MENU_TEXT == "High-Dimensional Point Cloud (.csv, .txt, .npy, .npz, .ply)"


def test_several_dropped_files_import_together_or_not_at_all(scene, tmp_path):
    import bpy

    points, columns = flat_cloud(50)
    write_csv(tmp_path / "a.csv", points, columns)
    write_csv(tmp_path / "b.csv", points[:, ::-1], columns)
    (tmp_path / "bad.csv").write_text("x,y,z\n1,2\n")
    bpy.ops.import_scene.highdim_cloud(directory=str(tmp_path),
                                       files=[{"name": "a.csv"}, {"name": "b.csv"}])
    assert sorted(o.name for o in bpy.data.objects) == ["a", "b"]
    assert bpy.context.active_object.name == "b"
    np.testing.assert_array_equal(_float_attr(bpy.data.objects["b"].data, "x"),
                                  points[:, 5].astype(np.float32))
    with pytest.raises(RuntimeError, match="bad.csv"):
        bpy.ops.import_scene.highdim_cloud(directory=str(tmp_path),
                                           files=[{"name": "a.csv"}, {"name": "bad.csv"}])
    assert sorted(o.name for o in bpy.data.objects) == ["a", "b"]


def test_drag_and_drop_invocation_imports_with_the_dropped_paths(scene, tmp_path):
    """The file handler invokes the operator with filepath (one file) or directory + files;
    headless, the options dialog runs straight through to execute."""
    import bpy

    points, columns = flat_cloud(60)
    write_csv(tmp_path / "drop.csv", points, columns)
    assert bpy.ops.import_scene.highdim_cloud('INVOKE_DEFAULT',
                                              filepath=str(tmp_path / "drop.csv")) == {'FINISHED'}
    assert bpy.ops.import_scene.highdim_cloud('INVOKE_DEFAULT', directory=str(tmp_path),
                                              files=[{"name": "drop.csv"}]) == {'FINISHED'}
    assert sorted(o.name for o in bpy.data.objects) == ["drop", "drop.001"]
    # the dropped path is not remembered for the next call (SKIP_SAVE)
    with pytest.raises(RuntimeError, match="no file given"):
        bpy.ops.import_scene.highdim_cloud()
