"""Figure of docs/surface-model.md: states sampled on a meshed CR3BP torus.

    PYTHONPATH=. python scripts/figure_surface_model.py [OUT.png]

Earth-Moon L2 southern halo torus (generator defaults of the docs example), 3000 trajectory
points meshed with a time column; left: the mesh (x, y, z) with 400 smooth-model states at
random (u, v); right: relative Jacobi deviation of 1000 random states, smooth vs linear model.
"""
import sys

import numpy as np


def main(out="docs/img/surface-model.png"):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    sys.path.insert(0, "benchmarks")
    from bench_surface_model import make_circle

    import torus_core as tc
    from torus_core.datasets import qp_torus
    from torus_core.datasets.cr3bp import jacobi
    from torus_core.mesh_model import fit_models

    circle = make_circle("earth-moon")
    s = qp_torus.sample_torus(circle, 3000, sampling="trajectory")
    mesh = tc.mesh_torus(s.points, columns=s.columns)
    mesh.data, mesh.time_column = {"t": s.time[mesh.input_index]}, "t"
    fit_models(mesh)
    rng = np.random.default_rng(0)
    shown = mesh.evaluate(rng.random((400, 2)))
    q = rng.random((1000, 2))
    c0 = np.mean(circle.jacobi)
    dev = {m: np.abs(jacobi(mesh.evaluate(q, model=m), circle.mu) - c0) / c0
           for m in ("smooth", "linear")}
    fig = plt.figure(figsize=(12, 5.2), dpi=100)
    ax = fig.add_subplot(1, 2, 1, projection="3d")
    v = mesh.vertices
    ax.plot_trisurf(v[:, 0], v[:, 1], v[:, 2], triangles=mesh.faces, color="#b8c4d6",
                    edgecolor="#7f8fa6", linewidth=0.1, alpha=0.35)
    ax.scatter(shown[:, 0], shown[:, 1], shown[:, 2], s=6, c="#d62728", depthshade=False,
               label="400 sampled states (smooth model)")
    ax.set_xlabel("x"), ax.set_ylabel("y"), ax.set_zlabel("z")
    ax.set_title("Earth-Moon L2 halo torus, 3000 points: mesh and sampled states")
    ax.legend(loc="upper left", fontsize=8)
    ax.view_init(elev=22, azim=-60)
    ax2 = fig.add_subplot(1, 2, 2)
    bins = np.logspace(-16, -4, 49)
    for m, color in (("smooth", "#d62728"), ("linear", "#1f77b4")):
        ax2.hist(np.maximum(dev[m], 1e-16), bins=bins, color=color, alpha=0.7,
                 label=f"{m}: median {np.median(dev[m]):.1e}")
    ax2.set_xscale("log")
    ax2.set_xlabel("relative Jacobi-constant deviation |C - C0| / C0")
    ax2.set_ylabel("states (of 1000 random (u, v))")
    ax2.set_title("the same (u, v), two models")
    ax2.legend()
    fig.tight_layout()
    fig.savefig(out)
    print(f"wrote {out}")


if __name__ == "__main__":
    main(*sys.argv[1:])
