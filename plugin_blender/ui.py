"""Menus, the "Torus" sidebar panel and the drag-and-drop file handler."""
from __future__ import annotations

import bpy
import torus_core.io

from . import attributes, cloud, projection_nodes
from .operators import (IMPORT_SCENE_OT_highdim_cloud, OBJECT_OT_torus_apply_projection,
                        OBJECT_OT_torus_export_states, OBJECT_OT_torus_mesh,
                        OBJECT_OT_torus_pca_projection, OBJECT_OT_torus_set_projection)
from .properties import torus_data

IMPORT_MENU_TEXT = "High-Dimensional Point Cloud (.csv, .txt, .npy, .npz, .ply)"


class IO_FH_highdim_cloud(bpy.types.FileHandler):
    """Drop a point file on the 3D viewport to import it as a high-dimensional cloud."""

    bl_idname = "IO_FH_highdim_cloud"
    bl_label = "High-Dimensional Point Cloud"
    bl_import_operator = IMPORT_SCENE_OT_highdim_cloud.bl_idname
    bl_file_extensions = ";".join(torus_core.io.POINT_SUFFIXES)

    @classmethod
    def poll_drop(cls, context):
        return context.area is not None and context.area.type == 'VIEW_3D'


class VIEW3D_PT_torus_mesh(bpy.types.Panel):
    """Sidebar (N) > Torus: import, mesh, and choose the projection of the active object."""

    bl_space_type = 'VIEW_3D'
    bl_region_type = 'UI'
    bl_category = "Torus"
    bl_label = "Torus Mesh"

    def draw(self, context):
        layout = self.layout
        obj = context.active_object
        layout.operator(IMPORT_SCENE_OT_highdim_cloud.bl_idname, text="Import Cloud",
                        icon='IMPORT')
        layout.operator(OBJECT_OT_torus_mesh.bl_idname, icon='MESH_TORUS')
        if obj is None or obj.type != 'MESH':
            return
        box = layout.box()
        box.label(text="Projection", icon='ORIENTATION_VIEW')
        mod = projection_nodes.projection_modifier(obj)
        current = projection_nodes.current_projection(obj)
        if mod is not None and current:
            col = box.column(align=True)
            for axis, name in zip(projection_nodes.AXES, current):
                col.label(text=f"{axis}: {name}")
        elif mod is None:
            box.label(text="none (positions as stored)")
        row = box.row(align=True)
        row.operator(OBJECT_OT_torus_set_projection.bl_idname, text="Choose")
        row.operator(OBJECT_OT_torus_pca_projection.bl_idname, text="PCA")
        box.operator(OBJECT_OT_torus_apply_projection.bl_idname, text="Apply (Bake)")
        if cloud.is_cloud(obj):
            columns, _ = attributes.coordinate_columns(obj)
            layout.label(text=f"{len(obj.data.vertices)} points, D = {len(columns)}")
            layout.label(text=", ".join(columns))
        data = torus_data(obj)
        if data is not None and data.role == 'MESH':
            layout.label(text=f"meshed with k = {data.k}, {len(obj.data.polygons)} triangles")
        if data is not None and data.source_path:
            layout.label(text=f"source: {bpy.path.basename(data.source_path)}", icon='FILE')
            layout.operator(OBJECT_OT_torus_export_states.bl_idname, text="Export Exact States",
                            icon='EXPORT')


def menu_import(self, context):
    self.layout.operator(IMPORT_SCENE_OT_highdim_cloud.bl_idname, text=IMPORT_MENU_TEXT)


def menu_object(self, context):
    layout = self.layout
    layout.separator()
    layout.operator(OBJECT_OT_torus_mesh.bl_idname, icon='MESH_TORUS')
    layout.operator(OBJECT_OT_torus_set_projection.bl_idname, text="Torus: Set Projection")
    layout.operator(OBJECT_OT_torus_pca_projection.bl_idname, text="Torus: PCA Projection")
    layout.operator(OBJECT_OT_torus_apply_projection.bl_idname, text="Torus: Apply Projection")
    layout.operator(OBJECT_OT_torus_export_states.bl_idname, text="Torus: Export Exact States")


def menu_edit_vertices(self, context):
    self.layout.separator()
    self.layout.operator(OBJECT_OT_torus_export_states.bl_idname,
                         text="Torus: Export Exact States")


CLASSES = (IO_FH_highdim_cloud, VIEW3D_PT_torus_mesh)
MENUS = ((bpy.types.TOPBAR_MT_file_import, menu_import),
         (bpy.types.VIEW3D_MT_object, menu_object),
         (bpy.types.VIEW3D_MT_edit_mesh_vertices, menu_edit_vertices))
