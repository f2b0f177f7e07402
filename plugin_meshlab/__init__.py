"""plugin_meshlab: the torus-mesh pipeline in MeshLab's vocabulary.

pymeshlab level (needs ``pymeshlab``; imported on first use)::

    import pymeshlab, plugin_meshlab as pm
    ms = pymeshlab.MeshSet()
    pm.load_highdim_cloud(ms, "cloud.csv")          # layer + one attribute per column
    pm.generate_toroidal_mesh(ms, k=10)              # new layer: faces, uv, side, colours
    pm.apply_coordinate_projection(ms, "x", "vy", "z")
    pm.register()                                    # or: ms.generate_toroidal_mesh(...)

MeshLab GUI level (pure numpy/text): :func:`export_meshlab` / ``torus-mesh export-meshlab``
writes a PLY with the coordinates in channels MeshLab reads plus ``.mlx`` projection scripts.

Never import bpy in the same process after pymeshlab: it breaks bpy.
"""
# Everything is imported on first use: pymeshlab only when a filter is used (the export works
# without it), numpy only when something is exported (``torus-mesh --version`` loads this
# package through the command entry point and should stay fast).
_EXPORT_API = ("CHANNELS", "MeshLabExport", "export_meshlab", "projection_script",
               "write_meshlab_ply")

_PYMESHLAB_API = ("load_highdim_cloud", "generate_toroidal_mesh", "apply_coordinate_projection",
                  "current_torus_mesh", "apply_steps", "layer_columns", "register",
                  "FILTER_FUNCTIONS")

__all__ = ["CHANNELS", "MeshLabExport", "export_meshlab", "projection_script",
           "write_meshlab_ply", "attribute_names", *_PYMESHLAB_API]


def __getattr__(name):
    if name in _EXPORT_API:
        from . import export

        return getattr(export, name)
    if name == "attribute_names":
        from .names import attribute_names

        return attribute_names
    if name in _PYMESHLAB_API:
        from . import filters

        return getattr(filters, name)
    raise AttributeError(f"module 'plugin_meshlab' has no attribute {name!r}")
