# SPDX-License-Identifier: GPL-3.0-or-later
"""Run in a real Blender window (Xvfb) with gui_tools.sh driving the mouse:
Live Solve while a paired patch on the mug is dragged.

Setup: the default scene, the default mug pairs stored and solved (EXEC),
Live Solve on in the Grasp panel settings, the mug active with its
index-tip patch active, the view looking at that patch.  Steps:

a. the drag key (KEYS: contact_edit.drag) with the mouse on a_1, then the
   mouse in 8 steps of 1.5 mm along the patch's axis direction on the mug
   (no click): the hand's pose changes while the drag runs;
b. Esc: the drag is cancelled, the patch and the hand's pose are back.

State JSON: the path after '--'."""
import importlib
import pathlib
import sys
import time

import bpy
import numpy as np

ROOT = pathlib.Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "scripts"))
sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))
from gui_common import (MOD, WAIT, Runner, addon_key, default_scene, look_along, modal_running,  # noqa: E402
                        set_tool, state_path, to_screen)

STATE = state_path("/tmp/ce_gui_live.json")
CTX = {}


def mod(name):
    return importlib.import_module(f"{MOD}.operators.{name}")


def pose():
    arm = bpy.data.objects["CE_HandRig"]
    return [round(float(v), 6) for n in ("wrist", "index.01", "index.02", "middle.02")
            for v in list(arm.pose.bones[n].location) + list(arm.pose.bones[n].rotation_euler)]


def mug_patch():
    mug = bpy.data.objects["CE_Mug"]
    for i, it in enumerate(mug.contact_edit.patches):
        if "index" in it.name:
            return mug, i, it
    raise RuntimeError("no index patch on the mug")


def a1_and_path(steps=8, step=0.0015):
    from contact_edit_ext.contact_edit.geodesics import trace
    mug, i, it = mug_patch()
    p = mod("store.patches").read(mug, it)
    ax = p.axis
    L = np.arange(0, steps + 1) * step
    L[0] = 1e-9
    res = trace(p.mesh, np.repeat(ax.start_face, steps + 1), np.repeat(ax.start_bary[None], steps + 1, axis=0),
                np.repeat(ax.start_dir[None], steps + 1, axis=0), L)
    M = np.array(mug.matrix_world)
    W = p.mesh.positions(res.faces, res.bary) @ M[:3, :3].T + M[:3, 3]
    n = p.mesh.normals(res.faces[:1], res.bary[:1])[0] @ M[:3, :3].T
    return W, n / np.linalg.norm(n)


def setup():
    default_scene(pairs=True)
    hand = bpy.data.objects["CE_Hand"]
    mug = bpy.data.objects["CE_Mug"]
    assert bpy.ops.contact_edit.solve_grasp(armature="CE_HandRig", hand="CE_Hand") == {"FINISHED"}
    s = mod("grasp.settings").settings(bpy.context)
    s.rig, s.hand, s.live_solve = bpy.data.objects["CE_HandRig"], hand, True
    for ob in bpy.context.view_layer.objects:
        ob.select_set(False)
    bpy.context.view_layer.objects.active = mug
    mug.select_set(True)
    _, i, _ = mug_patch()
    mug.contact_edit.active_index = i
    set_tool("builtin.select_box")
    W, n = a1_and_path()
    look_along(W[len(W) // 2], -n, (0, 0, 1) if abs(n[2]) < 0.9 else (0, 1, 0), 0.12)
    CTX["records"] = {}


R = Runner(STATE, setup, boot_delay=3.0)
request, step = R.request, R.step
R.S["samples"] = []


def sample():
    if CTX.get("dragging"):
        R.S["samples"].append([round(time.time() - CTX["t0"], 2), modal_running("drag"), pose()])


R.watch.append(sample)


@step
def drag_with_live_solve():
    rec = R.S["records"] = CTX["records"]
    W, _ = a1_and_path()
    mug, i, it = mug_patch()
    rec["a"] = {"before": pose(), "a1_before": W[0].tolist(), "path_px": to_screen(W)}
    CTX["dragging"], CTX["t0"] = True, time.time()
    request("key_then_path", key=addon_key("contact_edit.drag")[0], path=to_screen(W), click=False,
            shot="live_drag.png")


@step
def during():
    a = R.S["records"]["a"]
    a["running_after_path"] = modal_running("drag")
    a["during"] = pose()
    request("key", key="Escape")


@step
def after_escape():
    if modal_running("drag"):
        if time.time() - CTX["t0"] > 60:
            raise RuntimeError("Esc did not end the drag")
        return WAIT
    CTX["dragging"] = False
    a = R.S["records"]["a"]
    W, _ = a1_and_path()
    a["after"] = pose()
    a["a1_after"] = W[0].tolist()
    a["moved_while_dragging"] = any(s[2] != a["before"] for s in R.S["samples"] if s[1])


R.start()
