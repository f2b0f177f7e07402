"""Render the README's Blender showcase: the demo torus meshed in Blender, both sides coloured.

Usage (a Python 3.11 venv with bpy, from the repository root)::

    python -m plugin_blender.showcase --out docs/img/blender-showcase.png \\
        --strip docs/img/blender-projection-{}.png

It writes the built-in Saturn-Enceladus quasi-periodic torus (6D states,
``torus_core.datasets.default_cloud``) to a temporary CSV, imports it with
``import_scene.highdim_cloud``, meshes it with ``object.torus_mesh``, shows the chosen
projection (``--projection``, default x,y,z) with the two-sided "Torus Sidedness" material
(orange front, blue back) and renders it with Cycles on the CPU. ``--strip`` adds one smaller
frame per projection (x,y,z / x,vy,z / PCA); ``{}`` in the path becomes xyz, xvyz, pca.
Everything goes through the add-on's operators, as a user would click them.
"""
from __future__ import annotations

import argparse
import math
import os
import sys
import tempfile
import time

#: Projections of the strip: (file tag, three attribute names or "pca").
STRIP = (("xyz", ("x", "y", "z")), ("xvyz", ("x", "vy", "z")), ("pca", "pca"))
#: Angle (degrees) between the camera's line of sight and the object's thinnest principal
#: axis: 0 looks straight through the hole, 90 at the rim; in between shows both.
VIEW_TILT = 35.0


def parse_projection(text):
    """'x,vy,z' -> ('x', 'vy', 'z'); 'pca' -> 'pca'."""
    if text.strip().lower() == "pca":
        return "pca"
    names = tuple(t.strip() for t in text.split(","))
    if len(names) != 3 or not all(names):
        raise ValueError(f"--projection {text!r}: give three attribute names (x,vy,z) or pca")
    return names


def build_scene(context, csv_path):
    """Import and mesh ``csv_path`` with the add-on's operators; returns the mesh object.

    The import standardizes every column (mean 0, standard deviation 1): positions and
    velocities of the CR3BP torus span very different ranges, and unscaled, the projections
    mixing them are so thin that smooth shading streaks.
    """
    import bpy

    assert bpy.ops.import_scene.highdim_cloud(filepath=csv_path,
                                              scaling='STANDARDIZE') == {'FINISHED'}
    assert bpy.ops.object.torus_mesh() == {'FINISHED'}
    obj = context.active_object
    obj.data.shade_smooth()  # Backfacing uses the true normal, so the sides stay exact
    return obj


def show(obj, projection):
    """Switch ``obj`` to ``projection`` (three attribute names or "pca")."""
    import bpy

    bpy.context.view_layer.objects.active = obj
    if projection == "pca":
        assert bpy.ops.object.torus_pca_projection() == {'FINISHED'}
    else:
        x, y, z = projection
        assert bpy.ops.object.torus_set_projection(x=x, y=y, z=z) == {'FINISHED'}


def uniform_world(scene, color, strength):
    """Give ``scene`` a new world lit by one uniform ``color`` (linear RGBA) x ``strength``."""
    import bpy

    world = bpy.data.worlds.new("Torus World")
    scene.world = world
    if world.node_tree is None:  # Blender < 5.0 makes worlds without a node tree
        world.use_nodes = True
    background = next(n for n in world.node_tree.nodes if n.bl_idname == "ShaderNodeBackground")
    background.inputs["Color"].default_value = color
    background.inputs["Strength"].default_value = strength
    return world


def setup_render(scene, width, height, samples):
    """Cycles on the CPU, denoised, light grey world, a sun and a camera."""
    import bpy

    uniform_world(scene, (0.85, 0.85, 0.85, 1.0), 0.9)
    sun = bpy.data.objects.new("Sun", bpy.data.lights.new("Sun", 'SUN'))
    sun.data.energy = 2.5
    sun.data.angle = math.radians(20)  # soft shadows, fewer samples needed
    sun.rotation_euler = (math.radians(40), math.radians(10), math.radians(30))
    scene.collection.objects.link(sun)
    cam = bpy.data.objects.new("Camera", bpy.data.cameras.new("Camera"))
    cam.data.lens = 50
    scene.collection.objects.link(cam)
    scene.camera = cam
    scene.render.engine = 'CYCLES'
    scene.cycles.device = 'CPU'
    scene.cycles.samples = samples
    scene.cycles.use_adaptive_sampling = True
    scene.cycles.adaptive_threshold = 0.03
    scene.cycles.use_denoising = samples >= 8
    # a matte surface under a sky: two bounces look the same as twelve and cost far less
    scene.cycles.max_bounces = 2
    scene.cycles.diffuse_bounces = scene.cycles.glossy_bounces = 1
    scene.cycles.transparent_max_bounces = scene.cycles.transmission_bounces = 0
    scene.render.resolution_x, scene.render.resolution_y = width, height
    scene.render.resolution_percentage = 100
    scene.render.film_transparent = False
    scene.view_settings.view_transform = 'Standard'  # keep the two side colours as they are
    settings = scene.render.image_settings
    settings.file_format, settings.color_mode, settings.color_depth = 'PNG', 'RGB', '8'
    settings.compression = 100
    return cam


def view_direction(points3):
    """Unit vector from the centre of ``points3`` ((N, 3)) towards the camera.

    Projections of a 6D torus have very different extents per axis, so a fixed direction can
    see one edge-on. This one comes from the points' principal axes e1 >= e2 >= e3: tilted by
    VIEW_TILT from e3 (through the hole) towards e2, and from above (z > 0).
    """
    import numpy as np

    p = np.asarray(points3, dtype=np.float64)
    _, _, axes = np.linalg.svd(p - p.mean(axis=0), full_matrices=False)
    e2, e3 = axes[1], axes[2]
    tilt = math.radians(VIEW_TILT)
    d = math.cos(tilt) * e3 + math.sin(tilt) * e2
    if d[2] < 0:
        d = -d
    return d / np.linalg.norm(d)


def frame_camera(cam, obj, scene):
    """Aim ``cam`` at the projected object (see view_direction) so that it fills the frame."""
    import bpy
    import numpy as np
    from mathutils import Vector

    from . import projection_nodes

    depsgraph = bpy.context.evaluated_depsgraph_get()
    p = projection_nodes.evaluated_positions(obj, depsgraph)
    world = np.asarray(obj.matrix_world)
    p = p @ world[:3, :3].T + world[:3, 3]
    lo, hi = p.min(axis=0), p.max(axis=0)
    centre = Vector(((lo + hi) / 2).tolist())
    radius = float(np.linalg.norm(hi - lo)) / 2
    direction = Vector(view_direction(p).tolist())
    fov = min(cam.data.angle_x, cam.data.angle_y) if hasattr(cam.data, "angle_x") \
        else cam.data.angle
    distance = radius / math.sin(fov / 2) * 0.9
    cam.location = centre + direction * distance
    cam.rotation_euler = (-direction).to_track_quat('-Z', 'Y').to_euler()
    cam.data.clip_start, cam.data.clip_end = distance * 0.01, distance * 10


def render(scene, path):
    """Render the still to ``path`` (PNG); returns the seconds the render took."""
    import bpy

    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    scene.render.filepath = os.path.abspath(path)
    t0 = time.perf_counter()
    bpy.ops.render.render(write_still=True)
    seconds = time.perf_counter() - t0
    compact_png(path)
    return seconds


def compact_png(path) -> bool:
    """Rewrite the PNG with a 256-colour palette (about half the bytes; the picture is two
    hues on grey) when Pillow is installed. Returns whether it did."""
    try:
        from PIL import Image
    except ImportError:
        return False
    with Image.open(path) as im:
        palette = im.convert("RGB").quantize(colors=256, method=Image.Quantize.MEDIANCUT)
    palette.save(path, optimize=True)
    return True


def showcase(out, strip=None, projection=("x", "y", "z"), size=(1200, 900), samples=32,
             strip_size=(480, 360), strip_samples=24, n_points=None, log=print):
    """Render the showcase image to ``out`` (and the strip frames); returns {path: seconds}.

    Registers the add-on from this source tree and unregisters it at the end.
    """
    import bpy
    import torus_core.io
    from torus_core.datasets import default_cloud

    from . import register, unregister

    points, columns, _meta = default_cloud(n_points) if n_points else default_cloud()
    register()
    times = {}
    try:
        bpy.ops.wm.read_factory_settings(use_empty=True)
        scene = bpy.context.scene
        with tempfile.TemporaryDirectory(prefix="torus-showcase-") as tmp:
            csv = os.path.join(tmp, "enceladus.csv")
            torus_core.io.write_points(csv, points, columns)
            t0 = time.perf_counter()
            obj = build_scene(bpy.context, csv)
            log(f"meshed {len(points)} points: {len(obj.data.polygons)} triangles in "
                f"{time.perf_counter() - t0:.1f} s")
        cam = setup_render(scene, *size, samples)
        show(obj, projection)
        frame_camera(cam, obj, scene)
        times[out] = render(scene, out)
        log(f"{out}: {times[out]:.1f} s, {os.path.getsize(out) // 1024} KB")
        if strip:
            setup_render(scene, *strip_size, strip_samples)
            scene.camera = cam
            for tag, proj in STRIP:
                show(obj, proj)
                frame_camera(cam, obj, scene)
                path = strip.format(tag)
                times[path] = render(scene, path)
                log(f"{path}: {times[path]:.1f} s, {os.path.getsize(path) // 1024} KB")
    finally:
        unregister()
    return times


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m plugin_blender.showcase",
                                     description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", required=True, help="PNG of the main image")
    parser.add_argument("--strip", help="PNG path with {} for the projection frames "
                                        "(xyz, xvyz, pca)")
    parser.add_argument("--projection", default="x,y,z",
                        help="three attribute names or pca (default x,y,z)")
    parser.add_argument("--size", default="1200x900", help="WxH of the main image")
    parser.add_argument("--samples", type=int, default=32,
                        help="Cycles samples of the main image (denoised; default 32)")
    parser.add_argument("--points", type=int, default=None,
                        help="points of the demo cloud (default: its ~3000)")
    args = parser.parse_args(argv)
    try:
        projection = parse_projection(args.projection)
        width, height = (int(v) for v in args.size.lower().split("x"))
        if args.strip and "{}" not in args.strip:
            raise ValueError("--strip needs {} in the path (replaced by xyz, xvyz, pca)")
    except ValueError as e:
        print(f"plugin_blender.showcase: error: {e}", file=sys.stderr)
        return 2
    showcase(args.out, args.strip, projection, (width, height), args.samples,
             n_points=args.points)
    return 0


if __name__ == "__main__":
    sys.exit(main())
