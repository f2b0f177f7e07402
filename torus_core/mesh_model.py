"""A meshed torus as a queryable model: geometry vs data columns, the fitted surface and phase
models, evaluation, and their storage next to the mesh.

- :func:`split_columns` picks the geometry columns (they enter the neighbour graph) and carries
  the others (Jacobi constant, time, labels) as per-point data.
- :func:`fit_models` fits the smooth surface (:mod:`torus_core.surface_model`) and, when the
  mesh has a time column, the frequencies and the dynamical-phase model
  (:mod:`torus_core.frequencies`).
- :func:`evaluate` is :meth:`TorusMesh.evaluate`.
- :func:`storage_arrays` / :func:`restore_storage` put data columns and models into an NPZ file
  and back; :func:`write_ply_sidecar` / :func:`read_ply_sidecar` do the same for a PLY file
  (``MESH.ply.model.npz`` next to it: float64 coefficients survive exactly, and PLY readers never
  see a huge header).
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .errors import FileFormatError, InputError

__all__ = ["ColumnSplit", "TIME_COLUMN_NAMES", "split_columns", "attach_data", "fit_models", "evaluate",
           "sample_parameters", "sample_states",
           "storage_arrays", "restore_storage", "sidecar_path", "write_ply_sidecar",
           "read_ply_sidecar", "ply_data_properties", "MODELS"]

MODELS = ("smooth", "linear")
#: Without ``time_column`` (None), the first column with one of these names (any case) is the
#: time column: sample times are never a coordinate of a compact torus, and a generator CSV
#: with ``--extra-columns`` (jacobi, t) must not be meshed with t as an eighth coordinate.
TIME_COLUMN_NAMES = ("t", "time")
_DATA_PREFIX = "data__"


@dataclass
class ColumnSplit:
    """Geometry and data columns of a table of points.

    geometry : (N, D) float64, the columns that enter the graph; columns : their D names
    data : {name: (N,) float64}, the other columns, in file order
    time_column : name of the time column (one of ``data``) or None
    """

    geometry: np.ndarray
    columns: list
    data: dict
    time_column: str | None = None


def _names(spec) -> list[str]:
    if spec is None:
        return []
    if isinstance(spec, str):
        return [t.strip() for t in spec.split(",") if t.strip()]
    return [str(t) for t in spec]


def split_columns(points, columns, geometry=None, time_column=None) -> ColumnSplit:
    """Select the geometry columns of (N, C) ``points`` named ``columns``.

    geometry : names or 0-based indices (list, or one comma-separated string); default: every
        column except the time column
    time_column : name or index of the time column (never geometry); None: the first column
        named as in :data:`TIME_COLUMN_NAMES` that ``geometry`` does not list, if any; "": none
    """
    pts = np.asarray(points, dtype=np.float64)
    cols = [str(c) for c in columns]

    def index(tok):
        if tok in cols:
            return cols.index(tok)
        try:
            i = int(tok)
        except ValueError:
            raise InputError(f"no column {tok!r}; the columns are {', '.join(cols)}") from None
        if not 0 <= i < len(cols):
            raise InputError(f"column index {i} is out of range (0..{len(cols) - 1})")
        return i

    wanted = _names(geometry)
    if time_column is None:
        named = [c for c in cols if c.lower() in TIME_COLUMN_NAMES and c not in wanted]
        time_column = named[0] if named else ""
    t_idx = None if time_column == "" else index(str(time_column))
    if wanted:
        g = [index(t) for t in wanted]
        if len(set(g)) != len(g):
            raise InputError(f"--columns names a column twice: {','.join(wanted)}")
        if t_idx is not None and t_idx in g:
            raise InputError(f"the time column {cols[t_idx]!r} cannot also be a geometry column")
    else:
        g = [i for i in range(len(cols)) if i != t_idx]
    data = {cols[i]: pts[:, i].copy() for i in range(len(cols)) if i not in g}
    return ColumnSplit(pts[:, g], [cols[i] for i in g], data,
                       None if t_idx is None else cols[t_idx])


def attach_data(mesh, split: ColumnSplit):
    """Copy the split's data columns onto ``mesh`` (rows follow ``mesh.input_index``)."""
    rows = mesh.input_index
    mesh.data = {k: np.asarray(v, dtype=np.float64)[rows] for k, v in split.data.items()}
    mesh.time_column = split.time_column
    return mesh


def fit_models(mesh):
    """Fit and attach the smooth model(s) of ``mesh``; returns ``mesh``.

    With a time column (``mesh.time_column``): the frequencies and the phase model X(theta)
    (:func:`torus_core.frequencies.fit_phase_model`); the smooth model in (u, v) is then
    X(theta(u, v)) through the fitted conjugacy. Without one: a Fourier surface in (u, v) fitted
    by orthogonal distance, the points' parameters refined with it
    (:func:`torus_core.surface_model.fit_fourier_surface`).
    Fit residuals go to ``mesh.diagnostics["surface_model"]``, with the
    :func:`~torus_core.surface_model.parameter_gap_ratio` of the points and, when the points
    leave gaps in which the model is unreliable, a ``warning``.
    """
    from .frequencies import fit_phase_model
    from .surface_model import fit_fourier_surface, gap_warning, parameter_gap_ratio

    models = dict(mesh.models)
    if mesh.time_column is not None:
        t = mesh.data[mesh.time_column]
        pm = fit_phase_model(mesh.vertices, mesh.uv, t, mesh.columns, mesh.toroidal_cycle)
        models["phase"] = pm
        mesh.diagnostics["surface_model"] = {
            "kind": "phase", "phase_surface": pm.surface.diagnostics,
            "conjugacy": pm.conjugacy.diagnostics, "frequencies": pm.frequencies.as_dict()}
    else:
        surface, _ = fit_fourier_surface(mesh.vertices, mesh.uv, mesh.columns)
        models["smooth"] = surface
        mesh.diagnostics["surface_model"] = {"kind": "fourier-uv", **surface.diagnostics}
    gaps = parameter_gap_ratio(mesh.uv)
    mesh.diagnostics["surface_model"]["parameter_gap_ratio"] = gaps
    if gap_warning(gaps):
        mesh.diagnostics["surface_model"]["warning"] = gap_warning(gaps)
    mesh.models = models
    return mesh


def evaluate(mesh, query, model: str = "smooth", phases: bool = False) -> np.ndarray:
    """(M, D) states of ``mesh`` at (M, 2) ``query``: (u, v) in turns, or with ``phases`` the
    dynamical phases (theta_1, theta_2) in rad (needs a time column). ``model``: "smooth"
    (fitted on first use when the mesh has none) or "linear" (barycentric on the mesh)."""
    from .surface_model import check_uv, evaluate_linear

    q = check_uv(query)
    if model not in MODELS:
        raise InputError(f"model must be one of {', '.join(MODELS)}, not {model!r}")
    if phases:
        if model != "smooth":
            raise InputError("states at dynamical phases come from the smooth model only")
        if "phase" not in mesh.models:
            if mesh.time_column is None:
                raise InputError("dynamical phases need a time column: mesh the points with "
                                 "--time-column (or set mesh.time_column and mesh.data)")
            fit_models(mesh)
        return mesh.models["phase"].evaluate(q)
    if model == "linear":
        return evaluate_linear(mesh.vertices, mesh.faces, mesh.uv, q)
    if "phase" in mesh.models:
        return mesh.models["phase"].evaluate_uv(q)
    if "smooth" not in mesh.models:
        fit_models(mesh)
        if "phase" in mesh.models:
            return mesh.models["phase"].evaluate_uv(q)
    return mesh.models["smooth"].evaluate(q)


def sample_parameters(pairs=None, grid=None, random=None, seed=0) -> np.ndarray:
    """(M, 2) parameters in turns from exactly one of: ``pairs`` (M, 2), ``grid`` (NU, NV): a
    regular grid over [0, 1)^2, or ``random`` N: uniform points (seeded by ``seed``)."""
    given = [pairs is not None, grid is not None, random is not None]
    if sum(given) != 1:
        raise InputError("give exactly one of: parameter pairs, a grid, or a random count")
    if pairs is not None:
        from .surface_model import check_uv

        return check_uv(pairs)
    if grid is not None:
        nu, nv = (int(g) for g in grid)
        if nu < 1 or nv < 1:
            raise InputError(f"a sampling grid needs positive counts, got {nu}x{nv}")
        u, v = np.meshgrid(np.arange(nu) / nu, np.arange(nv) / nv, indexing="ij")
        return np.column_stack([u.ravel(), v.ravel()])
    if int(random) < 1:
        raise InputError(f"the random count must be positive, got {random}")
    return np.random.default_rng(seed).random((int(random), 2))


def sample_states(mesh, turns, model: str = "smooth", phases: bool = False):
    """States of ``mesh`` at parameters ``turns`` (M, 2), as one table.

    phases False: ``turns`` are (u, v); True: dynamical phases theta / 2 pi (needs a time
    column). Returns (table (M, D + 2) float64, names): the D states named by the mesh's
    columns, then u, v or theta1, theta2 (rad).
    """
    turns = np.asarray(turns, dtype=np.float64).reshape(-1, 2)
    if phases:
        theta = 2 * np.pi * turns
        return (np.column_stack([evaluate(mesh, theta, model, phases=True), theta]),
                list(mesh.columns) + ["theta1", "theta2"])
    return (np.column_stack([evaluate(mesh, turns, model), turns]),
            list(mesh.columns) + ["u", "v"])


# --------------------------------------------------------------------------- storage

def storage_arrays(mesh) -> dict:
    """NPZ arrays holding the data columns, the time column's name and the fitted models."""
    from .frequencies import phase_model_arrays
    from .surface_model import model_arrays

    out = {}
    for k, v in mesh.data.items():
        out[_DATA_PREFIX + k] = np.asarray(v, dtype=np.float64)
    if mesh.data:
        out["data_columns"] = np.array(list(mesh.data), dtype=str)
    if mesh.time_column is not None:
        out["time_column"] = np.array(mesh.time_column)
    if "smooth" in mesh.models:
        out.update(model_arrays("smooth", mesh.models["smooth"]))
    if "phase" in mesh.models:
        out.update(phase_model_arrays(mesh.models["phase"]))
    return out


def restore_storage(mesh, arrays):
    """Inverse of :func:`storage_arrays` (``arrays``: an open NPZ or a dict); returns mesh."""
    from .frequencies import phase_model_from_arrays
    from .surface_model import model_from_arrays

    names = [str(c) for c in arrays["data_columns"]] if "data_columns" in arrays else []
    mesh.data = {k: np.asarray(arrays[_DATA_PREFIX + k], dtype=np.float64) for k in names}
    mesh.time_column = str(arrays["time_column"]) if "time_column" in arrays else None
    models = {}
    stored = model_from_arrays(arrays)
    if "smooth" in stored:
        models["smooth"] = stored["smooth"]
    pm = phase_model_from_arrays(arrays)
    if pm is not None:
        models["phase"] = pm
    mesh.models = models
    return mesh


def sidecar_path(ply_path) -> Path:
    """Where the models of ``MESH.ply`` live: ``MESH.ply.model.npz``."""
    p = Path(ply_path)
    return p.with_name(p.name + ".model.npz")


def ply_data_properties(mesh, taken=()) -> dict:
    """{PLY property name: (N,) float64} for the data columns (written as doubles after u, v):
    the column's name made PLY-safe, with ``_data`` appended when it collides with ``taken``
    (the geometry properties) or x, y, z, u, v."""
    import re

    used = set(taken) | {"x", "y", "z", "u", "v", "nx", "ny", "nz"}
    out = {}
    for k, v in mesh.data.items():
        name = re.sub(r"[^A-Za-z0-9_.\-]", "_", k) or "data"
        if not re.match(r"[A-Za-z_]", name):
            name = "c_" + name
        while name in used:
            name += "_data"
        used.add(name)
        out[name] = np.asarray(v, dtype=np.float64)
    return out


def write_ply_sidecar(ply_path, mesh, protect=()):
    """Write the data and models of ``mesh`` next to its PLY file (nothing when it has none;
    a stale sidecar of an earlier mesh is removed)."""
    from .io import AtomicWriter

    arrays = storage_arrays(mesh)
    side = sidecar_path(ply_path)
    if not mesh.models and not mesh.data:
        if side.exists():
            side.unlink()
        return None
    with AtomicWriter(side, protect) as fh:
        np.savez_compressed(fh, **arrays)
    return side


def read_ply_sidecar(ply_path, mesh):
    """Restore data and models from ``MESH.ply.model.npz`` when it exists; returns mesh."""
    side = sidecar_path(ply_path)
    if not side.exists():
        return mesh
    try:
        with np.load(side, allow_pickle=False) as z:
            arrays = {k: z[k] for k in z.files}
    except Exception as e:
        raise FileFormatError(f"{side}: not a readable model file ({e})") from None
    if "data_columns" in arrays:
        n = {len(arrays[_DATA_PREFIX + k]) for k in arrays["data_columns"]}
        if n and n != {mesh.n_vertices}:
            raise FileFormatError(f"{side}: belongs to a mesh of {n.pop()} vertices, not "
                                  f"{mesh.n_vertices}; delete it or re-mesh")
    return restore_storage(mesh, arrays)

