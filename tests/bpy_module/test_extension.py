# SPDX-License-Identifier: GPL-3.0-or-later
"""Tier (b): build the linux zip for this Python, install it into a temporary
BLENDER_USER_EXTENSIONS with the bpy module, enable/disable it twice, and use
the bundled wheels (they are hidden from the test's own environment),
mujoco-core (rollout, minimize: the grasp solver's LM method) included."""
import json
import os
import pathlib
import re
import subprocess
import sys
import tomllib
import zipfile

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[2]
BUNDLED = ("scipy", "potpourri3d", "igl", "libigl", "trimesh", "nlopt", "mujoco")   # + mujoco_core
MOD = "bl_ext.user_default.contact_edit"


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


def _result(r):
    lines = [l for l in r.stdout.splitlines() if l.startswith("RESULT ")]
    assert r.returncode == 0 and lines, r.stdout[-3000:] + r.stderr[-3000:]
    return json.loads(lines[-1][7:])


@pytest.fixture(scope="module")
def installed(ext_zip, bare_site, tmp_path_factory):
    """_install_check.py's result and the BLENDER_USER_EXTENSIONS it installed into."""
    ext = tmp_path_factory.mktemp("installed") / "ext"
    env = dict(os.environ, BLENDER_USER_EXTENSIONS=str(ext))
    r = subprocess.run([sys.executable, "-S", str(ROOT / "tests" / "bpy_module" / "_install_check.py"),
                        str(ext_zip), str(bare_site)], env=env, capture_output=True, text=True, timeout=600)
    return _result(r), ext


def _requirements():
    """(wheel distribution name, version) of each line of requirements-ext.txt."""
    out = []
    for line in (ROOT / "requirements-ext.txt").read_text().splitlines():
        line = line.split("#")[0].strip()
        if line:
            name, version = line.split("==")
            out.append((re.sub(r"[-_.]+", "_", name).lower(), version))
    return out


def test_every_platform_zip_bundles_each_requirement(ext_zip):
    """Each zip built (here: linux-x64 for this Python) carries a wheel of
    every pinned requirement, listed in its manifest; mujoco-core (not the
    mujoco meta-package) as a cpXY wheel for the running Python."""
    py = f"cp{sys.version_info.major}{sys.version_info.minor}"
    reqs = _requirements()
    assert ("mujoco_core", "4.0.1") in reqs and not any(n == "mujoco" for n, _ in reqs)
    for z in sorted(ext_zip.parent.glob("contact_edit-*.zip")):
        with zipfile.ZipFile(z) as zf:
            files = {pathlib.PurePosixPath(n).name for n in zf.namelist() if n.startswith("wheels/")}
            manifest = tomllib.loads(zf.read("blender_manifest.toml").decode())
        listed = {pathlib.PurePosixPath(w).name for w in manifest["wheels"]}
        assert listed == files, (z.name, listed ^ files)
        for name, version in reqs:
            assert any(f.startswith(f"{name}-{version}-") for f in files), (z.name, name)
        mj = [f for f in files if f.startswith("mujoco")]
        assert mj == [f"mujoco_core-4.0.1-{py}-{py}-manylinux_2_27_x86_64.manylinux_2_28_x86_64.whl"], mj


# run in a fresh `python -S` on the bare site: enable the installed extension,
# then use mujoco from its site-packages (rollout of a falling box, and
# minimize.least_squares on Rosenbrock's residuals)
MUJOCO_CHECK = """
import json, pathlib, sys
sys.path.insert(0, sys.argv[1])
import bpy, addon_utils, numpy as np
addon_utils.enable(%(mod)r, default_set=True)
import mujoco, mujoco.rollout, mujoco.minimize
out = {"ext_site": bpy.utils.user_resource("EXTENSIONS", path=".local"), "version": mujoco.__version__,
       "files": [m.__file__ for m in (mujoco, mujoco.rollout, mujoco.minimize)],
       "dists": sorted(p.name for p in pathlib.Path(mujoco.__file__).parents[1].glob("mujoco*.dist-info"))}
xml = '<mujoco><worldbody><body pos="0 0 1"><freejoint/><geom type="box" size=".1 .1 .1"/></body></worldbody></mujoco>'
model = mujoco.MjModel.from_xml_string(xml)
data = mujoco.MjData(model)
state0 = np.empty(mujoco.mj_stateSize(model, mujoco.mjtState.mjSTATE_FULLPHYSICS))
mujoco.mj_getState(model, data, state0, mujoco.mjtState.mjSTATE_FULLPHYSICS)
nstep = 100
state, _ = mujoco.rollout.rollout(model, data, state0[None], nstep=nstep)
out["z_drop"] = float(1.0 - state[0, -1, 1 + 2])            # [time, qpos...]: qpos[2] = z
out["timestep"] = float(model.opt.timestep)
out["nstep"] = nstep
x, trace = mujoco.minimize.least_squares(np.array([-1.2, 1.0]),
                                         lambda x: np.stack([10 * (x[1] - x[0] ** 2), 1 - x[0]]),
                                         verbose=0)
out["rosenbrock_x"] = np.asarray(x).reshape(-1).tolist()
out["iterations"] = len(trace)
addon_utils.disable(%(mod)r, default_set=True)
print("RESULT " + json.dumps(out))
""" % {"mod": MOD}


def test_bundled_mujoco_rollout_and_minimize(installed, bare_site):
    _, ext = installed
    env = dict(os.environ, BLENDER_USER_EXTENSIONS=str(ext))
    r = subprocess.run([sys.executable, "-S", "-c", MUJOCO_CHECK, str(bare_site)], env=env,
                       capture_output=True, text=True, timeout=300)
    out = _result(r)
    assert out["version"] == "4.0.1"
    assert out["dists"] == ["mujoco_core-4.0.1.dist-info"]            # not the meta-package
    for f in out["files"]:
        assert f.startswith(out["ext_site"]), f            # the bundled mujoco-core wheel
    n, dt = out["nstep"], out["timestep"]
    assert abs(out["z_drop"] - 9.81 * dt ** 2 * n * (n + 1) / 2) < 1e-8      # free fall, semi-implicit Euler
    assert max(abs(v - 1.0) for v in out["rosenbrock_x"]) < 1e-6
    assert out["iterations"] < 100


def test_zip_installs_registers_twice_and_bundles_wheels(installed):
    out, _ = installed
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
