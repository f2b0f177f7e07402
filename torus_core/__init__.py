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

# The rest of the public API is imported on first use (PEP 562), so that ``torus-mesh --version``
# and ``import torus_core.errors`` do not pay for scipy.
_LAZY = {
    "mesh_torus": "pipeline", "DEFAULT_K": "pipeline", "TorusMesh": "result",
    "validate": "validation", "ValidationReport": "validation", "orient_faces": "orientation",
    "project": "projection", "face_sides": "projection", "read_points": "io",
    "read_mesh": "io", "write_mesh": "io",
}


def __getattr__(name):
    if name in _LAZY:
        from importlib import import_module

        value = getattr(import_module(f".{_LAZY[name]}", __name__), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__():
    return sorted(set(globals()) | set(_LAZY))


__all__ = [
    "mesh_torus", "DEFAULT_K", "TorusMesh", "validate", "ValidationReport", "orient_faces",
    "project", "face_sides", "read_points", "read_mesh", "write_mesh", "TorusMeshError",
    "InputError", "FileFormatError", "DisconnectedGraphError", "NotATorusError",
    "ParameterizationFoldError", "NonOrientableError", "NonManifoldError",
]
