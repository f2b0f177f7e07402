"""plugin_meshlab with MeshLab itself (pymeshlab): filters, topology, projection, GUI scripts.

pymeshlab never runs in the pytest process: importing it before bpy breaks bpy, and CI runs the
Blender tests in the same session. Each test sends a module-level ``_case_*`` function to one
spawned worker process (fresh interpreter, started once per module) and checks what it returns.
If pymeshlab cannot be imported there, every test here FAILS with the reason.
"""
from __future__ import annotations

import concurrent.futures as cf
import multiprocessing
import subprocess
import sys

import numpy as np
import pytest

COLUMNS6 = ["x", "y", "z", "vx", "vy", "vz"]
# distinct scales per column: a swapped or zeroed column cannot go unnoticed
SCALE6 = [1.0, 2.0, 3.0, 1e3, 2e3, 3e3]
FRONT, BACK = (230, 159, 0), (86, 180, 233)


# --------------------------------------------------------------------------- worker plumbing

def _probe():
    import pymeshlab  # noqa: F401

    import plugin_meshlab.filters  # noqa: F401  (imports pymeshlab the way users do)
    return pymeshlab.__file__


class _Worker:
    def __init__(self):
        self.pool = None

    def start(self):
        self.pool = cf.ProcessPoolExecutor(max_workers=1,
                                           mp_context=multiprocessing.get_context("spawn"))
        try:
            self.pool.submit(_probe).result(timeout=180)
        except Exception as e:
            self.pool.shutdown(cancel_futures=True)
            pytest.fail(f"pymeshlab is not importable by {sys.executable}: "
                        f"{type(e).__name__}: {e} -- install it into this environment "
                        "(pip install pymeshlab)", pytrace=False)

    def __call__(self, case, *args):
        """Run ``case(*args)`` in the worker; its exceptions are re-raised here."""
        try:
            return self.pool.submit(case, *args).result(timeout=300)
        except cf.process.BrokenProcessPool:
            self.pool.shutdown(cancel_futures=True)
            self.start()  # the next test gets a fresh worker
            raise AssertionError(f"the pymeshlab worker process crashed in {case.__name__}")


@pytest.fixture(scope="module")
def meshlab():
    worker = _Worker()
    worker.start()
    yield worker
    worker.pool.shutdown(cancel_futures=True)


# --------------------------------------------------------------------------- test data

def _cloud(n=600, seed=3):
    from torus_core.datasets.synthetic import flat_torus

    points, _, columns = flat_torus(n, dim=6, scale=SCALE6, seed=seed)
    return points, columns


@pytest.fixture(scope="module")
def cloud_csv(tmp_path_factory):
    """A 6D torus cloud as CSV, and the exact numbers the file holds (parsed here with numpy)."""
    points, columns = _cloud()
    path = tmp_path_factory.mktemp("cloud") / "cloud6d.csv"
    np.savetxt(path, points, delimiter=",", header=",".join(columns), comments="", fmt="%.17g")
    table = np.loadtxt(path, delimiter=",", skiprows=1)
    assert columns == COLUMNS6
    return path, table


def _sides(points3, faces):
    """Independent reference of the side rule: +1 where (p1-p0) x (p2-p0) points away from the
    centroid of all points."""
    t = points3[faces]
    normal = np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0])
    return np.where((normal * (t.mean(axis=1) - points3.mean(axis=0))).sum(axis=1) >= 0, 1, -1)


def _layer_state(ms):
    """Numbers of the current layer: positions, faces, attributes, texcoords, colours."""
    m = ms.current_mesh()
    out = {"id": ms.current_mesh_id(), "label": m.label(), "layers": ms.mesh_number(),
           "vertices": m.vertex_matrix().copy(), "faces": m.face_matrix().copy(),
           "attributes": {c: m.vertex_custom_scalar_attribute_array(c).copy() for c in COLUMNS6}}
    if m.face_number():
        out["side"] = m.face_custom_scalar_attribute_array("side").copy()
        out["face_rgba"] = np.rint(m.face_color_matrix() * 255).astype(int)
        out["topology"] = ms.get_topological_measures()
    if m.has_vertex_tex_coord():
        out["texcoords"] = m.vertex_tex_coord_matrix().copy()
    return out


# --------------------------------------------------------------------------- cases (worker side)

def _case_load(path):
    import pymeshlab

    import plugin_meshlab as pm

    ms = pymeshlab.MeshSet()
    measures = pm.load_highdim_cloud(ms, path)
    first = _layer_state(ms)
    second_measures = pm.load_highdim_cloud(ms, path, projection="vx,vy,z", label="again")
    second = _layer_state(ms)
    projection = pm.apply_coordinate_projection(ms, "vz", "x", "vy")  # on a point cloud
    return measures, first, second_measures, second, projection, _layer_state(ms)


def _case_mesh_and_project(path):
    import pymeshlab

    import plugin_meshlab as pm
    from torus_core import validate

    ms = pymeshlab.MeshSet()
    pm.load_highdim_cloud(ms, path)
    cloud_id = ms.current_mesh_id()
    measures = pm.generate_toroidal_mesh(ms, k=10, scale="standardize")
    meshed = _layer_state(ms)
    report = validate(np.column_stack([meshed["attributes"][c] for c in COLUMNS6]),
                      meshed["faces"])
    projection = pm.apply_coordinate_projection(ms, "x", "vy", "z")
    projected = _layer_state(ms)
    pm.apply_coordinate_projection(ms, "x", "y", "z")  # back: names mean data, not positions
    restored = _layer_state(ms)["vertices"]
    pca = pm.apply_coordinate_projection(ms, "pca")
    pca_vertices = ms.current_mesh().vertex_matrix().copy()
    mesh = pm.current_torus_mesh(ms)
    return {"cloud_id": cloud_id, "measures": measures, "meshed": meshed,
            "consistently_oriented": report.consistently_oriented, "projection": projection,
            "projected": projected, "restored": restored, "pca": pca,
            "pca_vertices": pca_vertices, "roundtrip_vertices": mesh.vertices,
            "roundtrip_faces": mesh.faces, "roundtrip_uv": mesh.uv}


def _case_projection_errors(path):
    import pymeshlab

    import plugin_meshlab as pm
    from torus_core.errors import InputError

    ms = pymeshlab.MeshSet()
    pm.load_highdim_cloud(ms, path)
    before = ms.current_mesh().vertex_matrix().copy()
    messages = []
    for args in (("x", "vw", "z"), ("x", "vy")):
        try:
            pm.apply_coordinate_projection(ms, *args)
        except InputError as e:
            messages.append(str(e))
    unchanged = np.array_equal(ms.current_mesh().vertex_matrix(), before)
    ms.create_torus()  # a layer that torus-mesh did not make
    try:
        pm.generate_toroidal_mesh(ms)
    except InputError as e:
        messages.append(str(e))
    return messages, unchanged


def _case_bad_input(csv_text_path, sphere_path, few_path):
    import pymeshlab

    import plugin_meshlab as pm
    from torus_core.errors import TorusMeshError

    results = []
    for path, step in ((csv_text_path, "load"), (sphere_path, "mesh"), (few_path, "mesh")):
        ms = pymeshlab.MeshSet()
        try:
            pm.load_highdim_cloud(ms, path)
            layers = ms.mesh_number()
            pm.generate_toroidal_mesh(ms, k=10, scale="standardize")
            results.append((step, "no error", None, ms.mesh_number()))
        except TorusMeshError as e:
            results.append((step, type(e).__name__, str(e), ms.mesh_number()))
            assert step == "load" or ms.mesh_number() == layers  # no half-made layer
    return results


def _case_duplicates(path):
    import pymeshlab

    import plugin_meshlab as pm

    ms = pymeshlab.MeshSet()
    pm.load_highdim_cloud(ms, path)
    measures = pm.generate_toroidal_mesh(ms, k=10, scale="standardize")
    return measures, _layer_state(ms)


def _case_mesh_with_defaults(path):
    import pymeshlab

    import plugin_meshlab as pm
    from torus_core import validate

    ms = pymeshlab.MeshSet()
    pm.load_highdim_cloud(ms, path)
    measures = pm.generate_toroidal_mesh(ms)  # every option at its default
    state = _layer_state(ms)
    table = np.column_stack([state["attributes"][c] for c in COLUMNS6])
    report = validate(table, state["faces"])
    mesh = pm.current_torus_mesh(ms)
    return measures, state, report.is_torus, mesh.diagnostics.get("scale", "")


def _case_register(path):
    import pymeshlab

    import plugin_meshlab as pm
    from torus_core.errors import InputError

    cls = pm.register()
    ms = pymeshlab.MeshSet()
    loaded = ms.load_highdim_cloud(path)
    meshed = ms.generate_toroidal_mesh(k=10, scale="standardize")
    projected = ms.apply_coordinate_projection("vx", "vy", "vz")
    vertices = ms.current_mesh().vertex_matrix().copy()

    class Other:
        def generate_toroidal_mesh(self):
            return "pymeshlab's own"

    try:
        pm.register(Other)
        refused = None
    except InputError as e:
        refused = str(e)
    return cls is pymeshlab.MeshSet, loaded, meshed, projected, vertices, refused


def _case_gui_scripts(ply, scripts):
    """What a MeshLab GUI user does: open the PLY, apply scripts, one after another."""
    import pymeshlab

    import plugin_meshlab as pm

    ms = pymeshlab.MeshSet()
    ms.load_new_mesh(str(ply))
    states = []
    for script in scripts:
        ms.load_filter_script(str(script))
        ms.apply_filter_script()
        states.append(_layer_state(ms))
    mesh = pm.current_torus_mesh(ms, columns=COLUMNS6)
    return states, mesh.vertices, mesh.faces


# the export-meshlab command as users run it, with pymeshlab made unimportable and the plugin's
# entry point declared as in pyproject (see tests/test_meshlab_export.py)
_CLI = r"""
import sys
sys.modules["pymeshlab"] = None
from importlib.metadata import EntryPoint
import torus_core.cli as cli
ep = EntryPoint(name="export-meshlab", value="plugin_meshlab.cli:register",
                group="torus_mesh.commands")
cli.entry_points = lambda group=None: [ep] if group == "torus_mesh.commands" else []
sys.exit(cli.main(sys.argv[1:]))
"""


def _run_cli(*args):
    return subprocess.run([sys.executable, "-c", _CLI, *map(str, args)], capture_output=True,
                          text=True, timeout=120)


# --------------------------------------------------------------------------- tests

def test_load_highdim_cloud_stores_every_column_by_name(meshlab, cloud_csv):
    path, table = cloud_csv
    measures, first, again_measures, again, projection, projected = meshlab(_case_load, path)
    assert measures["vertices_number"] == 600 and measures["dimension"] == 6
    assert measures["columns"] == COLUMNS6 and measures["attributes"] == COLUMNS6
    assert first["label"] == "cloud6d" and len(first["faces"]) == 0
    for j, c in enumerate(COLUMNS6):
        assert np.array_equal(first["attributes"][c], table[:, j]), c
    assert np.array_equal(first["vertices"], table[:, :3])
    # a second layer, made current, projected at load time
    assert again["layers"] == 2 and again["id"] != first["id"] and again["label"] == "again"
    assert again_measures["projection"] == ["vx", "vy", "z"]
    assert np.array_equal(again["vertices"], table[:, [3, 4, 2]])
    assert np.array_equal(again["attributes"]["vz"], table[:, 5])
    assert projection["front_faces"] == projection["back_faces"] == 0
    assert np.array_equal(projected["vertices"], table[:, [5, 0, 4]])


@pytest.fixture(scope="module")
def meshed(meshlab, cloud_csv):
    return meshlab(_case_mesh_and_project, cloud_csv[0])


def test_meshlab_sees_a_closed_genus_one_two_manifold_on_all_vertices(meshed):
    topo = meshed["meshed"]["topology"]
    assert topo["vertices_number"] == 600
    assert topo["unreferenced_vertices"] == 0
    assert topo["is_mesh_two_manifold"] is True
    assert topo["non_two_manifold_edges"] == 0 and topo["non_two_manifold_vertices"] == 0
    assert topo["boundary_edges"] == 0 and topo["number_holes"] == 0
    assert topo["connected_components_number"] == 1
    assert topo["genus"] == 1
    # Euler characteristic V - E + F = 0 of a torus
    assert topo["vertices_number"] - topo["edges_number"] + topo["faces_number"] == 0
    assert meshed["consistently_oriented"]


def test_generated_layer_carries_attributes_uv_sides_and_colours(meshed, cloud_csv):
    _, table = cloud_csv
    layer, measures = meshed["meshed"], meshed["measures"]
    assert layer["layers"] == 2 and layer["id"] == measures["mesh_id"] != meshed["cloud_id"]
    assert measures["faces_number"] == len(layer["faces"]) == 1200  # F = 2V on a torus
    for j, c in enumerate(COLUMNS6):
        assert np.array_equal(layer["attributes"][c], table[:, j]), c
    assert np.array_equal(layer["vertices"], table[:, :3])  # the cloud layer's view
    uv = meshed["roundtrip_uv"]
    assert np.all((uv >= 0) & (uv < 1)) and np.ptp(uv[:, 0]) > 0.9 and np.ptp(uv[:, 1]) > 0.9
    expected = _sides(table[:, :3], layer["faces"])
    assert np.array_equal(layer["side"], expected)
    assert measures["front_faces"] == np.sum(expected > 0)
    assert measures["back_faces"] == np.sum(expected < 0)
    rgb = layer["face_rgba"][:, :3]
    assert np.array_equal(rgb, np.where(expected[:, None] > 0, FRONT, BACK))
    tor, pol = measures["toroidal_cycle"], measures["poloidal_cycle"]
    assert len(tor) >= 3 and len(pol) >= 3 and tor.max() < 600 and pol.max() < 600


def test_projection_to_x_vy_z_gives_exactly_those_columns(meshed, cloud_csv):
    _, table = cloud_csv
    proj, layer = meshed["projection"], meshed["projected"]
    assert proj["projection"] == ["x", "vy", "z"] and proj["expressions"] == ["x", "vy", "z"]
    assert np.array_equal(layer["vertices"], table[:, [0, 4, 2]])
    # MeshLab re-evaluated the sides and colours for the new view
    expected = _sides(table[:, [0, 4, 2]], layer["faces"])
    assert not np.array_equal(expected, meshed["meshed"]["side"])  # the view matters
    assert np.array_equal(layer["side"], expected)
    assert proj["front_faces"] == np.sum(expected > 0)
    assert np.array_equal(layer["face_rgba"][:, :3], np.where(expected[:, None] > 0, FRONT, BACK))
    assert np.array_equal(layer["attributes"]["vy"], table[:, 4])  # attributes untouched
    assert np.array_equal(meshed["restored"], table[:, :3])


def test_pca_projection_and_round_trip_to_torus_mesh(meshed, cloud_csv):
    from torus_core.projection import project

    _, table = cloud_csv
    expected, _ = project(table, COLUMNS6, "pca")
    np.testing.assert_allclose(meshed["pca_vertices"], expected, rtol=0, atol=1e-9 * 3e3)
    assert meshed["pca"]["projection"] == ["pc1", "pc2", "pc3"]
    assert np.array_equal(meshed["roundtrip_vertices"], table)
    assert np.array_equal(meshed["roundtrip_faces"], meshed["meshed"]["faces"])


def test_unknown_names_raise_instead_of_silent_zeros(meshlab, cloud_csv):
    messages, unchanged = meshlab(_case_projection_errors, cloud_csv[0])
    assert len(messages) == 3
    assert "no coordinate attribute 'vw'" in messages[0] and "available: x, y, z, vx" in messages[0]
    assert "needs three coordinates" in messages[1]
    assert "has no known coordinate attributes" in messages[2] and "load_highdim_cloud" in messages[2]
    assert unchanged


def test_bad_input_raises_the_core_errors(meshlab, tmp_path):
    from torus_core.datasets.synthetic import flat_torus

    bad = tmp_path / "bad.csv"
    bad.write_text("x,y,z\n1,2,3\n4,oops,6\n")
    rng = np.random.default_rng(0)
    s = rng.normal(size=(600, 3))
    sphere = tmp_path / "sphere.csv"
    np.savetxt(sphere, s / np.linalg.norm(s, axis=1, keepdims=True), delimiter=",",
               header="x,y,z", comments="")
    few = tmp_path / "few.csv"
    np.savetxt(few, flat_torus(20, dim=6)[0], delimiter=",", header=",".join(COLUMNS6),
               comments="")
    (load, load_type, load_msg, _), (s_step, s_type, s_msg, _), (f_step, f_type, f_msg, _) = \
        meshlab(_case_bad_input, bad, sphere, few)
    assert load_type == "FileFormatError"
    assert "data row 2 (file line 3), column 2: 'oops' is not a number" in load_msg
    assert s_type in ("NotATorusError", "DisconnectedGraphError"), (s_type, s_msg)
    assert f_type == "InputError", (f_type, f_msg)
    for msg in (load_msg, s_msg, f_msg):
        assert "\n" not in msg and len(msg) > 20


def test_exact_duplicate_rows_become_one_vertex(meshlab, tmp_path):
    points, columns = _cloud()
    doubled = np.vstack([points, points[[5, 17, 99]]])  # rows 600-602 repeat rows 5, 17, 99
    path = tmp_path / "dups.csv"
    np.savetxt(path, doubled, delimiter=",", header=",".join(columns), comments="", fmt="%.17g")
    measures, layer = meshlab(_case_duplicates, path)
    assert measures["merged_duplicates"] == 3
    assert measures["vertices_number"] == len(layer["vertices"]) == 600
    assert layer["topology"]["genus"] == 1 and layer["topology"]["unreferenced_vertices"] == 0
    # every vertex is one input row: its attributes and its position (the cloud's view)
    table = np.column_stack([layer["attributes"][c] for c in COLUMNS6])
    assert np.array_equal(np.unique(table, axis=0), np.unique(points, axis=0))
    assert np.array_equal(layer["vertices"], table[:, :3])


def test_km_and_km_per_s_cloud_meshes_with_the_filter_defaults(meshlab, tmp_path):
    # positions in km (~10^4), velocities in km/s (~10^-3): spreads 10^7 apart; the filter's
    # default scale="auto" scales the two unit groups, as the core's default does
    from torus_core.datasets.synthetic import flat_torus

    points, _, columns = flat_torus(600, dim=6, scale=[1e4] * 3 + [1e-3] * 3, seed=5)
    path = tmp_path / "km.csv"
    np.savetxt(path, points, delimiter=",", header=",".join(columns), comments="", fmt="%.17g")
    measures, layer, is_torus, _ = meshlab(_case_mesh_with_defaults, path)
    assert is_torus and measures["vertices_number"] == 600
    assert layer["topology"]["genus"] == 1 and layer["topology"]["unreferenced_vertices"] == 0
    assert measures["faces_number"] == 1200


def test_register_makes_the_filters_meshset_methods(meshlab, cloud_csv):
    _, table = cloud_csv
    is_meshset, loaded, meshed, projected, vertices, refused = meshlab(_case_register,
                                                                       cloud_csv[0])
    assert is_meshset and loaded["vertices_number"] == 600
    assert meshed["faces_number"] == 1200
    assert projected["projection"] == ["vx", "vy", "vz"]
    assert np.array_equal(vertices, table[:, 3:])
    assert refused and "already has a method 'generate_toroidal_mesh'" in refused


def test_exported_ply_and_mlx_reproduce_the_projection_in_a_fresh_meshset(meshlab, tmp_path):
    """torus-mesh export-meshlab (no pymeshlab in that process), then MeshLab applies the
    scripts: x,vy,z, then vx,vy,vz, then x,vy,z again (the channel copy happens once)."""
    from torus_core import mesh_torus, write_mesh

    points, columns = _cloud()
    mesh = mesh_torus(points, k=10, scale="standardize", columns=columns)
    write_mesh(tmp_path / "m.npz", mesh)
    proc = _run_cli("export-meshlab", tmp_path / "m.npz", "-o", tmp_path / "gui.ply",
                   "-p", "x,vy,z", "-p", "vx,vy,vz", "-p", "pca")
    assert proc.returncode == 0, proc.stderr
    first, second, pca = tmp_path / "gui.mlx", tmp_path / "gui.vx_vy_vz.mlx", tmp_path / "gui.pca.mlx"
    states, vertices, faces = meshlab(_case_gui_scripts, tmp_path / "gui.ply",
                                      [first, second, first, pca])
    for state, cols in zip(states[:3], ([0, 4, 2], [3, 4, 5], [0, 4, 2])):
        assert np.array_equal(state["vertices"], points[:, cols]), cols
        expected = _sides(points[:, cols], mesh.faces)
        assert np.array_equal(state["side"], expected)
        assert np.array_equal(state["face_rgba"][:, :3], np.where(expected[:, None] > 0, FRONT, BACK))
        for j, c in enumerate(COLUMNS6):
            assert np.array_equal(state["attributes"][c], points[:, j]), c
        topo = state["topology"]
        assert topo["genus"] == 1 and topo["is_mesh_two_manifold"] and topo["boundary_edges"] == 0
        assert topo["unreferenced_vertices"] == 0 and topo["vertices_number"] == len(points)
    from torus_core.projection import project

    np.testing.assert_allclose(states[3]["vertices"], project(points, columns, "pca")[0],
                               rtol=0, atol=1e-9 * 3e3)
    np.testing.assert_allclose(states[0]["texcoords"], mesh.uv, rtol=0, atol=1e-6)
    assert np.array_equal(vertices, points) and np.array_equal(faces, mesh.faces)


def test_pymeshlab_is_not_loaded_in_the_pytest_process():
    # guards the bpy rule: everything above ran pymeshlab in the worker only
    assert "pymeshlab" not in sys.modules
    out = subprocess.run([sys.executable, "-c", "import plugin_meshlab, sys; "
                          "print('pymeshlab' in sys.modules)"], capture_output=True, text=True)
    assert out.stdout.strip() == "False", out.stderr
