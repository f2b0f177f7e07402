"""Embedding-agnostic sidedness: consistent orientation propagated over triangle adjacency.

The paper's rule: give a seed triangle an arbitrary vertex order, then propagate so that any
two triangles sharing an edge traverse it in opposite directions. Only the face list is used,
never coordinates, so it works the same in any embedding dimension and for meshes made
elsewhere. Implemented without Python loops over faces: the face adjacency graph's BFS tree
(scipy) carries a parity "flip relative to parent", and the flip of every face is the XOR of
parities along its tree path, computed by pointer jumping. The mesh helpers it uses (edges,
half-edges, their convention) are in :mod:`torus_core.topology`.
"""
from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import breadth_first_order, connected_components

from ._tree import path_to_root_reduce
from .errors import NonManifoldError, NonOrientableError
from .topology import MeshEdges, check_faces, mesh_edges

__all__ = ["orient_faces", "orientation_flips"]


def orient_faces(faces, edges: MeshEdges | None = None):
    """Consistently orient a triangle mesh by propagation over face adjacency.

    The first face of each connected component keeps its vertex order; every other face is
    reversed where needed so that neighbours traverse each shared edge in opposite directions.

    Parameters
    ----------
    faces : (F, 3) int array
    edges : optional :func:`torus_core.topology.mesh_edges` of ``faces``, when the caller has
        it already

    Returns
    -------
    oriented : (F, 3) int64, the faces with some rows reversed
    flipped : (F,) bool, which rows were reversed
    component : (F,) int64, connected component label of each face (over shared edges)

    Raises
    ------
    NonManifoldError if an edge is shared by more than two faces.
    NonOrientableError if no consistent orientation exists (Moebius strip, Klein bottle, ...).
    """
    f = check_faces(faces)
    flip, comp = _propagate(f, edges, components=True)
    out = f.copy()
    out[flip] = out[flip][:, ::-1]
    return out, flip, comp


def orientation_flips(faces, edges: MeshEdges | None = None) -> np.ndarray:
    """(F,) bool: the rows :func:`orient_faces` reverses, without the component labels (on a
    mesh that is already consistent, a Delaunay mesh, that is one test over its edges).
    Same arguments and errors."""
    return _propagate(check_faces(faces), edges, components=False)[0]


def _propagate(f, edges, components):
    """(flip (F,) bool, component (F,) int64 or None unless ``components``) for the checked
    faces ``f`` (F, 3) int64 (:func:`orient_faces`)."""
    nf = len(f)
    if nf == 0:
        return np.zeros(0, bool), np.zeros(0, np.int64)
    e = mesh_edges(f) if edges is None else edges
    f1, f2, same, counts = e.f1, e.f2, e.same_direction, e.counts
    if np.any(counts > 2):
        raise NonManifoldError(
            f"{int(np.sum(counts > 2))} edge(s) are shared by more than two faces; "
            "orientation is only defined on edge-manifold meshes"
        )
    comp = None
    if components or same.any():
        inner = sp.csr_matrix((np.ones(len(f1) * 2), (np.r_[f1, f2], np.r_[f2, f1])),
                              shape=(nf, nf))
        comp = connected_components(inner, directed=False)[1].astype(np.int64)
    if not same.any():  # already consistent: the propagation flips nothing
        return np.zeros(nf, bool), comp
    # A virtual root node nf is linked to the lowest-index face of every component, so one BFS
    # covers all components and each component's seed face keeps its vertex order.
    first_face = np.full(comp.max() + 1, nf)
    np.minimum.at(first_face, comp, np.arange(nf))
    rows = np.r_[f1, f2, np.full(len(first_face), nf)]
    cols = np.r_[f2, f1, first_face]
    data = np.r_[same + 1, same + 1, np.ones(len(first_face))].astype(np.int8)
    adj = sp.csr_matrix((data, (rows, cols)), shape=(nf + 1, nf + 1))
    _, pred = breadth_first_order(adj, nf, directed=False, return_predecessors=True)
    parent = pred[:nf].astype(np.int64)
    parent[parent == nf] = np.arange(nf)[parent == nf]
    parent[parent < 0] = np.arange(nf)[parent < 0]
    rel = np.asarray(adj[np.arange(nf), parent]).reshape(-1) == 2  # same direction as parent
    rel[parent == np.arange(nf)] = False
    flip = path_to_root_reduce(parent, rel, op="xor")
    bad = same ^ flip[f1] ^ flip[f2]
    if np.any(bad):
        raise NonOrientableError(
            f"the mesh is not orientable: {int(bad.sum())} adjacent face pair(s) disagree "
            "whichever way faces are flipped (a Moebius strip or Klein bottle in the mesh)"
        )
    return flip, comp
