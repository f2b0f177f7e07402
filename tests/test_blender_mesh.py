"""Mesh Toroidal Cloud: bpy.ops.object.torus_mesh on a cloud imported into Blender."""
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent / "blender"))
from blender_support import (addon, flat_cloud, new_objects_since, require_bpy,  # noqa: E402,F401,E501
                             scene, sphere_cloud, write_csv)

import torus_core  # noqa: E402


def _import(tmp_path, points, columns, name="cloud"):
    import bpy

    path = write_csv(tmp_path / f"{name}.csv", points, columns)
    bpy.ops.import_scene.highdim_cloud(filepath=str(path))
    return bpy.context.active_object


def _faces(mesh):
    loops = np.empty(len(mesh.loops), np.int32)
    mesh.loops.foreach_get("vertex_index", loops)
    sizes = np.empty(len(mesh.polygons), np.int32)
    mesh.polygons.foreach_get("loop_total", sizes)
    assert np.all(sizes == 3)
    return loops.reshape(-1, 3).astype(np.int64)


def _columns(mesh, names):
    out = []
    for name in names:
        attr = mesh.attributes[name]
        assert (attr.domain, attr.data_type) == ('POINT', 'FLOAT')
        v = np.empty(len(attr.data), np.float32)
        attr.data.foreach_get("value", v)
        out.append(v)
    return np.stack(out, axis=1).astype(np.float64)


@pytest.fixture(scope="module")
def meshed(addon, tmp_path_factory):
    """A 600-point 6D flat torus imported and meshed once for the read-only checks below."""
    import bpy

    bpy.ops.wm.read_factory_settings(use_empty=True)
    points, columns = flat_cloud(600)
    cloud = _import(tmp_path_factory.mktemp("mesh"), points, columns)
    before = [o.name for o in bpy.data.objects]
    assert bpy.ops.object.torus_mesh() == {'FINISHED'}
    obj = bpy.context.active_object
    assert new_objects_since(before) == [obj.name]
    return cloud, obj, points, columns


def test_mesh_is_closed_oriented_torus_on_every_point(meshed):
    cloud, obj, points, columns = meshed
    assert obj is not cloud and obj.type == 'MESH' and obj.select_get()
    mesh = obj.data
    vertices = _columns(mesh, columns)  # the D-dimensional vertices, read back from Blender
    report = torus_core.validate(vertices, _faces(mesh))
    assert report.closed and report.consistently_oriented and report.edge_manifold
    assert report.euler_characteristic == 0 and report.genus == 1
    assert report.n_vertices == 600 and report.unreferenced_vertices == 0
    assert report.n_faces == 1200  # V - E + F = 0 with E = 3F/2 on a closed triangle mesh
    # every input point is a vertex: same rows (float32 in Blender), same order here
    np.testing.assert_array_equal(vertices, points.astype(np.float32).astype(np.float64))
    assert cloud.hide_get() and cloud.hide_render  # hide_cloud defaults to True


def test_mesh_keeps_all_six_attributes_and_the_cycles(meshed):
    _, obj, points, columns = meshed
    mesh = obj.data
    for j, name in enumerate(columns):
        np.testing.assert_array_equal(_columns(mesh, [name])[:, 0],
                                      points[:, j].astype(np.float32))
    for name in ("torus_toroidal_cycle", "torus_poloidal_cycle"):
        attr = mesh.attributes[name]
        assert (attr.domain, attr.data_type) == ('POINT', 'BOOLEAN')
        flags = np.empty(len(attr.data), bool)
        attr.data.foreach_get("value", flags)
        assert 3 <= flags.sum() < 600


def test_uv_map_has_no_triangle_across_the_seam(meshed):
    _, obj, _, _ = meshed
    mesh = obj.data
    assert mesh.uv_layers.active.name == "torus_uv"
    corners = np.empty(len(mesh.loops) * 2, np.float32)
    mesh.uv_layers["torus_uv"].uv.foreach_get("vector", corners)
    corners = corners.reshape(-1, 3, 2).astype(np.float64)
    extent = corners.max(axis=1) - corners.min(axis=1)
    # 1200 small triangles on the unit square: none may stretch across it
    assert extent.max() < 0.25
    # corners of one vertex agree up to whole periods: one (u, v) per vertex on R^2 / Z^2
    faces = _faces(mesh)
    wrapped = np.mod(corners, 1.0).reshape(-1, 2)
    per_vertex = np.zeros((len(mesh.vertices), 2))
    per_vertex[faces.reshape(-1)] = wrapped
    delta = wrapped - per_vertex[faces.reshape(-1)]
    assert np.abs(delta - np.round(delta)).max() < 1e-5
    # a naive per-vertex UV (no unwrapping) would put triangles across the seam
    naive = per_vertex[faces]
    assert (naive.max(axis=1) - naive.min(axis=1)).max() > 0.5
    # all UV triangles turn the same way: the parameterization does not fold
    d1, d2 = corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0]
    area = d1[:, 0] * d2[:, 1] - d1[:, 1] * d2[:, 0]
    assert np.all(area > 0) or np.all(area < 0)
    # seams: edges whose two faces place a shared vertex at different UVs
    seams = np.empty(len(mesh.edges), bool)
    mesh.edges.foreach_get("use_seam", seams)
    assert 10 < seams.sum() < len(mesh.edges) // 4
    edge_verts = np.empty(len(mesh.edges) * 2, np.int32)
    mesh.edges.foreach_get("vertices", edge_verts)
    seam_set = {tuple(sorted(e)) for e in edge_verts.reshape(-1, 2)[seams].tolist()}
    corner_uv = {}
    mismatched = set()
    for f, tri in enumerate(faces):
        for c in range(3):
            a, b = tri[c], tri[(c + 1) % 3]
            key = (min(a, b), max(a, b))
            uvs = (tuple(corners[f, c]), tuple(corners[f, (c + 1) % 3]))
            uvs = uvs if a < b else uvs[::-1]
            if key in corner_uv and not np.allclose(corner_uv[key], uvs, atol=1e-5):
                mismatched.add(key)
            corner_uv.setdefault(key, uvs)
    assert seam_set == mismatched


def test_sidedness_face_attribute_and_two_sided_material(meshed):
    _, obj, points, columns = meshed
    mesh = obj.data
    attr = mesh.attributes["torus_side"]
    assert (attr.domain, attr.data_type) == ('FACE', 'INT')
    side = np.empty(len(attr.data), np.int32)
    attr.data.foreach_get("value", side)
    expected = torus_core.face_sides(_columns(mesh, ["x", "y", "z"]), _faces(mesh))
    np.testing.assert_array_equal(side, expected)
    assert set(np.unique(side)) <= {-1, 1}
    mat = mesh.materials[0]
    assert mat.name == "Torus Sidedness" and not mat.use_backface_culling
    links = {(lk.from_node.bl_idname, lk.from_socket.identifier, lk.to_node.bl_idname,
              lk.to_socket.identifier) for lk in mat.node_tree.links}
    assert ("ShaderNodeNewGeometry", "Backfacing", "ShaderNodeMixShader", "Fac") in links
    colours = {tuple(round(c, 3) for c in n.inputs["Base Color"].default_value[:3])
               for n in mat.node_tree.nodes if n.bl_idname == "ShaderNodeBsdfPrincipled"}
    assert len(colours) == 2  # front and back differ


def test_operator_passes_core_options_and_progress(scene, tmp_path, monkeypatch):
    import bpy

    points, columns = flat_cloud(600)
    _import(tmp_path, points, columns)
    calls, results = [], []
    real = torus_core.mesh_torus

    def recording(pts, **kwargs):
        stages = []
        user = kwargs["progress"]

        def progress(stage, fraction):
            stages.append((stage, fraction))
            user(stage, fraction)

        kwargs["progress"] = progress
        # mesh once; later calls on the same points reuse that result (saves test time)
        if not results:
            results.append(real(pts, **kwargs))
        calls.append((pts, kwargs, stages))
        return results[0]

    monkeypatch.setattr(torus_core, "mesh_torus", recording)
    assert bpy.ops.object.torus_mesh(k=12, scaling='STANDARDIZE', triangulation='PATCH',
                                     seed=3) == {'FINISHED'}
    (pts, kwargs, stages), = calls
    assert pts.shape == (600, 6)  # all D coordinates, not the 3D positions
    np.testing.assert_array_equal(pts, points.astype(np.float32).astype(np.float64))
    assert kwargs["k"] == 12 and kwargs["scale"] == "standardize"
    assert kwargs["triangulation"] == "patch" and kwargs["seed"] == 3
    assert kwargs["columns"] == columns
    assert stages[0][0] == "graph" and stages[-1] == ("done", 1.0)
    bpy.context.view_layer.objects.active = bpy.data.objects["cloud"]
    calls.clear()
    bpy.ops.object.torus_mesh(scaling='WEIGHTS', weights="1, 1, 1, 2, 2, 2")
    assert calls[0][1]["scale"] == [1, 1, 1, 2, 2, 2] and calls[0][1]["k"] is None


def test_window_manager_progress_is_begun_updated_and_ended():
    from types import SimpleNamespace

    require_bpy()
    from plugin_blender.operators import _WindowProgress

    log = []
    wm = SimpleNamespace(progress_begin=lambda a, b: log.append(("begin", a, b)),
                         progress_update=lambda v: log.append(("update", v)),
                         progress_end=lambda: log.append(("end",)))
    with pytest.raises(ValueError), _WindowProgress(SimpleNamespace(window_manager=wm)) as p:
        p("graph", 0.0)
        p("cycles", 0.5)
        p("done", 1.0)
        raise ValueError("the core failed")
    assert log == [("begin", 0, 1000), ("update", 0), ("update", 500), ("update", 1000),
                   ("end",)]


def test_duplicate_rows_and_extra_attributes_follow_the_vertices(scene, tmp_path):
    import bpy

    points, columns = flat_cloud(600)
    points = np.vstack([points, points[7:8]])  # row 600 repeats row 7
    cloud = _import(tmp_path, points, columns)
    label = cloud.data.attributes.new("label", 'INT', 'POINT')
    label.data.foreach_set("value", np.arange(601, dtype=np.int32) * 10)
    bpy.ops.object.torus_mesh()
    mesh = bpy.context.active_object.data
    assert len(mesh.vertices) == 600
    values = np.empty(600, np.int32)
    mesh.attributes["label"].data.foreach_get("value", values)
    vertices = _columns(mesh, columns)
    rows = values // 10
    np.testing.assert_array_equal(vertices, points[rows].astype(np.float32))
    assert len(set(rows.tolist())) == 600


@pytest.mark.parametrize("make, options, message", [
    (lambda: (sphere_cloud(600), ["x", "y", "z"]), {}, "sphere"),
    (lambda: flat_cloud(600), {"k": 2}, "k = 2"),
    (lambda: flat_cloud(600), {"scaling": 'WEIGHTS', "weights": "1,2"}, "2 given for 6"),
    (lambda: (flat_cloud(600)[0][:30], flat_cloud(600)[1]), {}, "at least 50"),
])
def test_non_torus_or_bad_option_is_one_error_line_and_no_new_object(scene, tmp_path, make,
                                                                      options, message):
    import bpy

    points, columns = make()
    cloud = _import(tmp_path, points, columns)
    before = [o.name for o in bpy.data.objects]
    n_meshes = len(bpy.data.meshes)
    with pytest.raises(RuntimeError) as info:
        bpy.ops.object.torus_mesh(**options)
    text = str(info.value)
    assert text.startswith("Error: ") and message in text
    assert "Traceback" not in text and text.strip().count("\n") == 0
    assert new_objects_since(before) == [] and len(bpy.data.meshes) == n_meshes
    assert bpy.context.active_object == cloud and not cloud.hide_get()


def test_mesh_operator_needs_an_active_cloud(scene):
    import bpy

    assert not bpy.ops.object.torus_mesh.poll()
    bpy.ops.mesh.primitive_cube_add()  # 8 vertices but no float attributes: not a cloud
    assert not bpy.ops.object.torus_mesh.poll()
    rna = bpy.types.OBJECT_OT_torus_mesh
    assert {'REGISTER', 'UNDO'} <= set(rna.bl_options)
    props = bpy.ops.object.torus_mesh.get_rna_type().properties
    assert {e.identifier for e in props["triangulation"].enum_items} == {'PERIODIC', 'PATCH'}
    assert {e.identifier for e in props["scaling"].enum_items} == {'AUTO', 'NONE', 'STANDARDIZE',
                                                                   'WEIGHTS'}
    assert props["scaling"].default == 'AUTO'  # the core's default


def test_km_and_km_per_s_cloud_meshes_with_the_operator_defaults(addon, tmp_path):
    # positions in km (~10^4), velocities in km/s (~10^-3): spreads 10^7 apart. The operator's
    # default Scaling is Auto, the core's default: the unit groups are brought together
    import bpy

    from torus_core.datasets.synthetic import flat_torus

    bpy.ops.wm.read_factory_settings(use_empty=True)
    points, _, columns = flat_torus(600, dim=6, scale=[1e4] * 3 + [1e-3] * 3, seed=5)
    _import(tmp_path, points, columns, name="km")
    assert bpy.ops.object.torus_mesh() == {'FINISHED'}
    mesh = bpy.context.active_object.data
    report = torus_core.validate(_columns(mesh, columns), _faces(mesh))
    assert report.is_torus, report.summary()
    assert report.n_vertices == 600 and report.n_faces == 1200
