# SPDX-License-Identifier: GPL-3.0-or-later
"""Tier (b): build the linux zip for this Python, install it into a temporary
BLENDER_USER_EXTENSIONS with the bpy module, enable/disable it twice, and use
the bundled wheels (they are hidden from the test's own environment)."""
import json
import os
import pathlib
import subprocess
import sys

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[2]
BUNDLED = ("scipy", "potpourri3d", "igl", "libigl", "trimesh", "nlopt")


@pytest.fixture(scope="session")
def ext_zip(tmp_path_factory):
    out = tmp_path_factory.mktemp("dist")
    py = f"{sys.version_info.major}{sys.version_info.minor}"
    subprocess.run([sys.executable, str(ROOT / "scripts" / "build_extension.py"), "--pythons", py,
                    "--platforms", "linux-x64", "--out", str(out)], check=True)
    zips = list(out.glob("contact_edit-*-linux_x64.zip"))
    assert len(zips) == 1
    return zips[0]


@pytest.fixture(scope="session")
def bare_site(tmp_path_factory):
    """A site dir with everything of ours except the packages the zip bundles."""
    import bpy  # noqa: F401  (find the venv's site-packages)
    site = pathlib.Path(sys.modules["numpy"].__file__).parents[1]
    bare = tmp_path_factory.mktemp("site")
    for entry in site.iterdir():
        if entry.name.lower().startswith(BUNDLED):
            continue
        (bare / entry.name).symlink_to(entry)
    return bare


def test_zip_installs_registers_twice_and_bundles_wheels(ext_zip, bare_site, tmp_path):
    env = dict(os.environ, BLENDER_USER_EXTENSIONS=str(tmp_path / "ext"))
    r = subprocess.run([sys.executable, "-S", str(ROOT / "tests" / "bpy_module" / "_install_check.py"),
                        str(ext_zip), str(bare_site)], env=env, capture_output=True, text=True, timeout=600)
    lines = [l for l in r.stdout.splitlines() if l.startswith("RESULT ")]
    assert r.returncode == 0 and lines, r.stdout[-3000:] + r.stderr[-3000:]
    out = json.loads(lines[-1][7:])
    assert out["install"] == ["FINISHED"]
    assert out["enabled_after_install"]
    assert out["cycles"] == [[False, True], [False, True]]
    assert out["disabled_clean"]
    for name, path in out["wheel_paths"].items():
        assert path.startswith(out["ext_site"]), (name, path)
    assert out["transfer_points"] == 200
    assert out["transfer_max_radius_err"] < 2e-3          # on the (faceted) cylinder
    assert out["roundtrip_max_err"] < 1e-6


def test_root_imports_without_bpy():
    """The root loads as a package by path with no bpy import."""
    code = (
        "import importlib.util, sys, pathlib\n"
        f"root = pathlib.Path({str(ROOT)!r})\n"
        "spec = importlib.util.spec_from_file_location('contact_edit_ext', root/'__init__.py', "
        "submodule_search_locations=[str(root)])\n"
        "m = importlib.util.module_from_spec(spec); sys.modules['contact_edit_ext'] = m\n"
        "spec.loader.exec_module(m)\n"
        "import contact_edit_ext.contact_edit as c, contact_edit_ext.solvers\n"
        "assert 'bpy' not in sys.modules, 'bpy was imported'\n"
        "print(c.SurfaceMesh.__name__)\n")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert r.returncode == 0 and "SurfaceMesh" in r.stdout, r.stderr
