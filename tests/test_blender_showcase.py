"""The README's Blender showcase (plugin_blender.showcase), rendered small: the demo torus
imported, meshed and rendered through the add-on shows both side colours."""
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent / "blender"))
from blender_support import require_bpy  # noqa: E402


def _pixels(path):
    import bpy

    image = bpy.data.images.load(str(path))
    try:
        w, h = image.size
        px = np.empty(w * h * image.channels, np.float32)
        image.pixels.foreach_get(px)
    finally:
        bpy.data.images.remove(image)
    return px.reshape(h * w, -1)[:, :3]


def test_small_showcase_render_shows_front_and_back(tmp_path):
    require_bpy()
    from plugin_blender import material, showcase

    out = tmp_path / "showcase.png"
    times = showcase.showcase(str(out), size=(160, 120), samples=4, n_points=1500,
                              log=lambda *a: None)
    assert list(times) == [str(out)] and out.stat().st_size > 0
    rgb = _pixels(out)
    r, b = rgb[:, 0], rgb[:, 2]
    front = np.sum(r > 2 * b)  # orange: FRONT_COLOR is red >> blue
    back = np.sum(b > 2 * r)   # blue: BACK_COLOR is blue >> red
    grey = np.sum(np.abs(r - b) < 0.05)  # the world background
    assert material.FRONT_COLOR[0] > 2 * material.FRONT_COLOR[2]
    assert material.BACK_COLOR[2] > 2 * material.BACK_COLOR[0]
    n = len(rgb)
    assert front > 0.03 * n and back > 0.03 * n, (front, back, n)
    assert grey > 0.3 * n  # the torus fits in the frame


def test_projection_argument_is_checked():
    from plugin_blender.showcase import main, parse_projection

    assert parse_projection("x, vy ,z") == ("x", "vy", "z")
    assert parse_projection("PCA") == "pca"
    with pytest.raises(ValueError, match="three attribute names"):
        parse_projection("x,y")
    assert main(["--out", "x.png", "--projection", "x,y"]) == 2
    assert main(["--out", "x.png", "--strip", "no-placeholder.png"]) == 2
