"""Operators: import a cloud, mesh it, choose / PCA / bake the projection.

Python names (stable; scripts use them):
``bpy.ops.import_scene.highdim_cloud(filepath=...)``, ``bpy.ops.object.torus_mesh(...)``,
``bpy.ops.object.torus_set_projection(x=..., y=..., z=...)``,
``bpy.ops.object.torus_pca_projection()``, ``bpy.ops.object.torus_apply_projection()``.

Every error torus_core raises on purpose (and any file or option problem) becomes one
``self.report({'ERROR'}, ...)`` line and ``{'CANCELLED'}``; nothing is created then.
"""
# No ``from __future__ import annotations`` here: Blender reads the bpy.props annotations of
# operator classes as objects.
import os
import traceback

import numpy as np
import torus_core
from bpy.props import (BoolProperty, CollectionProperty, EnumProperty, FloatProperty,
                       IntProperty, StringProperty)
from bpy.types import Operator, OperatorFileListElement
from bpy_extras.io_utils import ImportHelper

from . import attributes, cloud, mesh_object, projection_nodes

#: File types the importer offers (torus_core.io.read_points reads them all).
POINT_EXTENSIONS = (".csv", ".tsv", ".txt", ".dat", ".xyz", ".npy", ".npz", ".ply")

_DELIMITERS = {'AUTO': None, 'COMMA': ",", 'TAB': "\t", 'SEMICOLON': ";",
               'WHITESPACE': "whitespace"}
_HEADERS = {'AUTO': "auto", 'YES': "yes", 'NO': "no"}


def _one_line(error) -> str:
    text = " ".join(str(error).split())
    return text or type(error).__name__


def _report_unexpected(op, what, error):
    # A bug, not a user error: one line for the user, the traceback only in the console.
    traceback.print_exc()
    op.report({'ERROR'}, f"{what} failed unexpectedly ({type(error).__name__}: "
                         f"{_one_line(error)}); see the system console")
    return {'CANCELLED'}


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

class IMPORT_SCENE_OT_highdim_cloud(Operator, ImportHelper):
    """Import a point cloud with any number of coordinates (x, y, z, vx, vy, vz, ...) as a
    vertex-only mesh with one float attribute per column"""

    bl_idname = "import_scene.highdim_cloud"
    bl_label = "Import High-Dimensional Point Cloud"
    bl_options = {'REGISTER', 'UNDO'}

    filename_ext = ".csv"
    filter_glob: StringProperty(default=";".join("*" + e for e in POINT_EXTENSIONS),
                                options={'HIDDEN'})
    # SKIP_SAVE: a dropped or scripted path must never be remembered for the next call
    filepath: StringProperty(name="File Path", subtype='FILE_PATH',
                             options={'SKIP_SAVE', 'HIDDEN'})
    files: CollectionProperty(type=OperatorFileListElement, options={'HIDDEN', 'SKIP_SAVE'})
    directory: StringProperty(subtype='DIR_PATH', options={'HIDDEN', 'SKIP_SAVE'})

    delimiter: EnumProperty(
        name="Delimiter", description="Column separator of text files",
        items=[('AUTO', "Auto", "Detect comma, tab, semicolon or whitespace"),
               ('COMMA', "Comma", ""), ('TAB', "Tab", ""), ('SEMICOLON', "Semicolon", ""),
               ('WHITESPACE', "Whitespace", "Spaces or tabs")],
        default='AUTO')
    header: EnumProperty(
        name="Header", description="Whether the first row of a text file names the columns",
        items=[('AUTO', "Auto", "A first row that is not all numbers is a header"),
               ('YES', "Yes", ""), ('NO', "No", "Columns become dim_0, dim_1, ...")],
        default='AUTO')
    scaling: EnumProperty(
        name="Scaling", description="How the stored values relate to the file's numbers",
        items=[('NONE', "None", "Store the file's values"),
               ('STANDARDIZE', "Standardize",
                "Each column shifted and scaled to mean 0, standard deviation 1"),
               ('FACTOR', "Factor", "Every column multiplied by Scale Factor")],
        default='NONE')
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
        return [self.filepath]

    def execute(self, context):
        paths = self._paths()
        if not paths or not paths[0]:
            self.report({'ERROR'}, "no file given; pass filepath=... or pick a file")
            return {'CANCELLED'}
        loaded = []
        for path in paths:
            try:
                points, columns = torus_core.read_points(
                    path, delimiter=_DELIMITERS[self.delimiter], header=_HEADERS[self.header])
                if points.shape[0] == 0:
                    raise torus_core.FileFormatError(f"{path}: the file holds no points")
                if points.shape[1] < 3:
                    raise torus_core.FileFormatError(
                        f"{path}: {points.shape[1]} column(s); a torus cloud needs at least 3 "
                        "coordinates (check the delimiter)")
                if not np.all(np.isfinite(points)):
                    raise torus_core.FileFormatError(
                        f"{path}: {int((~np.isfinite(points)).any(axis=1).sum())} row(s) hold "
                        "NaN or infinite values; fix or remove them")
                stored, offset, factors = cloud.scaled_values(points, self.scaling,
                                                              self.scale_factor)
            except (torus_core.TorusMeshError, OSError) as e:
                self.report({'ERROR'}, _one_line(e))
                return {'CANCELLED'}
            except Exception as e:  # noqa: BLE001 - never let a traceback reach the user
                return _report_unexpected(self, "import", e)
            loaded.append((path, stored, columns, offset, factors))
        # create objects only once every file has been read, so an error leaves no half import
        for path, stored, columns, offset, factors in loaded:
            name = os.path.splitext(os.path.basename(path))[0] or "Cloud"
            cloud.create_cloud_object(context, name, stored, columns, source_path=path,
                                      scaling=(offset, factors) if self.scaling != 'NONE'
                                      else None)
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
    bl_options = {'REGISTER', 'UNDO'}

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

    def execute(self, context):
        source = context.active_object
        try:
            columns, names = attributes.coordinate_columns(source.data)
            points = attributes.read_float_columns(source.data, names)
            if self.scaling == 'WEIGHTS':
                scale = _parse_weights(self.weights, len(columns))
            else:
                scale = self.scaling.lower()
            with _WindowProgress(context) as progress:
                torus = torus_core.mesh_torus(
                    points, k=self.k or None, scale=scale, columns=columns,
                    triangulation=self.triangulation.lower(), seed=self.seed,
                    progress=progress)
        except torus_core.TorusMeshError as e:
            self.report({'ERROR'}, _one_line(e))
            return {'CANCELLED'}
        except Exception as e:  # noqa: BLE001
            return _report_unexpected(self, "meshing", e)
        try:
            obj = mesh_object.create_mesh_object(
                context, torus, name=f"{source.name} Torus", source=source,
                projection_names=projection_nodes.current_projection(source))
        except Exception as e:  # noqa: BLE001
            return _report_unexpected(self, "creating the mesh", e)
        if self.hide_cloud:
            source.hide_set(True)
            source.hide_render = True
        self.report({'INFO'}, f"{obj.name}: {len(obj.data.vertices)} vertices, "
                              f"{len(obj.data.polygons)} triangles (k = "
                              f"{torus.diagnostics.get('k', self.k)})")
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

    def execute(self, context):
        obj = context.active_object
        names = [self.x, self.y, self.z]
        available = attributes.float_point_attribute_names(obj.data)
        missing = [nm for nm in names if nm not in available]
        if missing:
            self.report({'ERROR'}, f"{obj.name} has no float point attribute "
                                   f"{', '.join(repr(m) for m in missing)}; available: "
                                   f"{', '.join(available) or 'none'}")
            return {'CANCELLED'}
        try:
            projection_nodes.set_projection(obj, names)
            _refresh_sides(obj, names)
        except Exception as e:  # noqa: BLE001
            return _report_unexpected(self, "setting the projection", e)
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

    def execute(self, context):
        obj = context.active_object
        try:
            columns, names = attributes.coordinate_columns(obj.data)
            values = attributes.read_float_columns(obj.data, names)
            points3, _labels = torus_core.project(values, columns, "pca")
            attributes.write_float_columns(obj.data, attributes.PCA_ATTRIBUTES, points3)
            projection_nodes.set_projection(obj, attributes.PCA_ATTRIBUTES)
            _refresh_sides(obj, attributes.PCA_ATTRIBUTES)
        except torus_core.TorusMeshError as e:
            self.report({'ERROR'}, _one_line(e))
            return {'CANCELLED'}
        except Exception as e:  # noqa: BLE001
            return _report_unexpected(self, "the PCA projection", e)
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

    def execute(self, context):
        obj = context.active_object
        try:
            n = projection_nodes.bake_projection(obj, context.evaluated_depsgraph_get())
        except Exception as e:  # noqa: BLE001
            return _report_unexpected(self, "applying the projection", e)
        self.report({'INFO'}, f"{obj.name}: projection applied to {n} vertices")
        return {'FINISHED'}


CLASSES = (
    IMPORT_SCENE_OT_highdim_cloud,
    OBJECT_OT_torus_mesh,
    OBJECT_OT_torus_set_projection,
    OBJECT_OT_torus_pca_projection,
    OBJECT_OT_torus_apply_projection,
)
