"""Static pictures of a torus mesh: the paper's two kinds of figure, with matplotlib (Agg).

``mesh`` style (paper Fig. 3): the down-projected mesh, each triangle coloured by which side of
the consistently oriented surface faces the chosen view (blue front, red back), thin edges in a
lighter tint of the side colour, input points in black, sized by the mesh density. ``cycles`` style (paper Fig. 2): the neighbour-graph edges in orange, the toroidal cycle
in green, the poloidal cycle in blue, the points in black.

Everything is drawn with collections (one Poly3DCollection for all triangles, one
Line3DCollection per kind of line), so 10^5 triangles take seconds, and straight onto a
:class:`matplotlib.figure.Figure` with no pyplot, so it never needs a display and never touches
global backend state. matplotlib is optional: it is imported only when a figure is made.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from .errors import InputError
from .projection import face_sides, project
from .result import TorusMesh
from .topology import mesh_edges

__all__ = [
    "render_mesh_figure", "mesh_figure", "parse_view", "view_direction", "box_coordinates",
    "visible_sides", "STYLES", "IMAGE_SUFFIXES", "DEFAULT_VIEW", "PALETTE", "check_picture_path",
]

STYLES = ("mesh", "cycles")
IMAGE_SUFFIXES = (".png", ".svg", ".pdf")
DEFAULT_VIEW = (-60.0, 30.0)  # (azimuth, elevation) in degrees: matplotlib's own default

# Hues are far apart (blue ~212 deg, red ~352, orange ~28, green ~128, blue ~226) so each
# element stays recognisable after shading and anti-aliasing, in print and on screen.
PALETTE = {
    "front": "#3a7dc9",      # side of the oriented surface whose normal faces the viewer
    "back": "#d1495b",       # the other side: seen where the down-projection turns it over
    "edge": "#ffd400",       # triangle edges of the interactive viewer (paper: yellow)
    "points": "#000000",     # the input points (paper: black)
    "graph": "#ff8c1a",      # kNN-graph edges (paper: orange)
    "toroidal": "#1fa336",   # toroidal cycle (paper: green)
    "poloidal": "#1f4fe0",   # poloidal cycle (paper: blue)
}

# above this many triangles, vector output (SVG/PDF) embeds the surface as an image: millions of
# tiny vector paths make files no viewer can open
_RASTERIZE_ABOVE = 4000
# typical on-screen triangle size (pixels) below which, in "auto", edges are not drawn; edges
# fade in up to _EDGE_SOLID_PX; point dots are drawn from _POINT_MIN_PX
_EDGE_MIN_PX = 4.0
_EDGE_SOLID_PX = 12.0
_POINT_MIN_PX = 7.0
# a figure's edge is drawn in its face's colour mixed with EDGE_MIX by EDGE_TINT: the mesh
# structure shows, and the two sides still read as blue and red (solid yellow edges over blue
# read green, over red orange)
EDGE_MIX = "#ffffff"
EDGE_TINT = 0.45
# unit of an axis label by column name, from the metadata "units" of a CR3BP data set
_UNIT_KIND = {"x": "position", "y": "position", "z": "position", "vx": "velocity",
              "vy": "velocity", "vz": "velocity", "t": "time", "time": "time"}


def _require_matplotlib():
    """Import matplotlib's object-oriented pieces, or explain how to install them."""
    try:
        import matplotlib
        from matplotlib.figure import Figure
        from mpl_toolkits.mplot3d import art3d  # noqa: F401  (registers the 3d projection)
    except ImportError:
        raise InputError("pictures need matplotlib, which is not installed; install it with "
                         "pip install 'torus-mesh[render]'") from None
    return matplotlib, Figure


def parse_view(view) -> tuple[float, float]:
    """``"azimuth,elevation"`` (degrees), a pair of numbers, or None -> (azimuth, elevation)."""
    if view is None:
        return DEFAULT_VIEW
    if isinstance(view, str):
        parts = [p.strip() for p in view.split(",")]
    else:
        parts = list(view)
    try:
        if len(parts) != 2:
            raise ValueError
        azim, elev = (float(p) for p in parts)
    except (TypeError, ValueError):
        raise InputError(f"a view is two angles in degrees, azimuth,elevation (e.g. --view=-60,30),"
                         f" got {view!r}") from None
    if not (np.isfinite(azim) and np.isfinite(elev)):
        raise InputError(f"view angles must be finite numbers, got {view!r}")
    return azim, elev


def view_direction(azim: float, elev: float) -> np.ndarray:
    """Unit (3,) vector from the scene towards the viewer, matplotlib's convention (z up)."""
    a, e = np.deg2rad(azim), np.deg2rad(elev)
    return np.array([np.cos(e) * np.cos(a), np.cos(e) * np.sin(a), np.sin(e)])


def box_coordinates(points3, aspect="auto"):
    """Map projected points into the plot box that matplotlib draws.

    matplotlib scales each axis so its limits span ``box_aspect[i]``; sidedness must be judged
    in those coordinates, since a view direction means nothing in raw data units when the axes
    are scaled differently.

    Parameters
    ----------
    points3 : (N, 3) float array, the projected vertices
    aspect : "equal" (one scale for all axes: true shape), "cube" (each axis fills the box) or
        "auto": when the three spreads are within a factor 10 (coordinates of one kind, e.g.
        x, y, z) the true shape, no axis drawn shorter than a quarter of the longest; otherwise
        (a velocity next to positions, say) the coordinates are not comparable and each axis
        fills the box

    Returns
    -------
    box : (N, 3) float64, the points in box coordinates (axis i runs over [0, box_aspect[i]])
    limits : (3, 2) float64, the axis limits (min, max) to give matplotlib
    box_aspect : (3,) float64, relative box lengths, the largest is 1
    """
    p = np.asarray(points3, dtype=np.float64)
    lo, hi = p.min(axis=0), p.max(axis=0)
    span = hi - lo
    # a flat projection (zero spread on an axis) would divide by zero; give it a token thickness
    scale_ref = span.max() if span.max() > 0 else 1.0
    span = np.where(span > 1e-12 * scale_ref, span, scale_ref * 1e-3)
    centre = (lo + hi) / 2
    pad = 0.03 * span  # keep points and edge lines off the panes
    limits = np.column_stack([centre - span / 2 - pad, centre + span / 2 + pad])
    width = limits[:, 1] - limits[:, 0]
    if aspect == "equal":
        box_aspect = width / width.max()
    elif aspect == "cube":
        box_aspect = np.ones(3)
    elif aspect == "auto":
        ratio = width / width.max()
        box_aspect = np.maximum(ratio, 0.25) if ratio.min() >= 0.1 else np.ones(3)
    else:
        raise InputError(f"aspect must be 'auto', 'equal' or 'cube', not {aspect!r}")
    box = (p - limits[:, 0]) / width * box_aspect
    return box, limits, box_aspect


def visible_sides(points3, faces, view=DEFAULT_VIEW, aspect="auto") -> np.ndarray:
    """(F,) int8: +1 where the front of a consistently oriented face is seen from ``view``, -1
    where its back is. ``view`` is (azimuth, elevation) in degrees; see
    :func:`torus_core.projection.face_sides` for the rule."""
    box, _, _ = box_coordinates(points3, aspect)
    return face_sides(box, faces, view=view_direction(*parse_view(view)))


def _shade(base_rgb, box, faces, view_dir):
    """(F, 4) RGBA face colours: the side colour darkened by a head-light (abs Lambert term, so
    both sides shade alike and flipping all faces exactly swaps the two colours)."""
    t = box[faces]
    n = np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0])
    length = np.linalg.norm(n, axis=1)
    n = n / np.where(length > 0, length, 1.0)[:, None]
    up = np.array([0.0, 0.0, 1.0])
    light = view_dir + 0.6 * (up - view_dir * view_dir @ up)  # from the viewer, a bit above
    light = light / np.linalg.norm(light)
    factor = 0.55 + 0.45 * np.abs(n @ light)
    rgba = np.empty((len(faces), 4))
    rgba[:, :3] = base_rgb * factor[:, None]
    rgba[:, 3] = 1.0
    return rgba


def _screen_xy(ax, points3) -> np.ndarray:
    """(N, 2) pixel positions of data points in a set-up 3D axes (works before drawing)."""
    from mpl_toolkits.mplot3d import proj3d

    xs, ys, _ = proj3d.proj_transform(points3[:, 0], points3[:, 1], points3[:, 2], ax.get_proj())
    return ax.transData.transform(np.column_stack([xs, ys]))


def _pixels_per_box_unit(ax, limits, box_aspect, eye) -> float:
    """Screen pixels per unit length in box coordinates, across the line of sight."""
    w = eye / np.linalg.norm(eye)
    u = np.cross([0.0, 0.0, 1.0], w)
    u = u / np.linalg.norm(u) if np.linalg.norm(u) > 1e-9 else np.array([1.0, 0.0, 0.0])
    b = np.stack([box_aspect / 2, box_aspect / 2 + 0.1 * u])
    d = limits[:, 0] + b * ((limits[:, 1] - limits[:, 0]) / box_aspect)
    s = _screen_xy(ax, d)
    return float(np.linalg.norm(s[1] - s[0]) / 0.1)


def _point_dots(box, eye, radius, lift):
    """(N, 3, 3) tiny triangles facing the viewer, one per vertex, in box coordinates.

    The points of the mesh style are drawn as these "dots" inside the surface's own
    depth-sorted collection, so a point hidden behind a sheet of the surface stays hidden (a
    separate scatter would be drawn wholly on top or wholly below). Each dot is lifted towards
    the viewer by ``lift`` so it wins the depth sort against the triangles around its vertex.
    """
    w = eye / np.linalg.norm(eye)
    u = np.cross([0.0, 0.0, 1.0], w)
    if np.linalg.norm(u) < 1e-9:  # looking straight down or up: any horizontal "right" will do
        u = np.array([1.0, 0.0, 0.0])
    u = u / np.linalg.norm(u)
    v = np.cross(w, u)
    angles = np.deg2rad([90.0, 210.0, 330.0])
    corners = radius * (np.cos(angles)[:, None] * u + np.sin(angles)[:, None] * v)  # (3, 3)
    return (box + lift * w)[:, None, :] + corners[None, :, :]


def _switch(value, name, auto: bool) -> bool:
    """"on"/"off"/"auto" (or True/False) -> bool."""
    if value in ("auto", None):
        return auto
    if value in ("on", True):
        return True
    if value in ("off", False):
        return False
    raise InputError(f"{name} must be 'auto', 'on' or 'off', not {value!r}")


def _offset_axes(points3, labels):
    """Shift coordinates that sit far from zero compared with their spread.

    Returns (points3 shifted (N, 3), axis titles): e.g. ``"x − 1.002"`` when x runs over
    1.0015..1.0025. Translations change neither the picture nor the sidedness.
    """
    p = np.array(points3, dtype=np.float64)
    titles = list(labels)
    for i in range(3):
        lo, hi = p[:, i].min(), p[:, i].max()
        span, centre = hi - lo, (lo + hi) / 2
        if span > 0 and abs(centre) > 20 * span:
            step = 10.0 ** np.floor(np.log10(span))  # round to the spread's leading digit
            offset = float(np.round(centre / step) * step)
            p[:, i] -= offset
            titles[i] = f"{labels[i]} \u2212 {offset:.10g}" if offset > 0 else \
                f"{labels[i]} + {-offset:.10g}"
    return p, titles


def axis_units(mesh: TorusMesh, labels) -> list:
    """Unit of each shown coordinate (str or None) from ``mesh.diagnostics["units"]``, the
    metadata of a CR3BP data set: ``{"position": "km", "velocity": "km/s", ...}`` or
    ``"nondimensional ..."`` (written ``nondim.``)."""
    units = mesh.diagnostics.get("units")
    out = []
    for label in labels:
        unit = units.get(_UNIT_KIND.get(label, ""), None) if isinstance(units, dict) else None
        if isinstance(unit, str) and unit.startswith("nondimensional"):
            unit = "nondim."
        out.append(unit if isinstance(unit, str) and unit else None)
    return out


_SUPERSCRIPT = str.maketrans("-0123456789", "\u207b\u2070\u00b9\u00b2\u00b3\u2074\u2075\u2076\u2077\u2078\u2079")


def axis_ticks(lo: float, hi: float, nbins: int = 4):
    """Tick positions, their labels and a power of ten for the axis title.

    Labels use a true minus sign (U+2212) and as many decimals as the step needs; values of
    1e5 and more or under 1e-3 are written in units of a power of 10^(3k) that goes into the
    axis title ("x (10³ km)"), never as matplotlib's floating offset text.

    Returns (ticks (T,) float64, labels list of T str, exponent int).
    """
    from matplotlib.ticker import MaxNLocator

    ticks = MaxNLocator(nbins=nbins, steps=[1, 2, 2.5, 5, 10]).tick_values(lo, hi)
    ticks = ticks[(ticks >= lo - 1e-9 * (hi - lo)) & (ticks <= hi + 1e-9 * (hi - lo))]
    step = float(np.diff(ticks).min()) if len(ticks) > 1 else max(abs(hi - lo), 1e-300)
    biggest = float(np.abs(ticks).max()) if len(ticks) else 0.0
    exponent = 0
    if biggest >= 1e5 or 0 < biggest < 1e-3:
        exponent = int(3 * np.floor((np.log10(biggest) + 1) / 3))  # tick values 0.1 .. 99
    scaled_step = step / 10.0 ** exponent
    decimals = max(0, int(-np.floor(np.log10(scaled_step) + 1e-9)))
    if decimals and round(scaled_step * 10 ** decimals) % 10 != 0 and \
            abs(scaled_step * 10 ** decimals - round(scaled_step * 10 ** decimals)) > 1e-6:
        decimals += 1  # a step of 2.5 needs one more digit than its leading one
    labels = []
    for t in ticks:
        value = t / 10.0 ** exponent
        text = f"{value:.{decimals}f}"
        if abs(value) < 0.5 * 10.0 ** -decimals:
            text = f"{0:.{decimals}f}"  # never "-0.0"
        labels.append(text.replace("-", "\u2212"))
    return ticks, labels, exponent


def _axis_title(title: str, exponent: int, unit) -> str:
    """``"x − 1.003 (nondim.)"``, ``"y (10³ km)"`` or the plain title."""
    power = f"10{str(exponent).translate(_SUPERSCRIPT)}" if exponent else ""
    inside = " ".join(t for t in (power, unit) if t)
    return f"{title} ({inside})" if inside else title


def _dataset_name(mesh: TorusMesh, dataset):
    if dataset:
        return str(dataset)
    for key in ("dataset", "name", "source"):
        if mesh.diagnostics.get(key):
            return str(mesh.diagnostics[key])
    return "torus"


def _closed_loop_segments(points3, cycle) -> np.ndarray:
    """(L, 2, 3) line segments of a closed vertex loop (last vertex joins the first)."""
    c = np.asarray(cycle, dtype=np.int64)
    if len(c) < 2:
        return np.zeros((0, 2, 3))
    return np.stack([points3[c], points3[np.roll(c, -1)]], axis=1)


def _check_mesh(mesh, style):
    if not isinstance(mesh, TorusMesh):
        raise InputError(f"expected a TorusMesh (from torus_core.mesh_torus or read_mesh), got "
                         f"{type(mesh).__name__}")
    if style not in STYLES:
        raise InputError(f"unknown figure style {style!r}; use one of: {', '.join(STYLES)}")
    if mesh.n_vertices == 0:
        raise InputError("the mesh has no vertices; nothing to draw")
    if not np.all(np.isfinite(mesh.vertices)):
        raise InputError("the mesh's vertices hold NaN or infinite values; cannot draw them")
    if style == "mesh" and len(mesh.faces) == 0:
        raise InputError("the mesh has no faces; draw it with style 'cycles' or mesh it first")
    if len(mesh.faces) and (mesh.faces.min() < 0 or mesh.faces.max() >= mesh.n_vertices):
        raise InputError(f"the mesh's faces index vertices outside 0..{mesh.n_vertices - 1}; "
                         "the file is damaged")
    if style == "cycles" and len(mesh.toroidal_cycle) == 0 and len(mesh.poloidal_cycle) == 0:
        raise InputError("this mesh stores no toroidal/poloidal cycles; write it with "
                         "torus-mesh mesh (.npz keeps them) to draw the cycles figure")


def _setup_axes(fig, limits, box_aspect, axis_titles, azim, elev, units=(None,) * 3):
    """One orthographic 3D axes filling the figure below the title, limits and box fixed, ticks
    and titles from :func:`axis_ticks`; then zoomed so the box with its labels fills the room
    below the title (:func:`_fit_axes`)."""
    from matplotlib.ticker import FixedFormatter, FixedLocator

    fig.subplots_adjust(left=0.0, right=1.0, bottom=0.0, top=0.9)
    # computed_zorder=False: collections are stacked by their zorder (surface, then points on
    # top) instead of by their mean depth, which flips unpredictably between views
    ax = fig.add_subplot(projection="3d", computed_zorder=False)
    ax.set_proj_type("ortho")  # orthographic: what face_sides with a view direction assumes
    ax.view_init(elev=elev, azim=azim)
    ax.set_xlim3d(*limits[0])
    ax.set_ylim3d(*limits[1])
    ax.set_zlim3d(*limits[2])
    ax.set_box_aspect(tuple(box_aspect), zoom=1.0)
    ax.tick_params(labelsize=7, pad=9)
    for i, (axis, setter) in enumerate(zip((ax.xaxis, ax.yaxis, ax.zaxis),
                                           (ax.set_xlabel, ax.set_ylabel, ax.set_zlabel))):
        ticks, labels, exponent = axis_ticks(*limits[i])
        axis.set_major_locator(FixedLocator(ticks))
        axis.set_major_formatter(FixedFormatter(labels))
        setter(_axis_title(axis_titles[i], exponent, units[i]), fontsize=8, labelpad=15)
        axis.set_pane_color((0.965, 0.965, 0.965, 1.0))
        axis._axinfo["grid"]["linewidth"] = 0.4
        # tick marks point into the box, away from the labels: an outward tick mark beside a
        # centred label reads as its minus sign (or hides it)
        axis._axinfo["tick"]["inward_factor"] = 0.25
        axis._axinfo["tick"]["outward_factor"] = 0.0
    _fit_axes(fig, ax, top=0.9)
    return ax


def _fit_axes(fig, ax, top, margin=0.015):
    """Zoom and move the 3D axes so the box, its ticks and axis titles fill the figure below
    ``top`` (figure fraction): mplot3d leaves a wide empty frame around the box otherwise."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.transforms import Bbox

    canvas = fig.canvas if isinstance(fig.canvas, FigureCanvasAgg) else FigureCanvasAgg(fig)
    renderer = canvas.get_renderer()
    W, H = fig.bbox.width, fig.bbox.height
    limits = np.array([ax.get_xlim3d(), ax.get_ylim3d(), ax.get_zlim3d()])
    corners = np.array([[limits[0, i], limits[1, j], limits[2, k]]
                        for i in (0, 1) for j in (0, 1) for k in (0, 1)])

    def extent():
        fig.draw_without_rendering()  # updates the projection that tick positions use
        xy = _screen_xy(ax, corners)
        boxes = [Bbox([xy.min(axis=0), xy.max(axis=0)])]
        boxes += [a.get_tightbbox(renderer) for a in (ax.xaxis, ax.yaxis, ax.zaxis)]
        return Bbox.union([b for b in boxes if b is not None and b.width > 0])

    zoom = 1.0
    for _ in range(2):
        bb = extent()
        room_w, room_h = (1 - 2 * margin) * W, (top - 2 * margin) * H
        zoom = float(np.clip(zoom * min(room_w / bb.width, room_h / bb.height), 0.5, 2.5))
        ax.set_box_aspect(ax.get_box_aspect(), zoom=zoom)
        bb = extent()
        pos = ax.get_position()
        dx = (W / 2 - (bb.x0 + bb.x1) / 2) / W
        dy = (top * H / 2 - (bb.y0 + bb.y1) / 2) / H
        ax.set_position([pos.x0 + dx, pos.y0 + dy, pos.width, pos.height])


def _screen_triangle_size(ax, p3, faces) -> float:
    """Typical on-screen triangle size in pixels (the axes' own projection, foreshortening
    included): the edge of an equilateral triangle of the median screen area, so thin slivers
    (points along trajectory strands) count as small however long they are."""
    tri = _screen_xy(ax, p3)[faces]
    e1, e2 = tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]
    area = 0.5 * np.abs(e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0])
    return float(np.sqrt(4.0 * np.median(area) / np.sqrt(3.0)))


def _draw_mesh_style(ax, mesh, p3, box, limits, box_aspect, eye, dpi, edges, points):
    """Sidedness-coloured triangles, tinted edges and black point dots; returns legend keys."""
    from matplotlib.colors import to_rgb, to_rgba
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    n, n_faces = mesh.n_vertices, len(mesh.faces)
    sides = face_sides(box, mesh.faces, view=eye)
    rgb = np.where((sides > 0)[:, None], np.array(to_rgb(PALETTE["front"])),
                   np.array(to_rgb(PALETTE["back"])))
    colours = _shade(rgb, box, mesh.faces, eye)
    edge_px = _screen_triangle_size(ax, p3, mesh.faces)
    # dense meshes: edges on triangles a few pixels wide would paint the whole surface in the
    # edge colour and hide the sidedness, so in "auto" they fade with density and go below
    # _EDGE_MIN_PX; the black dots go below _POINT_MIN_PX (the legend says so)
    show_edges = _switch(edges, "edges", edge_px >= _EDGE_MIN_PX)
    show_points = _switch(points, "points", edge_px >= _POINT_MIN_PX)
    edge_alpha = 1.0 if edges in ("on", True) else \
        float(np.clip((edge_px - _EDGE_MIN_PX) / (_EDGE_SOLID_PX - _EDGE_MIN_PX), 0.25, 1.0))
    polys, face_rgba = p3[mesh.faces], colours
    if show_edges:  # the face's own colour, lighter: blended by hand, so no alpha is needed
        tint = EDGE_TINT * edge_alpha
        edge_rgba = colours.copy()
        edge_rgba[:, :3] = (1 - tint) * colours[:, :3] + tint * np.array(to_rgb(EDGE_MIX))
    else:
        edge_rgba = colours
    edge_width = float(np.clip(edge_px / 30.0, 0.35, 0.7)) * 72.0 / dpi  # points
    if show_points:
        # dots scale with the mesh density: an eighth of a typical triangle across, 1.2 to
        # 3 px; lifted towards the viewer by half a typical 3D edge so they win the depth
        # sort against their own triangles (they share the surface's collection, so hidden
        # points stay hidden)
        px = 1.0 / _pixels_per_box_unit(ax, limits, box_aspect, eye)
        radius = px * float(np.clip(edge_px / 16.0, 0.6, 1.5))
        tri = box[mesh.faces]
        edge_box = float(np.median(np.linalg.norm(tri - np.roll(tri, 1, axis=1), axis=2)))
        dots = _point_dots(box, eye, radius, lift=0.5 * edge_box)
        dots = limits[:, 0] + dots * ((limits[:, 1] - limits[:, 0]) / box_aspect)
        black = np.repeat([[0.0, 0.0, 0.0, 1.0]], n, axis=0)
        polys = np.concatenate([polys, dots])
        face_rgba = np.concatenate([face_rgba, black])
        edge_rgba = np.concatenate([edge_rgba, black])
    surface = Poly3DCollection(polys, facecolors=face_rgba, edgecolors=edge_rgba,
                               linewidths=edge_width, zorder=1)
    surface.set_rasterized(n_faces > _RASTERIZE_ABOVE)
    ax.add_collection3d(surface)

    def left_out(limit):
        return f" not drawn (triangles < {limit:g} px: enlarge --size)" if edge_px < limit \
            else " not drawn"

    n_front = int(np.count_nonzero(sides > 0))
    return [Patch(facecolor=PALETTE["front"], label=f"front side ({n_front} triangles)"),
            Patch(facecolor=PALETTE["back"], label=f"back side ({n_faces - n_front})"),
            Line2D([], [], color="#9ab5d9", lw=1.5,
                   label="triangle edges" + ("" if show_edges else left_out(_EDGE_MIN_PX))),
            Line2D([], [], color=PALETTE["points"], marker=".", lw=0,
                   label=f"points ({n})" + ("" if show_points else left_out(_POINT_MIN_PX)))]


def _draw_cycles_style(ax, mesh, p3, point_size):
    """Orange graph edges, green/blue cycles, black points; returns legend keys."""
    from matplotlib.lines import Line2D
    from mpl_toolkits.mplot3d.art3d import Line3DCollection

    n = mesh.n_vertices
    graph = mesh.graph_edges
    graph_label = f"kNN-graph edges ({len(graph)})"
    if len(graph) == 0 and len(mesh.faces):
        # a PLY file does not store the graph; the triangle edges are a subgraph of the same
        # neighbourhood structure, so show those rather than nothing, and say so
        graph = mesh_edges(mesh.faces).edges
        graph_label = f"triangle edges ({len(graph)}; graph not stored in this file)"
    if len(graph):
        lines = Line3DCollection(np.stack([p3[graph[:, 0]], p3[graph[:, 1]]], axis=1),
                                 colors=PALETTE["graph"], linewidths=0.5, alpha=0.7, zorder=1)
        lines.set_rasterized(len(graph) > 3 * _RASTERIZE_ABOVE)
        ax.add_collection3d(lines)
    # a wireframe hides nothing, so a plain scatter (depthshade=False: every point black)
    ax.scatter(p3[:, 0], p3[:, 1], p3[:, 2], s=point_size, c=PALETTE["points"], marker=".",
               linewidths=0, depthshade=False, zorder=2, rasterized=n > 3 * _RASTERIZE_ABOVE)
    for name, cycle in (("toroidal", mesh.toroidal_cycle), ("poloidal", mesh.poloidal_cycle)):
        seg = _closed_loop_segments(p3, cycle)
        if len(seg):
            ax.add_collection3d(Line3DCollection(seg, colors=PALETTE[name], linewidths=2.4,
                                                 zorder=3))
    return [Line2D([], [], color=PALETTE["graph"], lw=1, label=graph_label),
            Line2D([], [], color=PALETTE["toroidal"], lw=2.4,
                   label=f"toroidal cycle ({len(mesh.toroidal_cycle)} vertices)"),
            Line2D([], [], color=PALETTE["poloidal"], lw=2.4,
                   label=f"poloidal cycle ({len(mesh.poloidal_cycle)} vertices)"),
            Line2D([], [], color=PALETTE["points"], marker=".", lw=0, label=f"points ({n})")]


def mesh_figure(mesh: TorusMesh, projection=None, view=DEFAULT_VIEW, style="mesh", title=None,
                dataset=None, size=(1000, 750), dpi=100, legend=True, aspect="auto", edges="auto",
                points="auto"):
    """Build the figure (a :class:`matplotlib.figure.Figure`, not yet saved).

    Parameters
    ----------
    mesh : TorusMesh; ``vertices`` (N, D), ``faces`` (F, 3) consistently oriented, and for the
        cycles style ``graph_edges`` (E, 2), ``toroidal_cycle``, ``poloidal_cycle``
    projection : three coordinates to show, e.g. ``"x,vy,z"``, ``[0, 4, 2]`` or ``"pca"``;
        None (default): ``mesh.projection``, the one recorded at mesh time
    view : (azimuth, elevation) in degrees or ``"azimuth,elevation"``
    style : "mesh" (paper Fig. 3) or "cycles" (paper Fig. 2)
    title : the whole title; default names dataset, N, D, the projection and the view
    dataset : dataset name for the default title (default: ``mesh.diagnostics['dataset']``)
    size : (width, height) of the picture in pixels at ``dpi``
    legend : draw a colour key
    aspect : "auto", "equal" or "cube", see :func:`box_coordinates`
    edges, points : mesh style: "on", "off" or "auto". In "auto" edges fade as the triangles
        get smaller on screen (solid from 12 px) and are left out under 4 px; points are left
        out under 7 px, where they would only paint the surface yellow and black. "on" draws
        them solid regardless.
    """
    _check_mesh(mesh, style)
    _, Figure = _require_matplotlib()

    azim, elev = parse_view(view)
    try:
        width_px, height_px = (int(s) for s in size)
    except (TypeError, ValueError):
        raise InputError(f"size is (width, height) in pixels, got {size!r}") from None
    if not (16 <= width_px <= 20000 and 16 <= height_px <= 20000):
        raise InputError(f"picture size {width_px}x{height_px} is out of range (16..20000 pixels)")
    for name, value in (("edges", edges), ("points", points)):
        _switch(value, name, True)  # reject a bad value before any drawing
    p3, labels = project(mesh.vertices, mesh.columns,
                         mesh.projection if projection is None else projection)
    # a coordinate far from zero relative to its spread (x near 1.002 varying by 1e-3) is shown
    # relative to a round offset named in the axis label: readable ticks, no floating offset text
    p3, axis_titles = _offset_axes(p3, labels)
    box, limits, box_aspect = box_coordinates(p3, aspect)
    eye = view_direction(azim, elev)
    n, n_faces = mesh.n_vertices, len(mesh.faces)

    fig = Figure(figsize=(width_px / dpi, height_px / dpi), dpi=dpi)
    ax = _setup_axes(fig, limits, box_aspect, axis_titles, azim, elev,
                     units=axis_units(mesh, labels))
    # point size (scatter units) shrinks with density, so dense clouds do not turn black
    point_size = float(np.clip(2.5e4 * (width_px * height_px / 4.8e5) / max(n, 1), 0.15, 6.0))
    if style == "mesh":
        keys = _draw_mesh_style(ax, mesh, p3, box, limits, box_aspect, eye, dpi,
                                edges, points)
        what = "mesh sidedness"
    else:
        keys = _draw_cycles_style(ax, mesh, p3, point_size)
        what = "neighbour graph and non-trivial cycles"
    if title is None:
        title = (f"{_dataset_name(mesh, dataset)}: {what}\n"
                 f"N = {n} points, D = {mesh.dimension}, {n_faces} triangles; projection "
                 f"({', '.join(labels)}), view azimuth {azim:g}\u00b0, elevation {elev:g}\u00b0")
    fig.suptitle(title, fontsize=10, y=0.985)
    if legend:
        # top left, under the title: the back corner of the 3D box leaves that area empty
        fig.legend(handles=keys, loc="upper left", bbox_to_anchor=(0.005, 0.9), fontsize=8,
                   frameon=True, framealpha=0.9)
    return fig


def check_picture_path(path) -> Path:
    """``path`` as a Path if its extension is a picture format, else InputError."""
    out = Path(path)
    suffix = out.suffix.lower()
    if suffix not in IMAGE_SUFFIXES:
        raise InputError(f"{out}: cannot write a picture as {suffix or 'no extension'!r}; "
                         f"use {', '.join(IMAGE_SUFFIXES)}")
    return out


def render_mesh_figure(mesh: TorusMesh, path, projection=None, view=DEFAULT_VIEW, style="mesh",
                       title=None, dataset=None, size=(1000, 750), dpi=100, legend=True,
                       aspect="auto", edges="auto", points="auto", protect=()) -> Path:
    """Write a mesh or cycles figure to ``path`` (.png, .svg or .pdf, by extension).

    Deterministic: the same mesh and options give byte-identical files (no dates or software
    versions in the metadata, fixed SVG ids). The PNG is exactly ``size`` pixels. The file is
    written atomically and never over one of the ``protect`` paths (the input mesh).
    See :func:`mesh_figure` for the parameters. Returns the path written.
    """
    from .io import AtomicWriter

    out = check_picture_path(path)
    suffix = out.suffix.lower()
    matplotlib, _ = _require_matplotlib()
    fig = mesh_figure(mesh, projection=projection, view=view, style=style, title=title,
                      dataset=dataset, size=size, dpi=dpi, legend=legend, aspect=aspect,
                      edges=edges, points=points)
    metadata = {".png": {"Software": None}, ".svg": {"Date": None, "Creator": None},
                ".pdf": {"CreationDate": None, "ModDate": None, "Creator": None,
                         "Producer": None}}[suffix]
    with matplotlib.rc_context({"svg.hashsalt": "torus-mesh", "svg.fonttype": "path",
                                "pdf.compression": 6}):
        with AtomicWriter(out, protect) as fh:
            fig.savefig(fh, format=suffix[1:], dpi=dpi, metadata=metadata)
    return out
