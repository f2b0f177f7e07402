"""register/unregister symmetry, reloading, the sidebar panel and the Object menu."""
import importlib
import sys
from pathlib import Path
from types import SimpleNamespace

sys.path.insert(0, str(Path(__file__).resolve().parent / "blender"))
from blender_support import REPO, flat_cloud, require_bpy  # noqa: E402

OPERATORS = ["IMPORT_SCENE_OT_highdim_cloud", "OBJECT_OT_torus_mesh",
             "OBJECT_OT_torus_set_projection", "OBJECT_OT_torus_pca_projection",
             "OBJECT_OT_torus_apply_projection", "OBJECT_OT_torus_export_states"]
OTHER = ["IO_FH_highdim_cloud", "VIEW3D_PT_torus_mesh"]
PROPERTY_GROUPS = ["TorusColumn", "TorusObjectData"]


def _registered(bpy):
    from plugin_blender import properties

    # registered property groups are not reachable as bpy.types attributes
    groups = [cls.__name__ for cls in properties.CLASSES if cls.is_registered]
    return groups + [name for name in OPERATORS + OTHER if hasattr(bpy.types, name)]


def _menu_draws(bpy):
    return (bpy.types.TOPBAR_MT_file_import._dyn_ui_initialize(),
            bpy.types.VIEW3D_MT_object._dyn_ui_initialize(),
            bpy.types.VIEW3D_MT_edit_mesh_vertices._dyn_ui_initialize())


def test_register_unregister_are_symmetric_and_repeatable():
    bpy = require_bpy()
    import plugin_blender

    assert _registered(bpy) == []
    counts = [len(d) for d in _menu_draws(bpy)]
    for _ in range(2):
        plugin_blender.register()
        plugin_blender.register()  # twice: no duplicates, no error
        assert _registered(bpy) == PROPERTY_GROUPS + OPERATORS + OTHER
        assert "torus_mesh" in dir(bpy.ops.object)
        assert "torus_mesh" in bpy.types.Object.bl_rna.properties  # the PointerProperty
        assert [len(d) for d in _menu_draws(bpy)] == [c + 1 for c in counts]
        plugin_blender.unregister()
        assert _registered(bpy) == []
        assert "torus_mesh" not in bpy.types.Object.bl_rna.properties
        assert [len(d) for d in _menu_draws(bpy)] == counts
        plugin_blender.unregister()  # harmless when nothing is registered


def test_reload_replaces_the_code_and_still_unregisters_cleanly():
    bpy = require_bpy()
    import plugin_blender
    import plugin_blender.operators as ops_before

    plugin_blender.register()
    old_class = bpy.types.OBJECT_OT_torus_mesh
    plugin_blender.unregister()
    reloaded = importlib.reload(plugin_blender)
    reloaded.register()
    try:
        import plugin_blender.operators as ops_after

        assert ops_after is sys.modules["plugin_blender.operators"]
        assert bpy.types.OBJECT_OT_torus_mesh is not old_class  # new code is registered
        # the package reload re-ran the submodule in place: the old module object has new code
        assert ops_before.OBJECT_OT_torus_mesh is bpy.types.OBJECT_OT_torus_mesh
        # reloading while registered, then unregistering, removes everything
        importlib.reload(reloaded)
    finally:
        reloaded.unregister()
    assert _registered(bpy) == []


def test_addon_code_uses_relative_imports_and_never_edits_sys_path():
    import ast

    for path in sorted((REPO / "plugin_blender").glob("*.py")):
        tree = ast.parse(path.read_text())
        for node in ast.walk(tree):
            if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                assert not node.module.startswith("plugin_blender"), f"{path.name}: absolute"
            if isinstance(node, ast.Import):
                assert all(not a.name.startswith("plugin_blender") for a in node.names)
        assert "sys.path" not in path.read_text(), path.name


class _Layout:
    """Records what a panel or menu draws (no UI exists headless)."""

    def __init__(self, log):
        self.log = log
        self.use_property_split = False

    def _child(self, *a, **k):
        return _Layout(self.log)

    box = row = column = _child

    def operator(self, idname, **kwargs):
        self.log.append(("operator", idname, kwargs.get("text")))

    def label(self, text="", **kwargs):
        self.log.append(("label", text))

    def prop(self, *a, **k):
        self.log.append(("prop",) + a[1:2])

    def separator(self, **k):
        pass


def test_panel_and_menus_draw_for_a_cloud_and_a_mesh(tmp_path):
    bpy = require_bpy()
    import numpy as np
    import plugin_blender
    from plugin_blender import ui

    plugin_blender.register()
    try:
        bpy.ops.wm.read_factory_settings(use_empty=True)
        panel = bpy.types.VIEW3D_PT_torus_mesh
        assert (panel.bl_space_type, panel.bl_region_type, panel.bl_category) == \
            ('VIEW_3D', 'UI', "Torus")
        pts = flat_cloud(600)[0][:, :4]  # a Clifford torus in R^4
        np.savetxt(tmp_path / "c.csv", pts, delimiter=",", header="p,q,r,s", comments="")
        bpy.ops.import_scene.highdim_cloud(filepath=str(tmp_path / "c.csv"))
        log = []
        panel.draw(SimpleNamespace(layout=_Layout(log)), bpy.context)
        assert ("operator", "object.torus_mesh", None) in log
        assert ("label", "X: p") in log and ("label", "Z: r") in log
        assert ("label", "600 points, D = 4") in log
        bpy.ops.object.torus_mesh()
        log.clear()
        panel.draw(SimpleNamespace(layout=_Layout(log)), bpy.context)
        assert ("label", "meshed with k = 10, 1200 triangles") in log
        log.clear()
        ui.menu_object(SimpleNamespace(layout=_Layout(log)), bpy.context)
        ui.menu_import(SimpleNamespace(layout=_Layout(log)), bpy.context)
        assert [e[1] for e in log if e[0] == "operator"] == [
            "object.torus_mesh", "object.torus_set_projection", "object.torus_pca_projection",
            "object.torus_apply_projection", "object.torus_export_states",
            "import_scene.highdim_cloud"]
    finally:
        plugin_blender.unregister()
