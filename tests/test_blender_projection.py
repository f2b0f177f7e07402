"""The projection chooser (Geometry Nodes modifier), PCA, bake, and .blend save/load."""
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent / "blender"))
from blender_support import addon, flat_cloud, write_csv  # noqa: E402,F401

import torus_core  # noqa: E402


def _attr(mesh, name):
    attr = mesh.attributes[name]
    v = np.empty(len(attr.data), np.float32)
    attr.data.foreach_get("value", v)
    return v


def _evaluated(obj):
    """Positions after modifiers, read by hand from the evaluated mesh or point cloud."""
    import bpy

    ev = obj.evaluated_get(bpy.context.evaluated_depsgraph_get())
    if len(ev.data.vertices):
        co = np.empty(len(ev.data.vertices) * 3, np.float32)
        ev.data.vertices.foreach_get("co", co)
        return co.reshape(-1, 3)
    cloud = _evaluated_point_cloud(obj)
    co = np.empty(len(cloud.points) * 3, np.float32)
    cloud.attributes["position"].data.foreach_get("vector", co)
    return co.reshape(-1, 3)


def _evaluated_point_cloud(obj):
    """The point cloud a modifier made from ``obj``: the depsgraph lists it as an instance of
    the object (Object.evaluated_geometry, the other way to reach it, needs Blender 4.3+)."""
    import bpy

    depsgraph = bpy.context.evaluated_depsgraph_get()
    found = [inst.object.data for inst in depsgraph.object_instances
             if inst.object.type == 'POINTCLOUD' and inst.object.original == obj]
    assert len(found) == 1, f"{obj.name}: {len(found)} evaluated point clouds"
    return found[0]


@pytest.fixture(scope="module")
def meshed_blend(addon, tmp_path_factory):
    """Import and mesh once; each test then opens this saved scene afresh (meshing is the
    slow part)."""
    import bpy

    bpy.ops.wm.read_factory_settings(use_empty=True)
    tmp = tmp_path_factory.mktemp("projection")
    points, columns = flat_cloud(600)
    bpy.ops.import_scene.highdim_cloud(filepath=str(write_csv(tmp / "orbit.csv", points,
                                                              columns)))
    cloud = bpy.context.active_object.name
    bpy.ops.object.torus_mesh(hide_cloud=False)
    mesh = bpy.context.active_object.name
    path = tmp / "meshed.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(path))
    return path, cloud, mesh, points


@pytest.fixture
def cloud_and_mesh(meshed_blend):
    import bpy

    path, cloud, mesh, points = meshed_blend
    bpy.ops.wm.open_mainfile(filepath=str(path))
    return bpy.data.objects[cloud], bpy.data.objects[mesh], points


def test_default_projection_is_x_y_z_and_cloud_shows_as_points(cloud_and_mesh):
    cloud, mesh_obj, points = cloud_and_mesh
    p32 = points.astype(np.float32)
    for obj in (cloud, mesh_obj):
        mod = obj.modifiers["Torus Projection"]
        assert mod.type == 'NODES' and mod.node_group.name == "Torus Projection"
        np.testing.assert_array_equal(_evaluated(obj), p32[:, :3])
    # the cloud's evaluated geometry is a point cloud (loose vertices are not drawn)
    import bpy

    ev = cloud.evaluated_get(bpy.context.evaluated_depsgraph_get())
    points_data = _evaluated_point_cloud(cloud)
    assert len(ev.data.vertices) == 0 and len(points_data.points) == 600
    assert [m.name for m in points_data.materials] == ["Torus Points"]


def test_switching_projection_moves_both_objects_without_touching_the_data(cloud_and_mesh):
    import bpy

    cloud, mesh_obj, points = cloud_and_mesh
    p32 = points.astype(np.float32)
    for obj in (cloud, mesh_obj):
        bpy.context.view_layer.objects.active = obj
        assert bpy.ops.object.torus_set_projection(x="x", y="vy", z="vz") == {'FINISHED'}
        np.testing.assert_array_equal(_evaluated(obj), p32[:, [0, 4, 5]])
        bpy.ops.object.torus_set_projection(x="vz", y="z", z="vx")
        np.testing.assert_array_equal(_evaluated(obj), p32[:, [5, 2, 3]])
        # the stored data never changes, only the modifier's inputs
        for j, name in enumerate(["x", "y", "z", "vx", "vy", "vz"]):
            np.testing.assert_array_equal(_attr(obj.data, name), p32[:, j])
    # the mesh's sidedness attribute follows the chosen projection
    mesh = mesh_obj.data
    faces = np.empty(len(mesh.loops), np.int32)
    mesh.loops.foreach_get("vertex_index", faces)
    side = np.empty(len(mesh.polygons), np.int32)
    mesh.attributes["torus_side"].data.foreach_get("value", side)
    np.testing.assert_array_equal(
        side, torus_core.face_sides(p32[:, [5, 2, 3]].astype(np.float64), faces.reshape(-1, 3)))


def test_modifier_inputs_are_attribute_fields_set_by_hand(cloud_and_mesh):
    """What the modifier panel's attribute picker does: write the input's attribute name."""
    _, mesh_obj, points = cloud_and_mesh
    mod = mesh_obj.modifiers["Torus Projection"]
    items = {it.name: it for it in mod.node_group.interface.items_tree
             if getattr(it, "in_out", None) == 'INPUT'}
    assert [items[a].default_attribute_name for a in "XYZ"] == ["x", "y", "z"]
    ident = items["Y"].identifier
    assert mod[ident + "_use_attribute"]
    mod[ident + "_attribute_name"] = "vx"
    mesh_obj.update_tag()
    np.testing.assert_array_equal(_evaluated(mesh_obj)[:, 1], points[:, 3].astype(np.float32))


def test_unknown_attribute_is_an_error_and_keeps_the_projection(cloud_and_mesh):
    import bpy

    _, mesh_obj, points = cloud_and_mesh
    with pytest.raises(RuntimeError, match="no float point attribute 'speed'.*available: x, y"):
        bpy.ops.object.torus_set_projection(x="x", y="speed", z="z")
    np.testing.assert_array_equal(_evaluated(mesh_obj), points[:, :3].astype(np.float32))


def test_pca_projection_uses_all_coordinates(cloud_and_mesh):
    import bpy

    cloud, mesh_obj, points = cloud_and_mesh
    p64 = points.astype(np.float32).astype(np.float64)
    expected, labels = torus_core.project(p64, ["x", "y", "z", "vx", "vy", "vz"], "pca")
    assert labels == ["pc1", "pc2", "pc3"]
    for obj in (mesh_obj, cloud):
        bpy.context.view_layer.objects.active = obj
        assert bpy.ops.object.torus_pca_projection() == {'FINISHED'}
        stored = np.column_stack([_attr(obj.data, f"torus_pc{i}") for i in (1, 2, 3)])
        np.testing.assert_allclose(stored, expected, atol=2e-6)
        np.testing.assert_array_equal(_evaluated(obj), stored)
    # PCA attributes are not coordinates: meshing the cloud again still uses the 6 columns
    from plugin_blender.attributes import coordinate_columns

    assert coordinate_columns(cloud)[0] == ["x", "y", "z", "vx", "vy", "vz"]


def test_apply_projection_bakes_positions_and_keeps_attributes(cloud_and_mesh):
    import bpy

    cloud, mesh_obj, points = cloud_and_mesh
    p32 = points.astype(np.float32)
    for obj in (mesh_obj, cloud):  # the cloud is shown as points: baked all the same
        bpy.context.view_layer.objects.active = obj
        bpy.ops.object.torus_set_projection(x="vx", y="vy", z="vz")
        assert bpy.ops.object.torus_apply_projection() == {'FINISHED'}
        assert len(obj.modifiers) == 0
        co = np.empty(600 * 3, np.float32)
        obj.data.vertices.foreach_get("co", co)
        np.testing.assert_array_equal(co.reshape(-1, 3), p32[:, 3:])
        np.testing.assert_array_equal(_attr(obj.data, "x"), p32[:, 0])
        assert not bpy.ops.object.torus_apply_projection.poll()  # nothing left to apply
        # the projection can be set again after baking; a cloud is shown as points again
        bpy.ops.object.torus_set_projection(x="x", y="y", z="z")
        np.testing.assert_array_equal(_evaluated(obj), p32[:, :3])
        ev = obj.evaluated_get(bpy.context.evaluated_depsgraph_get())
        assert len(ev.data.vertices) == (0 if obj is cloud else 600)
    assert len(mesh_obj.data.polygons) == 1200


def test_objects_survive_blend_save_and_load(cloud_and_mesh, tmp_path):
    import bpy

    cloud, mesh_obj, points = cloud_and_mesh
    p32 = points.astype(np.float32)
    bpy.context.view_layer.objects.active = mesh_obj
    bpy.ops.object.torus_set_projection(x="x", y="vy", z="vz")
    n_faces = len(mesh_obj.data.polygons)
    names = (cloud.name, mesh_obj.name)
    path = tmp_path / "scene.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(path))
    bpy.ops.wm.read_factory_settings(use_empty=True)
    assert names[0] not in bpy.data.objects
    bpy.ops.wm.open_mainfile(filepath=str(path))
    cloud, mesh_obj = bpy.data.objects[names[0]], bpy.data.objects[names[1]]
    assert len(mesh_obj.data.polygons) == n_faces
    for obj in (cloud, mesh_obj):
        for j, name in enumerate(["x", "y", "z", "vx", "vy", "vz"]):
            np.testing.assert_array_equal(_attr(obj.data, name), p32[:, j])
        assert obj.modifiers["Torus Projection"].node_group is not None
    np.testing.assert_array_equal(_evaluated(mesh_obj), p32[:, [0, 4, 5]])
    np.testing.assert_array_equal(_evaluated(cloud), p32[:, :3])
    assert "torus_uv" in mesh_obj.data.uv_layers and "torus_side" in mesh_obj.data.attributes
    # after loading, the operators still work on the loaded objects
    bpy.context.view_layer.objects.active = cloud
    bpy.ops.object.torus_set_projection(x="vx", y="vy", z="vz")
    np.testing.assert_array_equal(_evaluated(cloud), p32[:, 3:])
