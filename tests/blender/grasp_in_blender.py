# SPDX-License-Identifier: GPL-3.0-or-later
"""Run inside a real Blender (--background): build the default scene with
assets/build.py, pair the default contact set with the mug, and solve the
grasp through the installed extension's operator (EXEC, as a batch job);
then one short Levenberg-Marquardt solve (mujoco.minimize from the bundled
mujoco-core wheel) of the wrist stage from the rest pose again, to compare
with SLSQP's.  Prints one RESULT line."""
import json
import pathlib
import sys
import time

import addon_utils
import bpy
import numpy as np

ROOT = pathlib.Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "scripts"))
mod = "bl_ext.user_default.contact_edit"
LM_ITERATIONS = 8
out = {"blender": bpy.app.version_string, "python": sys.version.split()[0]}
bpy.ops.wm.read_factory_settings(use_empty=True)      # (this resets add-ons: enable after it)
addon_utils.enable(mod, default_set=True)
import importlib  # noqa: E402
bridge = importlib.import_module(mod + ".operators.bridge")
patches = importlib.import_module(mod + ".operators.store.patches")
import nlopt  # noqa: E402
out["nlopt"] = nlopt.__file__
import mujoco, mujoco.minimize, mujoco.rollout  # noqa: E402,F401
out["mujoco"] = {"file": mujoco.__file__, "version": mujoco.__version__,
                 "minimize": mujoco.minimize.__file__, "rollout": mujoco.rollout.__file__}
import coacd  # noqa: E402
import trimesh  # noqa: E402
ring = trimesh.creation.torus(major_radius=0.03, minor_radius=0.008, major_sections=24, minor_sections=10)
parts = importlib.import_module(mod + ".solvers.sim.decompose").convex_parts(ring.vertices, ring.faces, 0.1, 8)
out["coacd"] = {"file": coacd.__file__, "parts": len(parts)}

from extpath import load_extension  # noqa: E402
load_extension()                     # assets/ use the path-loaded package
from contact_edit_ext import contact_edit as core  # noqa: E402
from assets import build  # noqa: E402
from assets.contacts import default_mug_pairs  # noqa: E402

out["scene"] = build.build_scene(bpy, core)
hand, mug_obj = bpy.data.objects["CE_Hand"], bpy.data.objects["CE_Mug"]
from contact_edit_ext.operators import bridge as local_bridge  # noqa: E402  (same classes as assets/)
pairs = default_mug_pairs(local_bridge.surface_mesh(hand), local_bridge.surface_mesh(mug_obj), mug_obj.location)
patches.store_pairs(hand, mug_obj, pairs)
# staged, as an artist would: wrist first, then everything
KEYS = ("status", "evaluations", "contact_distance", "normal_alignment", "penetration", "prior", "objective")
arm = bpy.data.objects["CE_HandRig"]
r1 = bpy.ops.contact_edit.solve_grasp(armature="CE_HandRig", hand="CE_Hand", only_bones="wrist")
rep1 = json.loads(arm["contact_edit_report"])
out["report_wrist"] = {k: rep1[k] for k in KEYS}
r2 = bpy.ops.contact_edit.solve_grasp(armature="CE_HandRig", hand="CE_Hand", insert_keyframe=True)
out["ops"] = [sorted(r1), sorted(r2)]
rep = json.loads(arm["contact_edit_report"])
out["report"] = {k: rep[k] for k in KEYS}
rig = bridge.rig_from_blender(arm, hand)
theta = bridge.get_pose(arm, rig)
bpy.context.view_layer.update()
Vb = bridge.world_arrays(hand, evaluated=True)[0]
out["fk_parity"] = float(np.abs(rig.pose(theta)[0] - Vb).max())
# LM (mujoco.minimize): the wrist stage again, from the rest pose with the rest prior (= r1's problem)
bridge.set_pose(arm, rig, rig.rest_theta)
bpy.context.view_layer.update()
t0 = time.perf_counter()
r3 = bpy.ops.contact_edit.solve_grasp(armature="CE_HandRig", hand="CE_Hand", only_bones="wrist", method="LM",
                                      max_iter=LM_ITERATIONS, prior="REST")
out["lm_seconds"] = time.perf_counter() - t0
rep3 = json.loads(arm["contact_edit_report"])
out["lm_op"] = sorted(r3)
out["report_lm"] = {k: rep3[k] for k in KEYS + ("method", "iterations")}
addon_utils.disable(mod, default_set=True)
print("RESULT " + json.dumps(out))
