"""Shared set-up of the Blender tests (tests/test_blender_*.py).

The tests run the ``bpy`` module (bpy 4.2.x, 4.5.x or 5.0.x from PyPI, Python 3.11, numpy < 2;
scripts/test_blender.sh makes one venv per version) headless in the
pytest process, except installing the built extension, which needs a fresh Blender session
with BLENDER_USER_RESOURCES pointed at a temporary folder and so runs in a subprocess
(tests/blender/install_check.py).

Without bpy every Blender test FAILS (never skips) with a message saying how to install it.
"""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[2]
HERE = Path(__file__).resolve().parent

BPY_MISSING = (
    "bpy is not importable in this Python ({exe}): the Blender tests need the bpy module, e.g. "
    "`bash scripts/test_blender.sh 5.0` (a Python 3.11 venv with bpy, numpy < 2 and this "
    "package; also 4.2 and 4.5), and import bpy before pymeshlab in one process. "
    "Import error: {error}")


def require_bpy():
    """The bpy module, or pytest.fail with how to install it."""
    try:
        import bpy
    except Exception as e:  # ImportError, or a broken native library after pymeshlab
        pytest.fail(BPY_MISSING.format(exe=sys.executable, error=f"{type(e).__name__}: {e}"),
                    pytrace=False)
    return bpy


@pytest.fixture(scope="module")
def addon():
    """The add-on registered from the source tree (plugin_blender), unregistered afterwards."""
    require_bpy()
    import plugin_blender

    plugin_blender.register()
    yield plugin_blender
    plugin_blender.unregister()


@pytest.fixture
def scene(addon):
    """An empty factory-default scene; returns bpy.context."""
    import bpy

    bpy.ops.wm.read_factory_settings(use_empty=True)
    return bpy.context


def write_csv(path, points, columns=None, delimiter=","):
    """Write points with an optional header row (numpy only, independent of torus_core.io)."""
    header = delimiter.join(columns) if columns else ""
    np.savetxt(path, points, delimiter=delimiter, header=header, comments="", fmt="%.17g")
    return Path(path)


def flat_cloud(n=600, seed=0):
    """(points (n, 6), columns x..vz): a flat torus in R^6,
    (cos a, sin a, cos b, sin b, cos(a + b), sin(a + b)).

    The angles are jittered-grid samples (one random point in each of 30 x n/30 cells, rows
    shuffled): as random as uniform sampling but without the clumps and holes that can make a
    600-point cloud too uneven to mesh, so the Blender tests do not hinge on the seed.
    """
    rng = np.random.default_rng(seed)
    nu = 30
    nv = max(n // nu, 1)
    i, j = np.meshgrid(np.arange(nu), np.arange(nv), indexing="ij")
    a = 2 * np.pi * (i.ravel() + rng.uniform(0.1, 0.9, nu * nv)) / nu
    b = 2 * np.pi * (j.ravel() + rng.uniform(0.1, 0.9, nu * nv)) / nv
    points = np.column_stack([np.cos(a), np.sin(a), np.cos(b), np.sin(b), np.cos(a + b),
                              np.sin(a + b)])
    points = points[rng.permutation(len(points))][:n]
    return points, ["x", "y", "z", "vx", "vy", "vz"]


def sphere_cloud(n=600, seed=0):
    """(n, 3) points on the unit sphere: not a torus."""
    rng = np.random.default_rng(seed)
    p = rng.normal(size=(n, 3))
    return p / np.linalg.norm(p, axis=1, keepdims=True)


def grid_torus(nu=32, nv=16, R=2.0, r=0.7):
    """A torus of revolution as a (u, v) grid with every face's normal pointing outwards.

    Returns (points (nu*nv, 3), faces (2*nu*nv, 3), uv (nu*nv, 2), toroidal (nu,), poloidal
    (nv,)). The orientation is checked here against the tube's outward direction.
    """
    i, j = np.meshgrid(np.arange(nu), np.arange(nv), indexing="ij")
    a, b = 2 * np.pi * i / nu, 2 * np.pi * j / nv
    pts = np.stack([(R + r * np.cos(b)) * np.cos(a), (R + r * np.cos(b)) * np.sin(a),
                    r * np.sin(b)], -1).reshape(-1, 3)
    v00 = i * nv + j
    v10 = ((i + 1) % nu) * nv + j
    v01 = i * nv + (j + 1) % nv
    v11 = ((i + 1) % nu) * nv + (j + 1) % nv
    faces = np.concatenate([np.stack([v00, v10, v11], -1).reshape(-1, 3),
                            np.stack([v00, v11, v01], -1).reshape(-1, 3)])
    t = pts[faces]
    normal = np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0])
    centre = t.mean(axis=1)
    phi = np.arctan2(centre[:, 1], centre[:, 0])
    outward = centre - np.stack([R * np.cos(phi), R * np.sin(phi), 0 * phi], -1)
    side = np.sign(np.einsum("ij,ij->i", normal, outward))
    if side.mean() < 0:
        faces = faces[:, ::-1].copy()
        side = -side
    assert np.all(side != 0) and abs(side.sum()) == len(side), "grid faces not all outward"
    uv = np.stack([i / nu, j / nv], -1).reshape(-1, 2).astype(np.float64)
    return pts, faces, uv, v00[:, 0].copy(), v00[0, :].copy()


def point_values(mesh, name, data_type='FLOAT'):
    """(N,) values of POINT attribute ``name`` (float32 or int32), checking domain and type."""
    attr = mesh.attributes[name]
    assert (attr.domain, attr.data_type) == ('POINT', data_type), name
    out = np.empty(len(attr.data), np.float32 if data_type == 'FLOAT' else np.int32)
    attr.data.foreach_get("value", out)
    return out


def new_objects_since(before):
    """Names of objects created since the set ``before`` of names."""
    import bpy

    return sorted(set(o.name for o in bpy.data.objects) - set(before))


def build_extension(output_dir, *extra):
    """Run ``python -m plugin_blender.build`` offline; returns the written .zip paths."""
    cmd = [sys.executable, "-m", "plugin_blender.build", "--offline", "-o", str(output_dir),
           *extra]
    proc = subprocess.run(cmd, cwd=REPO, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, f"build failed: {proc.stderr}"
    return [Path(line) for line in proc.stdout.split()]


@pytest.fixture(scope="session")
def built_extension(tmp_path_factory):
    """The extension .zip built once per session with only torus_core bundled (--no-deps):
    tests never download, and Blender here has scipy from the venv already."""
    out = tmp_path_factory.mktemp("extension-dist")
    (zip_path,) = build_extension(out, "--no-deps")
    return zip_path


def blender_ext_script() -> Path:
    """Blender's own extension command-line tool (validate/build) inside the bpy module."""
    bpy = require_bpy()
    script = Path(bpy.utils.system_resource('SCRIPTS')) / "addons_core" / "bl_pkg" / "cli" / \
        "blender_ext.py"
    assert script.exists(), f"Blender's blender_ext.py not found at {script}"
    return script
