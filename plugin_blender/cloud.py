"""Point-cloud objects: a vertex-only mesh with one FLOAT POINT attribute per coordinate.

A mesh (not Blender's PointCloud type) because Python can size a mesh in every Blender from
4.2 on, geometry nodes and modifiers treat both alike, and the meshing step writes a mesh
anyway. The projection modifier shows the vertices as small points, since Blender does not
draw loose vertices in Object Mode.
"""
from __future__ import annotations

from dataclasses import dataclass

import bpy
import numpy as np

from . import attributes, material, projection_nodes, properties


def scaled_values(points, mode, factor=1.0):
    """Values to store for import scaling ``mode``.

    Parameters
    ----------
    points : (N, D) float64 as read from the file
    mode : 'NONE' (keep), 'STANDARDIZE' (each column to mean 0, standard deviation 1; a
        constant column is only shifted) or 'FACTOR' (every column times ``factor``)

    Returns (stored (N, D) float64, offset (D,), factors (D,)) with
    ``stored = (points - offset) * factors``.
    """
    p = np.asarray(points, dtype=np.float64)
    d = p.shape[1]
    if mode == 'NONE':
        offset, factors = np.zeros(d), np.ones(d)
    elif mode == 'STANDARDIZE':
        offset = p.mean(axis=0)
        sd = p.std(axis=0)
        factors = np.where(sd > 0, 1.0 / np.where(sd > 0, sd, 1.0), 1.0)
    elif mode == 'FACTOR':
        offset, factors = np.zeros(d), np.full(d, float(factor))
    else:
        raise ValueError(f"unknown scaling mode {mode!r}")
    return (p - offset) * factors, offset, factors


def default_point_radius(points3) -> float:
    """A display radius for the points: 0.4 % of the cloud's largest extent (never 0)."""
    p = np.asarray(points3, dtype=np.float64)
    if len(p) == 0:
        return 0.01
    extent = float(np.max(p.max(axis=0) - p.min(axis=0)))
    return extent * 0.004 if extent > 0 else 0.01


@dataclass(frozen=True)
class SourceFile:
    """Where a cloud's exact values are: the file, its checksum and how it was read."""

    path: str            # absolute path
    sha256: str          # hex digest of the file's bytes
    rows: int            # number of points in the file
    delimiter: str = 'AUTO'  # properties.DELIMITER_ITEMS identifier
    header: str = 'AUTO'     # properties.HEADER_ITEMS identifier


def create_cloud_object(context, name, points, columns, *, source=None, scaling='NONE',
                        offset=None, factors=None):
    """Link a new cloud object into the active collection and make it the active object.

    Parameters
    ----------
    context : bpy.types.Context
    name : object and mesh name
    points : (N, D) float array, the values to store (row i is row i of the source file)
    columns : D column names; each becomes a FLOAT POINT attribute (see
        attributes.attribute_names_for for names Blender reserves)
    source : SourceFile the points were read from, recorded in ``obj.torus_mesh``
    scaling, offset, factors : import scaling mode and its (D,) offset and factors, with
        ``stored = (file - offset) * factors``

    Returns the object. Vertex positions are the first three columns, which the projection
    modifier (added here) also shows. ``input_index`` numbers the vertices 0..N-1.
    """
    p = np.asarray(points, dtype=np.float64)
    names = attributes.attribute_names_for(columns)
    mesh = bpy.data.meshes.new(name)
    mesh.vertices.add(len(p))
    mesh.vertices.foreach_set("co", p[:, :3].astype(np.float32).reshape(-1))
    attributes.write_float_columns(mesh, names, p)
    attributes.write_input_index(mesh, np.arange(len(p)))
    mesh.materials.append(material.ensure_points_material())
    mesh.update()
    obj = bpy.data.objects.new(name, mesh)
    data = obj.torus_mesh
    data.role = 'CLOUD'
    properties.set_columns(data, columns, names, offset, factors)
    data.scaling = scaling
    if source is not None:
        data.source_path, data.source_sha256 = source.path, source.sha256
        data.source_rows = source.rows
        data.delimiter, data.header = source.delimiter, source.header
    context.collection.objects.link(obj)
    projection_nodes.set_projection(obj, names[:3], as_points=True,
                                    point_radius=default_point_radius(p[:, :3]))
    return attributes.make_active(context, obj)


def is_cloud(obj) -> bool:
    """A mesh object with at least three FLOAT POINT attributes (coordinates to mesh)."""
    if obj is None or obj.type != 'MESH' or obj.data is None:
        return False
    return len(attributes.coordinate_columns(obj)[1]) >= 3
