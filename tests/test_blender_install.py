"""The built extension: manifest, archive layout, Blender's validator, and a real install.

The archive is built once per session with ``python -m plugin_blender.build --offline
--no-deps`` (torus_core's wheel only: no network at test time; Blender here gets scipy from the
venv). Bundling scipy is tested with small stand-in wheels in a
local folder, which exercises the same pip-download / platform-filter path offline.
"""
import base64
import hashlib
import json
import os
import subprocess
import sys
import tomllib
import zipfile
from pathlib import Path


sys.path.insert(0, str(Path(__file__).resolve().parent / "blender"))
from blender_support import (HERE, blender_ext_script, build_extension,  # noqa: E402,F401
                             built_extension, flat_cloud, require_bpy, write_csv)


def _manifest(zip_path):
    with zipfile.ZipFile(zip_path) as zf:
        return tomllib.loads(zf.read("blender_manifest.toml").decode()), set(zf.namelist())


def test_manifest_has_the_required_fields(built_extension):
    manifest, names = _manifest(built_extension)
    assert manifest["schema_version"] == "1.0.0" and manifest["type"] == "add-on"
    assert manifest["id"] == "torus_mesh" and manifest["blender_version_min"] == "4.2.0"
    major, minor, patch = manifest["version"].split(".")
    assert all(part.isdigit() for part in (major, minor, patch))
    assert manifest["license"] == ["SPDX:GPL-3.0-or-later"]
    assert manifest["tagline"] and manifest["maintainer"] and manifest["name"]
    assert isinstance(manifest["permissions"], dict) and manifest["permissions"]["files"]
    assert manifest["wheels"] == ["./wheels/torus_mesh-0.1.0-py3-none-any.whl"]
    assert "platforms" not in manifest  # pure-Python bundle works on every platform
    assert "__init__.py" in names and "wheels/torus_mesh-0.1.0-py3-none-any.whl" in names
    assert not any("__pycache__" in n or n.endswith(".pyc") or n in ("build.py", "showcase.py")
                   for n in names)
    assert not any("numpy" in n for n in names)  # Blender ships numpy


def test_blenders_own_validator_accepts_the_archive_and_the_source(built_extension):
    script = blender_ext_script()
    for target in (built_extension, HERE.parents[1] / "plugin_blender"):
        proc = subprocess.run([sys.executable, str(script), "validate", str(target)],
                              capture_output=True, text=True, timeout=120)
        assert proc.returncode == 0, proc.stdout + proc.stderr
        assert "Success" in proc.stdout


def test_bundled_torus_core_wheel_is_complete(built_extension, tmp_path):
    with zipfile.ZipFile(built_extension) as zf:
        (tmp_path / "core.whl").write_bytes(zf.read("wheels/torus_mesh-0.1.0-py3-none-any.whl"))
    repo_files = {p.relative_to(HERE.parents[1]).as_posix()
                  for p in (HERE.parents[1] / "torus_core").rglob("*.py")
                  if "__pycache__" not in p.parts}
    with zipfile.ZipFile(tmp_path / "core.whl") as whl:
        names = set(whl.namelist())
        assert repo_files <= names
        record = whl.read("torus_mesh-0.1.0.dist-info/RECORD").decode().splitlines()
        for line in record:
            name, digest, size = line.rsplit(",", 2)
            if digest:  # RECORD lists itself without a hash
                data = whl.read(name)
                expect = base64.urlsafe_b64encode(hashlib.sha256(data).digest()).rstrip(b"=")
                assert digest == "sha256=" + expect.decode() and int(size) == len(data)
        meta = whl.read("torus_mesh-0.1.0.dist-info/METADATA").decode()
        assert "Name: torus-mesh" in meta and "Requires-Dist: scipy" in meta


def _fake_wheel(folder, dist, version, tag):
    """A minimal valid wheel (dist-info only) standing in for a real scipy wheel."""
    info = f"{dist}-{version}.dist-info"
    files = {f"{info}/METADATA": f"Metadata-Version: 2.1\nName: {dist}\nVersion: {version}\n",
             f"{info}/WHEEL": f"Wheel-Version: 1.0\nRoot-Is-Purelib: false\nTag: {tag}\n"}
    record = [f"{n},,"for n in files] + [f"{info}/RECORD,,"]
    files[f"{info}/RECORD"] = "\n".join(record) + "\n"
    path = Path(folder) / f"{dist}-{version}-{tag}.whl"
    with zipfile.ZipFile(path, "w") as zf:
        for name, text in files.items():
            zf.writestr(name, text)
    return path


def test_build_bundles_scipy_per_platform_and_no_networkx_offline(tmp_path):
    cache = tmp_path / "cache"
    cache.mkdir()
    _fake_wheel(cache, "scipy", "1.15.3", "cp311-cp311-manylinux_2_17_x86_64")
    _fake_wheel(cache, "scipy", "1.15.3", "cp311-cp311-win_amd64")
    _fake_wheel(cache, "scipy", "1.15.3", "cp312-cp312-win_amd64")  # wrong Python: left out
    _fake_wheel(cache, "networkx", "3.4.2", "py3-none-any")
    zips = build_extension(tmp_path / "dist", "--wheel-dir", str(cache), "--platform",
                           "linux-x64", "--platform", "windows-x64")
    assert [z.name for z in zips] == ["torus_mesh-0.1.0-linux_x64.zip",
                                      "torus_mesh-0.1.0-windows_x64.zip"]
    expected = {"linux-x64": "scipy-1.15.3-cp311-cp311-manylinux_2_17_x86_64.whl",
                "windows-x64": "scipy-1.15.3-cp311-cp311-win_amd64.whl"}
    for zip_path, plat in zip(zips, ["linux-x64", "windows-x64"]):
        manifest, names = _manifest(zip_path)
        assert manifest["platforms"] == [plat]
        assert manifest["wheels"] == ["./wheels/torus_mesh-0.1.0-py3-none-any.whl",
                                      f"./wheels/{expected[plat]}"]
        assert {w[2:] for w in manifest["wheels"]} <= names
        assert sum(n.startswith("wheels/scipy") for n in names) == 1
        # the core does not need networkx: never bundled, even when the wheel folder has it
        assert not any("networkx" in n for n in names)
        proc = subprocess.run([sys.executable, str(blender_ext_script()), "validate",
                               str(zip_path)], capture_output=True, text=True, timeout=120)
        assert proc.returncode == 0, proc.stdout + proc.stderr


def test_build_without_needed_wheels_fails_with_a_clear_message(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "plugin_blender.build", "--offline",
                           "--wheel-dir", str(tmp_path), "-o", str(tmp_path / "dist")],
                          cwd=HERE.parents[1], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2
    assert proc.stderr.startswith("plugin_blender.build: error: downloading scipy")
    assert not list((tmp_path / "dist").glob("*.zip"))


def test_installed_extension_imports_meshes_and_reloads(built_extension, tmp_path):
    require_bpy()
    user = tmp_path / "blender-user"
    user.mkdir()
    points, columns = flat_cloud(600)
    csv = write_csv(tmp_path / "cloud.csv", points, columns)
    env = dict(os.environ, BLENDER_USER_RESOURCES=str(user))
    env.pop("PYTHONPATH", None)  # torus_core must come from the installed extension
    proc = subprocess.run([sys.executable, str(HERE / "install_check.py"), str(built_extension),
                           str(csv)], env=env, capture_output=True, text=True, timeout=300)
    lines = [ln for ln in proc.stdout.splitlines() if ln.startswith("RESULT ")]
    assert proc.returncode == 0 and lines, proc.stdout[-3000:] + proc.stderr[-3000:]
    out = json.loads(lines[-1][len("RESULT "):])
    assert Path(out["extensions_dir"]).resolve() == (user / "extensions").resolve()
    assert out["install"] == ["FINISHED"] and out["enabled"] and out["has_operators"]
    ext = user / "extensions" / "user_default" / "torus_mesh"
    assert Path(out["module_file"]).resolve() == (ext / "__init__.py").resolve()
    # torus_core comes from the bundled wheel, unpacked into Blender's extension site-packages
    site = user / "extensions" / ".local" / "lib" / "python3.11" / "site-packages"
    assert Path(out["torus_core_file"]).resolve() == (site / "torus_core" / "__init__.py").resolve()
    report = out["report"]
    assert report["is_torus"] and report["n_vertices"] == 600 and \
        report["euler_characteristic"] == 0
    assert out["objects"] == ["cloud", "cloud Torus"]
    assert out["new_files_in_extension"] == []  # nothing written into its own folder
    assert out["after_disable"] is False and out["after_enable"] and out["after_reload"]
    assert out["after_reload_operator"] == "FINISHED"
