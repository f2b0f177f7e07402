"""Build the installable Blender extension .zip, with wheels for torus_core and scipy.

Usage (from the repository root, any Python 3.11+ with pip)::

    python -m plugin_blender.build                       # this platform -> dist/
    python -m plugin_blender.build --platform linux-x64 --platform windows-x64 \\
        --platform macos-arm64 --platform macos-x64      # one .zip per platform
    python -m plugin_blender.build --no-deps             # bundle torus_core only (any platform;
                                                         # scipy must be there already)
    python -m plugin_blender.build --wheel-dir W --offline   # no network: wheels from folder W

How: ``pip wheel`` builds torus_core's wheel from the repository; ``pip download`` fetches the
binary scipy wheel for Blender's Python (3.11, CPython) and each target platform
(from PyPI, or from ``--wheel-dir`` with ``--offline``). With ``--offline`` torus_core's
pure-Python wheel is assembled from the source tree directly (no build backend needed). numpy is never bundled: Blender ships
it, and a second copy would clash. The archive holds the add-on's files at its root and a copy
of ``blender_manifest.toml`` that lists the wheels (and ``platforms`` when they are platform
specific), the layout ``blender --command extension build`` produces.

Nothing is written into the source folder; only the output folder (default ``dist``) changes.
"""
from __future__ import annotations

import argparse
import base64
import fnmatch
import hashlib
import os
import platform
import re
import subprocess
import sys
import tempfile
import tomllib
import zipfile
from pathlib import Path

SOURCE_DIR = Path(__file__).resolve().parent
PROJECT_ROOT = SOURCE_DIR.parent
MANIFEST = "blender_manifest.toml"

#: Blender 4.2 LTS .. 5.0 all embed CPython 3.11 with numpy 1.26.
BLENDER_PYTHON = "3.11"
#: Versions that work with Blender's numpy 1.26 and Python 3.11.
#: torus_core's only runtime dependency beyond numpy (networkx is a test-only reference now).
DEFAULT_REQUIREMENTS = ("scipy>=1.11,<1.16",)

#: Blender platform name -> pip ``--platform`` tags accepted for it (preferred first). pip
#: also accepts older OS versions than a macOS tag names, so the tags name the oldest macOS
#: that a bundled wheel may require (Blender 4.2 runs on macOS 11.2 and later).
PIP_PLATFORMS = {
    "linux-x64": ["manylinux_2_28_x86_64", "manylinux_2_17_x86_64", "manylinux2014_x86_64"],
    "linux-arm64": ["manylinux_2_28_aarch64", "manylinux_2_17_aarch64", "manylinux2014_aarch64"],
    "windows-x64": ["win_amd64"],
    "windows-arm64": ["win_arm64"],
    "macos-x64": ["macosx_11_0_x86_64"],
    "macos-arm64": ["macosx_12_0_arm64"],
}

# Files of the source folder that never go into the archive.
_EXCLUDE_NAMES = ("__pycache__", "*.pyc", "*.pyo", ".*", "*.zip", "build.py", "showcase.py",
                  "dist")


class BuildError(Exception):
    """The extension could not be built; the message says why and what to do."""


def this_platform() -> str:
    """Blender's name for the running platform, e.g. ``linux-x64``."""
    system = {"darwin": "macos"}.get(platform.system().lower(), platform.system().lower())
    machine = platform.machine().lower()
    machine = {"x86_64": "x64", "amd64": "x64", "aarch64": "arm64"}.get(machine, machine)
    return f"{system}-{machine}"


def read_manifest(source_dir=SOURCE_DIR) -> tuple[str, dict]:
    """(text, parsed table) of the source ``blender_manifest.toml``."""
    path = Path(source_dir) / MANIFEST
    text = path.read_text(encoding="utf-8")
    return text, tomllib.loads(text)


def manifest_with_wheels(text: str, wheels, platforms=None) -> str:
    """The manifest ``text`` with top-level ``wheels`` (and ``platforms``) keys added.

    They go before the first ``[table]`` line: TOML keys after a table header would belong to
    that table.
    """
    data = tomllib.loads(text)
    if "wheels" in data or "platforms" in data:
        raise BuildError(f"the source {MANIFEST} must not list wheels or platforms; the build "
                         "adds them")
    extra = ["wheels = [" + ", ".join(f'"./wheels/{Path(w).name}"' for w in wheels) + "]"]
    if platforms:
        extra.append("platforms = [" + ", ".join(f'"{p}"' for p in platforms) + "]")
    lines = text.splitlines()
    at = next((i for i, ln in enumerate(lines) if ln.lstrip().startswith("[")), len(lines))
    while at > 0 and lines[at - 1].lstrip().startswith("#"):  # keep a table's comment on it
        at -= 1
    out = lines[:at] + ["# Added by plugin_blender/build.py.", *extra, ""] + lines[at:]
    result = "\n".join(out) + "\n"
    tomllib.loads(result)  # must still parse
    return result


def _run_pip(args, what):
    cmd = [sys.executable, "-m", "pip", *args]
    proc = subprocess.run(cmd, capture_output=True, text=True)
    if proc.returncode != 0:
        tail = " | ".join((proc.stderr or proc.stdout).strip().splitlines()[-3:])
        raise BuildError(f"{what} failed (pip exit {proc.returncode}): {tail}")
    return proc


def build_torus_core_wheel(dest, project_root=PROJECT_ROOT, offline=False) -> Path:
    """The torus_core wheel in ``dest``; returns its path.

    Online: ``pip wheel`` of the repository (the normal PEP 517 build). ``offline``: the
    pure-Python wheel is assembled from the source tree by :func:`assemble_core_wheel`, which
    needs neither network nor a build backend.
    """
    if offline:
        return assemble_core_wheel(dest, project_root)
    args = ["wheel", str(project_root), "--no-deps", "--wheel-dir", str(dest), "--quiet"]
    _run_pip(args, "building the torus_core wheel")
    found = sorted(Path(dest).glob("torus_mesh-*.whl"))
    if not found:
        raise BuildError(f"pip wheel produced no torus_mesh wheel in {dest}")
    return found[-1]


def _record_hash(data: bytes) -> str:
    digest = hashlib.sha256(data).digest()
    return "sha256=" + base64.urlsafe_b64encode(digest).rstrip(b"=").decode("ascii")


def assemble_core_wheel(dest, project_root=PROJECT_ROOT, package="torus_core") -> Path:
    """Write a ``py3-none-any`` wheel of ``package`` from the source tree (offline builds).

    Name, version, Python requirement and dependencies come from ``pyproject.toml``; the wheel
    holds the package's files (no caches) and a ``.dist-info`` with METADATA, WHEEL,
    top_level.txt and RECORD, as the wheel specification (PEP 427) asks.
    """
    root = Path(project_root)
    try:
        project = tomllib.loads((root / "pyproject.toml").read_text(encoding="utf-8"))["project"]
    except (OSError, KeyError, tomllib.TOMLDecodeError) as e:
        raise BuildError(f"cannot read [project] of {root / 'pyproject.toml'}: {e}") from None
    dist = re.sub(r"[-_.]+", "_", project["name"]).lower()
    version = project["version"]
    info = f"{dist}-{version}.dist-info"
    metadata = ["Metadata-Version: 2.1", f"Name: {project['name']}", f"Version: {version}"]
    if project.get("description"):
        metadata.append(f"Summary: {project['description']}")
    if project.get("requires-python"):
        metadata.append(f"Requires-Python: {project['requires-python']}")
    metadata += [f"Requires-Dist: {req}" for req in project.get("dependencies", [])]
    files = {}
    for path in sorted((root / package).rglob("*")):
        rel = path.relative_to(root)
        if path.is_file() and not any(fnmatch.fnmatch(part, pat) for part in rel.parts
                                      for pat in ("__pycache__", "*.pyc", "*.pyo", ".*")):
            files[rel.as_posix()] = path.read_bytes()
    if f"{package}/__init__.py" not in files:
        raise BuildError(f"{root / package} is not a Python package (no __init__.py)")
    files[f"{info}/METADATA"] = ("\n".join(metadata) + "\n").encode("utf-8")
    files[f"{info}/WHEEL"] = ("Wheel-Version: 1.0\nGenerator: plugin_blender.build\n"
                              "Root-Is-Purelib: true\nTag: py3-none-any\n").encode("ascii")
    files[f"{info}/top_level.txt"] = f"{package}\n".encode("ascii")
    record = [f"{name},{_record_hash(data)},{len(data)}" for name, data in files.items()]
    record.append(f"{info}/RECORD,,")
    files[f"{info}/RECORD"] = ("\n".join(record) + "\n").encode("utf-8")
    dest = Path(dest)
    dest.mkdir(parents=True, exist_ok=True)
    wheel = dest / f"{dist}-{version}-py3-none-any.whl"
    with zipfile.ZipFile(wheel, "w", zipfile.ZIP_DEFLATED) as zf:
        for name, data in files.items():
            zf.writestr(name, data)
    return wheel


def download_dependency_wheels(dest, blender_platform, requirements=DEFAULT_REQUIREMENTS,
                               wheel_dir=None, offline=False,
                               python_version=BLENDER_PYTHON) -> list[Path]:
    """Binary wheels of ``requirements`` for Blender's Python on ``blender_platform``.

    Without ``offline`` they come from PyPI (``wheel_dir``, if given, is searched first);
    with ``offline`` only from ``wheel_dir``. No dependencies of dependencies are fetched:
    scipy's only one is numpy, which Blender ships.
    """
    if blender_platform not in PIP_PLATFORMS:
        raise BuildError(f"unknown platform {blender_platform!r}; choose from "
                         f"{', '.join(PIP_PLATFORMS)}")
    if offline and not wheel_dir:
        raise BuildError("--offline needs --wheel-dir with the scipy wheels "
                         "(or use --no-deps)")
    dest = Path(dest)
    dest.mkdir(parents=True, exist_ok=True)
    abi = "cp" + python_version.replace(".", "")
    args = ["download", *requirements, "--dest", str(dest), "--only-binary=:all:", "--no-deps",
            "--python-version", python_version, "--implementation", "cp", "--abi", abi,
            "--abi", "abi3", "--abi", "none", "--quiet"]
    for tag in PIP_PLATFORMS[blender_platform]:
        args += ["--platform", tag]
    if wheel_dir:
        args += ["--find-links", str(wheel_dir)]
    if offline:
        args += ["--no-index"]
    _run_pip(args, f"downloading {', '.join(requirements)} for {blender_platform}")
    names = {r.split(">")[0].split("<")[0].split("=")[0].split("[")[0].strip().lower()
             for r in requirements}
    wheels = [w for w in sorted(dest.glob("*.whl"))
              if w.name.split("-")[0].lower().replace("_", "-") in names]
    missing = names - {w.name.split("-")[0].lower().replace("_", "-") for w in wheels}
    if missing:
        raise BuildError(f"no wheel for {', '.join(sorted(missing))} on {blender_platform}")
    return wheels


def source_files(source_dir=SOURCE_DIR) -> list[Path]:
    """The add-on's own files (relative paths), without caches, build script and outputs."""
    root = Path(source_dir)
    out = []
    for dirpath, dirnames, filenames in os.walk(root):
        dirnames[:] = sorted(d for d in dirnames
                             if not any(fnmatch.fnmatch(d, p) for p in _EXCLUDE_NAMES))
        for name in sorted(filenames):
            if name == MANIFEST or any(fnmatch.fnmatch(name, p) for p in _EXCLUDE_NAMES):
                continue
            out.append((Path(dirpath) / name).relative_to(root))
    return out


def write_archive(path, manifest_text, wheels, source_dir=SOURCE_DIR) -> Path:
    """Write the extension .zip at ``path`` (via a temporary file, renamed at the end)."""
    path = Path(path)
    tmp = path.with_name("." + path.name + ".tmp")
    try:
        with zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED, compresslevel=9) as zf:
            zf.writestr(MANIFEST, manifest_text)
            for rel in source_files(source_dir):
                zf.write(Path(source_dir) / rel, rel.as_posix())
            for wheel in wheels:
                # wheels are zip files already: store, do not compress again
                zf.write(wheel, f"wheels/{Path(wheel).name}", compress_type=zipfile.ZIP_STORED)
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()
    return path


def build(output_dir="dist", platforms=None, no_deps=False, wheel_dir=None, offline=False,
          requirements=DEFAULT_REQUIREMENTS, project_root=PROJECT_ROOT,
          source_dir=SOURCE_DIR) -> list[Path]:
    """Build one archive per platform (or one platform-independent archive with ``no_deps``).

    Returns the paths of the written .zip files.
    """
    text, manifest = read_manifest(source_dir)
    ext_id, version = manifest["id"], manifest["version"]
    output_dir = Path(output_dir)
    output_dir.mkdir(parents=True, exist_ok=True)
    written = []
    with tempfile.TemporaryDirectory(prefix="torus-mesh-build-") as tmp:
        tmp = Path(tmp)
        core_wheel = build_torus_core_wheel(tmp / "core", project_root, offline=offline)
        if no_deps:
            archive = output_dir / f"{ext_id}-{version}.zip"
            written.append(write_archive(archive, manifest_with_wheels(text, [core_wheel]),
                                         [core_wheel], source_dir))
            return written
        for plat in platforms or [this_platform()]:
            deps = download_dependency_wheels(tmp / plat, plat, requirements, wheel_dir,
                                              offline)
            wheels = [core_wheel, *deps]
            # a pure-Python dependency set would work everywhere; scipy never is one
            platform_specific = any(not w.name.endswith("-any.whl") for w in wheels)
            archive = output_dir / f"{ext_id}-{version}-{plat.replace('-', '_')}.zip"
            text_for = manifest_with_wheels(text, wheels, [plat] if platform_specific else None)
            written.append(write_archive(archive, text_for, wheels, source_dir))
    return written


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m plugin_blender.build",
        description="Build the Torus Mesh Blender extension (.zip) with bundled wheels.")
    parser.add_argument("--output-dir", "-o", default="dist",
                        help="folder for the .zip files (default: dist)")
    parser.add_argument("--platform", action="append", dest="platforms",
                        choices=sorted(PIP_PLATFORMS),
                        help=f"Blender platform to build for; repeat for several "
                             f"(default: this one, {this_platform()})")
    parser.add_argument("--no-deps", action="store_true",
                        help="bundle only the torus_core wheel (platform independent)")
    parser.add_argument("--wheel-dir", help="folder of ready wheels to take scipy from")
    parser.add_argument("--offline", action="store_true",
                        help="never use the network: scipy wheels only from "
                             "--wheel-dir, torus_core's wheel assembled from the source tree")
    parser.add_argument("--requirement", action="append", dest="requirements",
                        help="dependency to bundle instead of the defaults "
                             f"({', '.join(DEFAULT_REQUIREMENTS)}); repeat for several")
    args = parser.parse_args(argv)
    try:
        paths = build(args.output_dir, args.platforms, args.no_deps, args.wheel_dir,
                      args.offline, tuple(args.requirements or DEFAULT_REQUIREMENTS))
    except (BuildError, OSError) as e:
        print(f"plugin_blender.build: error: {e}", file=sys.stderr)
        return 2
    for p in paths:
        print(p)
    return 0


if __name__ == "__main__":
    sys.exit(main())
