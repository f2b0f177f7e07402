"""Static figures (torus_core.figures, ``torus-mesh render``): pixels, sidedness, formats, CLI.

Colour classes are defined here by hue, independently of the code under test (the palette is
part of the documented look: front blue ~212 deg, back red ~352, figure edges a light tint of
the side colour (same hue, saturation well under the faces'), the viewer's edges yellow ~50,
graph orange ~30, toroidal green ~130, poloidal blue ~225).
"""
from __future__ import annotations

import hashlib
import io
import sys
from functools import lru_cache

import numpy as np
import pytest
from matplotlib.colors import rgb_to_hsv
from PIL import Image

from torus_core import TorusMesh, mesh_torus
from torus_core.cli import main
from torus_core.datasets import clifford_torus
from torus_core.errors import InputError
from torus_core.figures import (axis_ticks, box_coordinates, mesh_figure,
                                render_mesh_figure, visible_sides)
from torus_core.io import read_mesh, write_mesh

# ----------------------------------------------------------------------------- test meshes


def grid_torus_mesh(na=40, nb=24, R=2.0, r=0.8, flip=False) -> TorusMesh:
    """A (u, v)-grid torus in R^4 with known, consistently oriented faces.

    Vertices ((R + r cos b) cos a, (R + r cos b) sin a, r sin b, r sin 2b), columns x, y, z, w.
    Projection (x, y, z) is the embedded torus of revolution, faces oriented outwards (the
    normal d/da x d/db points away from the tube's axis). Projection (x, y, w) is an immersed
    torus whose cross-section is a figure eight: its inner lobe is turned inside out, so both
    sides of the surface face the viewer.
    """
    a = np.arange(na) * 2 * np.pi / na
    b = np.arange(nb) * 2 * np.pi / nb
    A, B = (g.ravel() for g in np.meshgrid(a, b, indexing="ij"))
    V = np.column_stack([(R + r * np.cos(B)) * np.cos(A), (R + r * np.cos(B)) * np.sin(A),
                         r * np.sin(B), r * np.sin(2 * B)])
    I, J = (g.ravel() for g in np.meshgrid(np.arange(na), np.arange(nb), indexing="ij"))

    def idx(i, j):
        return (i % na) * nb + (j % nb)

    p00, p10, p11, p01 = idx(I, J), idx(I + 1, J), idx(I + 1, J + 1), idx(I, J + 1)
    F = np.concatenate([np.column_stack([p00, p10, p11]), np.column_stack([p00, p11, p01])])
    if flip:
        F = F[:, ::-1].copy()
    E = np.unique(np.sort(np.concatenate([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]]), axis=1),
                  axis=0)
    return TorusMesh(vertices=V, faces=F, uv=np.column_stack([A, B]) / (2 * np.pi),
                     columns=["x", "y", "z", "w"], toroidal_cycle=idx(np.arange(na), 0),
                     poloidal_cycle=idx(0, np.arange(nb)), graph_edges=E)


def plane_rotation(i, j, angle, dim=4) -> np.ndarray:
    """(dim, dim) rotation by ``angle`` in the plane of coordinates i and j."""
    q = np.eye(dim)
    q[i, i] = q[j, j] = np.cos(angle)
    q[i, j], q[j, i] = -np.sin(angle), np.sin(angle)
    return q


@lru_cache(maxsize=None)
def pipeline_mesh(n=900) -> TorusMesh:
    """A real ``mesh_torus`` mesh: a Clifford torus turned in R^4 (columns a, b, c, d).

    Any projection of the plain Clifford torus onto three coordinates covers a cylinder twice;
    after this rotation (a, b, c) is a generic projection in which the surface turns over
    (half the torus shows its front, half its back), and (a, b, d) is another one.
    """
    p, _, _ = clifford_torus(n, seed=1)
    q = plane_rotation(1, 2, np.pi / 4) @ plane_rotation(0, 3, np.pi / 6)
    return mesh_torus(p @ q.T, columns=["a", "b", "c", "d"])


def flipped(mesh: TorusMesh) -> TorusMesh:
    return TorusMesh(vertices=mesh.vertices, faces=mesh.faces[:, ::-1].copy(), uv=mesh.uv,
                     columns=mesh.columns, toroidal_cycle=mesh.toroidal_cycle,
                     poloidal_cycle=mesh.poloidal_cycle, graph_edges=mesh.graph_edges)


# ----------------------------------------------------------------------------- pixel classes

HUES = {  # (lowest, highest) hue in degrees; red wraps around 0
    "front": (195, 222), "back": (335, 10), "edge": (42, 58), "graph": (20, 36),
    "toroidal": (115, 145), "poloidal": (218, 234),
}


def colour_masks(image) -> dict:
    """Boolean (H, W) masks per colour class of an RGB image (PIL image, PNG bytes or array)."""
    if isinstance(image, (bytes, bytearray)):
        image = Image.open(io.BytesIO(image))
    if isinstance(image, Image.Image):
        image = np.asarray(image.convert("RGB"))
    hsv = rgb_to_hsv(np.asarray(image, dtype=np.float64)[..., :3] / 255.0)
    hue, sat, val = hsv[..., 0] * 360, hsv[..., 1], hsv[..., 2]
    vivid = (sat > 0.45) & (val > 0.3)
    out = {}
    for name, (lo, hi) in HUES.items():
        in_range = (hue >= lo) & (hue <= hi) if lo <= hi else (hue >= lo) | (hue <= hi)
        out[name] = vivid & in_range
    out["edge"] &= val > 0.7  # the viewer's yellow edges
    # a figure's triangle edges: a side's hue, pale (mixed with white) and bright
    pale = (sat > 0.1) & (sat <= 0.45) & (val > 0.7)
    side_hue = ((hue >= 195) & (hue <= 222)) | (hue >= 335) | (hue <= 10)
    out["tint"] = pale & side_hue
    out["black"] = val < 0.15
    return out


def counts(image) -> dict:
    return {k: int(m.sum()) for k, m in colour_masks(image).items()}


def render_png(mesh, tmp_path, name="fig.png", **kw) -> Image.Image:
    kw.setdefault("legend", False)   # the colour key would add both side colours by itself
    kw.setdefault("size", (800, 600))
    out = render_mesh_figure(mesh, tmp_path / name, **kw)
    return Image.open(out)


# ----------------------------------------------------------------------------- mesh style


def test_png_has_the_requested_size(tmp_path):
    img = render_png(grid_torus_mesh(), tmp_path, size=(512, 384))
    assert img.format == "PNG" and img.size == (512, 384)
    img = render_png(grid_torus_mesh(), tmp_path, "b.png", size=(300, 200), dpi=50)
    assert img.size == (300, 200)


def test_embedded_projection_shows_only_the_front(tmp_path):
    # a closed embedded surface oriented outwards: everything visible is front-facing
    c = counts(render_png(grid_torus_mesh(), tmp_path, projection="x,y,z"))
    surface = c["front"] + c["back"]
    assert surface > 0.05 * 800 * 600
    assert c["back"] < 0.01 * surface
    # triangle edges in yellow: clearly there, but not drowning the triangles
    assert 0.1 * surface < c["tint"] < 0.8 * surface
    assert c["edge"] < 0.001 * surface  # no yellow: the sides must read blue and red
    assert c["black"] > 200  # the points (and axis text)


def test_immersed_projection_shows_both_sides_in_plausible_proportions(tmp_path):
    c = counts(render_png(grid_torus_mesh(), tmp_path, projection="x,y,w"))
    surface = c["front"] + c["back"]
    # from (-60, 30) the outer lobe (front) covers most, the turned-over inner lobe ~ a third
    assert 0.15 < c["back"] / surface < 0.5
    assert 0.1 * surface < c["tint"] < 0.8 * surface


def test_flipping_all_faces_swaps_the_two_side_colours(tmp_path):
    a = colour_masks(render_png(grid_torus_mesh(), tmp_path, "a.png", projection="x,y,w"))
    b = colour_masks(render_png(grid_torus_mesh(flip=True), tmp_path, "b.png",
                                projection="x,y,w"))
    for mine, theirs in (("front", "back"), ("back", "front")):
        inter = np.count_nonzero(a[mine] & b[theirs])
        union = np.count_nonzero(a[mine] | b[theirs])
        assert union > 5000 and inter / union > 0.9, (mine, inter, union)
    # the embedded projection turns from all-front into all-back
    c = counts(render_png(grid_torus_mesh(flip=True), tmp_path, "c.png", projection="x,y,z"))
    assert c["front"] < 0.01 * (c["front"] + c["back"]) and c["back"] > 10000


def test_real_pipeline_mesh_both_sides_and_swap(tmp_path):
    mesh = pipeline_mesh()
    assert mesh.validate().is_torus
    a = colour_masks(render_png(mesh, tmp_path, "a.png", projection="a,b,c"))
    b = colour_masks(render_png(flipped(mesh), tmp_path, "b.png", projection="a,b,c"))
    sa = np.count_nonzero(a["front"] | a["back"])
    # the projection turns the surface over: both sides in view, each a sizeable share
    assert 0.2 < np.count_nonzero(a["front"]) / sa < 0.8
    # flipping every face swaps the colours pixel for pixel (same geometry, same depth order)
    for mine, theirs in (("front", "back"), ("back", "front")):
        inter = np.count_nonzero(a[mine] & b[theirs])
        union = np.count_nonzero(a[mine] | b[theirs])
        assert inter / union > 0.9, (mine, inter, union)
    # and in numbers of triangles: the legend counts of the two renderings are exchanged
    from torus_core.figures import visible_sides
    p3 = mesh.vertices[:, :3]
    assert np.array_equal(visible_sides(p3, mesh.faces), -visible_sides(p3, flipped(mesh).faces))


def test_sidedness_matches_matplotlib_screen_winding():
    # the view direction convention must be matplotlib's: project the vertices with the axes'
    # own matrix and compare the 2D winding of every triangle with visible_sides
    from mpl_toolkits.mplot3d import proj3d

    mesh = grid_torus_mesh()
    for view, proj in (((-60, 30), "x,y,w"), ((35, -20), "x,w,y"), ((120, 70), "w,y,z")):
        fig = mesh_figure(mesh, projection=proj, view=view, size=(400, 300), legend=False)
        fig.canvas.draw()
        ax = fig.axes[0]
        p3 = mesh.vertices[:, ["xyzw".index(c) for c in proj.split(",")]]
        xs, ys, _ = proj3d.proj_transform(p3[:, 0], p3[:, 1], p3[:, 2], ax.get_proj())
        screen = np.column_stack([xs, ys])[mesh.faces]
        e1, e2 = screen[:, 1] - screen[:, 0], screen[:, 2] - screen[:, 0]
        area = e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0]  # signed 2D area (counter-clockwise > 0)
        sides = visible_sides(p3, mesh.faces, view=view)
        clear = np.abs(area) > 1e-6 * np.abs(area).max()
        assert clear.sum() > 0.9 * len(area)
        assert np.array_equal(np.sign(area[clear]).astype(int), sides[clear].astype(int)), view


def test_box_coordinates_keep_true_shape_or_fill_the_box():
    p = np.array([[0, 0, 0], [10, 5, 0.01]], dtype=float)
    box, limits, aspect = box_coordinates(p, "equal")
    assert np.allclose(aspect, [1, 0.5, 0.001], rtol=0.01)
    assert np.all(box >= 0) and np.all(box <= aspect + 1e-12)
    # spreads differing by more than 10x (positions next to velocities): each axis fills
    _, _, aspect = box_coordinates(p, "auto")
    assert np.array_equal(aspect, [1, 1, 1])
    # comparable spreads: true shape, no axis thinner than a quarter
    _, _, aspect = box_coordinates(np.array([[0, 0, 0], [10, 5, 1.5]]), "auto")
    assert np.allclose(aspect, [1, 0.5, 0.25])
    with pytest.raises(InputError, match="aspect"):
        box_coordinates(p, "stretchy")


def test_far_offset_coordinates_are_labelled_relative_to_a_round_offset():
    # a small torus near x = 1.003 (like a CR3BP torus near a libration point)
    mesh = grid_torus_mesh(20, 12)
    mesh.vertices = mesh.vertices * 1e-4 + np.array([1.003, 0.0, 0.0, 0.0])
    fig = mesh_figure(mesh, projection="x,y,w")
    ax = fig.axes[0]
    # the spread (3e-4) is written in units of 10^-3, named in the label too
    assert ax.get_xlabel() == "x \u2212 1.003 (10\u207b\u00b3)"
    assert ax.get_ylabel() == "y (10\u207b\u00b3)"
    fig.draw_without_rendering()
    ticks = [t.get_text() for t in ax.xaxis.get_ticklabels()]
    assert "\u22120.2" in ticks and "0.2" in ticks, ticks   # a true minus sign
    assert ax.xaxis.get_offset_text().get_text() == ""      # no floating "1e-3" text
    lo, hi = ax.get_xlim3d()
    assert -5e-4 < lo < 0 < hi < 5e-4
    # a translation changes nothing about which side is seen
    shifted = visible_sides(mesh.vertices[:, [0, 1, 3]] - [1.003, 0, 0], mesh.faces)
    assert np.array_equal(visible_sides(mesh.vertices[:, [0, 1, 3]], mesh.faces), shifted)


def test_tick_labels_have_true_minus_signs_and_powers_in_the_title():
    ticks, labels, exponent = axis_ticks(-50000.0, 50000.0)
    assert exponent == 0 and "\u221250000" in labels and "50000" in labels and "0" in labels
    ticks, labels, exponent = axis_ticks(-2.4e6, 1.1e6)
    assert exponent == 6 and labels[0].startswith("\u2212") and "0" in labels
    assert all(float(t.replace("\u2212", "-")) * 1e6 == pytest.approx(v)
               for t, v in zip(labels, ticks))


def test_cr3bp_axis_labels_carry_the_units_of_the_metadata():
    mesh = grid_torus_mesh(20, 12)
    mesh.columns = ["x", "y", "z", "vx"]
    mesh.diagnostics["units"] = {"position": "km", "velocity": "km/s", "time": "s"}
    ax = mesh_figure(mesh, projection="x,y,vx").axes[0]
    assert (ax.get_xlabel(), ax.get_ylabel(), ax.get_zlabel()) == ("x (km)", "y (km)",
                                                                   "vx (km/s)")
    mesh.diagnostics["units"] = {"position": "nondimensional (primaries' distance)",
                                 "velocity": "nondimensional"}
    ax = mesh_figure(mesh, projection="x,y,vx").axes[0]
    assert ax.get_xlabel() == "x (nondim.)" and ax.get_zlabel() == "vx (nondim.)"
    del mesh.diagnostics["units"]
    assert mesh_figure(mesh, projection="x,y,vx").axes[0].get_xlabel() == "x"


def test_edges_and_points_can_be_forced_on_or_off(tmp_path):
    mesh = grid_torus_mesh()
    off = counts(render_png(mesh, tmp_path, "off.png", projection="x,y,w", edges="off",
                            points="off"))
    on = counts(render_png(mesh, tmp_path, "on.png", projection="x,y,w"))
    assert off["tint"] < 50 < 3000 < on["tint"]
    assert off["black"] + 500 < on["black"]
    # a picture so small that the triangles are ~3 px: auto leaves the edges out, "on" keeps
    # them (solid)
    tiny = {"projection": "x,y,w", "size": (160, 120)}
    auto = counts(render_png(mesh, tmp_path, "auto.png", **tiny))
    forced = counts(render_png(mesh, tmp_path, "forced.png", edges="on", **tiny))
    assert auto["tint"] < 20 and forced["tint"] > 0.2 * (forced["front"] + forced["back"])
    with pytest.raises(InputError, match="edges"):
        mesh_figure(mesh, edges="sometimes")


def test_large_mesh_renders_with_collections(tmp_path):
    # 10^5 triangles: triangles under a few pixels, so edges and dots are left out (and said so
    # in the legend); the surface still shows both sides
    big = grid_torus_mesh(250, 200)
    assert len(big.faces) == 100_000
    c = counts(render_png(big, tmp_path, projection="x,y,w", size=(800, 600)))
    surface = c["front"] + c["back"]
    assert surface > 0.1 * 800 * 600 and c["back"] > 0.15 * surface
    assert c["tint"] < 0.01 * surface
    fig = mesh_figure(big, projection="x,y,w", size=(800, 600))
    labels = [t.get_text() for t in fig.legends[0].get_texts()]
    assert any("not drawn" in t for t in labels)
    # one collection for all triangles, not one artist per triangle
    assert len(fig.axes[0].collections) == 1


# ----------------------------------------------------------------------------- cycles style


def test_cycles_style_has_green_blue_and_orange(tmp_path):
    c = counts(render_png(grid_torus_mesh(), tmp_path, style="cycles", projection="x,y,w"))
    assert c["toroidal"] > 800 and c["poloidal"] > 300
    assert c["graph"] > 3000
    assert c["black"] > 300
    # no triangles are filled in this style
    assert c["front"] < 200 and c["back"] < 200


def test_cycles_style_real_pipeline_mesh(tmp_path):
    mesh = pipeline_mesh()
    assert len(mesh.graph_edges) > len(mesh.faces)
    c = counts(render_png(mesh, tmp_path, style="cycles", projection="a,b,c"))
    assert c["toroidal"] > 300 and c["poloidal"] > 300 and c["graph"] > 3000


def test_cycles_from_ply_fall_back_to_triangle_edges(tmp_path):
    # PLY files keep the cycles but not the kNN graph
    write_mesh(tmp_path / "m.ply", grid_torus_mesh())
    mesh = read_mesh(tmp_path / "m.ply")
    assert len(mesh.graph_edges) == 0 and len(mesh.toroidal_cycle) == 40
    fig = mesh_figure(mesh, style="cycles")
    assert any("graph not stored" in t.get_text() for t in fig.legends[0].get_texts())
    c = counts(render_png(mesh, tmp_path, style="cycles", projection="x,y,w"))
    assert c["graph"] > 3000 and c["toroidal"] > 800


def test_title_names_dataset_n_d_and_projection():
    fig = mesh_figure(grid_torus_mesh(), projection="x,w,z", dataset="demo-4d")
    title = fig._suptitle.get_text()
    for part in ("demo-4d", "N = 960", "D = 4", "1920 triangles", "(x, w, z)"):
        assert part in title
    fig = mesh_figure(grid_torus_mesh(), title="My torus")
    assert fig._suptitle.get_text() == "My torus"


# ----------------------------------------------------------------------------- formats


@pytest.mark.parametrize("suffix,magic", [(".png", b"\x89PNG"), (".svg", b"<?xml"),
                                          (".pdf", b"%PDF")])
def test_formats_by_extension_are_deterministic(tmp_path, suffix, magic):
    mesh = grid_torus_mesh(20, 12)
    a = render_mesh_figure(mesh, tmp_path / f"a{suffix}", projection="x,y,w").read_bytes()
    b = render_mesh_figure(mesh, tmp_path / f"b{suffix}", projection="x,y,w").read_bytes()
    assert a.startswith(magic)
    assert hashlib.sha256(a).digest() == hashlib.sha256(b).digest()
    if suffix == ".svg":
        assert b"<svg" in a[:2000]


def test_bad_requests_raise_input_errors(tmp_path):
    mesh = grid_torus_mesh(20, 12)
    with pytest.raises(InputError, match=r"\.gif"):
        render_mesh_figure(mesh, tmp_path / "x.gif")
    with pytest.raises(InputError, match="style"):
        render_mesh_figure(mesh, tmp_path / "x.png", style="wire")
    with pytest.raises(InputError, match="azimuth,elevation"):
        render_mesh_figure(mesh, tmp_path / "x.png", view="30")
    with pytest.raises(InputError, match="unknown coordinate"):
        render_mesh_figure(mesh, tmp_path / "x.png", projection="x,y,q")
    nan = TorusMesh(mesh.vertices.copy(), mesh.faces, mesh.uv, mesh.columns, [], [])
    nan.vertices[3, 1] = np.nan
    with pytest.raises(InputError, match="NaN"):
        render_mesh_figure(nan, tmp_path / "x.png")
    no_cycles = TorusMesh(mesh.vertices, mesh.faces, mesh.uv, mesh.columns, [], [])
    with pytest.raises(InputError, match="cycles"):
        render_mesh_figure(no_cycles, tmp_path / "x.png", style="cycles")
    assert not list(tmp_path.iterdir())  # nothing half-written


def test_missing_matplotlib_names_the_extra(tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "matplotlib", None)
    monkeypatch.setitem(sys.modules, "matplotlib.figure", None)
    with pytest.raises(InputError, match=r"torus-mesh\[render\]"):
        render_mesh_figure(grid_torus_mesh(20, 12), tmp_path / "x.png")


# ----------------------------------------------------------------------------- CLI


def test_cli_render_both_styles_and_protects_input(tmp_path, capsys):
    src = tmp_path / "torus4d.npz"
    write_mesh(src, grid_torus_mesh())
    before = src.read_bytes()
    assert main(["render", str(src), "-o", str(tmp_path / "m.png"), "--project", "x,y,w",
                 "--view=-50,25", "--size", "600x450"]) == 0
    img = Image.open(tmp_path / "m.png")
    assert img.size == (600, 450)
    c = counts(img)
    assert c["front"] > 5000 and c["back"] > 1500 and c["tint"] > 1000
    assert main(["render", str(src), "--style", "cycles", "--project", "x,y,w"]) == 0
    default = tmp_path / "torus4d-cycles.png"  # default name beside the mesh
    assert Image.open(default).size == (1000, 750)
    c = counts(Image.open(default))
    assert c["toroidal"] > 500 and c["poloidal"] > 300
    assert main(["render", str(src), "-o", str(tmp_path / "plain.png"), "--project", "x,y,w",
                 "--view=-50,25", "--size", "600x450", "--edges", "off", "--no-legend"]) == 0
    assert counts(Image.open(tmp_path / "plain.png"))["tint"] < 50
    assert main(["render", str(src), "-o", str(tmp_path / "m.svg")]) == 0
    assert (tmp_path / "m.svg").read_bytes().startswith(b"<?xml")
    assert src.read_bytes() == before
    capsys.readouterr()
    # errors: one line on stderr, exit 2, no output file
    assert main(["render", str(src), "-o", str(tmp_path / "m.gif")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("torus-mesh: error:") and ".gif" in err[0]
    assert main(["render", str(tmp_path / "missing.npz"), "-o", str(tmp_path / "n.png")]) == 2
    assert "no such file" in capsys.readouterr().err
    assert not (tmp_path / "m.gif").exists() and not (tmp_path / "n.png").exists()
