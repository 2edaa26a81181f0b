# SPDX-License-Identifier: GPL-3.0-or-later
"""Run in a real Blender window (Xvfb) with gui_tools.sh driving the mouse:
Fig. 5.1 (a)-(d) as an artist does it.  A timer-driven script asks the
driver for one input action at a time (screen coordinates computed from the
3D view), waits for Blender to process it, and records the stored patch data:

1. paint a stroke on the index fingertip pad with the Paint Contact tool;
2. pick the Select Box tool (the disks hide under Paint Contact) and drag
   the patch (the contact_edit.drag key of operators/ui/keymap.py KEYS,
   read at run time) onto the middle fingertip;
3. rotate it with the disk (drag around the dial; its radius from
   operators/ui/gizmos.disk_radius);
4. bend it with a bend disk (0.6 x that radius);
5. transfer it onto the mug with two clicks (the contact_edit.transfer key);
6. undo (Ctrl+Z) and redo (Ctrl+Shift+Z) the transfer.

The state JSON (path after '--') holds the requests and the records."""
import json
import math
import pathlib
import sys

import addon_utils
import bpy
import numpy as np

ROOT = pathlib.Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "scripts"))
sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))
from gui_common import (MOD, Runner, addon_key, count_edits, dial_path, disks, free_angle,  # noqa: E402
                        empty_pixel, set_tool, state_path, to_screen, view3d)
STATE = state_path("/tmp/ce_gui_tools.json")
CTX = {}


def look(target, up_from_below=True, distance=0.12):
    from mathutils import Quaternion
    win, area, region = view3d()
    r3d = area.spaces.active.region_3d
    r3d.view_perspective = "PERSP"
    r3d.view_location = tuple(target)
    r3d.view_distance = distance
    # looking up at the palm (+Z) or from the side (+Y toward -Y... see callers)
    r3d.view_rotation = Quaternion((0.0, 1.0, 0.0, 0.0)) if up_from_below else Quaternion(
        (0.7071, 0.7071, 0.0, 0.0))
    area.tag_redraw()


def hand_patch():
    hand = bpy.data.objects["CE_Hand"]
    return hand, hand.contact_edit.patches


def record(name):
    pk = CTX["patches"]
    hand, items = hand_patch()
    mug = bpy.data.objects["CE_Mug"]
    rec = {"hand_patches": len(items), "mug_patches": len(mug.contact_edit.patches)}
    if len(items):
        it = items[hand.contact_edit.active_index]
        p = pk.read(hand, it)
        a = p.mesh.positions(*p.axis_points())
        M = np.array(hand.matrix_world)
        rec.update(points=len(it.points), axis_points=len(a),
                   a1=(M[:3, :3] @ a[0] + M[:3, 3]).tolist(),
                   start_angle=json.loads(it.axis_json)["start_angle"],
                   turning_sum=float(np.abs(json.loads(it.axis_json)["turning"]).sum()),
                   paired=it.paired_object.name if it.paired_object else None)
    R.S["records"][name] = rec


def setup():
    addon_utils.enable(MOD, default_set=True)
    import importlib
    CTX["patches"] = importlib.import_module(MOD + ".operators.store.patches")
    from extpath import load_extension
    load_extension()
    from contact_edit_ext import contact_edit as core
    from assets import build
    for ob in list(bpy.data.objects):
        bpy.data.objects.remove(ob)
    build.build_scene(bpy, core)
    for ob in bpy.data.objects:
        ob.hide_set(ob.name not in ("CE_Hand", "CE_Mug", "CE_HandRig"))
    hand = bpy.data.objects["CE_Hand"]
    bpy.context.view_layer.objects.active = hand
    hand.select_set(True)
    from assets.hand import skeleton
    bones = {b["name"]: b for b in skeleton()}

    def pad(name, t):
        b = bones[name]
        P = b["head"] + np.asarray(t)[:, None] * (b["tail"] - b["head"])
        return P + 0.02 * b["z"]
    mesh = CTX["patches"].surface(hand)
    CTX["pad"] = lambda name, t: mesh.positions(*mesh.closest_points(pad(name, t)))
    set_tool("contact_edit.paint_tool")
    bpy.context.scene.contact_edit_ui.brush_radius = 0.004
    count_edits(R.S.setdefault("edits", []))
    look(CTX["pad"]("middle.03", [0.5])[0] + [-0.009, 0, 0])


R = Runner(STATE, setup)
request, step = R.request, R.step


@step
def paint():
    pts = CTX["pad"]("index.03", np.linspace(0.15, 0.85, 8))
    request("drag", path=to_screen(pts), shot="tools_1_paint.png")


@step
def drag():
    record("paint")
    set_tool("builtin.select_box")        # the disks are hidden while Paint Contact is active
    dst = CTX["pad"]("middle.03", [0.5])
    CTX["drag_target"] = dst[0].tolist()
    src = to_screen(np.array(record_a1()))[0]
    path = [src] + [[int(src[0] + (d[0] - src[0]) * t), int(src[1] + (d[1] - src[1]) * t)]
                    for d in to_screen(dst) for t in np.linspace(0.2, 1.0, 5)]
    request("key_then_path", key=addon_key("contact_edit.drag")[0], path=path, click=True,
            shot="tools_2_drag.png")


def record_a1():
    hand, items = hand_patch()
    p = CTX["patches"].read(hand, items[hand.contact_edit.active_index])
    a = p.mesh.positions(*p.axis_points())
    M = np.array(hand.matrix_world)
    return [(M[:3, :3] @ a[0] + M[:3, 3]).tolist()]


@step
def rotate():
    record("drag")
    ds = disks(hand_patch()[0])
    a, clear = free_angle(ds[0], ds[1:])              # press where no bend disk's ring is near
    _k, c, n, radius = ds[0]
    path = to_screen(dial_path(c, n, radius, a, a + 1.2))
    R.S["records"]["rotate_disk"] = dict(center=c.tolist(), radius=radius, clearance=clear, path=path)
    request("drag", path=path, shot="tools_3_rotate.png")


@step
def bend():
    record("rotate")
    ds = disks(hand_patch()[0])
    if len(ds) < 2:
        request("noop")
        return
    j = 1 + (len(ds) - 1) // 2                          # a bend disk in the middle of the axis
    a, clear = free_angle(ds[j], ds[:j] + ds[j + 1:])
    _k, c, n, radius = ds[j]
    path = to_screen(dial_path(c, n, radius, a, a + 0.8))
    R.S["records"]["bend_disk"] = dict(k=ds[j][0], radius=radius, clearance=clear, path=path)
    request("drag", path=path, shot="tools_4_bend.png")


@step
def transfer():
    record("bend")
    mug = bpy.data.objects["CE_Mug"]
    loc = np.array(mug.location)
    look(loc + [0, -0.041, 0.05], up_from_below=False, distance=0.25)
    # the wall facing the camera, then a step around the mug
    CTX["mug_clicks"] = [loc + [0, -0.041, 0.05], loc + [0.041 * math.sin(0.3), -0.041 * math.cos(0.3), 0.05]]
    request("wait")


@step
def transfer_clicks():
    # side view of the mug: a click on empty space first (the tool says so in
    # the status bar and waits), then two on its wall
    pts = [empty_pixel()] + to_screen(np.array(CTX["mug_clicks"]))
    request("key_then_clicks", key=addon_key("contact_edit.transfer")[0], points=pts,
            shot="tools_5_transfer.png")


@step
def undo():
    record("transfer")
    request("key", key="ctrl+z")


@step
def redo():
    record("undo")
    request("key", key="ctrl+shift+z")


@step
def finish():
    record("redo")


R.start()
