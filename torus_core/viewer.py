"""A self-contained interactive HTML viewer of a torus mesh (``torus-mesh view``).

One HTML file, nothing fetched when it opens: the page's JavaScript and CSS (in
``torus_core/viewer_assets/``) are inlined, and so is the mesh with all D coordinates. The page
draws with WebGL; three drop-downs choose which coordinates are X, Y and Z, and a slider turns
the torus in the plane of any two coordinates (e.g. x and a hidden vx), a 4D-style rotation.
Triangles are coloured by the side of the consistently oriented surface the viewer sees, per
pixel (``gl_FrontFacing``), the same rule as :func:`torus_core.projection.face_sides` with a view
direction. No Python package beyond numpy is needed.
"""
from __future__ import annotations

import base64
import html
import json
from importlib import resources
from pathlib import Path

import numpy as np

from .errors import InputError
from .figures import DEFAULT_VIEW, PALETTE, parse_view
from .projection import parse_projection
from .result import TorusMesh

__all__ = ["viewer_html", "write_viewer_html", "check_viewer_path", "viewer_payload", "VIEWER_SUFFIXES"]

VIEWER_SUFFIXES = (".html", ".htm")


def _asset(name: str) -> str:
    return resources.files("torus_core").joinpath("viewer_assets", name).read_text("utf-8")


def _b64(array, dtype) -> str:
    """Little-endian bytes of ``array`` as ``dtype``, base64 (what JS typed arrays read)."""
    return base64.b64encode(np.ascontiguousarray(array, dtype=np.dtype(dtype).newbyteorder("<"))
                            .tobytes()).decode("ascii")


def viewer_payload(mesh: TorusMesh, projection="0,1,2", view=DEFAULT_VIEW, title=None,
                   dataset=None) -> dict:
    """The JSON-able data the page embeds.

    Coordinates are centred and divided by each column's standard deviation in float64 here,
    then stored as float32: raw float32 would lose a torus that is small next to its offset
    (e.g. positions near x = 1 varying by 1e-4). ``mean`` and ``scale`` (D,) undo it:
    ``value = mean + scale * z``.
    """
    if not isinstance(mesh, TorusMesh):
        raise InputError(f"expected a TorusMesh (from torus_core.mesh_torus or read_mesh), got "
                         f"{type(mesh).__name__}")
    v = mesh.vertices
    n, d = v.shape
    if n == 0 or len(mesh.faces) == 0:
        raise InputError("the mesh has no vertices or no faces; nothing to show")
    if mesh.faces.min() < 0 or mesh.faces.max() >= n:
        raise InputError(f"the mesh's faces index vertices outside 0..{n - 1}; the file is damaged")
    if not np.all(np.isfinite(v)):
        raise InputError("the mesh's vertices hold NaN or infinite values; cannot show them")
    axes = parse_projection(projection, mesh.columns)
    if axes == "pca":
        raise InputError("the viewer shows original coordinates; give three names "
                         "(e.g. --project x,vy,z), PCA is available in torus-mesh render")
    azim, elev = parse_view(view)
    mean = v.mean(axis=0)
    scale = v.std(axis=0)
    # a constant column has no spread: keep it at zero instead of dividing by zero
    scale = np.where(scale > 0, scale, 1.0)
    z = (v - mean) / scale
    if title is None:  # the page lists N, D and the counts under the title
        title = str(dataset or mesh.diagnostics.get("dataset") or "torus mesh")
    return {
        "format": "torus-mesh-viewer/1",
        "title": str(title),
        "file_stem": str(dataset or "torus"),
        "columns": list(mesh.columns),
        "n_vertices": int(n),
        "n_faces": int(len(mesh.faces)),
        "axes": [int(i) for i in axes],
        "view": [float(azim), float(elev)],
        "mean": mean.tolist(),
        "scale": scale.tolist(),
        "coordinates": _b64(z, np.float32),
        "faces": _b64(mesh.faces, np.uint32),
        "toroidal_cycle": _b64(mesh.toroidal_cycle, np.uint32),
        "poloidal_cycle": _b64(mesh.poloidal_cycle, np.uint32),
        "palette": dict(PALETTE),
    }


def viewer_html(mesh: TorusMesh, projection="0,1,2", view=DEFAULT_VIEW, title=None,
                dataset=None) -> str:
    """The whole viewer page as one string (see :func:`write_viewer_html`)."""
    from . import __version__

    payload = viewer_payload(mesh, projection=projection, view=view, title=title, dataset=dataset)
    # "</" inside the JSON would end the <script> element early (a title like "</script>")
    data = json.dumps(payload, separators=(",", ":")).replace("</", "<\\/")
    page = _asset("template.html")
    replacements = {"__VERSION__": __version__, "__TITLE__": html.escape(payload["title"]),
                    "__CSS__": _asset("viewer.css")}
    replacements.update({f"__{k.upper()}__": c for k, c in PALETTE.items()})
    for key, value in replacements.items():
        page = page.replace(key, value)
    # the data and the script go in last, so nothing in them is mistaken for a placeholder
    script = _asset("viewer.js")
    if "</script" in script.lower():  # would end the inline script element early
        raise RuntimeError("viewer.js must not contain '</script'")  # a packaging bug, not input
    before, _, after = page.partition("__DATA__")
    head, _, tail = after.partition("__JS__")
    return before + data + head + script + tail


def check_viewer_path(path) -> Path:
    """``path`` as a Path if it names an HTML file, else InputError."""
    out = Path(path)
    if out.suffix.lower() not in VIEWER_SUFFIXES:
        raise InputError(f"{out}: the viewer is an HTML page; name it with .html")
    return out


def write_viewer_html(mesh: TorusMesh, path, projection="0,1,2", view=DEFAULT_VIEW, title=None,
                      dataset=None, protect=()) -> Path:
    """Write the interactive viewer of ``mesh`` to ``path`` (.html).

    Parameters
    ----------
    mesh : TorusMesh with vertices (N, D), faces (F, 3) consistently oriented, and optionally
        the two cycles (shown on request)
    projection : the three coordinates shown first, e.g. ``"x,vy,z"`` or ``[0, 4, 2]``
    view : starting (azimuth, elevation) in degrees
    title, dataset : page title, or the dataset name used in the default title
    protect : paths never to overwrite (the input mesh)

    Returns the path written. The file is written atomically; it opens from disk with no
    network and handles 10^5 triangles (about 3 MB per 10^5 triangles in 4D).
    """
    from .io import AtomicWriter

    out = check_viewer_path(path)
    text = viewer_html(mesh, projection=projection, view=view, title=title, dataset=dataset)
    with AtomicWriter(out, protect) as fh:
        fh.write(text.encode("utf-8"))
    return out
