"""D-dimensional coordinates as per-point FLOAT attributes of a Blender mesh.

Blender meshes hold three numbers per vertex (``position``). The D coordinates of a cloud
(x, y, z, vx, vy, vz, ... or dim_0 ... dim_{D-1}) live next to it as one FLOAT attribute per
column on the POINT domain, named by the column, so they survive modifiers, undo and .blend
files and can always be read back. The ordered column list is kept on the object
(``obj.torus_mesh.columns``, see properties.py) so readers do not have to guess which
attributes are coordinates.

Blender attributes are 32-bit floats: values read back are the file's values rounded to float32.
The INT POINT attribute ``input_index`` gives each vertex's row in the source file, where the
exact values stay.
"""
from __future__ import annotations

import numpy as np

#: Names of what the add-on derives from torus_core's result (never used for a column).
SIDE_ATTRIBUTE = "torus_side"            # FACE, INT: +1 / -1, torus_core.face_sides
TOROIDAL_ATTRIBUTE = "torus_toroidal_cycle"  # POINT, BOOLEAN: vertex on the longer loop
POLOIDAL_ATTRIBUTE = "torus_poloidal_cycle"  # POINT, BOOLEAN: vertex on the shorter loop
UV_MAP_NAME = "torus_uv"                 # CORNER, FLOAT2: the (u, v) parameterization
PCA_ATTRIBUTES = ("torus_pc1", "torus_pc2", "torus_pc3")  # POINT, FLOAT: PCA projection
INPUT_INDEX_ATTRIBUTE = "input_index"    # POINT, INT: row of the vertex in the source file
DERIVED_ATTRIBUTES = (SIDE_ATTRIBUTE, INPUT_INDEX_ATTRIBUTE, TOROIDAL_ATTRIBUTE, POLOIDAL_ATTRIBUTE, UV_MAP_NAME,
                      *PCA_ATTRIBUTES)

# Names Blender reserves on meshes (built-in attributes with their own type, or the positions),
# and the add-on's own derived attributes.
_RESERVED = {
    "position", "material_index", "sharp_face", "sharp_edge", "crease_vert", "crease_edge",
    "bevel_weight_vert", "bevel_weight_edge", "normal", "id", "uv_seam", *DERIVED_ATTRIBUTES,
}
# Blender's limit is 63 bytes (MAX_CUSTOMDATA_LAYER_NAME - 1).
_MAX_NAME_BYTES = 63

# foreach_get/foreach_set property and number of values per element, by attribute data type.
_ATTRIBUTE_LAYOUT = {
    "FLOAT": ("value", 1, np.float32),
    "INT": ("value", 1, np.int32),
    "INT8": ("value", 1, np.int8),
    "BOOLEAN": ("value", 1, bool),
    "FLOAT2": ("vector", 2, np.float32),
    "INT32_2D": ("value", 2, np.int32),
    "FLOAT_VECTOR": ("vector", 3, np.float32),
    "FLOAT_COLOR": ("color", 4, np.float32),
    "BYTE_COLOR": ("color", 4, np.float32),
    "QUATERNION": ("value", 4, np.float32),
}


def attribute_names_for(columns) -> list[str]:
    """Attribute name of each column: the column itself unless Blender reserves that name.

    A reserved, internal (``.name``), empty, too long or repeated name becomes ``col_<i>``
    plus the cleaned name, so every column still gets its own attribute.
    """
    names, seen = [], set()
    for i, col in enumerate(columns):
        name = str(col)
        if (not name or name.startswith(".") or name in _RESERVED or name in seen
                or len(name.encode("utf-8")) > _MAX_NAME_BYTES):
            stem = name.lstrip(".")[:40] or "column"
            name = f"col_{i}_{stem}"
        seen.add(name)
        names.append(name)
    return names


def write_float_columns(mesh, names, values) -> None:
    """Store column j of ``values`` ((N, D) array) as FLOAT POINT attribute ``names[j]``.

    An existing attribute of that name is replaced. ``mesh`` must already have N vertices.
    """
    values = np.asarray(values)
    for j, name in enumerate(names):
        old = mesh.attributes.get(name)
        if old is not None:
            mesh.attributes.remove(old)
        attr = mesh.attributes.new(name, 'FLOAT', 'POINT')
        attr.data.foreach_set("value", np.ascontiguousarray(values[:, j], dtype=np.float32))


def read_float_columns(mesh, names) -> np.ndarray:
    """(N, D) float64 array of the FLOAT POINT attributes ``names`` of ``mesh`` (original or
    evaluated). Raises KeyError naming a missing attribute."""
    n = len(mesh.vertices)
    out = np.empty((n, len(names)), dtype=np.float64)
    buf = np.empty(n, dtype=np.float32)
    for j, name in enumerate(names):
        attr = mesh.attributes.get(name)
        if attr is None or attr.domain != 'POINT' or attr.data_type != 'FLOAT':
            raise KeyError(name)
        attr.data.foreach_get("value", buf)
        out[:, j] = buf
    return out


def coordinate_columns(obj) -> tuple[list[str], list[str]]:
    """(column names, attribute names) of the coordinates held by mesh object ``obj``.

    Uses the list the add-on stored (``obj.torus_mesh.columns``); for objects made elsewhere,
    every FLOAT POINT attribute that is not internal (``.name``) or derived counts as a
    coordinate, in the mesh's attribute order.
    """
    mesh = obj.data
    data = getattr(obj, "torus_mesh", None)
    if data is not None and len(data.columns):
        columns = [c.name for c in data.columns]
        names = [c.attribute for c in data.columns]
        if all(_is_float_point(mesh, nm) for nm in names):
            return columns, names
    names = [a.name for a in mesh.attributes if _is_float_point(mesh, a.name)
             and not a.name.startswith(".") and a.name not in DERIVED_ATTRIBUTES]
    return list(names), names


def write_input_index(mesh, rows) -> None:
    """Store ``rows`` ((N,) ints: each vertex's row in the source file) as INT POINT
    attribute ``input_index``."""
    old = mesh.attributes.get(INPUT_INDEX_ATTRIBUTE)
    if old is not None:
        mesh.attributes.remove(old)
    attr = mesh.attributes.new(INPUT_INDEX_ATTRIBUTE, 'INT', 'POINT')
    attr.data.foreach_set("value", np.ascontiguousarray(rows, dtype=np.int32))


def read_input_index(mesh):
    """(N,) int64 source-file row of every vertex, or None without an ``input_index``."""
    attr = mesh.attributes.get(INPUT_INDEX_ATTRIBUTE)
    if attr is None or attr.domain != 'POINT' or attr.data_type != 'INT':
        return None
    rows = np.empty(len(mesh.vertices), dtype=np.int32)
    attr.data.foreach_get("value", rows)
    return rows.astype(np.int64)


def _is_float_point(mesh, name) -> bool:
    attr = mesh.attributes.get(name)
    return attr is not None and attr.domain == 'POINT' and attr.data_type == 'FLOAT'


def float_point_attribute_names(mesh) -> list[str]:
    """Names of all user-visible FLOAT POINT attributes (candidates for a projection axis)."""
    return [a.name for a in mesh.attributes
            if a.domain == 'POINT' and a.data_type == 'FLOAT' and not a.name.startswith(".")]


def copy_point_attributes(source, target, rows, skip=()) -> list[str]:
    """Copy the user POINT attributes of ``source`` onto ``target``, taking source row
    ``rows[i]`` for target vertex i (``rows``: (N_target,) int array).

    Positions, internal attributes and names in ``skip`` are left out; attribute types this
    function does not know are skipped too. Returns the copied names.
    """
    rows = np.asarray(rows, dtype=np.int64)
    n_src = len(source.vertices)
    copied = []
    for attr in list(source.attributes):
        name, dtype = attr.name, attr.data_type
        if (attr.domain != 'POINT' or name.startswith(".") or name == "position" or name in skip
                or dtype not in _ATTRIBUTE_LAYOUT or (name in _RESERVED
                                                      and name not in PCA_ATTRIBUTES)):
            continue
        prop, width, np_type = _ATTRIBUTE_LAYOUT[dtype]
        values = np.empty(n_src * width, dtype=np_type)
        attr.data.foreach_get(prop, values)
        values = values.reshape(n_src, width)[rows]
        old = target.attributes.get(name)
        if old is not None:
            target.attributes.remove(old)
        new = target.attributes.new(name, dtype, 'POINT')
        new.data.foreach_set(prop, np.ascontiguousarray(values).reshape(-1))
        copied.append(name)
    return copied


def make_active(context, obj):
    """Make ``obj`` the only selected object and the active one; returns it."""
    for other in context.view_layer.objects:
        if other is not None and other.select_get():  # None: removed, not yet resynced
            other.select_set(False)
    obj.select_set(True)
    context.view_layer.objects.active = obj
    return obj
