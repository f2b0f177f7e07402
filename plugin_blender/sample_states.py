"""Operator "Sample States on Surface": states of a meshed torus at a grid or at random (u, v)
(or dynamical phases), from the model stored in a torus-mesh file, as a new point cloud.

``bpy.ops.object.torus_sample_states(filepath=MESH, mode='RANDOM', count=1000, ...)``

All mathematics is torus_core's (:func:`torus_core.mesh_model.sample_states`). Blender
attributes are float32, so the double-precision states are also written to a file (``output``,
default ``MESH.states.npz`` next to the mesh file).
"""
# No ``from __future__ import annotations``: Blender reads the bpy.props annotations.
import os

import torus_core
from bpy.props import BoolProperty, EnumProperty, IntProperty, StringProperty
from bpy.types import Operator

from . import cloud
from .properties import file_sha256


def default_output(mesh_path) -> str:
    """Where the float64 states go when no output file is given."""
    root, _ = os.path.splitext(mesh_path)
    return root + ".states.npz"


class OBJECT_OT_torus_sample_states(Operator):
    """Sample states on the surface of a meshed torus (smooth or linear model of a torus-mesh
    .npz / .ply file) as a new point cloud with every column as an attribute"""

    bl_idname = "object.torus_sample_states"
    bl_label = "Sample States on Surface"
    bl_options = {'REGISTER', 'UNDO'}

    filepath: StringProperty(name="Mesh File", subtype='FILE_PATH', options={'SKIP_SAVE'},
                             description="torus-mesh .npz or .ply (with its model sidecar)")
    mode: EnumProperty(name="Mode", items=[('RANDOM', "Random", "Uniform random parameters"),
                                           ('GRID', "Grid", "A regular grid of parameters")],
                       default='RANDOM')
    count: IntProperty(name="Count", default=1000, min=1, soft_max=100000)
    grid_u: IntProperty(name="Grid U", default=40, min=1)
    grid_v: IntProperty(name="Grid V", default=20, min=1)
    seed: IntProperty(name="Seed", default=0, min=0)
    model: EnumProperty(name="Model", items=[('SMOOTH', "Smooth", "Fourier model of the torus"),
                                             ('LINEAR', "Linear", "Barycentric on the mesh")],
                        default='SMOOTH')
    phases: BoolProperty(name="Dynamical Phases", default=False,
                         description="Parameters are the dynamical phases (mesh made with a "
                                     "time column)")
    output: StringProperty(name="States File", subtype='FILE_PATH', options={'SKIP_SAVE'},
                           description="float64 states (.npz or .csv); default MESH.states.npz")

    def invoke(self, context, event):
        return context.window_manager.invoke_props_dialog(self)

    def execute(self, context):
        import bpy
        from torus_core.io import read_mesh, write_points
        from torus_core.mesh_model import sample_parameters, sample_states

        path = bpy.path.abspath(self.filepath)
        out = bpy.path.abspath(self.output) if self.output else default_output(path)
        try:
            mesh = read_mesh(path)
            turns = sample_parameters(
                grid=(self.grid_u, self.grid_v) if self.mode == 'GRID' else None,
                random=self.count if self.mode == 'RANDOM' else None, seed=self.seed)
            table, names = sample_states(mesh, turns, model=self.model.lower(),
                                         phases=self.phases)
            write_points(out, table, names, protect=[path])
        except torus_core.TorusMeshError as e:
            self.report({'ERROR'}, str(e).splitlines()[0])
            return {'CANCELLED'}
        name = f"{os.path.splitext(os.path.basename(path))[0]} States"
        # the cloud's exact (float64) values are in the states file: it is the cloud's source
        source = cloud.SourceFile(os.path.abspath(out), file_sha256(out), len(table))
        obj = cloud.create_cloud_object(context, name, table, names, source=source)
        self.report({'INFO'}, f"{obj.name}: {len(table)} states ({self.model.lower()} model); "
                              f"float64 values in {out}")
        return {'FINISHED'}


CLASSES = (OBJECT_OT_torus_sample_states,)
