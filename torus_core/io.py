"""Reading point clouds and reading/writing meshes (CSV/TSV/text, NPY, NPZ, PLY, OBJ).

Writers go through a temporary file in the target folder and rename it at the end, so a failed
run never leaves a half-written output, and they refuse to overwrite an input they were given.
A command lists all its outputs in one :class:`OutputSet`: they are checked before the work
starts and renamed into place together at the end (all or none).
"""
from __future__ import annotations

import contextvars
import errno
import io as _io
import json
import os
import re
import tempfile
from pathlib import Path
from typing import Sequence

import numpy as np

from .errors import FileFormatError, InputError, OutputError
from .result import TorusMesh

__all__ = [
    "read_points", "write_points", "write_mesh", "read_mesh", "write_ply", "read_ply",
    "write_obj", "write_npz", "POINT_SUFFIXES", "MESH_SUFFIXES", "AtomicWriter", "OutputSet",
    "check_output_paths", "write_bytes", "write_json", "json_default", "os_error_message",
    "ply_property_names", "check_column_names", "remove_stale_temporaries", "TEMP_PREFIX",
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
        text = path.read_bytes().decode("utf-8-sig")
    except UnicodeDecodeError as e:
        raise FileFormatError(f"{path}: not a text file ({e.reason}); expected CSV/TSV/whitespace "
                              "numbers, .npy, .npz or .ply") from None
    # (file line number, text) of every line that holds data: blank and '#' lines are skipped
    lines = [(i + 1, ln) for i, ln in enumerate(text.splitlines())
             if ln.strip() and not ln.lstrip().startswith("#")]
    if not lines:
        raise FileFormatError(f"{path}: the file holds no data rows")
    delim = _sniff_delimiter(lines[0][1]) if delimiter in (None, "auto") else delimiter
    if delimiter in ("\\t", "tab"):
        delim = "\t"
    if delimiter in ("whitespace", "space", " "):
        delim = None

    def split(ln):
        return [t.strip().strip('"').strip("'") for t in (ln.split(delim) if delim else ln.split())]

    first = split(lines[0][1])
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
    width = len(columns) if columns else len(split(body[0][1]))

    def where(row):  # data rows count from 1 after the header; the file line helps an editor
        return f"{path}, data row {row + 1} (file line {body[row][0]})"

    rows = []
    for i, (_, ln) in enumerate(body):
        toks = split(ln)
        if len(toks) != width:
            raise FileFormatError(f"{where(i)}: {len(toks)} values where the "
                                  f"{'header' if has_header else 'first row'} has {width}")
        rows.append(toks)
    try:
        arr = np.array(rows, dtype=np.float64)
    except ValueError:
        for i, toks in enumerate(rows):
            for j, t in enumerate(toks):
                if not _is_number(t):
                    raise FileFormatError(f"{where(i)}, column {j + 1}: {t[:40]!r} is not a number "
                                          "(is the header or delimiter right?)") from None
        raise FileFormatError(f"{path}: the values are not all numbers") from None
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
    try:
        return _read_points(p, delimiter, header)
    except OSError as e:  # unreadable (permissions), a device error, ...
        raise FileFormatError(os_error_message(e, p, "read")) from None


def _read_points(p: Path, delimiter, header):
    suffix = p.suffix.lower()
    if suffix == ".npy":
        try:
            with open(p, "rb") as fh:
                arr = np.load(fh, allow_pickle=False)
        except Exception as e:  # numpy raises several types for corrupt files
            raise FileFormatError(f"{p}: not a readable .npy file ({e})") from None
        columns = None
    elif suffix == ".npz":
        try:
            with open(p, "rb") as fh, np.load(fh, allow_pickle=False) as z:  # closed on errors too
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
    if np.iscomplexobj(arr):
        raise FileFormatError(f"{p}: the points are complex numbers (dtype {arr.dtype}); store "
                              "real coordinates, e.g. real and imaginary parts as columns")
    arr = arr.astype(np.float64)
    if columns is None or len(columns) != arr.shape[1]:
        columns = default_columns(arr.shape[1])
    check_column_names(columns, p)
    return arr, list(columns)


def check_column_names(columns, source=None):
    """Refuse a column name given twice (a projection or a PLY property could not tell them
    apart). Raises FileFormatError naming both positions."""
    seen = {}
    for j, c in enumerate(columns):
        if c in seen:
            where = f"{source}: " if source else ""
            raise FileFormatError(f"{where}column name {c!r} appears "
                                  f"twice (columns {seen[c] + 1} and {j + 1}); give every column "
                                  "its own name")
        seen[c] = j


# --------------------------------------------------------------------------- atomic writing

#: Prefix of the temporary files outputs are written to before the rename (hidden on Unix).
TEMP_PREFIX = ".tmp-"

_OS_HINTS = {
    errno.ENOSPC: "the disk is full; free some space or write elsewhere",
    errno.EDQUOT: "the disk quota is used up; free some space or write elsewhere",
    errno.EROFS: "write to another folder",
    errno.EACCES: "check the permissions or write elsewhere",
    errno.EPERM: "check the permissions or write elsewhere",
    errno.EISDIR: "name a file, not a folder",
    errno.ENOTDIR: "a part of the path is a file, not a folder",
    errno.ENOENT: "check the path",
    errno.ENAMETOOLONG: "choose a shorter name",
}


def os_error_message(error: OSError, path=None, action="write") -> str:
    """One line for an OSError: what failed on which path, the system's reason and a hint."""
    where = path if path is not None else (error.filename or "")
    reason = error.strerror or str(error)
    hint = _OS_HINTS.get(error.errno)
    return f"{where}: cannot {action} ({reason}){'; ' + hint if hint else ''}"


def _same_path(a: Path, b: Path) -> bool:
    """Whether two paths name one file (also through symlinks or hard links)."""
    if os.path.abspath(a) == os.path.abspath(b) or a.resolve() == b.resolve():
        return True
    try:
        return os.path.samefile(a, b)
    except OSError:  # one of them does not exist (yet)
        return False


def _refuse_inputs(path: Path, inputs):
    for q in inputs:
        if _same_path(path, q):
            raise InputError(f"refusing to overwrite the input file {q}; choose another output")


def check_output_paths(paths, inputs=()) -> list[Path]:
    """Check every output path of a command before the work starts.

    Each must differ from every input and from the other outputs, must not be a folder, and its
    folder must exist and accept new files (probed by creating and deleting a temporary file).
    Returns the paths as :class:`Path`. Raises InputError (a clash with an input or another
    output) or OutputError (the path cannot be written, with the reason and a hint).
    """
    outs = [Path(p) for p in paths if p is not None]
    ins = [Path(q) for q in inputs if q is not None]
    for i, p in enumerate(outs):
        _refuse_inputs(p, ins)
        for other in outs[:i]:
            if _same_path(p, other):
                raise InputError(f"two outputs name the same file {p}; give each its own path")
        if p.is_dir():
            example = p / ("out" + p.suffix)
            raise OutputError(f"{p}: is a folder; name a file to write (e.g. {example})")
        folder = p.parent
        if not folder.exists():
            raise OutputError(f"{folder}: output folder does not exist; create it first")
        if not folder.is_dir():
            raise OutputError(f"{folder}: is a file, not a folder, so {p.name} cannot be written "
                              "in it")
        try:
            fd, probe = tempfile.mkstemp(prefix=TEMP_PREFIX, dir=str(folder))
            os.close(fd)
            os.unlink(probe)
        except OSError as e:
            raise OutputError(os_error_message(e, folder, "create files in this folder")) from None
    return outs


def _sharing_mode() -> int:
    """What a new file's mode would be under the umask (mkstemp creates 0600)."""
    umask = os.umask(0)
    os.umask(umask)
    return 0o666 & ~umask


_ACTIVE_OUTPUTS: contextvars.ContextVar = contextvars.ContextVar("torus_mesh_outputs", default=None)


class OutputSet:
    """The output files of one command: checked before the work, then written all or none.

    ::

        with OutputSet([mesh_path, report_path], inputs=[points_path]):
            mesh = mesh_torus(...)          # the work
            write_mesh(mesh_path, mesh)     # goes to a temporary file in the same folder
            ...
        # every output was renamed into place; on an exception (also Ctrl-C / SIGTERM) none was,
        # the temporary files are gone and any previous outputs are untouched

    Every :class:`AtomicWriter` opened inside the block joins the set; a path not listed up
    front is checked when its writer opens.
    """

    def __init__(self, paths, inputs=()):
        self.inputs = [Path(q) for q in inputs if q is not None]
        self.paths = check_output_paths(paths, self.inputs)
        for path in self.paths:  # what a killed earlier run left behind
            remove_stale_temporaries(path)
        self._pending: list[tuple[str, Path]] = []  # (complete temporary file, target)
        self._temps: set[str] = set()  # every temporary file, complete or not
        self._token = self._parent = None

    def __enter__(self):
        self._parent = _ACTIVE_OUTPUTS.get()  # a set inside another hands its files over
        self._token = _ACTIVE_OUTPUTS.set(self)
        return self

    def __exit__(self, exc_type, exc, tb):
        _ACTIVE_OUTPUTS.reset(self._token)
        if exc_type is None:
            self._commit()
        else:
            self.discard()
        return False

    def _join(self, path: Path):
        if not any(_same_path(path, p) for p in self.paths):
            check_output_paths([path], self.inputs + self.paths)
            self.paths.append(path)

    def _add(self, tmp: str, target: Path):
        self._pending.append((tmp, target))

    def discard(self):
        """Remove every temporary file written so far."""
        for tmp in self._temps | {tmp for tmp, _ in self._pending}:
            _remove_quietly(tmp)
        self._pending.clear()
        self._temps.clear()

    def _commit(self):
        if self._parent is not None:
            for path in self.paths:
                self._parent._join(path)
            self._parent._pending.extend(self._pending)
            self._parent._temps |= self._temps
            self._pending.clear()
            self._temps.clear()
            return
        # the renames are not interrupted half-way: a signal waits until all are done
        blocked = _block_signals()
        try:
            for i, (tmp, target) in enumerate(self._pending):
                try:
                    os.replace(tmp, target)
                except OSError as e:
                    for rest, _ in self._pending[i:]:
                        _remove_quietly(rest)
                    self._pending.clear()
                    raise OutputError(os_error_message(e, target)) from None
            self._pending.clear()
            self._temps.clear()
        finally:
            _unblock_signals(blocked)


def _temp_prefix(target: Path) -> str:
    """Temporary files of ``target`` are ``.tmp-NAME-PID-RANDOM`` in its folder."""
    return f"{TEMP_PREFIX}{target.name}-"


def remove_stale_temporaries(target) -> list[Path]:
    """Remove the temporary files of ``target`` left by runs that were killed (SIGKILL, power
    loss): those whose process no longer exists. Returns the files removed."""
    target = Path(target)
    prefix = _temp_prefix(target)
    removed = []
    try:
        names = os.listdir(target.parent)
    except OSError:
        return removed
    for name in names:
        pid = name[len(prefix):].partition("-")[0] if name.startswith(prefix) else ""
        if pid.isdigit() and not _process_exists(int(pid)):
            try:
                os.unlink(target.parent / name)
                removed.append(target.parent / name)
            except OSError:
                pass
    return removed


def _process_exists(pid: int) -> bool:
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except OSError:  # e.g. another user's process
        return True
    return True


def _remove_quietly(path):
    try:
        os.unlink(path)
    except FileNotFoundError:
        pass


def _block_signals():
    import signal
    import threading

    if not hasattr(signal, "pthread_sigmask") or \
            threading.current_thread() is not threading.main_thread():
        return None
    return signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT, signal.SIGTERM})


def _unblock_signals(previous):
    if previous is not None:
        import signal

        signal.pthread_sigmask(signal.SIG_SETMASK, previous)


class AtomicWriter:
    """``with AtomicWriter(path, protect) as fh: fh.write(...)``: write ``path`` through a
    temporary file in its folder, renamed over ``path`` only when the block succeeds (so a failed
    or interrupted write never leaves a partial file and never touches a previous one). The file
    gets the usual mode under the umask. Inside an :class:`OutputSet` the rename waits for the
    whole set. ``protect``: input paths it refuses to write over. OS errors become OutputError.
    """

    def __init__(self, path, protect=()):
        self.path = Path(path)
        self.outputs = _ACTIVE_OUTPUTS.get()
        if self.outputs is not None:
            _refuse_inputs(self.path, [Path(q) for q in protect if q is not None])
            self.outputs._join(self.path)
        else:
            check_output_paths([self.path], protect)
        self.tmp = None

    def __enter__(self):
        try:
            fd, self.tmp = tempfile.mkstemp(prefix=_temp_prefix(self.path) + f"{os.getpid()}-",
                                            dir=str(self.path.parent))
        except OSError as e:
            raise OutputError(os_error_message(e, self.path)) from None
        if self.outputs is not None:  # removed with the set even if interrupted right here
            self.outputs._temps.add(self.tmp)
        try:
            os.chmod(self.tmp, _sharing_mode())
        except OSError:
            pass
        self.fh = os.fdopen(fd, "wb")
        return self.fh

    def __exit__(self, exc_type, exc, tb):
        try:
            self.fh.close()  # flushes: a full disk may only show here
        except OSError as e:
            if exc_type is None:
                _remove_quietly(self.tmp)
                raise OutputError(os_error_message(e, self.path)) from None
        if exc_type is not None:
            _remove_quietly(self.tmp)
            if issubclass(exc_type, OSError):
                raise OutputError(os_error_message(exc, self.path)) from None
            return False
        if self.outputs is not None:
            self.outputs._add(self.tmp, self.path)
        else:
            try:
                os.replace(self.tmp, self.path)
            except OSError as e:
                _remove_quietly(self.tmp)
                raise OutputError(os_error_message(e, self.path)) from None
        return False


def write_bytes(path, data: bytes, protect=()):
    """Write ``data`` to ``path`` through :class:`AtomicWriter`."""
    with AtomicWriter(path, protect) as fh:
        fh.write(data)


def write_json(path, data, protect=(), indent=2):
    """Write ``data`` as JSON (numpy values converted by :func:`json_default`) atomically."""
    write_bytes(path, (json.dumps(data, indent=indent, default=json_default) + "\n").encode(),
                protect)


def json_default(o):
    """``json.dumps(default=...)`` for what torus-mesh puts in reports and metadata: numpy
    scalars and arrays, complex numbers (as [real, imag]), paths and sets. Anything else is a
    TypeError, as json itself would raise."""
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, np.generic):
        return json_default(o.item()) if isinstance(o, np.complexfloating) else o.item()
    if isinstance(o, complex):
        return [o.real, o.imag]
    if isinstance(o, Path):
        return str(o)
    if isinstance(o, (set, frozenset)):
        return sorted(o)
    raise TypeError(f"not JSON serializable: {type(o).__name__}")


def write_points(path, points, columns: Sequence[str] | None = None, extra: dict | None = None,
                 protect=()):
    """Write an (N, D) cloud as CSV (header row of column names) or NPZ (``points``, ``columns``).

    ``extra`` (NPZ only): more arrays to store, e.g. metadata as a JSON string.
    """
    pts = np.asarray(points, dtype=np.float64)
    cols = list(columns) if columns is not None else default_columns(pts.shape[1])
    p = Path(path)
    suffix = p.suffix.lower()
    with AtomicWriter(p, protect) as fh:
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


def ply_property_names(columns) -> list[str]:
    """PLY vertex property name of each column: its own name, with characters a PLY name cannot
    hold replaced by ``_``, and ``_data`` appended to x, y, z, u, v, nx, ny, nz (so the projection
    and (u, v) cannot shadow it). Raises InputError when two columns would get the same name
    (e.g. ``a b`` and ``a_b``, or ``x`` and ``x_data``), before any work is done."""
    names, source = [], {}
    for c in columns:
        name = c if _NAME_RE.match(c) else re.sub(r"[^A-Za-z0-9_]", "_", c)
        name = name or "_"  # an empty name would leave the header line without one
        if name in ("x", "y", "z", "u", "v", "nx", "ny", "nz"):
            name = name + "_data"
        if name in source:
            raise InputError(f"columns {source[name]!r} and {c!r} would both be stored as the PLY "
                             f"property {name!r}; rename one of them (or write .npz)")
        source[name] = c
        names.append(name)
    return names


def write_ply(path, mesh: TorusMesh, projection=None, ascii: bool = False, protect=()):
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

    names = ply_property_names(mesh.columns)
    p3, labels = project(mesh.vertices, mesh.columns,
                         mesh.projection if projection is None else projection)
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
    with AtomicWriter(path, protect) as fh:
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


_PLY_FORMATS = ("ascii", "binary_little_endian", "binary_big_endian")
_PLY_INTEGER_TYPES = {t for t, code in _PLY_TYPES.items() if code[0] in "iu"}


def _ply_header(raw: bytes, p: Path):
    """Parse the header line by line (a property or comment may contain the word end_header).

    Returns (format, elements, comments, body offset); elements are dicts with ``name``,
    ``count`` and ``props``: (name, dtype code) or (name, "list", count code, item code).
    """
    if not raw.startswith(b"ply"):
        raise FileFormatError(f"{p}: not a PLY file (it does not start with 'ply')")
    fmt, elements, comments, pos, lineno = None, [], [], 0, 0
    while True:
        nl = raw.find(b"\n", pos)
        if nl < 0:
            raise FileFormatError(f"{p}: PLY header has no end_header line (is the file cut "
                                  "short?)")
        line = raw[pos:nl].decode("ascii", errors="replace").strip()
        pos, lineno = nl + 1, lineno + 1
        tok = line.split()
        if lineno == 1:
            if tok != ["ply"]:
                raise FileFormatError(f"{p}: not a PLY file (the first line is not 'ply')")
            continue
        if line == "end_header":
            break

        def bad(why):
            return FileFormatError(f"{p}, PLY header line {lineno} {line[:60]!r}: {why}")

        if not tok:
            continue
        if tok[0] in ("comment", "obj_info"):
            if tok[0] == "comment":
                comments.append(line[len("comment"):].strip())
        elif tok[0] == "format":
            if len(tok) != 3 or tok[1] not in _PLY_FORMATS:
                raise bad("expected 'format ascii|binary_little_endian|binary_big_endian 1.0'")
            fmt = tok[1]
        elif tok[0] == "element":
            if len(tok) != 3 or not tok[2].isdigit():
                raise bad("expected 'element NAME COUNT' with a whole number COUNT")
            if any(el["name"] == tok[1] for el in elements):
                raise bad(f"element {tok[1]!r} is declared twice")
            elements.append({"name": tok[1], "count": int(tok[2]), "props": []})
        elif tok[0] == "property":
            if not elements:
                raise bad("a property before any element")
            if len(tok) >= 2 and tok[1] == "list":
                if len(tok) != 5:
                    raise bad("expected 'property list COUNT_TYPE ITEM_TYPE NAME'")
                if tok[2] not in _PLY_INTEGER_TYPES or tok[3] not in _PLY_INTEGER_TYPES:
                    raise bad("list count and item types must be integer types "
                              f"({', '.join(sorted(_PLY_INTEGER_TYPES))})")
                prop = (tok[4], "list", _PLY_TYPES[tok[2]], _PLY_TYPES[tok[3]])
            else:
                if len(tok) != 3:
                    raise bad("expected 'property TYPE NAME'")
                if tok[1] not in _PLY_TYPES:
                    raise bad(f"unknown property type {tok[1]!r}")
                prop = (tok[2], _PLY_TYPES[tok[1]])
            if any(q[0] == prop[0] for q in elements[-1]["props"]):
                raise bad(f"property {prop[0]!r} is declared twice")
            elements[-1]["props"].append(prop)
        else:
            raise bad("not a PLY header line (format, element, property, comment, end_header)")
    if fmt is None:
        raise FileFormatError(f"{p}: PLY header has no format line")
    return fmt, elements, comments, pos


def _ply_body(body: bytes, fmt: str, elements, p: Path) -> dict:
    """Element name -> (element, rows (ASCII: list of lists) or a structured array (binary))."""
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
                            if k < 0 or pos + k > len(words):
                                raise ValueError(f"list of {k} items")
                            row.append([int(w) for w in words[pos:pos + k]]); pos += k
                        else:
                            row.append(float(words[pos])); pos += 1
                    rows.append(row)
                data[el["name"]] = (el, rows)
        else:
            endian = "<" if fmt == "binary_little_endian" else ">"
            offset = 0
            for el in elements:
                dt = []
                for pr in el["props"]:
                    if pr[1] == "list":
                        # only fixed-size triangle lists are supported in binary (what meshers write)
                        dt += [(pr[0] + " n", endian + pr[2]), (pr[0], endian + pr[3], (3,))]
                    else:
                        dt.append((pr[0], endian + pr[1]))
                arr = np.frombuffer(body, dtype=np.dtype(dt), count=el["count"], offset=offset)
                for pr in el["props"]:
                    if pr[1] == "list" and el["count"] and np.any(arr[pr[0] + " n"] != 3):
                        raise FileFormatError(f"{p}: only triangle faces are supported (a "
                                              f"{el['name']} list holds other than 3 items)")
                offset += arr.nbytes
                data[el["name"]] = (el, arr)
    except (ValueError, IndexError, OverflowError) as e:
        raise FileFormatError(f"{p}: PLY body is truncated or does not match its header ({e})") from None
    return data


def _ply_meta(comments) -> dict:
    """The torus-mesh header comments (``torus-mesh KEY JSON``) that parse, by key."""
    meta = {}
    for c in comments:
        if c.startswith("torus-mesh "):
            key, _, val = c[len("torus-mesh "):].partition(" ")
            try:
                meta[key] = json.loads(val)
            except (json.JSONDecodeError, RecursionError):
                pass
    return meta


def _string_list(value) -> bool:
    return isinstance(value, list) and all(isinstance(v, str) for v in value)


def read_ply(path) -> dict:
    """Read a PLY file (ASCII or binary) written by torus-mesh or anything else.

    Returns a dict with ``points`` (N, D) float64 and ``columns``: the original coordinates when
    the file was written by torus-mesh, else every scalar vertex property (x, y, z first);
    ``faces`` (F, 3) int64 or None; ``uv`` (N, 2) or None; ``properties`` (all vertex arrays by
    name); ``comments``; and, for torus-mesh files, ``toroidal_cycle`` / ``poloidal_cycle``.
    Raises FileFormatError for anything malformed (header, counts, types, truncated body).
    """
    p = Path(path)
    try:
        raw = p.read_bytes()
    except OSError as e:
        raise FileFormatError(os_error_message(e, p, "read")) from None
    fmt, elements, comments, start = _ply_header(raw, p)
    data = _ply_body(raw[start:], fmt, elements, p)

    def column(el_name, prop):
        el, arr = data[el_name]
        names = [pr[0] for pr in el["props"]]
        j = names.index(prop)
        if isinstance(arr, list):
            return np.array([r[j] for r in arr], dtype=np.float64)
        return np.asarray(arr[prop])

    if "vertex" not in data:
        raise FileFormatError(f"{p}: PLY file has no vertex element")
    vel = data["vertex"][0]
    vnames = [pr[0] for pr in vel["props"] if pr[1] != "list"]
    props = {nm: column("vertex", nm).astype(np.float64) for nm in vnames}
    meta = _ply_meta(comments)
    columns, stored = meta.get("columns"), meta.get("column-properties")
    if _string_list(columns) and _string_list(stored) and len(columns) == len(stored) \
            and columns:
        missing = [nm for nm in stored if nm not in props]
        if missing:
            raise FileFormatError(f"{p}: the header comment names vertex properties the file "
                                  f"does not have ({', '.join(missing[:3])}); the file is damaged")
        points = np.column_stack([props[nm] for nm in stored])
    else:
        order = [nm for nm in ("x", "y", "z") if nm in props]
        skip = {"u", "v", "s", "t", "nx", "ny", "nz", "red", "green", "blue", "alpha", "quality",
                "texture_u", "texture_v"}
        order += [nm for nm in vnames if nm not in order and nm not in skip]
        columns = order
        points = np.column_stack([props[nm] for nm in order]) if order else \
            np.zeros((vel["count"], 0))
    faces = None
    if "face" in data:
        el, arr = data["face"]
        lst = [pr[0] for pr in el["props"] if pr[1] == "list"]
        if lst:
            if isinstance(arr, list):
                j = [pr[0] for pr in el["props"]].index(lst[0])
                rows = [r[j] for r in arr]
                if any(len(r) != 3 for r in rows):
                    raise FileFormatError(f"{p}: only triangle faces are supported")
                faces = np.array(rows, dtype=np.int64).reshape(-1, 3)
            else:
                faces = np.asarray(arr[lst[0]], dtype=np.int64).reshape(-1, 3)
    uv = np.column_stack([props["u"], props["v"]]) if "u" in props and "v" in props else None
    out = {"points": points, "columns": list(columns), "faces": faces, "uv": uv,
           "properties": props, "comments": comments}
    if isinstance(meta.get("projection"), list) and len(meta["projection"]) == 3:
        out["projection"] = [str(s) for s in meta["projection"]]
    for key in ("toroidal-cycle", "poloidal-cycle"):
        value = meta.get(key)
        if isinstance(value, list) and all(isinstance(i, int) and not isinstance(i, bool)
                                           and abs(i) < 2 ** 62 for i in value):
            out[key.replace("-", "_")] = np.asarray(value, dtype=np.int64).reshape(-1)
    return out


# --------------------------------------------------------------------------- OBJ / NPZ

def write_obj(path, mesh: TorusMesh, projection=None, protect=()):
    """Wavefront OBJ of the projected 3D mesh, with (u, v) as ``vt`` (one per vertex)."""
    from .projection import project

    p3, labels = project(mesh.vertices, mesh.columns,
                         mesh.projection if projection is None else projection)
    buf = _io.StringIO()
    buf.write(f"# torus-mesh: {mesh.n_vertices} vertices, projection {','.join(labels)}\n")
    np.savetxt(buf, p3, fmt="v %.9g %.9g %.9g")
    np.savetxt(buf, mesh.uv, fmt="vt %.9g %.9g")
    f1 = mesh.faces + 1
    np.savetxt(buf, np.column_stack([f1[:, 0], f1[:, 0], f1[:, 1], f1[:, 1], f1[:, 2], f1[:, 2]]),
               fmt="f %d/%d %d/%d %d/%d")
    with AtomicWriter(path, protect) as fh:
        fh.write(buf.getvalue().encode())


def write_npz(path, mesh: TorusMesh, projection=None, protect=()):
    """NPZ with ``vertices`` (N, D), ``faces`` (F, 3), ``uv`` (N, 2), ``columns`` (D,) str,
    ``toroidal_cycle``, ``poloidal_cycle`` (vertex index arrays; toroidal is the longer),
    ``graph_edges`` (E, 2), ``input_index`` (N,), ``diagnostics`` (JSON string),
    ``projection`` (str, the default view; ``mesh.projection`` unless given), and the data
    columns and fitted models (:func:`torus_core.mesh_model.storage_arrays`)."""
    from .mesh_model import storage_arrays
    from .projection import parse_projection

    projection = mesh.projection if projection is None else projection
    parse_projection(projection, mesh.columns)  # a bad name fails here, not when drawn
    with AtomicWriter(path, protect) as fh:
        np.savez_compressed(
            fh, vertices=mesh.vertices, faces=mesh.faces, uv=mesh.uv,
            columns=np.array(mesh.columns, dtype=str), toroidal_cycle=mesh.toroidal_cycle,
            poloidal_cycle=mesh.poloidal_cycle, graph_edges=mesh.graph_edges,
            input_index=mesh.input_index,
            diagnostics=np.array(json.dumps(mesh.diagnostics, default=json_default)),
            projection=np.array(_projection_text(projection)), **storage_arrays(mesh))


def _projection_text(spec) -> str:
    """A projection spec (``"x,vy,z"``, ``["x", 4, "z"]``, ``"pca"``) as one string."""
    return spec if isinstance(spec, str) else ",".join(str(s) for s in spec)


def _recorded_projection(spec, columns) -> str:
    """The projection recorded in a mesh file, or ``"0,1,2"`` when there is none or it names
    columns the file does not have. ``spec``: the NPZ's string, or the PLY's three labels
    (``pc1 pc2 pc3`` there means PCA)."""
    from .projection import parse_projection

    if isinstance(spec, list):
        spec = "pca" if spec == ["pc1", "pc2", "pc3"] and not set(spec) <= set(columns) \
            else ",".join(spec)
    try:
        parse_projection(str(spec), columns)
    except InputError:
        return "0,1,2"
    return str(spec)


def write_mesh(path, mesh: TorusMesh, projection=None, ascii: bool = False, protect=()):
    """Write ``mesh`` by extension: ``.ply`` (binary, or ASCII), ``.obj`` or ``.npz``.

    ``projection`` (default ``mesh.projection``) is what PLY and OBJ store as x, y, z; every
    format records it, and :func:`read_mesh` returns it as ``mesh.projection``."""
    projection = mesh.projection if projection is None else projection
    suffix = Path(path).suffix.lower()
    if suffix == ".ply":
        write_ply(path, mesh, projection, ascii=ascii, protect=protect)
    elif suffix == ".obj":
        write_obj(path, mesh, projection, protect=protect)
    elif suffix == ".npz":
        write_npz(path, mesh, projection, protect=protect)
    else:
        raise InputError(f"{path}: unknown mesh format {suffix!r}; use .ply, .obj or .npz")


def read_mesh(path) -> TorusMesh:
    """Read a mesh written by torus-mesh (``.npz`` or ``.ply``) back into a :class:`TorusMesh`.

    Raises FileFormatError when the file is unreadable or damaged: faces that are not (F, 3)
    integer vertex indices in range, vertices that are not finite, arrays of the wrong shape.
    """
    p = Path(path)
    if not p.exists():
        raise FileFormatError(f"{p}: no such file")
    if p.is_dir():
        raise FileFormatError(f"{p}: is a folder, not a mesh file")
    suffix = p.suffix.lower()
    if suffix == ".npz":
        try:
            with open(p, "rb") as fh, np.load(fh, allow_pickle=False) as z:
                missing = [k for k in ("vertices", "faces") if k not in z.files]
                if missing:
                    raise FileFormatError(f"{p}: not a torus-mesh NPZ (missing {', '.join(missing)})")
                d = {k: z[k] for k in z.files}
            diagnostics = json.loads(str(d["diagnostics"])) if "diagnostics" in d else {}
            if not isinstance(diagnostics, dict):
                raise ValueError("diagnostics is not a JSON object")
        except FileFormatError:
            raise
        except OSError as e:
            raise FileFormatError(os_error_message(e, p, "read")) from None
        except Exception as e:  # zipfile, numpy and json raise many types for damaged files
            raise FileFormatError(f"{p}: not a readable .npz file ({e})") from None
        from .mesh_model import restore_storage

        v = d["vertices"]
        columns = [str(c) for c in np.atleast_1d(d["columns"])] if "columns" in d else None
        mesh = _checked_mesh(p, v, d["faces"], d.get("uv"), columns, d.get("toroidal_cycle"),
                             d.get("poloidal_cycle"), d.get("graph_edges"), d.get("input_index"),
                             diagnostics)
        mesh.projection = _recorded_projection(str(d["projection"]) if "projection" in d
                                               else "0,1,2", mesh.columns)
        return restore_storage(mesh, d)
    if suffix == ".ply":
        d = read_ply(p)
        if d["faces"] is None:
            raise FileFormatError(f"{p}: PLY file has no faces")
        from .mesh_model import read_ply_sidecar

        mesh = _checked_mesh(p, d["points"], d["faces"], d["uv"], d["columns"],
                             d.get("toroidal_cycle"), d.get("poloidal_cycle"))
        mesh.projection = _recorded_projection(d.get("projection", "0,1,2"), mesh.columns)
        return read_ply_sidecar(p, mesh)
    if suffix == ".obj":
        raise FileFormatError(f"{p}: OBJ holds only the 3D projection; read the .npz or .ply")
    raise FileFormatError(f"{p}: unknown mesh format {suffix!r}; use .npz or .ply")


def _input_rows(a, n, damaged):
    a = np.asarray(a)
    if a.shape != (n,) or not np.issubdtype(a.dtype, np.integer) or (n and a.min() < 0):
        raise damaged(f"input_index must be {n} non-negative input row numbers")
    return a.astype(np.int64)


def _checked_mesh(p, vertices, faces, uv, columns, toroidal=None, poloidal=None, edges=None,
                  input_index=None, diagnostics=None) -> TorusMesh:
    """A TorusMesh from arrays read from ``p``, or FileFormatError saying what is damaged."""
    def damaged(what):
        return FileFormatError(f"{p}: {what}; the file is damaged or not a torus-mesh mesh")

    v = np.asarray(vertices)
    if v.ndim != 2 or not np.issubdtype(v.dtype, np.number) or np.iscomplexobj(v):
        raise damaged(f"vertices must be an (N, D) real array, not {v.dtype} of shape {v.shape}")
    n, dim = v.shape
    if n == 0 or dim < 3:
        raise damaged(f"{n} vertices with {dim} coordinates (at least 3 needed)")
    v = v.astype(np.float64)
    bad = ~np.isfinite(v).all(axis=1)
    if bad.any():
        count = int(bad.sum())
        raise damaged(f"{count} {'vertex has' if count == 1 else 'vertices have'} NaN or infinite "
                      f"coordinates (first: vertex {int(np.argmax(bad))})")

    def indices(a, name, width=None, allow_empty=True):
        a = np.asarray(a)
        if a.size == 0 and allow_empty:
            return np.zeros((0, width) if width else 0, dtype=np.int64)
        if not (np.issubdtype(a.dtype, np.integer)):
            raise damaged(f"{name} must be integer vertex indices, not {a.dtype}")
        if width is not None and (a.ndim != 2 or a.shape[1] != width):
            raise damaged(f"{name} must have shape (M, {width}), not {a.shape}")
        if width is None and a.ndim != 1:
            raise damaged(f"{name} must be a list of vertex indices, not shape {a.shape}")
        if a.size and (a.min() < 0 or a.max() >= n):
            raise damaged(f"{name} index vertices outside 0..{n - 1}")
        return a.astype(np.int64)

    f = indices(faces, "faces", 3, allow_empty=False)
    if uv is None:
        uv = np.zeros((n, 2))
    uv = np.asarray(uv)
    if uv.shape != (n, 2) or not np.issubdtype(uv.dtype, np.number) or np.iscomplexobj(uv):
        raise damaged(f"uv must be ({n}, 2) real numbers, not {uv.dtype} of shape {uv.shape}")
    if columns is None or len(columns) != dim:
        columns = default_columns(dim)
    return TorusMesh(
        vertices=v, faces=f, uv=uv.astype(np.float64), columns=list(columns),
        toroidal_cycle=indices(np.zeros(0, np.int64) if toroidal is None else toroidal,
                               "toroidal_cycle"),
        poloidal_cycle=indices(np.zeros(0, np.int64) if poloidal is None else poloidal,
                               "poloidal_cycle"),
        graph_edges=indices(np.zeros((0, 2), np.int64) if edges is None else edges,
                            "graph_edges", 2),
        input_index=None if input_index is None else _input_rows(input_index, n, damaged),
        diagnostics=diagnostics or {})
