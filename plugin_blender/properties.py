"""Per-object torus data: a typed PropertyGroup at ``Object.torus_mesh``.

What the add-on knows about a cloud or mesh object (which attributes hold the coordinates, the
file it came from with its SHA-256, how the file was read and scaled, how it was meshed) lives
here instead of in loose custom properties: typed, shown with its own names and descriptions,
saved in the .blend file, restored by undo, copied with the object.

Blender attributes are float32; the exact double rows stay in the source file, reachable
through the INT POINT attribute ``input_index`` (row in that file) and ``source_sha256``.
"""
import hashlib

import bpy
from bpy.props import (CollectionProperty, EnumProperty, FloatProperty, IntProperty,
                       PointerProperty, StringProperty)
from bpy.types import PropertyGroup

#: Text-file options of the importer, also needed to read the source file again.
DELIMITER_ITEMS = [('AUTO', "Auto", "Detect comma, tab, semicolon or whitespace"),
                   ('COMMA', "Comma", ""), ('TAB', "Tab", ""), ('SEMICOLON', "Semicolon", ""),
                   ('WHITESPACE', "Whitespace", "Spaces or tabs")]
HEADER_ITEMS = [('AUTO', "Auto", "A first row that is not all numbers is a header"),
                ('YES', "Yes", ""), ('NO', "No", "Columns become dim_0, dim_1, ...")]
#: torus_core.read_points arguments for the enum values above.
DELIMITERS = {'AUTO': None, 'COMMA': ",", 'TAB': "\t", 'SEMICOLON': ";",
              'WHITESPACE': "whitespace"}
HEADERS = {'AUTO': "auto", 'YES': "yes", 'NO': "no"}
SCALING_ITEMS = [('NONE', "None", "Store the file's values"),
                 ('STANDARDIZE', "Standardize",
                  "Each column shifted and scaled to mean 0, standard deviation 1"),
                 ('FACTOR', "Factor", "Every column multiplied by Scale Factor")]


def file_sha256(path) -> str:
    """Hex SHA-256 of the file's bytes (read in 1 MiB blocks)."""
    digest = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


class TorusColumn(PropertyGroup):
    """One coordinate column; ``name`` is the column's name in the file."""

    attribute: StringProperty(name="Attribute",
                              description="FLOAT POINT attribute holding this column")
    offset: FloatProperty(name="Offset", description="Import scaling: stored = (file - offset) "
                                                     "* factor")
    factor: FloatProperty(name="Factor", default=1.0,
                          description="Import scaling: stored = (file - offset) * factor")


class TorusObjectData(PropertyGroup):
    """What the Torus Mesh add-on knows about an object (``obj.torus_mesh``)."""

    role: EnumProperty(name="Role", default='NONE', items=[
        ('NONE', "None", "Not made by the Torus Mesh add-on"),
        ('CLOUD', "Cloud", "An imported point cloud"),
        ('MESH', "Mesh", "A torus mesh made from a cloud")])
    columns: CollectionProperty(type=TorusColumn, name="Columns",
                                description="The coordinates, in the file's column order")
    source_path: StringProperty(name="Source File", subtype='FILE_PATH',
                                description="The point file the exact values come from")
    source_sha256: StringProperty(name="Source SHA-256",
                                  description="Checksum of the source file when imported")
    source_rows: IntProperty(name="Source Rows", min=0,
                             description="Number of points in the source file")
    delimiter: EnumProperty(name="Delimiter", items=DELIMITER_ITEMS, default='AUTO',
                            description="How the source file was read")
    header: EnumProperty(name="Header", items=HEADER_ITEMS, default='AUTO',
                         description="How the source file was read")
    scaling: EnumProperty(name="Scaling", items=SCALING_ITEMS, default='NONE',
                          description="Import scaling of the stored attributes")
    # meshing results (role MESH)
    k: IntProperty(name="k", description="Neighbours per point used for the mesh")
    triangulation: StringProperty(name="Triangulation")
    n_input: IntProperty(name="Input Points")
    merged_duplicates: IntProperty(name="Merged Duplicates",
                                   description="Repeated input rows merged into one vertex")
    toroidal_cycle_length: IntProperty(name="Toroidal Loop Length")
    poloidal_cycle_length: IntProperty(name="Poloidal Loop Length")
    seconds: FloatProperty(name="Meshing Time", unit='TIME_ABSOLUTE')


# Helpers are module functions, not methods: a PropertyGroup class with methods makes the bpy
# 4.2 module segfault when Python exits (even after unregister_class; checked in isolation).

def set_columns(data, columns, attribute_names, offset=None, factor=None):
    """Replace the columns of ``data`` (with the import scaling's offset and factor)."""
    data.columns.clear()
    for j, (col, attr) in enumerate(zip(columns, attribute_names)):
        item = data.columns.add()
        item.name, item.attribute = str(col), str(attr)
        if offset is not None:
            item.offset, item.factor = float(offset[j]), float(factor[j])


def copy_source(data, other):
    """Give ``data`` the source-file fields and the columns of ``other`` (both
    TorusObjectData)."""
    for key in ("source_path", "source_sha256", "source_rows", "delimiter", "header",
                "scaling"):
        setattr(data, key, getattr(other, key))
    data.columns.clear()
    for c in other.columns:
        item = data.columns.add()
        item.name, item.attribute, item.offset, item.factor = (c.name, c.attribute,
                                                               c.offset, c.factor)


def torus_data(obj):
    """``obj.torus_mesh`` or None (no object, or the add-on not registered)."""
    return getattr(obj, "torus_mesh", None) if obj is not None else None


CLASSES = (TorusColumn, TorusObjectData)


def register_pointer():
    bpy.types.Object.torus_mesh = PointerProperty(type=TorusObjectData, name="Torus Mesh")


def unregister_pointer():
    if hasattr(bpy.types.Object, "torus_mesh"):
        del bpy.types.Object.torus_mesh
