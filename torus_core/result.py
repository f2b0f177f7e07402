"""The result object of :func:`torus_core.mesh_torus`."""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

__all__ = ["TorusMesh"]


@dataclass
class TorusMesh:
    """A closed, consistently oriented triangle mesh of a sampled 2-torus.

    Attributes
    ----------
    vertices : (N, D) float64, the input points themselves (not copies that drift)
    faces : (F, 3) int64, consistently oriented triangles indexing ``vertices``
    uv : (N, 2) float64 in [0, 1), the doubly periodic parameterization (R^2 / Z^2)
    columns : list of D str, coordinate names (``x, y, z, vx, vy, vz`` or ``dim_0 ...``)
    toroidal_cycle : (L,) int64, vertex indices of the longer non-trivial graph cycle (closed:
        the last vertex connects back to the first)
    poloidal_cycle : (M,) int64, the shorter non-trivial cycle
    graph_edges : (E, 2) int64, edges of the symmetric k-nearest-neighbour graph
    input_index : (N,) int64, row of the input that each vertex is (identity unless exact
        duplicate input rows were merged)
    diagnostics : dict, graph size, cycle lengths, solver residuals, per-stage times, ...
    projection : str, the three coordinates to show by default (``"x,vy,z"``, ``"0,1,2"`` or
        ``"pca"``): chosen at mesh time and recorded in the PLY / NPZ files, so that pictures
        and exports of a file show what its author chose
    data : {name: (N,) float64}, per-vertex columns that are not geometry (Jacobi constant,
        time, labels): they travel with the points but did not enter the graph
    time_column : name of the time column in ``data`` (one trajectory), or None
    models : fitted continuous models ({"smooth": FourierSurface} and/or {"phase": PhaseModel};
        see :mod:`torus_core.mesh_model`), stored with the mesh
    """

    vertices: np.ndarray
    faces: np.ndarray
    uv: np.ndarray
    columns: list
    toroidal_cycle: np.ndarray
    poloidal_cycle: np.ndarray
    graph_edges: np.ndarray = field(default_factory=lambda: np.zeros((0, 2), np.int64))
    input_index: np.ndarray | None = None
    diagnostics: dict = field(default_factory=dict)
    projection: str = "0,1,2"
    data: dict = field(default_factory=dict)
    time_column: str | None = None
    models: dict = field(default_factory=dict)

    def __post_init__(self):
        self.vertices = np.asarray(self.vertices, dtype=np.float64)
        self.faces = np.asarray(self.faces, dtype=np.int64).reshape(-1, 3)
        self.uv = np.asarray(self.uv, dtype=np.float64).reshape(-1, 2)
        self.columns = [str(c) for c in self.columns]
        self.toroidal_cycle = np.asarray(self.toroidal_cycle, dtype=np.int64)
        self.poloidal_cycle = np.asarray(self.poloidal_cycle, dtype=np.int64)
        self.graph_edges = np.asarray(self.graph_edges, dtype=np.int64).reshape(-1, 2)
        if self.input_index is None:
            self.input_index = np.arange(len(self.vertices), dtype=np.int64)
        self.input_index = np.asarray(self.input_index, dtype=np.int64)

    @property
    def n_vertices(self) -> int:
        return len(self.vertices)

    @property
    def dimension(self) -> int:
        return self.vertices.shape[1]

    def projected(self, spec="0,1,2"):
        """(N, 3) viewing coordinates and their labels; see :func:`torus_core.project`."""
        from .projection import project

        return project(self.vertices, self.columns, spec)

    def evaluate(self, uv, model="smooth", phases=False):
        """(M, D) float64 states at (M, 2) parameters: (u, v) in turns, or with ``phases`` the
        dynamical phases (theta_1, theta_2) in rad. ``model``: "smooth" (a Fourier model of the
        embedding; fitted on first use when the mesh has none, see
        :func:`torus_core.mesh_model.fit_models`) or "linear" (barycentric on the mesh)."""
        from .mesh_model import evaluate

        return evaluate(self, uv, model=model, phases=phases)

    def validate(self):
        """:func:`torus_core.validate` of this mesh, with the fold judgement the pipeline used
        (:func:`torus_core.validation.as_judged_when_meshed`: a coarse thin tube is judged in
        its unrolled chart, not by the dihedral test)."""
        from .validation import as_judged_when_meshed, validate

        return as_judged_when_meshed(validate(self.vertices, self.faces), self.diagnostics,
                                     self.vertices, self.faces)[0]
