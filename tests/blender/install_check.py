"""Install the built extension .zip in a fresh headless Blender (bpy) and use it.

Run by tests/test_blender_install.py as
``BLENDER_USER_RESOURCES=<tmp> python install_check.py <extension.zip> <cloud.csv>``;
prints one line ``RESULT {json}`` with what it saw. Blender reads BLENDER_USER_RESOURCES when
bpy starts, which is why this runs in its own process.
"""
import json
import os
import sys


def files_under(root):
    out = set()
    for dirpath, _dirs, names in os.walk(root):
        for name in names:
            out.add(os.path.relpath(os.path.join(dirpath, name), root))
    return out


def main(zip_path, csv_path):
    import bpy  # first: it puts Blender's script modules (addon_utils) on the path
    import addon_utils
    import numpy as np

    out = {"extensions_dir": bpy.utils.user_resource('EXTENSIONS')}
    result = bpy.ops.extensions.package_install_files(
        filepath=zip_path, repo='user_default', enable_on_install=True)
    out["install"] = sorted(result)
    module = "bl_ext.user_default.torus_mesh"
    out["enabled"] = module in bpy.context.preferences.addons
    out["module_file"] = sys.modules[module].__file__ if module in sys.modules else None
    out["has_operators"] = hasattr(bpy.types, "IMPORT_SCENE_OT_highdim_cloud") and \
        hasattr(bpy.types, "OBJECT_OT_torus_mesh")
    import torus_core

    out["torus_core_file"] = torus_core.__file__
    ext_folder = os.path.join(out["extensions_dir"], "user_default", "torus_mesh")
    before = files_under(ext_folder)
    out["extension_files"] = sorted(before)

    bpy.ops.import_scene.highdim_cloud(filepath=csv_path)
    cloud = bpy.context.active_object
    bpy.ops.object.torus_mesh()
    obj = bpy.context.active_object
    out["objects"] = [cloud.name, obj.name]
    mesh = obj.data
    columns = ["x", "y", "z", "vx", "vy", "vz"]
    verts = np.empty((len(mesh.vertices), 6))
    buf = np.empty(len(mesh.vertices), np.float32)
    for j, name in enumerate(columns):
        mesh.attributes[name].data.foreach_get("value", buf)
        verts[:, j] = buf
    loops = np.empty(len(mesh.loops), np.int32)
    mesh.loops.foreach_get("vertex_index", loops)
    report = torus_core.validate(verts, loops.reshape(-1, 3))
    out["report"] = {k: (bool(v) if isinstance(v, (bool, np.bool_)) else v)
                     for k, v in report.as_dict().items()}
    out["new_files_in_extension"] = sorted(files_under(ext_folder) - before)

    # disable / enable (what the Preferences checkbox does) and a full script reload
    addon_utils.disable(module)
    out["after_disable"] = hasattr(bpy.types, "OBJECT_OT_torus_mesh")
    addon_utils.enable(module)
    out["after_enable"] = hasattr(bpy.types, "OBJECT_OT_torus_mesh")
    bpy.ops.script.reload()
    out["after_reload"] = hasattr(bpy.types, "OBJECT_OT_torus_mesh")
    bpy.context.view_layer.objects.active = cloud
    cloud.hide_set(False)
    bpy.ops.object.torus_set_projection(x="x", y="vy", z="vz")
    out["after_reload_operator"] = "FINISHED"
    print("RESULT " + json.dumps(out), flush=True)


if __name__ == "__main__":
    main(sys.argv[-2], sys.argv[-1])
    # Leave without Python's shutdown: the bpy module of 4.2 segfaults at exit after
    # script.reload(), and that of 4.5 hangs at exit while any Python panel is registered,
    # with or without this add-on (checked with a one-panel script).
    os._exit(0)
