"""Cycles (CPU, 64 x 64, 4 samples) render of the two-sided sidedness material.

A torus of revolution with all normals outwards, seen from above, shows only the front colour;
with the faces of one half flipped, that half shows the back colour.
"""
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent / "blender"))
from blender_support import addon, grid_torus, scene  # noqa: E402,F401


def _setup_render(context, tmp_path):
    import bpy

    sc = context.scene
    cam = bpy.data.objects.new("Camera", bpy.data.cameras.new("Camera"))
    sc.collection.objects.link(cam)
    cam.location = (0.0, 0.0, 10.0)  # default orientation looks down -Z
    cam.data.type = 'ORTHO'
    cam.data.ortho_scale = 6.5
    sc.camera = cam
    from plugin_blender.showcase import uniform_world

    uniform_world(sc, (1.0, 1.0, 1.0, 1.0), 1.0)
    sc.render.engine = 'CYCLES'
    sc.cycles.device = 'CPU'
    sc.cycles.samples = 4
    sc.cycles.use_denoising = False
    sc.render.resolution_x = sc.render.resolution_y = 64
    sc.render.resolution_percentage = 100
    sc.render.film_transparent = True
    sc.view_settings.view_transform = 'Standard'
    sc.render.image_settings.file_format = 'PNG'
    sc.render.image_settings.color_mode = 'RGBA'


def _render(context, path):
    """Render to ``path`` and return the (64*64, 4) float pixels of the saved PNG."""
    import bpy

    context.scene.render.filepath = str(path)
    bpy.ops.render.render(write_still=True)
    image = bpy.data.images.load(str(path))
    px = np.empty(64 * 64 * 4, np.float32)
    image.pixels.foreach_get(px)
    bpy.data.images.remove(image)
    return px.reshape(-1, 4)


def _classify(px):
    """(object pixels, front-coloured, back-coloured): front is orange (red >> blue), back is
    blue (blue >> red) under white light."""
    on = px[:, 3] > 0.5
    r, b = px[on, 0], px[on, 2]
    return int(on.sum()), int(np.sum(r > 2 * b)), int(np.sum(b > 2 * r))


@pytest.mark.parametrize("flip_half", [False, True])
def test_front_and_back_faces_render_in_two_colours(scene, tmp_path, flip_half):
    from plugin_blender import material, mesh_object
    from torus_core import TorusMesh

    pts, faces, uv, tor, pol = grid_torus()
    if flip_half:
        right = pts[faces].mean(axis=1)[:, 0] > 0
        faces[right] = faces[right][:, ::-1]
    torus = TorusMesh(vertices=pts, faces=faces, uv=uv, columns=["x", "y", "z"],
                      toroidal_cycle=tor, poloidal_cycle=pol)
    obj = mesh_object.create_mesh_object(scene, torus, name="grid")
    assert obj.data.materials[0].name == material.MATERIAL_NAME
    _setup_render(scene, tmp_path)
    n, front, back = _classify(_render(scene, tmp_path / f"sides_{flip_half}.png"))
    assert n > 1000  # the torus fills a good part of the 4096 pixels
    if flip_half:
        # each half covers about half of the object; both colours clearly there
        assert front > 0.35 * n and back > 0.35 * n
    else:
        assert front > 0.9 * n and back == 0
