"""torus_core: closed, consistently oriented triangle meshes of sampled 2-tori in R^D.

The method of Basile, Tricoche and Lo (AAS 24-493), after Tewari, Gotsman and Gortler (2006):
k-nearest-neighbour graph -> minimum cycle basis -> harmonic one-forms -> doubly periodic (u, v)
parameterization -> Delaunay triangulation of the flat torus -> mesh on the original points ->
embedding-agnostic sidedness -> down-projection for viewing.

Public API
----------
mesh_torus(points, k=..., ...) -> TorusMesh
validate(vertices, faces) -> ValidationReport
orient_faces(faces) -> (oriented_faces, flipped, component)
project(vertices, columns, spec) -> (points3, labels)
read_points, read_mesh, write_mesh (torus_core.io)
"""
__version__ = "0.1.0"

from .errors import (DisconnectedGraphError, FileFormatError, InputError, NonManifoldError,
                     NonOrientableError, NotATorusError, ParameterizationFoldError,
                     TorusMeshError)
from .io import read_mesh, read_points, write_mesh
from .orientation import orient_faces
from .pipeline import DEFAULT_K, mesh_torus
from .projection import face_sides, project
from .result import TorusMesh
from .validation import ValidationReport, validate

__all__ = [
    "mesh_torus", "DEFAULT_K", "TorusMesh", "validate", "ValidationReport", "orient_faces",
    "project", "face_sides", "read_points", "read_mesh", "write_mesh", "TorusMeshError",
    "InputError", "FileFormatError", "DisconnectedGraphError", "NotATorusError",
    "ParameterizationFoldError", "NonOrientableError", "NonManifoldError",
]
