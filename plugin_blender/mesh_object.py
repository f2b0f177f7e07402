"""Turn a :class:`torus_core.TorusMesh` into a Blender mesh object.

Geometry is written with ``foreach_set`` (about 4x faster than ``from_pydata`` for 100k
vertices). The mesh keeps every coordinate as a FLOAT POINT attribute named by its column,
gets a UV map from the (u, v) parameterization with seams along the periodic boundary, a FACE
attribute with torus_core's sidedness for the current projection, the two non-trivial loops as
BOOLEAN POINT attributes, the two-sided material and the projection modifier.
"""
from __future__ import annotations

import bpy
import numpy as np
import torus_core

from . import attributes, material, projection_nodes, properties, uv_layout
from .attributes import POLOIDAL_ATTRIBUTE, SIDE_ATTRIBUTE, TOROIDAL_ATTRIBUTE, UV_MAP_NAME

def mesh_faces(mesh) -> np.ndarray:
    """(F, 3) int64 vertex indices of a triangle mesh, in loop order.

    Raises ValueError when a polygon is not a triangle.
    """
    n_poly = len(mesh.polygons)
    sizes = np.empty(n_poly, dtype=np.int32)
    mesh.polygons.foreach_get("loop_total", sizes)
    if n_poly and np.any(sizes != 3):
        raise ValueError(f"{int(np.sum(sizes != 3))} of the mesh's polygons are not triangles")
    loops = np.empty(len(mesh.loops), dtype=np.int32)
    corner_vert = mesh.attributes.get(".corner_vert")
    if corner_vert is not None and corner_vert.data_type == 'INT':
        corner_vert.data.foreach_get("value", loops)  # raw array: 10x faster than loops
    else:
        mesh.loops.foreach_get("vertex_index", loops)
    return loops.astype(np.int64).reshape(-1, 3)


def _set_int_face_attribute(mesh, name, values):
    old = mesh.attributes.get(name)
    if old is not None:
        mesh.attributes.remove(old)
    attr = mesh.attributes.new(name, 'INT', 'FACE')
    attr.data.foreach_set("value", np.ascontiguousarray(values, dtype=np.int32))


def _set_bool_point_attribute(mesh, name, indices):
    mask = np.zeros(len(mesh.vertices), dtype=bool)
    mask[np.asarray(indices, dtype=np.int64)] = True
    old = mesh.attributes.get(name)
    if old is not None:
        mesh.attributes.remove(old)
    mesh.attributes.new(name, 'BOOLEAN', 'POINT').data.foreach_set("value", mask)


def write_face_sides(mesh, points3) -> np.ndarray:
    """Store torus_core's sidedness of the faces seen in projection ``points3`` ((N, 3)) as the
    INT FACE attribute ``torus_side`` (+1 front, -1 back). Returns the (F,) int8 sides."""
    faces = mesh_faces(mesh)
    sides = torus_core.face_sides(points3, faces) if len(faces) else np.zeros(0, np.int8)
    _set_int_face_attribute(mesh, SIDE_ATTRIBUTE, sides)
    return sides


def write_uv_map(mesh, faces, uv) -> int:
    """Add the ``torus_uv`` map from per-vertex periodic (u, v) and mark the seam edges.

    Returns the number of seam edges.
    """
    corners = uv_layout.corner_uvs(faces, uv)
    layer = mesh.uv_layers.get(UV_MAP_NAME) or mesh.uv_layers.new(name=UV_MAP_NAME)
    mesh.uv_layers.active = layer
    mesh.attributes[UV_MAP_NAME].data.foreach_set(
        "vector", corners.astype(np.float32).reshape(-1))
    seams = uv_layout.seam_edges(faces, corners)
    edges = np.empty(len(mesh.edges) * 2, dtype=np.int32)
    mesh.edges.foreach_get("vertices", edges)
    edges = np.sort(edges.reshape(-1, 2).astype(np.int64), axis=1)
    n = max(len(mesh.vertices), 1)
    is_seam = np.isin(edges[:, 0] * n + edges[:, 1], seams[:, 0] * n + seams[:, 1])
    _set_seams(mesh, is_seam)
    return int(is_seam.sum())


def _set_seams(mesh, is_seam):
    """Mark seam edges. Seams are a BOOLEAN EDGE attribute ("uv_seam" in 5.0, ".uv_seam"
    before); writing it directly is ~1000x faster than ``edges.foreach_set("use_seam")``.
    Setting one edge through RNA first makes Blender create it under its own name."""
    if len(mesh.edges) == 0:
        return
    mesh.edges[0].use_seam = True  # creates the attribute; overwritten just below
    for name in ("uv_seam", ".uv_seam"):
        attr = mesh.attributes.get(name)
        if attr is not None and attr.domain == 'EDGE' and attr.data_type == 'BOOLEAN':
            attr.data.foreach_set("value", np.ascontiguousarray(is_seam, dtype=bool))
            return
    mesh.edges.foreach_set("use_seam", is_seam)


def build_mesh(name, torus, attribute_names, projection) -> bpy.types.Mesh:
    """A new Blender mesh holding ``torus`` (a torus_core.TorusMesh).

    Parameters
    ----------
    name : datablock name
    torus : TorusMesh; vertices (N, D), faces (F, 3), uv (N, 2), cycles
    attribute_names : D attribute names for the columns (see attributes.attribute_names_for)
    projection : three indices into the columns for the vertex positions

    Vertex positions are the projected columns, so the mesh looks right even without the
    projection modifier.
    """
    vertices = np.asarray(torus.vertices, dtype=np.float64)
    faces = np.asarray(torus.faces, dtype=np.int64)
    n, f = len(vertices), len(faces)
    mesh = bpy.data.meshes.new(name)
    mesh.vertices.add(n)
    mesh.loops.add(3 * f)
    mesh.polygons.add(f)
    mesh.vertices.foreach_set("co", vertices[:, list(projection)].astype(np.float32).reshape(-1))
    mesh.loops.foreach_set("vertex_index", faces.astype(np.int32).reshape(-1))
    mesh.polygons.foreach_set("loop_start", np.arange(0, 3 * f, 3, dtype=np.int32))
    mesh.update(calc_edges=True)
    attributes.write_float_columns(mesh, attribute_names, vertices)
    write_uv_map(mesh, faces, torus.uv)
    _set_bool_point_attribute(mesh, TOROIDAL_ATTRIBUTE, torus.toroidal_cycle)
    _set_bool_point_attribute(mesh, POLOIDAL_ATTRIBUTE, torus.poloidal_cycle)
    write_face_sides(mesh, vertices[:, list(projection)])
    mesh.materials.append(material.ensure_sidedness_material())
    mesh.update()
    return mesh


def record_meshing(data, torus) -> None:
    """Write what a user may want to look up later (k, sizes, loop lengths) from
    ``torus.diagnostics`` into ``data`` (an object's TorusObjectData)."""
    d = torus.diagnostics
    data.role = 'MESH'
    data.k = int(d.get("k", 0))
    data.triangulation = str(d.get("triangulation", ""))
    data.n_input = int(d.get("n_input", len(torus.input_index)))
    data.merged_duplicates = int(d.get("merged_duplicates", 0))
    data.toroidal_cycle_length = int(d.get("toroidal_cycle_length", len(torus.toroidal_cycle)))
    data.poloidal_cycle_length = int(d.get("poloidal_cycle_length", len(torus.poloidal_cycle)))
    seconds = d.get("stage_seconds")
    data.seconds = float(sum(seconds.values())) if isinstance(seconds, dict) else 0.0


def create_mesh_object(context, torus, *, name, source=None, projection_names=None):
    """Link a new mesh object for ``torus`` into the active collection and make it active.

    ``source`` (the cloud object) lends its other point attributes (copied row by row through
    ``torus.input_index``), its source-file record, its location/rotation/scale, and maps
    ``input_index`` to rows of its source file. ``projection_names`` (three
    attribute names) is what the projection modifier shows; default: the first three columns.
    Returns the object.
    """
    attr_names = attributes.attribute_names_for(torus.columns)
    projection_names = list(projection_names or attr_names[:3])
    known = {nm: i for i, nm in enumerate(attr_names)}
    projection = [known.get(nm, i) for i, nm in enumerate(projection_names)]
    mesh = build_mesh(name, torus, attr_names, projection)
    rows = np.asarray(torus.input_index, dtype=np.int64)
    if source is not None and source.type == 'MESH':
        attributes.copy_point_attributes(source.data, mesh, rows, skip=set(attr_names))
        source_rows = attributes.read_input_index(source.data)
        if source_rows is not None:
            rows = source_rows[rows]  # the cloud's vertex -> the file's row
    attributes.write_input_index(mesh, rows)
    obj = bpy.data.objects.new(name, mesh)
    data = obj.torus_mesh
    if source is not None:
        obj.matrix_world = source.matrix_world.copy()
        if source.torus_mesh.role != 'NONE':
            properties.copy_source(data, source.torus_mesh)
    if not len(data.columns):
        properties.set_columns(data, torus.columns, attr_names)
    record_meshing(data, torus)
    context.collection.objects.link(obj)
    # a projection that names attributes the mesh lacks would collapse it; fall back to columns
    available = set(attributes.float_point_attribute_names(mesh))
    if not set(projection_names) <= available:
        projection_names = attr_names[:3]
    else:
        write_face_sides(mesh, attributes.read_float_columns(mesh, projection_names))
    projection_nodes.set_projection(obj, projection_names, as_points=False)
    return attributes.make_active(context, obj)
