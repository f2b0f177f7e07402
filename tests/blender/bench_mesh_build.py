"""Timing of writing a mesh into Blender: foreach_set (what the add-on does) vs from_pydata.

Not a test (no timing asserts in unit tests); run by hand:

    .venv-bpy-5.0.1/bin/python tests/blender/bench_mesh_build.py [n_vertices]

It builds a (u, v) grid torus with about n vertices both ways and prints the seconds.
"""
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))


def main(n=100_000):
    import bpy
    from blender_support import grid_torus
    from torus_core import TorusMesh

    from plugin_blender import mesh_object

    nu = int(round((n * 2) ** 0.5))
    nv = max(3, n // nu)
    pts, faces, uv, tor, pol = grid_torus(nu, nv)
    torus = TorusMesh(vertices=pts, faces=faces, uv=uv, columns=["x", "y", "z"],
                      toroidal_cycle=tor, poloidal_cycle=pol)
    t0 = time.perf_counter()
    mesh_object.build_mesh("foreach_set", torus, ["x", "y", "z"], [0, 1, 2])
    t1 = time.perf_counter()
    plain = bpy.data.meshes.new("from_pydata")
    plain.from_pydata(pts.tolist(), [], faces.tolist())
    plain.update()
    t2 = time.perf_counter()
    print(f"{len(pts)} vertices, {len(faces)} triangles")
    print(f"build_mesh (foreach_set, with attributes, UVs, seams, sides): {t1 - t0:.3f} s")
    print(f"from_pydata (geometry only):                                 {t2 - t1:.3f} s")


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 100_000)
