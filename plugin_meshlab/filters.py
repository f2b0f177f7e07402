"""The torus-mesh pipeline as MeshLab filters on a ``pymeshlab.MeshSet``.

Each function takes the MeshSet first, works on its current layer like a pymeshlab filter, and
returns a dict of measures. ``register()`` also makes them MeshSet methods
(``ms.generate_toroidal_mesh(k=12)``).

Custom attributes are always added through ``ms.current_mesh()`` *after* ``ms.add_mesh``: added
to a standalone ``pymeshlab.Mesh`` first, they made MeshLab's expression filters crash.

Never import bpy in a process that imported this module: pymeshlab loaded before bpy breaks bpy.
"""
from __future__ import annotations

import weakref
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import numpy as np

try:
    import pymeshlab
except ImportError as _e:  # pragma: no cover - exercised only without pymeshlab
    raise ImportError(
        f"plugin_meshlab's filters need pymeshlab ({_e}); install it with "
        "'pip install pymeshlab' (or 'pip install torus-mesh[meshlab]'). The PLY/.mlx export "
        "(plugin_meshlab.export, 'torus-mesh export-meshlab') works without it.") from _e

import torus_core
from torus_core.errors import InputError
from torus_core.io import read_points
from torus_core.projection import face_sides, project
from torus_core.result import TorusMesh

from .expressions import projection_expressions, side_colors
from .mlx import FILTERS, projection_steps
from .names import SIDE_ATTRIBUTE, attribute_names

__all__ = ["load_highdim_cloud", "generate_toroidal_mesh", "apply_coordinate_projection",
           "current_torus_mesh", "generate_sampled_states", "apply_steps", "layer_columns",
           "register", "FILTER_FUNCTIONS"]


@dataclass(frozen=True)
class _Layer:
    columns: tuple  # original column names, D
    attributes: tuple  # MeshLab attribute names, D
    toroidal_cycle: tuple = ()
    poloidal_cycle: tuple = ()


# MeshSet -> {mesh id: _Layer}: which custom attributes of a layer are the coordinates, in order
# (pymeshlab cannot list a mesh's custom attributes).
_LAYERS: "weakref.WeakKeyDictionary" = weakref.WeakKeyDictionary()


def _remember(ms, mesh_id: int, layer: _Layer):
    _LAYERS.setdefault(ms, {})[mesh_id] = layer


def layer_columns(ms, mesh_id: int | None = None) -> tuple[list[str], list[str]] | None:
    """(columns, attribute names) of a layer made by this module, or None.

    mesh_id : layer id (default: the current layer)
    """
    mid = ms.current_mesh_id() if mesh_id is None else mesh_id
    layer = _LAYERS.get(ms, {}).get(mid)
    return (list(layer.columns), list(layer.attributes)) if layer else None


def _has_attribute(mesh, name: str) -> bool:
    try:
        mesh.vertex_custom_scalar_attribute_array(name)
    except pymeshlab.PyMeshLabException:
        return False
    return True


def _layer(ms, columns) -> _Layer:
    """The coordinate attributes of the current layer: registered ones, or ``columns`` given."""
    mesh = ms.current_mesh()
    if columns is not None:
        names = [str(c) for c in columns]
        layer = _Layer(tuple(names), tuple(names))
    else:
        layer = _LAYERS.get(ms, {}).get(ms.current_mesh_id())
        if layer is None:
            raise InputError(
                f"layer {mesh.label()!r} has no known coordinate attributes: load it with "
                "load_highdim_cloud(ms, path), or pass columns=[...] naming its per-vertex custom "
                "scalar attributes (after an exported .mlx script, the column names)")
    missing = [a for a in layer.attributes if not _has_attribute(mesh, a)]
    if missing:
        raise InputError(f"layer {mesh.label()!r} has no per-vertex attribute named "
                         f"{', '.join(map(repr, missing))}; columns= must name its per-vertex "
                         "custom scalar attributes")
    return layer


def apply_steps(ms, steps) -> None:
    """Run filter-script steps (see :mod:`plugin_meshlab.mlx`) on ``ms`` through pymeshlab."""
    for key, params in steps:
        getattr(ms, FILTERS[key][1])(**params)


def load_highdim_cloud(ms, path, projection="0,1,2", delimiter=None, header="auto",
                       label: str | None = None) -> dict:
    """Add a layer holding a D-dimensional point cloud, made current.

    The vertices are the projected points (``projection``: three column names/indices or
    ``"pca"``); every coordinate is a per-vertex custom scalar attribute named by its column
    (see :mod:`plugin_meshlab.names` for names MeshLab cannot take as they are).

    path : CSV/TSV/text/.npy/.npz/.ply, read by :func:`torus_core.read_points`
    Returns {"mesh_id", "vertices_number", "dimension", "columns", "attributes", "projection"}.
    """
    points, columns = read_points(path, delimiter=delimiter, header=header)
    attrs = attribute_names(columns)
    p3, labels = project(points, columns, projection)
    ms.add_mesh(pymeshlab.Mesh(vertex_matrix=p3), label or Path(path).stem)
    mesh = ms.current_mesh()
    for j, name in enumerate(attrs):
        mesh.add_vertex_custom_scalar_attribute(np.ascontiguousarray(points[:, j]), name)
    _remember(ms, ms.current_mesh_id(), _Layer(tuple(columns), tuple(attrs)))
    return {"mesh_id": ms.current_mesh_id(), "vertices_number": int(len(points)),
            "dimension": int(points.shape[1]), "columns": list(columns), "attributes": attrs,
            "projection": labels}


def generate_toroidal_mesh(ms, k: int | None = None, scale="auto", triangulation="periodic",
                           seed: int = 0, columns: Sequence[str] | None = None,
                           progress=None) -> dict:
    """Mesh the current layer's D-dimensional cloud with :func:`torus_core.mesh_torus`.

    Uses all D coordinate attributes (not the 3 displayed ones). Adds a new layer, made current,
    with the faces (consistently oriented), the same positions as the cloud layer, the coordinate
    attributes, (u, v) as per-vertex texture coordinates, the per-face custom attribute ``side``
    (+1 front / -1 back, :func:`torus_core.face_sides` of the displayed positions) and face
    colours from it (:data:`plugin_meshlab.expressions.FRONT_RGB` / ``BACK_RGB``).

    k, scale, triangulation, seed, progress : passed to :func:`torus_core.mesh_torus`
    columns : attribute names to use when the layer was not made by :func:`load_highdim_cloud`
    Raises the core's errors (InputError, NotATorusError, ...) with their one-line messages.
    Returns {"mesh_id", "vertices_number", "faces_number", "k", "merged_duplicates",
    "front_faces", "back_faces", "toroidal_cycle", "poloidal_cycle" (vertex index arrays)}.
    """
    cloud = ms.current_mesh()
    layer = _layer(ms, columns)
    points = np.column_stack([cloud.vertex_custom_scalar_attribute_array(a)
                              for a in layer.attributes])
    mesh = torus_core.mesh_torus(points, k=k, scale=scale, columns=list(layer.columns),
                                 triangulation=triangulation, seed=seed, progress=progress)
    positions = cloud.vertex_matrix()[mesh.input_index]
    sides = face_sides(positions, mesh.faces)
    ms.add_mesh(pymeshlab.Mesh(vertex_matrix=positions,
                               face_matrix=mesh.faces.astype(np.int32),
                               v_tex_coords_matrix=mesh.uv,
                               f_color_matrix=side_colors(sides)),
                f"{cloud.label()} torus")
    out = ms.current_mesh()
    for j, name in enumerate(layer.attributes):
        out.add_vertex_custom_scalar_attribute(np.ascontiguousarray(mesh.vertices[:, j]), name)
    out.add_face_custom_scalar_attribute(sides.astype(np.float64), SIDE_ATTRIBUTE)
    _remember(ms, ms.current_mesh_id(),
              _Layer(layer.columns, layer.attributes, tuple(mesh.toroidal_cycle.tolist()),
                     tuple(mesh.poloidal_cycle.tolist())))
    return {"mesh_id": ms.current_mesh_id(), "vertices_number": int(mesh.n_vertices),
            "faces_number": int(len(mesh.faces)), "k": int(mesh.diagnostics.get("k", k or 0)),
            "merged_duplicates": int(mesh.diagnostics.get("merged_duplicates", 0)),
            "front_faces": int(np.sum(sides > 0)), "back_faces": int(np.sum(sides < 0)),
            "toroidal_cycle": mesh.toroidal_cycle.copy(),
            "poloidal_cycle": mesh.poloidal_cycle.copy()}


def _resolve(name: str, layer: _Layer | None, mesh) -> str:
    """Attribute name for a column or attribute name; raise InputError if MeshLab lacks it
    (MeshLab would silently read an unknown name as 0)."""
    attr = str(name)
    if layer is not None and attr in layer.columns:
        attr = layer.attributes[layer.columns.index(attr)]
    if not _has_attribute(mesh, attr):
        known = f"; available: {', '.join(layer.columns)}" if layer is not None else \
            " (load the layer with load_highdim_cloud or apply the exported .mlx first)"
        raise InputError(f"layer {mesh.label()!r} has no coordinate attribute {name!r}{known}")
    return attr


def apply_coordinate_projection(ms, x: str, y: str | None = None, z: str | None = None) -> dict:
    """Show three coordinates of the current layer as X, Y, Z, done by MeshLab itself.

    ``apply_coordinate_projection(ms, 'x', 'vy', 'z')`` runs MeshLab's
    ``compute_coord_by_function`` on the named attributes; ``apply_coordinate_projection(ms,
    'pca')`` projects on the principal axes of all D attributes (those of
    :func:`torus_core.projection.pca_projection`). On a mesh layer the ``side`` face attribute
    and the face colours are then re-evaluated by MeshLab for the new view.

    Returns {"projection": three labels, "expressions": the three MeshLab expressions,
    "front_faces", "back_faces"} (face counts 0 for a point cloud).
    """
    mesh = ms.current_mesh()
    layer = _LAYERS.get(ms, {}).get(ms.current_mesh_id())
    if str(x).lower() == "pca" and y is None and z is None:
        if layer is None:
            raise InputError(f"layer {mesh.label()!r}: a pca projection needs all coordinate "
                             "attributes; load the layer with load_highdim_cloud")
        attrs = [_resolve(a, layer, mesh) for a in layer.attributes]
        values = np.column_stack([mesh.vertex_custom_scalar_attribute_array(a) for a in attrs])
        exprs, labels = projection_expressions("pca", list(layer.columns), attrs, values)
    else:
        if y is None or z is None:
            raise InputError("apply_coordinate_projection needs three coordinates "
                             "(e.g. 'x', 'vy', 'z') or just 'pca'")
        exprs = [_resolve(n, layer, mesh) for n in (x, y, z)]
        labels = [str(n) for n in (x, y, z)]
    apply_steps(ms, projection_steps(exprs, center=None))
    mesh = ms.current_mesh()
    front = back = 0
    if mesh.face_number():
        center = mesh.vertex_matrix().mean(axis=0)
        apply_steps(ms, projection_steps(exprs, center)[1:])  # the side and colour steps
        sides = ms.current_mesh().face_custom_scalar_attribute_array(SIDE_ATTRIBUTE)
        front, back = int(np.sum(sides > 0)), int(np.sum(sides < 0))
    return {"projection": labels, "expressions": exprs, "front_faces": front,
            "back_faces": back}


def current_torus_mesh(ms, columns: Sequence[str] | None = None) -> TorusMesh:
    """The current mesh layer as a :class:`torus_core.TorusMesh` (D-dimensional vertices from
    the coordinate attributes, faces, texture coordinates as uv), e.g. to save it with
    ``torus_core.write_mesh`` or ``plugin_meshlab.export_meshlab``."""
    mesh = ms.current_mesh()
    layer = _layer(ms, columns)
    if not mesh.face_number():
        raise InputError(f"layer {mesh.label()!r} is a point cloud; run generate_toroidal_mesh")
    vertices = np.column_stack([mesh.vertex_custom_scalar_attribute_array(a)
                                for a in layer.attributes])
    uv = mesh.vertex_tex_coord_matrix() if mesh.has_vertex_tex_coord() else \
        np.zeros((len(vertices), 2))
    return TorusMesh(vertices=vertices, faces=mesh.face_matrix(), uv=uv,
                     columns=list(layer.columns), toroidal_cycle=np.array(layer.toroidal_cycle),
                     poloidal_cycle=np.array(layer.poloidal_cycle))


def generate_sampled_states(ms, count: int = 1000, grid: Sequence[int] | None = None,
                            seed: int = 0, model: str = "smooth", phases: bool = False,
                            mesh_path=None, projection="0,1,2",
                            columns: Sequence[str] | None = None) -> dict:
    """Add a layer (made current) of states sampled on the torus's surface.

    The torus is ``mesh_path`` (a torus-mesh .npz / .ply with its stored smooth model and time
    column) or else the current mesh layer (:func:`current_torus_mesh`; its smooth model is then
    fitted now). ``count`` random or ``grid`` (NU, NV) parameters, (u, v) or with ``phases`` the
    dynamical phases; ``model`` "smooth" or "linear". The new layer's vertices are the
    ``projection`` of the states; every state column and u, v (or theta1, theta2) is a
    per-vertex custom scalar attribute (float64). Returns {"mesh_id", "vertices_number",
    "columns", "attributes"}.
    """
    from torus_core.io import read_mesh
    from torus_core.mesh_model import sample_parameters, sample_states

    torus = read_mesh(mesh_path) if mesh_path is not None else current_torus_mesh(ms, columns)
    turns = sample_parameters(grid=grid, random=None if grid is not None else count, seed=seed)
    table, names = sample_states(torus, turns, model=model, phases=phases)
    p3, _ = project(table[:, :torus.dimension], torus.columns, projection)
    attrs = attribute_names(names)
    ms.add_mesh(pymeshlab.Mesh(vertex_matrix=p3), f"sampled states ({model})")
    layer = ms.current_mesh()
    for j, name in enumerate(attrs):
        layer.add_vertex_custom_scalar_attribute(np.ascontiguousarray(table[:, j]), name)
    _remember(ms, ms.current_mesh_id(), _Layer(tuple(names), tuple(attrs)))
    return {"mesh_id": ms.current_mesh_id(), "vertices_number": int(len(table)),
            "columns": names, "attributes": attrs}


#: The functions :func:`register` attaches, by method name.
FILTER_FUNCTIONS = {f.__name__: f for f in (load_highdim_cloud, generate_toroidal_mesh,
                                            apply_coordinate_projection, current_torus_mesh,
                                            generate_sampled_states)}


def register(ms_class=None):
    """Make the filters methods of ``ms_class`` (default ``pymeshlab.MeshSet``) and return it,
    so ``ms.generate_toroidal_mesh(k=12)`` works. Refuses to hide an existing pymeshlab method."""
    cls = pymeshlab.MeshSet if ms_class is None else ms_class
    for name, func in FILTER_FUNCTIONS.items():
        existing = getattr(cls, name, None)
        if existing is not None and existing is not func:
            raise InputError(f"{cls.__name__} already has a method {name!r}; not replacing it")
        setattr(cls, name, func)
    return cls
