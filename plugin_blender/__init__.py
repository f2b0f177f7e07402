"""Torus Mesh for Blender 4.2+: import high-dimensional point clouds, mesh them as tori with
torus_core, and choose which three coordinates are shown.

A thin adapter: all the mathematics is torus_core's. Operators (Python names are stable):

- ``bpy.ops.import_scene.highdim_cloud(filepath=...)``: File > Import > High-Dimensional Point
  Cloud; makes a vertex-only mesh with one FLOAT POINT attribute per column, active.
- ``bpy.ops.object.torus_mesh(k=0, scaling='NONE', triangulation='PERIODIC', ...)``: meshes the
  active cloud from all its coordinates; the new mesh object becomes active.
- ``bpy.ops.object.torus_sample_states(filepath=MESH, mode='RANDOM', count=1000)``: states on
  the surface of a torus-mesh file as a new point cloud (plugin_blender.sample_states).
- ``bpy.ops.object.torus_set_projection(x=..., y=..., z=...)``,
  ``bpy.ops.object.torus_pca_projection()``, ``bpy.ops.object.torus_apply_projection()``.
- ``bpy.ops.object.torus_export_states(filepath=...)``: the exact float64 rows of the selected
  vertices, read again from the source file (Blender attributes are float32).

Per-object data (source file, SHA-256, columns, meshing results) is ``obj.torus_mesh``.

Importing this package does not import bpy (so ``python -m plugin_blender.build`` works
outside Blender); the Blender modules load in :func:`register`.
"""

# Leaf modules first: a reload must refresh a module before the modules that import from it.
_SUBMODULES = ("properties", "attributes", "uv_layout", "material", "projection_nodes",
               "cloud", "mesh_object", "operators", "sample_states", "ui")

if "_registered_classes" in globals():
    # importlib.reload() of this package (Blender's "Reload Scripts", add-on developers):
    # refresh the submodules too, so edited code takes effect.
    import importlib as _importlib
    import sys as _sys

    for _name in _SUBMODULES:
        _module = _sys.modules.get(f"{__name__}.{_name}")
        if _module is not None:
            _importlib.reload(_module)

# kept across a reload, so unregister() still removes what the previous code registered
_registered_classes = globals().get("_registered_classes", [])
_registered_menus = globals().get("_registered_menus", [])


def _classes_and_menus():
    from . import operators, properties, sample_states, ui

    return (*properties.CLASSES, *operators.CLASSES, *sample_states.CLASSES, *ui.CLASSES), \
        ui.MENUS


def register():
    """Register the property groups (``Object.torus_mesh``), operators, panel, file handler
    and menu entries (symmetric to :func:`unregister`; calling it twice is harmless)."""
    import bpy

    from . import properties

    if _registered_classes:
        unregister()
    classes, menus = _classes_and_menus()
    for cls in classes:
        bpy.utils.register_class(cls)
        _registered_classes.append(cls)
    properties.register_pointer()
    for menu, draw in menus:
        menu.append(draw)
        _registered_menus.append((menu, draw))


def unregister():
    """Remove everything :func:`register` added, in reverse order."""
    import bpy

    from . import properties

    properties.unregister_pointer()
    while _registered_menus:
        menu, draw = _registered_menus.pop()
        menu.remove(draw)
    while _registered_classes:
        cls = _registered_classes.pop()
        if getattr(cls, "is_registered", True):
            bpy.utils.unregister_class(cls)
