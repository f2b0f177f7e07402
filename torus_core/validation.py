"""Topological and geometric checks of a triangle mesh in any dimension.

``validate(vertices, faces)`` answers: is it closed, manifold, consistently oriented, connected,
of genus 1, using every vertex, and free of folds? Fold detection needs no ground truth: across
every edge shared by two consistently oriented faces, the two opposite vertices must lie on
opposite sides of the edge (dihedral angle above 90 degrees); where they lie on the same side
the surface is folded over itself (:func:`torus_core.topology.folded_edges`).
"""
from __future__ import annotations

from dataclasses import asdict, dataclass, replace

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components

from .errors import InputError, NonManifoldError, NonOrientableError
from .orientation import orient_faces
from .parameterization import wrap
from .topology import MeshEdges, check_faces, folded_across, mesh_edges

__all__ = ["ValidationReport", "validate", "count_parameter_folds", "as_judged_when_meshed"]


@dataclass(frozen=True)
class ValidationReport:
    """Result of :func:`validate`. ``is_torus`` sums up the checks that matter for this project."""

    n_vertices: int
    n_faces: int
    n_edges: int
    euler_characteristic: int
    closed: bool
    edge_manifold: bool
    vertex_manifold: bool
    orientable: bool
    consistently_oriented: bool
    n_components: int
    genus: int | None
    unreferenced_vertices: int
    degenerate_faces: int
    duplicate_faces: int
    folded_edges: int

    @property
    def all_vertices_used(self) -> bool:
        return self.unreferenced_vertices == 0

    @property
    def is_torus(self) -> bool:
        """Closed, manifold, consistently oriented, connected genus-1 mesh on every vertex, no folds."""
        return (
            self.closed and self.edge_manifold and self.vertex_manifold
            and self.consistently_oriented and self.n_components == 1
            and self.euler_characteristic == 0 and self.genus == 1
            and self.unreferenced_vertices == 0 and self.degenerate_faces == 0
            and self.duplicate_faces == 0 and self.folded_edges == 0
        )

    def as_dict(self) -> dict:
        d = asdict(self)
        d["all_vertices_used"] = self.all_vertices_used
        d["is_torus"] = self.is_torus
        return d

    def summary(self) -> str:
        """Human-readable multi-line summary (what ``torus-mesh check`` prints)."""
        yes = lambda b: "yes" if b else "NO"  # noqa: E731
        lines = [
            f"vertices: {self.n_vertices}  faces: {self.n_faces}  edges: {self.n_edges}",
            f"Euler characteristic: {self.euler_characteristic}  genus: {self.genus}",
            f"closed (every edge in two faces): {yes(self.closed)}",
            f"edge-manifold: {yes(self.edge_manifold)}  vertex-manifold: {yes(self.vertex_manifold)}",
            f"orientable: {yes(self.orientable)}  consistently oriented: {yes(self.consistently_oriented)}",
            f"connected components: {self.n_components}",
            f"unreferenced vertices: {self.unreferenced_vertices}  degenerate faces: "
            f"{self.degenerate_faces}  duplicate faces: {self.duplicate_faces}",
            f"folded edges (dihedral side test): {self.folded_edges}",
            f"closed genus-1 torus on all vertices: {yes(self.is_torus)}",
        ]
        return "\n".join(lines)


def as_judged_when_meshed(report: ValidationReport, diagnostics: dict, vertices, faces):
    """The report with the fold judgement the pipeline used, and a note saying so (or None).

    A mesh made by the tube winding (:mod:`torus_core.tube_winding`: a coarse thin tube, about
    9-17 points around its thin loop) was judged for folds in the tube unrolled into a flat
    chart, because a correct mesh of so coarse a tube has faces that bend by more than the
    dihedral test's 90 degrees. When ``diagnostics`` (the mesh's own) say it was made so, and
    the dihedral folds are the only thing the report finds, the chart's fold test is run again
    on ``vertices`` (N, D) and ``faces`` (F, 3) (:func:`torus_core.tube_winding.
    chart_folded_edges`, in the metric of :func:`torus_core.topology.fold_metric`): the
    report's ``folded_edges`` becomes the chart's count and the note names the dihedral count.
    Any other report is returned as it is, with None.
    """
    from .topology import fold_metric
    from .tube_winding import chart_folded_edges

    made = diagnostics.get("tube_winding") if isinstance(diagnostics, dict) else None
    if (not report.folded_edges or diagnostics.get("cycles") != "tube winding"
            or not isinstance(made, dict) or "frame_neighbours" not in made
            or not replace(report, folded_edges=0).is_torus):
        return report, None
    folds = chart_folded_edges(fold_metric(np.asarray(vertices, dtype=np.float64)), faces,
                               made["frame_neighbours"])
    if folds is None:
        return report, None
    there = "where it has no folds" if folds == 0 else f"where {folds} edge(s) fold"
    return replace(report, folded_edges=folds), (
        f"note: the {report.folded_edges} dihedral fold(s) are sharp bends of a coarse thin "
        f"tube: this mesh was made by the tube winding and is judged in the unrolled tube, "
        f"{there} (docs/robustness.md)")


def count_parameter_folds(faces, angles, period=2 * np.pi) -> int:
    """Number of faces whose orientation in periodic 2D coordinates disagrees with the majority.

    ``angles`` is (N, 2), e.g. the true torus angles of synthetic data (period 2 pi) or the
    (u, v) parameterization (period 1). Each triangle is unwrapped around its first vertex.
    """
    f = check_faces(faces)
    a = np.asarray(angles, dtype=np.float64)
    t = a[f]
    d1 = wrap(t[:, 1] - t[:, 0], period)
    d2 = wrap(t[:, 2] - t[:, 0], period)
    s = np.sign(d1[:, 0] * d2[:, 1] - d1[:, 1] * d2[:, 0])
    majority = 1.0 if np.sum(s > 0) >= np.sum(s < 0) else -1.0
    return int(np.sum(s != majority))


def _vertex_manifold(f, n, h1, h2, closed_consistent=False) -> bool:
    """Every vertex's faces form one fan (edge-manifold mesh; h1, h2 the half-edge pairs).

    Corners of one vertex are linked when their faces share an edge at that vertex; the vertex
    is manifold when its corners form one connected piece. On a closed, consistently oriented
    mesh (``closed_consistent``) the links are a permutation of the corners (around each
    vertex, to the corner across the half-edge leaving it), whose cycles are the fans: they
    are labelled by pointer jumping instead of a graph search."""
    if len(f) == 0:
        return True
    src = f.reshape(-1)
    if closed_consistent:
        twin = np.empty(len(src), np.int64)
        twin[h1], twin[h2] = h2, h1
        following = (3 * np.arange(len(f))[:, None] + [1, 2, 0]).reshape(-1)  # corner c + 1
        step = np.take(following, twin)  # the twin's target is the corner's vertex
        label = np.arange(len(src))
        # after round r, label = the smallest corner among the next 2^r along the cycle
        # (step jumps 2^r); once a round changes nothing, it is the cycle's smallest corner
        while True:
            nxt = np.minimum(label, np.take(label, step))
            if np.array_equal(nxt, label):
                break
            label, step = nxt, np.take(step, step)
        fans = src[label == np.arange(len(src))]
        return bool(np.all(np.bincount(fans, minlength=n) <= 1))
    # half-edge h = 3 face + c runs from corner c to corner c + 1; the shared edge links the
    # corners of its two end vertices in the two faces
    nxt = 3 * (h1 // 3) + (h1 % 3 + 1) % 3  # corner (flat index) of the edge's far end in face 1
    nxt2 = 3 * (h2 // 3) + (h2 % 3 + 1) % 3
    same = src[h1] == src[h2]
    # corner of vertex src[h1] in face 2, and of vertex src[nxt] in face 2
    a2 = np.where(same, h2, nxt2)
    b2 = np.where(same, nxt2, h2)
    k = len(src)
    g = sp.csr_matrix((np.ones(2 * len(h1)), (np.r_[h1, nxt], np.r_[a2, b2])), shape=(k, k))
    ncomp, lab = connected_components(g, directed=False)
    comp_owner = np.full(ncomp, -1)
    comp_owner[lab] = src
    return bool(np.all(np.bincount(comp_owner, minlength=n) <= 1))


def validate(vertices, faces, *, fold_scale="auto", edges: MeshEdges | None = None
             ) -> ValidationReport:
    """Check a triangle mesh: closedness, manifoldness, orientation, components, genus, folds.

    Parameters
    ----------
    vertices : (N, D) float array (D >= 2); only used for the fold test and the vertex count
    faces : (F, 3) int array of indices into ``vertices``
    fold_scale : "auto" (the fold test after :func:`torus_core.graph.auto_scale`) or None
        (the vertices are already in the metric to judge folds in)
    edges : optional :func:`torus_core.topology.mesh_edges` of ``faces``, when the caller has
        it already

    Returns
    -------
    ValidationReport
    """
    v = np.asarray(vertices, dtype=np.float64)
    if v.ndim != 2:
        raise InputError(f"vertices must be an (N, D) array, got shape {v.shape}")
    f = check_faces(faces)
    n = len(v)
    if f.size and f.max() >= n:
        raise InputError(f"faces index vertex {int(f.max())} but there are only {n} vertices")
    degenerate = int(np.sum((f[:, 0] == f[:, 1]) | (f[:, 1] == f[:, 2]) | (f[:, 0] == f[:, 2])))
    # each face's vertices in increasing order, as np.sort(f, axis=1) but 3x faster
    a, b, c = f[:, 0], f[:, 1], f[:, 2]
    lo, hi = np.minimum(np.minimum(a, b), c), np.maximum(np.maximum(a, b), c)
    mid = a + b + c - lo - hi
    duplicate = 0
    if len(f) and n ** 3 < np.iinfo(np.int64).max:  # one integer key per face: one sort
        key = np.sort((lo * n + mid) * n + hi)
        duplicate = int(np.sum(key[1:] == key[:-1]))
    elif len(f):
        o = np.lexsort((hi, mid, lo))
        sf = np.column_stack([lo, mid, hi])[o]
        duplicate = int(np.sum(np.all(sf[1:] == sf[:-1], axis=1)))
    if len(f):
        e = mesh_edges(f) if edges is None else edges
        same, counts, h1, h2, edges = e.same_direction, e.counts, e.h1, e.h2, e.edges
    else:
        edges, counts = np.zeros((0, 2), np.int64), np.zeros(0, np.int64)
    n_edges = len(edges)
    used = np.zeros(n, bool)
    used[f.reshape(-1)] = True
    unreferenced = int(n - used.sum())
    chi = int(used.sum()) - n_edges + len(f)
    closed = bool(len(f) > 0 and np.all(counts == 2))
    edge_manifold = bool(np.all(counts <= 2))
    vertex_manifold = edge_manifold and (not len(f) or _vertex_manifold(
        f, n, h1, h2, closed_consistent=closed and not same.any()))
    orientable = consistent = False
    n_components = 0
    folds = 0
    if len(f):
        # every used vertex lies on an edge, so components of the edge graph minus the
        # unused (isolated) vertices are the mesh's connected pieces
        g = sp.csr_matrix((np.ones(n_edges), (edges[:, 0], edges[:, 1])), shape=(n, n))
        n_components = connected_components(g, directed=False)[0] - unreferenced
    if edge_manifold and len(f):
        consistent = not bool(np.any(same))
        if consistent:
            orientable = True  # a consistent orientation is one
        else:
            try:
                orient_faces(f, edges=e)
                orientable = True
            except (NonOrientableError, NonManifoldError):
                orientable = False
        if orientable:
            # the fold test only needs the two faces of each edge, not their orientation
            folds = int(np.sum(folded_across(v, f, h1, h2, fold_scale)))
    genus = None
    if closed and orientable and n_components == 1:
        genus = (2 - chi) // 2
    return ValidationReport(
        n_vertices=n, n_faces=len(f), n_edges=n_edges, euler_characteristic=chi, closed=closed,
        edge_manifold=edge_manifold, vertex_manifold=vertex_manifold, orientable=orientable,
        consistently_oriented=consistent, n_components=int(n_components), genus=genus,
        unreferenced_vertices=unreferenced, degenerate_faces=degenerate,
        duplicate_faces=int(duplicate), folded_edges=folds,
    )
