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
                     NonOrientableError, NotATorusError, OutputError, ParameterizationFoldError,
                     TorusMeshError, UnderSampledError)

# The rest is imported on first use (PEP 562), so ``torus-mesh`` starts its error guard before
# numpy and scipy load (Ctrl-C during start-up is then one line, not a traceback).
_LAZY = {
    "read_mesh": "io", "read_points": "io", "write_mesh": "io", "orient_faces": "orientation",
    "face_sides": "projection", "project": "projection", "TorusMesh": "result",
    "ValidationReport": "validation", "validate": "validation", "DEFAULT_K": "pipeline",
    "mesh_torus": "pipeline",
}


def __getattr__(name):
    if name in _LAZY:
        import importlib

        value = getattr(importlib.import_module(f".{_LAZY[name]}", __name__), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__():
    return sorted(set(globals()) | set(_LAZY))


__all__ = [
    "mesh_torus", "DEFAULT_K", "TorusMesh", "validate", "ValidationReport", "orient_faces",
    "project", "face_sides", "read_points", "read_mesh", "write_mesh", "TorusMeshError",
    "InputError", "FileFormatError", "OutputError", "DisconnectedGraphError", "NotATorusError",
    "ParameterizationFoldError", "NonOrientableError", "NonManifoldError", "UnderSampledError",
]
