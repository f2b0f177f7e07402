"""Reading point clouds and reading/writing meshes (CSV/TSV/text, NPY, NPZ, PLY, OBJ).

Writers go through a temporary file in the target folder and rename it at the end, so a failed
run never leaves a half-written output, and they refuse to overwrite an input they were given.
"""
from __future__ import annotations

import io as _io
import json
import os
import re
import tempfile
from pathlib import Path
from typing import Sequence

import numpy as np

from .errors import FileFormatError, InputError
from .result import TorusMesh

__all__ = [
    "read_points", "write_points", "write_mesh", "read_mesh", "write_ply", "read_ply",
    "write_obj", "write_npz", "POINT_SUFFIXES", "MESH_SUFFIXES",
]

POINT_SUFFIXES = (".csv", ".tsv", ".txt", ".dat", ".xyz", ".npy", ".npz", ".ply")
MESH_SUFFIXES = (".ply", ".obj", ".npz")
_NAME_RE = re.compile(r"^[A-Za-z_][A-Za-z0-9_.\-]*$")


def default_columns(d: int) -> list[str]:
    return [f"dim_{i}" for i in range(d)]


# --------------------------------------------------------------------------- reading points

def _sniff_delimiter(line: str) -> str | None:
    for d in (",", "\t", ";"):
        if d in line:
            return d
    return None  # whitespace


def _is_number(tok: str) -> bool:
    try:
        float(tok)
        return True
    except ValueError:
        return False


def _read_text(path: Path, delimiter, header) -> tuple[np.ndarray, list[str]]:
    try:
        text = path.read_text(encoding="utf-8-sig")
    except UnicodeDecodeError as e:
        raise FileFormatError(f"{path}: not a text file ({e.reason}); expected CSV/TSV/whitespace "
                              "numbers, .npy, .npz or .ply") from None
    lines = [ln for ln in text.splitlines() if ln.strip() and not ln.lstrip().startswith("#")]
    if not lines:
        raise FileFormatError(f"{path}: the file holds no data rows")
    delim = _sniff_delimiter(lines[0]) if delimiter in (None, "auto") else delimiter
    if delimiter in ("\\t", "tab"):
        delim = "\t"
    if delimiter in ("whitespace", "space", " "):
        delim = None

    def split(ln):
        return [t.strip().strip('"').strip("'") for t in (ln.split(delim) if delim else ln.split())]

    first = split(lines[0])
    if header == "auto":
        has_header = not all(_is_number(t) for t in first if t != "")
    elif header in (True, "yes", "true", 1):
        has_header = True
    elif header in (False, "no", "false", 0):
        has_header = False
    else:
        raise InputError(f"header must be 'auto', 'yes' or 'no', not {header!r}")
    columns = [t if t else f"dim_{i}" for i, t in enumerate(first)] if has_header else None
    body = lines[1:] if has_header else lines
    if not body:
        raise FileFormatError(f"{path}: there is a header but no data rows")
    width = len(columns) if columns else len(split(body[0]))
    rows = []
    for i, ln in enumerate(body):
        toks = split(ln)
        if len(toks) != width:
            lineno = i + (2 if has_header else 1)
            raise FileFormatError(f"{path}, data row {lineno}: {len(toks)} values where the "
                                  f"{'header' if has_header else 'first row'} has {width}")
        rows.append(toks)
    try:
        arr = np.array(rows, dtype=np.float64)
    except ValueError:
        for i, toks in enumerate(rows):
            for j, t in enumerate(toks):
                if not _is_number(t):
                    lineno = i + (2 if has_header else 1)
                    raise FileFormatError(f"{path}, data row {lineno}, column {j + 1}: {t!r} is "
                                          "not a number (is the header or delimiter right?)") from None
        raise
    return arr, columns or default_columns(arr.shape[1])


def read_points(path, delimiter=None, header="auto") -> tuple[np.ndarray, list[str]]:
    """Read an (N, D) point cloud and its column names.

    Parameters
    ----------
    path : CSV/TSV/whitespace text (``.csv .tsv .txt .dat .xyz``), ``.npy``, ``.npz`` (array
        ``points``, else the only array; optional ``columns``) or ``.ply`` (vertex properties)
    delimiter : None/"auto" to detect (comma, tab, semicolon, whitespace) or the delimiter
    header : "auto" (a first row that is not all numbers is a header), "yes" or "no"

    Returns
    -------
    points : (N, D) float64
    columns : list of D str (``dim_0 ...`` when the file names none)
    """
    p = Path(path)
    if not p.exists():
        raise FileFormatError(f"{p}: no such file")
    if p.is_dir():
        raise FileFormatError(f"{p}: is a folder, not a point file")
    suffix = p.suffix.lower()
    if suffix == ".npy":
        try:
            arr = np.load(p, allow_pickle=False)
        except Exception as e:  # numpy raises several types for corrupt files
            raise FileFormatError(f"{p}: not a readable .npy file ({e})") from None
        columns = None
    elif suffix == ".npz":
        try:
            with np.load(p, allow_pickle=False) as z:
                names = list(z.files)
                key = "points" if "points" in names else ("vertices" if "vertices" in names else None)
                if key is None:
                    numeric = [k for k in names if z[k].ndim == 2]
                    if len(numeric) != 1:
                        raise FileFormatError(
                            f"{p}: holds arrays {names}; name the point array 'points' "
                            "(or store only one 2D array)")
                    key = numeric[0]
                arr = z[key]
                columns = [str(c) for c in z["columns"]] if "columns" in names else None
        except FileFormatError:
            raise
        except Exception as e:
            raise FileFormatError(f"{p}: not a readable .npz file ({e})") from None
    elif suffix == ".ply":
        data = read_ply(p)
        arr, columns = data["points"], data["columns"]
    else:
        arr, columns = _read_text(p, delimiter, header)
    arr = np.asarray(arr)
    if arr.ndim != 2:
        raise FileFormatError(f"{p}: expected a 2D table of points (N rows, D columns), "
                              f"got an array of shape {arr.shape}")
    if not np.issubdtype(arr.dtype, np.number):
        raise FileFormatError(f"{p}: the point array is not numeric (dtype {arr.dtype})")
    arr = arr.astype(np.float64)
    if columns is None or len(columns) != arr.shape[1]:
        columns = default_columns(arr.shape[1])
    return arr, list(columns)


# --------------------------------------------------------------------------- atomic writing

class _AtomicWriter:
    def __init__(self, path, protect=()):
        self.path = Path(path)
        for q in protect:
            if q is not None and Path(q).exists() and self.path.exists() and \
                    os.path.samefile(q, self.path):
                raise InputError(f"refusing to overwrite the input file {q}; choose another output")
        if self.path.parent and not self.path.parent.exists():
            raise FileFormatError(f"{self.path.parent}: output folder does not exist")

    def __enter__(self):
        fd, self.tmp = tempfile.mkstemp(prefix=".tmp-", suffix=self.path.suffix,
                                        dir=str(self.path.parent or "."))
        self.fh = os.fdopen(fd, "wb")
        return self.fh

    def __exit__(self, exc_type, exc, tb):
        self.fh.close()
        if exc_type is None:
            umask = os.umask(0)
            os.umask(umask)
            os.chmod(self.tmp, 0o666 & ~umask)  # mkstemp creates 0600; outputs are for sharing
            os.replace(self.tmp, self.path)
        else:
            os.unlink(self.tmp)
        return False


def write_points(path, points, columns: Sequence[str] | None = None, extra: dict | None = None,
                 protect=()):
    """Write an (N, D) cloud as CSV (header row of column names) or NPZ (``points``, ``columns``).

    ``extra`` (NPZ only): more arrays to store, e.g. metadata as a JSON string.
    """
    pts = np.asarray(points, dtype=np.float64)
    cols = list(columns) if columns is not None else default_columns(pts.shape[1])
    p = Path(path)
    suffix = p.suffix.lower()
    with _AtomicWriter(p, protect) as fh:
        if suffix == ".npz":
            np.savez_compressed(fh, points=pts, columns=np.array(cols), **(extra or {}))
        elif suffix in (".csv", ".txt", ".tsv"):
            delim = "\t" if suffix == ".tsv" else ","
            buf = _io.StringIO()
            np.savetxt(buf, pts, delimiter=delim, header=delim.join(cols), comments="", fmt="%.17g")
            fh.write(buf.getvalue().encode())
        else:
            raise InputError(f"{p}: cannot write points as {suffix!r}; use .csv, .tsv or .npz")


# --------------------------------------------------------------------------- PLY

_PLY_TYPES = {
    "char": "i1", "int8": "i1", "uchar": "u1", "uint8": "u1", "short": "i2", "int16": "i2",
    "ushort": "u2", "uint16": "u2", "int": "i4", "int32": "i4", "uint": "u4", "uint32": "u4",
    "float": "f4", "float32": "f4", "double": "f8", "float64": "f8",
}


def _ply_column_names(mesh_columns, projection_labels):
    """Property name for each original column: its own name unless it collides with x/y/z."""
    names = []
    for c in mesh_columns:
        name = c if _NAME_RE.match(c) else re.sub(r"[^A-Za-z0-9_]", "_", c)
        if name in ("x", "y", "z", "u", "v", "nx", "ny", "nz"):
            name = name + "_data"
        names.append(name)
    return names


def write_ply(path, mesh: TorusMesh, projection="0,1,2", ascii: bool = False, protect=()):
    """Write the mesh as PLY.

    Vertex properties: ``x y z`` (float, the chosen projection), then every original coordinate
    as its own double property (named by its column; a column literally called x, y, z, u or v
    is stored as ``x_data`` ... so the projection cannot shadow it), then ``u v`` (double).
    Faces: ``vertex_indices`` only, consistently oriented (the side seen is derived from the
    order; an extra face property would break meshio's reader). Comments record the column names, the projection
    and the two non-trivial cycles so :func:`read_ply` restores the D-dimensional mesh exactly.
    """
    from .mesh_model import ply_data_properties, write_ply_sidecar
    from .projection import project

    p3, labels = project(mesh.vertices, mesh.columns, projection)
    names = _ply_column_names(mesh.columns, labels)
    extra = ply_data_properties(mesh, names)  # data columns (jacobi, t, ...) as doubles
    n, f = mesh.n_vertices, len(mesh.faces)
    header = ["ply", f"format {'ascii' if ascii else 'binary_little_endian'} 1.0",
              "comment generated by torus-mesh",
              "comment torus-mesh columns " + json.dumps(list(mesh.columns)),
              "comment torus-mesh column-properties " + json.dumps(names),
              "comment torus-mesh projection " + json.dumps(labels),
              "comment torus-mesh toroidal-cycle " + json.dumps(mesh.toroidal_cycle.tolist()),
              "comment torus-mesh poloidal-cycle " + json.dumps(mesh.poloidal_cycle.tolist()),
              f"element vertex {n}",
              "property float x", "property float y", "property float z"]
    header += [f"property double {nm}" for nm in names]
    header += ["property double u", "property double v"]
    header += [f"property double {nm}" for nm in extra]
    header += [f"element face {f}", "property list uchar int vertex_indices",
               "end_header"]
    vdtype = [("x", "<f4"), ("y", "<f4"), ("z", "<f4")] + [(nm, "<f8") for nm in names] + \
             [("u", "<f8"), ("v", "<f8")] + [(nm, "<f8") for nm in extra]
    vert = np.empty(n, dtype=vdtype)
    vert["x"], vert["y"], vert["z"] = p3[:, 0], p3[:, 1], p3[:, 2]
    for j, nm in enumerate(names):
        vert[nm] = mesh.vertices[:, j]
    vert["u"], vert["v"] = mesh.uv[:, 0], mesh.uv[:, 1]
    for nm, values in extra.items():
        vert[nm] = values
    face = np.empty(f, dtype=[("n", "u1"), ("i", "<i4", (3,))])
    face["n"] = 3
    face["i"] = mesh.faces
    with _AtomicWriter(path, protect) as fh:
        fh.write(("\n".join(header) + "\n").encode("ascii"))
        if ascii:
            buf = _io.StringIO()
            fmt = " ".join(["%.9g"] * 3 + ["%.17g"] * (len(names) + 2 + len(extra)))
            np.savetxt(buf, np.column_stack([p3, mesh.vertices, mesh.uv, *extra.values()]),
                       fmt=fmt)
            np.savetxt(buf, np.column_stack([np.full(f, 3), mesh.faces]), fmt="%d")
            fh.write(buf.getvalue().encode("ascii"))
        else:
            fh.write(vert.tobytes())
            fh.write(face.tobytes())
    write_ply_sidecar(path, mesh, protect)


def read_ply(path) -> dict:
    """Read a PLY file (ASCII or binary) written by torus-mesh or anything else.

    Returns a dict with ``points`` (N, D) float64 and ``columns``: the original coordinates when
    the file was written by torus-mesh, else every scalar vertex property (x, y, z first);
    ``faces`` (F, 3) int64 or None; ``uv`` (N, 2) or None; ``properties`` (all vertex arrays by
    name); ``comments``; and, for torus-mesh files, ``toroidal_cycle`` / ``poloidal_cycle``.
    """
    p = Path(path)
    try:
        raw = p.read_bytes()
    except OSError as e:
        raise FileFormatError(f"{p}: cannot read ({e.strerror})") from None
    if not raw.startswith(b"ply"):
        raise FileFormatError(f"{p}: not a PLY file (it does not start with 'ply')")
    end = raw.find(b"end_header")
    if end < 0:
        raise FileFormatError(f"{p}: PLY header has no end_header line")
    nl = raw.find(b"\n", end)
    body = raw[nl + 1:]
    header = raw[:end].decode("ascii", errors="replace").splitlines()
    fmt, elements, comments = None, [], []
    for ln in header[1:]:
        tok = ln.split()
        if not tok:
            continue
        if tok[0] == "format":
            fmt = tok[1]
        elif tok[0] == "comment":
            comments.append(ln[len("comment "):])
        elif tok[0] == "element":
            elements.append({"name": tok[1], "count": int(tok[2]), "props": []})
        elif tok[0] == "property":
            if not elements:
                raise FileFormatError(f"{p}: PLY property before any element")
            if tok[1] == "list":
                elements[-1]["props"].append((tok[4], "list", _PLY_TYPES.get(tok[2]), _PLY_TYPES.get(tok[3])))
            else:
                if tok[1] not in _PLY_TYPES:
                    raise FileFormatError(f"{p}: unknown PLY property type {tok[1]!r}")
                elements[-1]["props"].append((tok[2], _PLY_TYPES[tok[1]]))
    if fmt not in ("ascii", "binary_little_endian", "binary_big_endian"):
        raise FileFormatError(f"{p}: unsupported PLY format {fmt!r}")
    data = {}
    try:
        if fmt == "ascii":
            words = body.decode("ascii").split()
            pos = 0
            for el in elements:
                rows = []
                for _ in range(el["count"]):
                    row = []
                    for prop in el["props"]:
                        if prop[1] == "list":
                            k = int(words[pos]); pos += 1
                            row.append([float(w) for w in words[pos:pos + k]]); pos += k
                        else:
                            row.append(float(words[pos])); pos += 1
                    rows.append(row)
                data[el["name"]] = (el, rows)
        else:
            endian = "<" if fmt == "binary_little_endian" else ">"
            offset = 0
            for el in elements:
                if any(pr[1] == "list" for pr in el["props"]):
                    # only fixed-size triangle lists are supported in binary (what meshers write)
                    dt = []
                    for pr in el["props"]:
                        if pr[1] == "list":
                            dt += [(pr[0] + "_n", endian + pr[2]), (pr[0], endian + pr[3], (3,))]
                        else:
                            dt.append((pr[0], endian + pr[1]))
                    arr = np.frombuffer(body, dtype=np.dtype(dt), count=el["count"], offset=offset)
                    for pr in el["props"]:
                        if pr[1] == "list" and el["count"] and np.any(arr[pr[0] + "_n"] != 3):
                            raise FileFormatError(f"{p}: only triangle faces are supported")
                else:
                    dt = np.dtype([(pr[0], endian + pr[1]) for pr in el["props"]])
                    arr = np.frombuffer(body, dtype=dt, count=el["count"], offset=offset)
                offset += arr.nbytes
                data[el["name"]] = (el, arr)
    except (ValueError, IndexError) as e:
        raise FileFormatError(f"{p}: PLY body is truncated or does not match its header ({e})") from None

    def column(el_name, prop):
        el, arr = data[el_name]
        names = [pr[0] for pr in el["props"]]
        j = names.index(prop)
        if isinstance(arr, list):
            vals = [r[j] for r in arr]
            return np.array(vals, dtype=np.float64 if el["props"][j][1] != "list" else np.int64)
        return np.asarray(arr[prop])

    if "vertex" not in data:
        raise FileFormatError(f"{p}: PLY file has no vertex element")
    vel = data["vertex"][0]
    vnames = [pr[0] for pr in vel["props"] if pr[1] != "list"]
    props = {nm: column("vertex", nm).astype(np.float64) for nm in vnames}
    meta = {}
    for c in comments:
        if c.startswith("torus-mesh "):
            key, _, val = c[len("torus-mesh "):].partition(" ")
            try:
                meta[key] = json.loads(val)
            except json.JSONDecodeError:
                pass
    if "columns" in meta and "column-properties" in meta:
        columns = meta["columns"]
        points = np.column_stack([props[nm] for nm in meta["column-properties"]])
    else:
        order = [nm for nm in ("x", "y", "z") if nm in props]
        skip = {"u", "v", "s", "t", "nx", "ny", "nz", "red", "green", "blue", "alpha", "quality",
                "texture_u", "texture_v"}
        order += [nm for nm in vnames if nm not in order and nm not in skip]
        columns = order
        points = np.column_stack([props[nm] for nm in order]) if order else np.zeros((0, 0))
    faces = None
    if "face" in data:
        fel = data["face"][0]
        lst = [pr[0] for pr in fel["props"] if pr[1] == "list"]
        if lst:
            el, arr = data["face"]
            if isinstance(arr, list):
                j = [pr[0] for pr in el["props"]].index(lst[0])
                rows = [r[j] for r in arr]
                if any(len(r) != 3 for r in rows):
                    raise FileFormatError(f"{p}: only triangle faces are supported")
                faces = np.array(rows, dtype=np.int64).reshape(-1, 3)
            else:
                faces = np.asarray(arr[lst[0]], dtype=np.int64).reshape(-1, 3)
    uv = np.column_stack([props["u"], props["v"]]) if "u" in props and "v" in props else None
    out = {"points": points, "columns": columns, "faces": faces, "uv": uv, "properties": props,
           "comments": comments}
    for key in ("toroidal-cycle", "poloidal-cycle"):
        if key in meta:
            out[key.replace("-", "_")] = np.asarray(meta[key], dtype=np.int64)
    return out


# --------------------------------------------------------------------------- OBJ / NPZ

def write_obj(path, mesh: TorusMesh, projection="0,1,2", protect=()):
    """Wavefront OBJ of the projected 3D mesh, with (u, v) as ``vt`` (one per vertex)."""
    from .projection import project

    p3, labels = project(mesh.vertices, mesh.columns, projection)
    buf = _io.StringIO()
    buf.write(f"# torus-mesh: {mesh.n_vertices} vertices, projection {','.join(labels)}\n")
    np.savetxt(buf, p3, fmt="v %.9g %.9g %.9g")
    np.savetxt(buf, mesh.uv, fmt="vt %.9g %.9g")
    f1 = mesh.faces + 1
    np.savetxt(buf, np.column_stack([f1[:, 0], f1[:, 0], f1[:, 1], f1[:, 1], f1[:, 2], f1[:, 2]]),
               fmt="f %d/%d %d/%d %d/%d")
    with _AtomicWriter(path, protect) as fh:
        fh.write(buf.getvalue().encode())


def write_npz(path, mesh: TorusMesh, protect=()):
    """NPZ with ``vertices`` (N, D), ``faces`` (F, 3), ``uv`` (N, 2), ``columns`` (D,) str,
    ``toroidal_cycle``, ``poloidal_cycle`` (vertex index arrays; toroidal is the longer),
    ``graph_edges`` (E, 2), ``input_index`` (N,), ``diagnostics`` (JSON string), and the data
    columns and fitted models (:func:`torus_core.mesh_model.storage_arrays`)."""
    from .mesh_model import storage_arrays

    with _AtomicWriter(path, protect) as fh:
        np.savez_compressed(
            fh, vertices=mesh.vertices, faces=mesh.faces, uv=mesh.uv,
            columns=np.array(mesh.columns, dtype=str), toroidal_cycle=mesh.toroidal_cycle,
            poloidal_cycle=mesh.poloidal_cycle, graph_edges=mesh.graph_edges,
            input_index=mesh.input_index,
            diagnostics=np.array(json.dumps(mesh.diagnostics, default=_json_default)),
            **storage_arrays(mesh))


def _json_default(o):
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    return str(o)


def write_mesh(path, mesh: TorusMesh, projection="0,1,2", ascii: bool = False, protect=()):
    """Write ``mesh`` by extension: ``.ply`` (binary, or ASCII), ``.obj`` or ``.npz``."""
    suffix = Path(path).suffix.lower()
    if suffix == ".ply":
        write_ply(path, mesh, projection, ascii=ascii, protect=protect)
    elif suffix == ".obj":
        write_obj(path, mesh, projection, protect=protect)
    elif suffix == ".npz":
        write_npz(path, mesh, protect=protect)
    else:
        raise InputError(f"{path}: unknown mesh format {suffix!r}; use .ply, .obj or .npz")


def read_mesh(path) -> TorusMesh:
    """Read a mesh written by torus-mesh (``.npz`` or ``.ply``) back into a :class:`TorusMesh`."""
    p = Path(path)
    if not p.exists():
        raise FileFormatError(f"{p}: no such file")
    suffix = p.suffix.lower()
    if suffix == ".npz":
        try:
            with np.load(p, allow_pickle=False) as z:
                missing = [k for k in ("vertices", "faces") if k not in z.files]
                if missing:
                    raise FileFormatError(f"{p}: not a torus-mesh NPZ (missing {', '.join(missing)})")
                d = {k: z[k] for k in z.files}
        except FileFormatError:
            raise
        except Exception as e:
            raise FileFormatError(f"{p}: not a readable .npz file ({e})") from None
        from .mesh_model import restore_storage

        v = d["vertices"]
        return restore_storage(TorusMesh(
            vertices=v, faces=d["faces"], uv=d.get("uv", np.zeros((len(v), 2))),
            columns=[str(c) for c in d["columns"]] if "columns" in d else default_columns(v.shape[1]),
            toroidal_cycle=d.get("toroidal_cycle", np.zeros(0)),
            poloidal_cycle=d.get("poloidal_cycle", np.zeros(0)),
            graph_edges=d.get("graph_edges", np.zeros((0, 2))),
            input_index=d.get("input_index"),
            diagnostics=json.loads(str(d["diagnostics"])) if "diagnostics" in d else {}), d)
    if suffix == ".ply":
        d = read_ply(p)
        if d["faces"] is None:
            raise FileFormatError(f"{p}: PLY file has no faces")
        from .mesh_model import read_ply_sidecar

        v = d["points"]
        return read_ply_sidecar(p, TorusMesh(vertices=v, faces=d["faces"],
                         uv=d["uv"] if d["uv"] is not None else np.zeros((len(v), 2)),
                         columns=d["columns"], toroidal_cycle=d.get("toroidal_cycle", np.zeros(0)),
                         poloidal_cycle=d.get("poloidal_cycle", np.zeros(0))))
    if suffix == ".obj":
        raise FileFormatError(f"{p}: OBJ holds only the 3D projection; read the .npz or .ply")
    raise FileFormatError(f"{p}: unknown mesh format {suffix!r}; use .npz or .ply")
