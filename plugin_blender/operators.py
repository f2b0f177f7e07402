"""Operators: import a cloud, mesh it, choose / PCA / bake the projection, export exact states.

Python names (stable; scripts use them):
``bpy.ops.import_scene.highdim_cloud(filepath=...)``, ``bpy.ops.object.torus_mesh(...)``,
``bpy.ops.object.torus_set_projection(x=..., y=..., z=...)``,
``bpy.ops.object.torus_pca_projection()``, ``bpy.ops.object.torus_apply_projection()``,
``bpy.ops.object.torus_export_states(filepath=...)``.

Every ``execute`` runs through :func:`guarded_execute`: an error torus_core raises on purpose
(and any file problem) becomes one ``self.report({'ERROR'}, ...)`` line and ``{'CANCELLED'}``,
and whatever objects or meshes the failed call had created are removed again.
"""
# No ``from __future__ import annotations`` here: Blender reads the bpy.props annotations of
# operator classes as objects.
import functools
import os
import traceback

import bpy
import numpy as np
import torus_core
import torus_core.io
from bpy.props import (BoolProperty, CollectionProperty, EnumProperty, FloatProperty,
                       IntProperty, StringProperty)
from bpy.types import Operator, OperatorFileListElement
from bpy_extras.io_utils import ExportHelper, ImportHelper

from . import attributes, cloud, mesh_object, projection_nodes
from .properties import (DELIMITER_ITEMS, DELIMITERS, HEADER_ITEMS, HEADERS, SCALING_ITEMS,
                         file_sha256, torus_data)

#: Formats the exporter writes (torus_core.io.write_points).
STATE_SUFFIXES = (".csv", ".tsv", ".txt", ".npz")


def _one_line(error) -> str:
    text = " ".join(str(error).split())
    return text or type(error).__name__


def _datablock_names():
    return {o.name for o in bpy.data.objects}, {m.name for m in bpy.data.meshes}


def _remove_new_datablocks(before):
    objects, meshes = before
    for obj in [o for o in bpy.data.objects if o.name not in objects]:
        bpy.data.objects.remove(obj)
    for mesh in [m for m in bpy.data.meshes if m.name not in meshes and m.users == 0]:
        bpy.data.meshes.remove(mesh)


def guarded_execute(what):
    """Decorator for ``Operator.execute``: a refusal is one report line, never a traceback, and
    never a half-built result.

    ``torus_core.TorusMeshError`` and ``OSError`` are refusals: their message is the report.
    Anything else is a bug: one line naming ``what`` failed, the traceback in the console.
    Either way the objects and meshes created during the call are removed and the operator
    returns ``{'CANCELLED'}``.
    """
    def decorate(execute):
        @functools.wraps(execute)
        def run(self, context):
            before = _datablock_names()
            try:
                return execute(self, context)
            except (torus_core.TorusMeshError, OSError) as e:
                _remove_new_datablocks(before)
                self.report({'ERROR'}, _one_line(e))
            except Exception as e:  # noqa: BLE001 - never let a traceback reach the user
                traceback.print_exc()
                _remove_new_datablocks(before)
                self.report({'ERROR'}, f"{what} failed unexpectedly ({type(e).__name__}: "
                                       f"{_one_line(e)}); see the system console")
            return {'CANCELLED'}
        return run
    return decorate


class _WindowProgress:
    """``progress(stage, fraction)`` for torus_core, shown with window_manager.progress_*."""

    STEPS = 1000

    def __init__(self, context):
        self.wm = context.window_manager
        self.workspace = getattr(context, "workspace", None)

    def __enter__(self):
        self.wm.progress_begin(0, self.STEPS)
        return self

    def __call__(self, stage, fraction):
        self.wm.progress_update(int(self.STEPS * min(max(float(fraction), 0.0), 1.0)))
        if self.workspace is not None:
            self.workspace.status_text_set(f"Torus mesh: {stage}")

    def __exit__(self, *exc):
        self.wm.progress_end()
        if self.workspace is not None:
            self.workspace.status_text_set(None)
        return False


# --------------------------------------------------------------------------- import

def read_cloud(path, delimiter='AUTO', header='AUTO'):
    """(points (N, D) float64, columns, SourceFile) of a point file, checked for meshing.

    Raises torus_core.FileFormatError (no points, fewer than 3 columns, NaN/inf rows) or
    OSError.
    """
    path = os.path.abspath(path)
    sha256 = file_sha256(path) if os.path.isfile(path) else ""
    points, columns = torus_core.read_points(path, delimiter=DELIMITERS[delimiter],
                                             header=HEADERS[header])
    if points.shape[0] == 0:
        raise torus_core.FileFormatError(f"{path}: the file holds no points")
    if points.shape[1] < 3:
        raise torus_core.FileFormatError(
            f"{path}: {points.shape[1]} column(s); a torus cloud needs at least 3 coordinates "
            "(check the delimiter)")
    if not np.all(np.isfinite(points)):
        raise torus_core.FileFormatError(
            f"{path}: {int((~np.isfinite(points)).any(axis=1).sum())} row(s) hold NaN or "
            "infinite values; fix or remove them")
    return points, columns, cloud.SourceFile(path, sha256, len(points), delimiter, header)


class IMPORT_SCENE_OT_highdim_cloud(Operator, ImportHelper):
    """Import a point cloud with any number of coordinates (x, y, z, vx, vy, vz, ...) as a
    vertex-only mesh with one float attribute per column"""

    bl_idname = "import_scene.highdim_cloud"
    bl_label = "Import High-Dimensional Point Cloud"
    bl_options = {'REGISTER', 'UNDO', 'PRESET'}

    filename_ext = ".csv"
    filter_glob: StringProperty(
        default=";".join("*" + e for e in torus_core.io.POINT_SUFFIXES),
        options={'HIDDEN'})
    # SKIP_SAVE: a dropped or scripted path must never be remembered for the next call
    filepath: StringProperty(name="File Path", subtype='FILE_PATH',
                             options={'SKIP_SAVE', 'HIDDEN', 'SKIP_PRESET'})
    files: CollectionProperty(type=OperatorFileListElement,
                              options={'HIDDEN', 'SKIP_SAVE', 'SKIP_PRESET'})
    directory: StringProperty(subtype='DIR_PATH', options={'HIDDEN', 'SKIP_SAVE', 'SKIP_PRESET'})

    delimiter: EnumProperty(name="Delimiter", description="Column separator of text files",
                            items=DELIMITER_ITEMS, default='AUTO')
    header: EnumProperty(name="Header",
                         description="Whether the first row of a text file names the columns",
                         items=HEADER_ITEMS, default='AUTO')
    scaling: EnumProperty(name="Scaling",
                          description="How the stored values relate to the file's numbers",
                          items=SCALING_ITEMS, default='NONE')
    scale_factor: FloatProperty(name="Scale Factor", default=1.0, min=1e-12, soft_min=1e-6,
                                soft_max=1e6)

    def invoke(self, context, event):
        # drag and drop (the file handler sets filepath, or directory + files for several
        # files): show the options, then import; otherwise open the file browser
        if self.filepath or (self.directory and any(f.name for f in self.files)):
            return context.window_manager.invoke_props_dialog(self)
        context.window_manager.fileselect_add(self)
        return {'RUNNING_MODAL'}

    def draw(self, context):
        layout = self.layout
        layout.use_property_split = True
        layout.prop(self, "delimiter")
        layout.prop(self, "header")
        layout.prop(self, "scaling")
        if self.scaling == 'FACTOR':
            layout.prop(self, "scale_factor")

    def _paths(self):
        names = [f.name for f in self.files if f.name]
        if names and self.directory:
            return [os.path.join(self.directory, nm) for nm in names]
        return [self.filepath] if self.filepath else []

    @guarded_execute("import")
    def execute(self, context):
        paths = self._paths()
        if not paths:
            raise torus_core.InputError("no file given; pass filepath=... or pick a file")
        # read every file first, so an error leaves no half import
        loaded = [read_cloud(path, self.delimiter, self.header) for path in paths]
        for points, columns, source in loaded:
            stored, offset, factors = cloud.scaled_values(points, self.scaling,
                                                          self.scale_factor)
            name = os.path.splitext(os.path.basename(source.path))[0] or "Cloud"
            cloud.create_cloud_object(context, name, stored, columns, source=source,
                                      scaling=self.scaling, offset=offset, factors=factors)
            self.report({'INFO'}, f"imported {len(stored)} points with {len(columns)} "
                                  f"coordinates ({', '.join(columns)})")
        return {'FINISHED'}


# --------------------------------------------------------------------------- meshing

def _parse_weights(text, d):
    try:
        weights = [float(t) for t in text.replace(";", ",").split(",") if t.strip()]
    except ValueError:
        raise torus_core.InputError(f"scale weights {text!r} are not numbers; give {d} "
                                    "comma-separated positive numbers") from None
    if len(weights) != d:
        raise torus_core.InputError(f"scale weights: {len(weights)} given for {d} coordinates; "
                                    "give one positive number per column")
    return weights


class OBJECT_OT_torus_mesh(Operator):
    """Mesh the active point cloud as a torus from all its coordinates (torus_core); the new
    mesh keeps every coordinate as an attribute"""

    bl_idname = "object.torus_mesh"
    bl_label = "Mesh Toroidal Cloud"
    bl_options = {'REGISTER', 'UNDO', 'PRESET'}

    k: IntProperty(name="Neighbours (k)", default=0, min=0, soft_max=40,
                   description="Neighbours per point in the k-nearest-neighbour graph; "
                               "0 uses torus_core's default")
    scaling: EnumProperty(
        name="Scaling", description="Per-coordinate scaling before distances are taken",
        items=[('AUTO', "Auto", "Decide per cloud: coordinates in different units (e.g. km and "
                "km/s) are brought to comparable spreads, others used as they are"),
               ('NONE', "None", "Use the coordinates as they are"),
               ('STANDARDIZE', "Standardize", "Divide each coordinate by its standard deviation"),
               ('WEIGHTS', "Weights", "Multiply each coordinate by a weight (Weights field)")],
        default='AUTO')
    weights: StringProperty(name="Weights", default="",
                            description="Comma-separated weights, one per coordinate")
    triangulation: EnumProperty(
        name="Triangulation",
        items=[('PERIODIC', "Periodic", "Global Delaunay triangulation of the flat torus"),
               ('PATCH', "Patch", "The paper's patch-wise triangulation, merged")],
        default='PERIODIC')
    seed: IntProperty(name="Seed", default=0, min=0, description="Seed of the random patches")
    hide_cloud: BoolProperty(name="Hide Cloud", default=True,
                             description="Hide the cloud in the viewport and in renders once "
                                         "the mesh is made")

    @classmethod
    def poll(cls, context):
        obj = context.active_object
        if context.mode != 'OBJECT':
            cls.poll_message_set("Switch to Object Mode")
            return False
        if not cloud.is_cloud(obj):
            cls.poll_message_set("The active object must be a point cloud with at least three "
                                 "float point attributes (File > Import > High-Dimensional "
                                 "Point Cloud)")
            return False
        return True

    def invoke(self, context, event):
        return context.window_manager.invoke_props_dialog(self)

    def draw(self, context):
        layout = self.layout
        layout.use_property_split = True
        layout.prop(self, "k")
        layout.prop(self, "scaling")
        if self.scaling == 'WEIGHTS':
            layout.prop(self, "weights")
        layout.prop(self, "triangulation")
        if self.triangulation == 'PATCH':
            layout.prop(self, "seed")
        layout.prop(self, "hide_cloud")

    @guarded_execute("meshing")
    def execute(self, context):
        source = context.active_object
        columns, names = attributes.coordinate_columns(source)
        points = attributes.read_float_columns(source.data, names)
        if self.scaling == 'WEIGHTS':
            scale = _parse_weights(self.weights, len(columns))
        else:
            scale = self.scaling.lower()
        with _WindowProgress(context) as progress:
            torus = torus_core.mesh_torus(
                points, k=self.k or None, scale=scale, columns=columns,
                triangulation=self.triangulation.lower(), seed=self.seed, progress=progress)
        obj = mesh_object.create_mesh_object(
            context, torus, name=f"{source.name} Torus", source=source,
            projection_names=projection_nodes.current_projection(source))
        if self.hide_cloud:
            source.hide_set(True)
            source.hide_render = True
        self.report({'INFO'}, f"{obj.name}: {len(obj.data.vertices)} vertices, "
                              f"{len(obj.data.polygons)} triangles (k = {obj.torus_mesh.k})")
        return {'FINISHED'}


# --------------------------------------------------------------------------- projection

def _projection_poll(cls, context):
    obj = context.active_object
    if obj is None or obj.type != 'MESH':
        cls.poll_message_set("The active object must be a torus cloud or mesh")
        return False
    if context.mode != 'OBJECT':
        cls.poll_message_set("Switch to Object Mode")
        return False
    return True


def _refresh_sides(obj, names):
    if len(obj.data.polygons):
        mesh_object.write_face_sides(obj.data,
                                     attributes.read_float_columns(obj.data, names))


class OBJECT_OT_torus_set_projection(Operator):
    """Show the active cloud or mesh with three chosen attributes as X, Y, Z (non-destructive:
    only the projection modifier changes)"""

    bl_idname = "object.torus_set_projection"
    bl_label = "Set Projection"
    bl_options = {'REGISTER', 'UNDO'}

    x: StringProperty(name="X", description="Attribute shown along X")
    y: StringProperty(name="Y", description="Attribute shown along Y")
    z: StringProperty(name="Z", description="Attribute shown along Z")

    @classmethod
    def poll(cls, context):
        return _projection_poll(cls, context)

    def invoke(self, context, event):
        current = projection_nodes.current_projection(context.active_object)
        if current:
            for prop, name in zip("xyz", current):
                if not self.properties.is_property_set(prop):
                    setattr(self, prop, name)
        return context.window_manager.invoke_props_dialog(self)

    def draw(self, context):
        layout = self.layout
        mesh = context.active_object.data
        for prop in "xyz":
            layout.prop_search(self, prop, mesh, "attributes")

    @guarded_execute("setting the projection")
    def execute(self, context):
        obj = context.active_object
        names = [self.x, self.y, self.z]
        available = attributes.float_point_attribute_names(obj.data)
        missing = [nm for nm in names if nm not in available]
        if missing:
            raise torus_core.InputError(
                f"{obj.name} has no float point attribute "
                f"{', '.join(repr(m) for m in missing)}; available: "
                f"{', '.join(available) or 'none'}")
        projection_nodes.set_projection(obj, names)
        _refresh_sides(obj, names)
        return {'FINISHED'}


class OBJECT_OT_torus_pca_projection(Operator):
    """Show the active cloud or mesh along its three principal components (all D coordinates;
    stored as attributes torus_pc1..3)"""

    bl_idname = "object.torus_pca_projection"
    bl_label = "PCA Projection"
    bl_options = {'REGISTER', 'UNDO'}

    @classmethod
    def poll(cls, context):
        return _projection_poll(cls, context) and cloud.is_cloud(context.active_object)

    @guarded_execute("the PCA projection")
    def execute(self, context):
        obj = context.active_object
        columns, names = attributes.coordinate_columns(obj)
        values = attributes.read_float_columns(obj.data, names)
        points3, _labels = torus_core.project(values, columns, "pca")
        attributes.write_float_columns(obj.data, attributes.PCA_ATTRIBUTES, points3)
        projection_nodes.set_projection(obj, attributes.PCA_ATTRIBUTES)
        _refresh_sides(obj, attributes.PCA_ATTRIBUTES)
        return {'FINISHED'}


class OBJECT_OT_torus_apply_projection(Operator):
    """Bake the current projection into the vertex positions and remove the projection
    modifier (the attributes stay)"""

    bl_idname = "object.torus_apply_projection"
    bl_label = "Apply Projection"
    bl_options = {'REGISTER', 'UNDO'}

    @classmethod
    def poll(cls, context):
        if not _projection_poll(cls, context):
            return False
        if projection_nodes.projection_modifier(context.active_object) is None:
            cls.poll_message_set("The active object has no projection modifier")
            return False
        return True

    @guarded_execute("applying the projection")
    def execute(self, context):
        obj = context.active_object
        n = projection_nodes.bake_projection(obj, context.evaluated_depsgraph_get())
        self.report({'INFO'}, f"{obj.name}: projection applied to {n} vertices")
        return {'FINISHED'}


# --------------------------------------------------------------------------- exact states

def selected_source_rows(obj) -> np.ndarray:
    """Sorted unique source-file rows (int64) of the selected vertices of ``obj``.

    Raises torus_core.InputError when nothing is selected or the mesh has no ``input_index``.
    """
    mesh = obj.data
    if obj.mode == 'EDIT':
        # in Edit Mode the attribute arrays live in the edit mesh (RNA shows them empty)
        import bmesh

        edit = bmesh.from_edit_mesh(mesh)
        layer = edit.verts.layers.int.get(attributes.INPUT_INDEX_ATTRIBUTE)
        rows = None if layer is None else np.array([v[layer] for v in edit.verts], np.int64)
        selected = np.array([v.select for v in edit.verts], dtype=bool)
    else:
        rows = attributes.read_input_index(mesh)
        selected = np.zeros(len(mesh.vertices), dtype=bool)
        mesh.vertices.foreach_get("select", selected)
    if rows is None:
        raise torus_core.InputError(f"{obj.name} has no 'input_index' attribute, so its "
                                    "vertices cannot be traced back to the source file")
    if not selected.any():
        raise torus_core.InputError(f"no vertex of {obj.name} is selected; select the "
                                    "vertices whose states to export (Edit Mode)")
    return np.unique(rows[selected])


def exact_states(data, rows):
    """(points (len(rows), D) float64, columns): the rows of ``data``'s source file exactly as
    the file holds them, after checking the file is the one imported (SHA-256)."""
    path = bpy.path.abspath(data.source_path)
    if not data.source_path:
        raise torus_core.InputError("the object records no source file; import the cloud "
                                    "with File > Import > High-Dimensional Point Cloud")
    if not os.path.isfile(path):
        raise torus_core.FileFormatError(f"{path}: the source file is gone; put it back or "
                                         "import the cloud again")
    if file_sha256(path) != data.source_sha256:
        raise torus_core.FileFormatError(f"{path}: the file changed since it was imported "
                                         "(SHA-256 differs); import it again")
    points, columns = torus_core.read_points(path, delimiter=DELIMITERS[data.delimiter],
                                             header=HEADERS[data.header])
    if len(points) != data.source_rows or (len(rows) and rows.max() >= len(points)):
        raise torus_core.FileFormatError(f"{path}: holds {len(points)} rows, not the "
                                         f"{data.source_rows} imported")
    return points[rows], columns


class OBJECT_OT_torus_export_states(Operator, ExportHelper):
    """Write the exact rows (float64, as in the source file) of the selected vertices of a
    torus cloud or mesh: Blender stores only float32 copies"""

    bl_idname = "object.torus_export_states"
    bl_label = "Export States of Selected Vertices"
    bl_options = {'REGISTER'}

    filename_ext = ".csv"
    filter_glob: StringProperty(default=";".join("*" + e for e in STATE_SUFFIXES),
                                options={'HIDDEN'})
    include_index: BoolProperty(name="Include Row Index", default=False,
                                description="Add a first column 'input_index' with each "
                                            "state's row in the source file")

    @classmethod
    def poll(cls, context):
        obj = context.active_object
        data = torus_data(obj)
        if obj is None or obj.type != 'MESH' or data is None or not data.source_path:
            cls.poll_message_set("The active object must be an imported torus cloud or mesh")
            return False
        return True

    @guarded_execute("exporting states")
    def execute(self, context):
        obj = context.active_object
        rows = selected_source_rows(obj)
        states, columns = exact_states(obj.torus_mesh, rows)
        if self.include_index:
            states = np.column_stack([rows.astype(np.float64), states])
            columns = [attributes.INPUT_INDEX_ATTRIBUTE, *columns]
        torus_core.io.write_points(self.filepath, states, columns,
                                   protect=[bpy.path.abspath(obj.torus_mesh.source_path)])
        self.report({'INFO'}, f"wrote {len(rows)} exact states to {self.filepath}")
        return {'FINISHED'}


CLASSES = (
    IMPORT_SCENE_OT_highdim_cloud,
    OBJECT_OT_torus_mesh,
    OBJECT_OT_torus_set_projection,
    OBJECT_OT_torus_pca_projection,
    OBJECT_OT_torus_apply_projection,
    OBJECT_OT_torus_export_states,
)
