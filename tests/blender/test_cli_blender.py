# SPDX-License-Identifier: GPL-3.0-or-later
"""Tier (c): the ``contact_edit`` command line in real Blenders, as a
pipeline runs it: ``blender -b --command contact_edit ...`` with the zip
installed (no --factory-startup: it would not load the extension).  The
.blend (the default scene with five default pads paired with the mug) is
written beforehand by that Blender with assets/build.py; then:
``--help``, the staged ``solve`` (wrist, then every DOF; ``--save-as``),
``report`` of the solved copy (its metrics are the solve's), and a bad
argument (exit code 2, one line on stderr, nothing written)."""
import json

import pytest

from test_real_blender import ALL, ROOT, _install, _run, chroot_zip, present  # noqa: F401

WRITE = r"""
import importlib, sys
sys.path[:0] = [{root!r}, {root!r} + "/scripts"]
import addon_utils, bpy
from extpath import load_extension
load_extension()                                   # assets/ use the path-loaded package
from contact_edit_ext import contact_edit as core
from assets import build
from assets.contacts import default_mug_pairs
mod = "bl_ext.user_default.contact_edit"
bpy.ops.wm.read_factory_settings(use_empty=True)
addon_utils.enable(mod, default_set=True)
patches = importlib.import_module(mod + ".operators.store.patches")
from contact_edit_ext.operators import bridge      # the path-loaded classes, as assets/ use
build.build_scene(bpy, core)
hand, mug = bpy.data.objects["CE_Hand"], bpy.data.objects["CE_Mug"]
pairs = default_mug_pairs(bridge.surface_mesh(hand), bridge.surface_mesh(mug), mug.location,
                          names=("palm", "thumb tip", "index tip", "middle tip", "ring tip"), density=0.3)
patches.store_pairs(hand, mug, pairs)
bpy.ops.wm.save_as_mainfile(filepath={path!r})
"""


def paired_blend(blender, env, path):
    """The default scene (assets/build.py) with five default pads paired with
    the mug, written by that Blender itself (Blender 4.3 cannot read a file
    saved by the bpy module 5.0)."""
    r = _run(blender, ["blender", "--background", "--python-expr", WRITE.format(root=str(ROOT), path=str(path))],
             env, timeout=300)
    assert r.returncode == 0 and path.is_file(), r.stdout[-2000:] + r.stderr[-2000:]
    return path


def _cli(blender, env, *args):
    return _run(blender, ["blender", "--background", "--command", "contact_edit",
                          *map(str, args)], env, timeout=300)


@pytest.mark.parametrize("version", ALL)
def test_cli_in_real_blender(version, chroot_zip, tmp_path):
    blender, env = _install(version, chroot_zip, tmp_path)
    paired = paired_blend(blender, env, tmp_path / "paired.blend")
    r = _cli(blender, env, "--help")
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-2000:]
    for sub in ("solve", "report", "transfer", "contacts-from-pose", "retarget", "simulate"):
        assert sub in r.stdout, (sub, r.stdout[-2000:])
    stage1, final = tmp_path / "stage1.blend", tmp_path / "solved.blend"
    before = paired.stat().st_mtime_ns
    r = _cli(blender, env, "solve", paired, "--armature", "CE_HandRig", "--only-bones", "wrist",
             "--save-as", stage1, "--out", tmp_path / "s1.json")
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    r = _cli(blender, env, "solve", stage1, "--armature", "CE_HandRig", "--prior", "REST", "--save-as", final,
             "--out", tmp_path / "s2.json")
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    s1, s2 = (json.loads((tmp_path / f).read_text()) for f in ("s1.json", "s2.json"))
    assert s1["result"]["changed_bones"] == ["wrist"] and s2["saved"] == str(final) and final.is_file()
    rep = s2["result"]["report"]
    assert rep["status"] == "converged" and rep["contact_distance"]["mean"] < 0.004
    assert rep["penetration"]["max_depth"] < 0.005 and rep["ferrari_canny"] > 0.05
    # report of the solved copy, JSON on stdout between the markers (Blender's own lines around it)
    r = _cli(blender, env, "report", final)
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    text = r.stdout
    begin, end = "---- contact_edit json begin ----", "---- contact_edit json end ----"
    env_json = json.loads(text[text.rindex(begin) + len(begin):text.rindex(end)])
    (m,) = env_json["result"]["metrics"]
    assert env_json["command"] == "report" and m["status"] == "current pose"
    assert abs(m["contact_distance"]["mean"] - rep["contact_distance"]["mean"]) < 1e-6
    assert abs(m["ferrari_canny"] - rep["ferrari_canny"]) < 1e-9
    assert env_json["result"]["pair_sets"][0]["pairs"] == sum(
        p["paired_points"] for p in env_json["result"]["objects"]["CE_Hand"])
    # a bad argument: exit code 2, the message on stderr, the file untouched
    r = _cli(blender, env, "solve", paired, "--armature", "Nope", "--save")
    assert r.returncode == 2, (r.returncode, r.stdout[-2000:], r.stderr[-2000:])
    assert "contact_edit solve: error: no armature called 'Nope' in the file" in r.stderr
    assert paired.stat().st_mtime_ns == before
