"""Down-projection of D-dimensional vertices to three viewing coordinates.

The mesh never changes; only which three numbers are shown as X, Y, Z.
"""
from __future__ import annotations

from typing import Sequence

import numpy as np

from .errors import InputError

__all__ = ["parse_projection", "project", "pca_projection", "face_sides"]


def parse_projection(spec, columns: Sequence[str]) -> list[int] | str:
    """Turn ``"x,vy,z"``, ``"0,4,2"``, ``["x", 4, "z"]`` or ``"pca"`` into column indices.

    Returns a list of three indices into ``columns``, or the string ``"pca"``.
    """
    cols = list(columns)
    if spec is None:
        spec = [0, 1, 2]
    if isinstance(spec, str):
        if spec.strip().lower() == "pca":
            return "pca"
        spec = [s.strip() for s in spec.split(",")]
    items = list(spec)
    if len(items) != 3:
        raise InputError(f"a projection names exactly three coordinates, got {len(items)}: {items!r}"
                         " (e.g. --project x,vy,z or --project pca)")
    out = []
    for it in items:
        if isinstance(it, (int, np.integer)) or (isinstance(it, str) and it.lstrip("-").isdigit()
                                                  and it not in cols):
            i = int(it)
            if not 0 <= i < len(cols):
                raise InputError(f"projection index {i} is out of range: there are {len(cols)} "
                                 f"coordinates ({', '.join(cols)})")
            out.append(i)
        elif it in cols:
            out.append(cols.index(it))
        else:
            raise InputError(f"unknown coordinate {it!r} in projection; available: {', '.join(cols)}")
    if len(set(out)) < 3:  # the picture would be flat, silently
        raise InputError(f"the projection {','.join(map(str, items))} names coordinate "
                         f"{cols[max(out, key=out.count)]!r} twice; choose three different ones")
    return out


def pca_projection(vertices) -> tuple[np.ndarray, np.ndarray]:
    """Principal-component projection to 3D.

    Returns (points3 (N, 3) float64, axes (3, D) float64): ``points3 = (vertices - mean) @ axes.T``.
    """
    v = np.asarray(vertices, dtype=np.float64)
    c = v - v.mean(axis=0)
    _, _, vt = np.linalg.svd(c, full_matrices=False)
    axes = vt[:3]
    # fix the sign so the result is deterministic: largest |component| of each axis positive
    s = np.sign(axes[np.arange(len(axes)), np.argmax(np.abs(axes), axis=1)])
    axes = axes * s[:, None]
    p = c @ axes.T
    if p.shape[1] < 3:
        p = np.pad(p, ((0, 0), (0, 3 - p.shape[1])))
    return p, axes


def project(vertices, columns: Sequence[str] | None = None, spec="0,1,2"):
    """Project (N, D) vertices to (N, 3) viewing coordinates.

    Parameters
    ----------
    vertices : (N, D) float array
    columns : names of the D coordinates (default ``dim_0 .. dim_{D-1}``)
    spec : three names or indices (``"x,vy,z"``) or ``"pca"``

    Returns
    -------
    points3 : (N, 3) float64
    labels : list of three str, what each axis shows (``"pc1"`` ... for PCA)
    """
    v = np.asarray(vertices, dtype=np.float64)
    cols = list(columns) if columns is not None else [f"dim_{i}" for i in range(v.shape[1])]
    idx = parse_projection(spec, cols)
    if idx == "pca":
        p, _ = pca_projection(v)
        return p, ["pc1", "pc2", "pc3"]
    return v[:, idx].copy(), [cols[i] for i in idx]


def face_sides(points3, faces, view=None) -> np.ndarray:
    """Which side of each consistently oriented face is seen: +1 front, -1 back.

    With ``view`` (a 3-vector pointing from the scene towards the viewer) a face is front-facing
    when its normal points towards the viewer. Without it, a face is "front" when its normal points
    away from the centroid of the projected mesh, so regions where the down-projection turns the
    surface inside out read as -1.

    Returns (F,) int8 array of +1 / -1.
    """
    p = np.asarray(points3, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    t = p[f]
    normal = np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0])
    if view is None:
        ref = t.mean(axis=1) - p.mean(axis=0)
    else:
        ref = np.broadcast_to(np.asarray(view, dtype=np.float64), normal.shape)
    return np.where(np.einsum("ij,ij->i", normal, ref) >= 0, 1, -1).astype(np.int8)
