# SPDX-License-Identifier: GPL-3.0-or-later
"""Run inside a real Blender (``blender -b --python cli_scene.py -- OUTDIR
[--retarget]``): write the .blend files the command-line tests
(test_cli_blender.py) run the sub-commands on, saved by *this* Blender
(Blender 4.3 cannot open files saved by the bpy 5.0 module):

- ``scene.blend``: the default scene of assets/build.py (rigged hand, six objects);
- ``paired.blend``: the same with the default contact set (five fingertip,
  four middle-phalanx and one palm pad, as ``make demo`` paints them) paired
  with the mug;
- ``stage1.blend`` (and ``stage1.json``): ``paired.blend`` after the first
  stage of the staged solve, the wrist (``solve --only-bones wrist
  --save-as`` through the installed extension's ``operators.cli.main``);
- with ``--retarget``, ``retarget.blend``: the retargeting scene of
  assets/retarget_scene.py (36 frames on 18 control points, no extra target
  hands) on ``scene.blend``, annotated as scripts/retarget_demo.py does
  (charts and markers of the generating hand, copied onto the source by
  topology; the Retarget panel filled in, one process).

Prints one ``RESULT {json}`` line: the files and the seconds each step took."""
import importlib
import json
import pathlib
import sys
import time

import addon_utils
import bpy

ROOT = pathlib.Path(__file__).resolve().parents[2]
sys.path[:0] = [str(ROOT), str(ROOT / "scripts")]
MOD = "bl_ext.user_default.contact_edit"

argv = sys.argv[sys.argv.index("--") + 1:]
out = pathlib.Path(argv[0])
out.mkdir(parents=True, exist_ok=True)
res = {"blender": bpy.app.version_string, "files": {}, "seconds": {}}

t0 = time.perf_counter()
bpy.ops.wm.read_factory_settings(use_empty=True)      # (resets the add-ons: enable after it)
addon_utils.enable(MOD, default_set=True)
patches = importlib.import_module(MOD + ".operators.store.patches")
from extpath import load_extension  # noqa: E402
load_extension()                                       # assets/ use the path-loaded package
from contact_edit_ext import contact_edit as core  # noqa: E402
from contact_edit_ext.operators import bridge  # noqa: E402  (the classes assets/ use)
from assets import build  # noqa: E402
from assets.contacts import default_mug_pairs  # noqa: E402

build.build_scene(bpy, core)
res["files"]["scene"] = str(out / "scene.blend")
bpy.ops.wm.save_as_mainfile(filepath=res["files"]["scene"])
hand, mug = bpy.data.objects["CE_Hand"], bpy.data.objects["CE_Mug"]
pairs = default_mug_pairs(bridge.surface_mesh(hand), bridge.surface_mesh(mug), mug.location)
patches.store_pairs(hand, mug, pairs)
res["pairs"] = int(sum(len(p.pairing[0]) for p in pairs))
res["files"]["paired"] = str(out / "paired.blend")
bpy.ops.wm.save_as_mainfile(filepath=res["files"]["paired"])
res["seconds"]["scene"] = round(time.perf_counter() - t0, 2)
# the first stage of the staged solve (the wrist) through the installed extension's command-line function;
# the test runs the second stage through the real --command entry
t0 = time.perf_counter()
cli = importlib.import_module(MOD + ".operators.cli")
res["stage1_code"] = cli.main(["solve", res["files"]["paired"], "--armature", "CE_HandRig", "--only-bones", "wrist",
                               "--save-as", str(out / "stage1.blend"), "--out", str(out / "stage1.json")])
res["files"]["stage1"] = str(out / "stage1.blend")
res["seconds"]["stage1"] = round(time.perf_counter() - t0, 2)

if "--retarget" in argv:
    t0 = time.perf_counter()
    from assets import retarget_scene  # noqa: E402
    import retarget_demo  # noqa: E402
    sc = retarget_scene.build(out / "retarget", n_frames=36, n_control=18, targets=False, save=False,
                              scene=pathlib.Path(res["files"]["scene"]))
    s = retarget_demo.annotate(sc)
    s.workers = 1
    res["retarget_objects"] = sc.objects
    res["charts"] = [[c.source_patch, c.target_patch] for c in s.charts]
    res["markers"] = len(s.markers)
    res["files"]["retarget"] = str(out / "retarget.blend")
    bpy.ops.wm.save_as_mainfile(filepath=res["files"]["retarget"])
    res["seconds"]["retarget"] = round(time.perf_counter() - t0, 2)
    res["seconds"]["retarget_build"] = {k: round(v, 2) for k, v in sc.timings.items()}

print("RESULT " + json.dumps(res))
