# SPDX-License-Identifier: GPL-3.0-or-later
"""Run in a real Blender window (Xvfb) with gui_tools.sh driving the mouse:
Fig. 5.1 (a)-(d) as an artist does it.  A timer-driven script asks the
driver for one input action at a time (screen coordinates computed from the
3D view), waits for Blender to process it, and records the stored patch data:

1. paint a stroke on the index fingertip pad with the Paint Contact tool;
2. drag the patch (Shift+Alt+D) onto the middle fingertip;
3. rotate it with the disk (drag around the dial);
4. bend it with a bend disk;
5. transfer it onto the mug with two clicks (Shift+Alt+T);
6. undo (Ctrl+Z) and redo (Ctrl+Shift+Z) the transfer.

The state JSON (path after '--') holds the requests and the records."""
import json
import math
import os
import pathlib
import sys
import time

import addon_utils
import bpy
import numpy as np

ROOT = pathlib.Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "scripts"))
sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))
from gui_common import save_state, state_path, view3d  # noqa: E402
STATE = state_path("/tmp/ce_gui_tools.json")
MOD = "bl_ext.user_default.contact_edit"
S = {"step": "boot", "records": {}, "log": [], "request": None}
T0 = time.time()
CTX = {}


def save():
    save_state(STATE, S)



def to_screen(P):
    """World points -> X11 screen pixels (origin top-left)."""
    from bpy_extras.view3d_utils import location_3d_to_region_2d
    win, area, region = view3d()
    r3d = area.spaces.active.region_3d
    out = []
    for p in np.atleast_2d(P):
        xy = location_3d_to_region_2d(region, r3d, tuple(p))
        out.append([int(region.x + xy[0]), int(win.height - (region.y + xy[1]))])
    return out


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
    S["records"][name] = rec


def request(kind, **kw):
    S["request"] = dict(id=len(S["log"]) + 1, kind=kind, **kw)
    S["log"].append(S["request"]["id"])
    CTX["asked"] = time.time()


def answered():
    r = S["request"]
    return r is not None and os.path.exists(f"{STATE}.done{r['id']}") and time.time() - CTX["asked"] > 0.5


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
    win, area, region = view3d()
    with bpy.context.temp_override(window=win, area=area, region=region):
        bpy.ops.wm.tool_set_by_id(name="contact_edit.paint_tool")
    bpy.context.scene.contact_edit_ui.brush_radius = 0.004
    look(CTX["pad"]("middle.03", [0.5])[0] + [-0.009, 0, 0])


STEPS = []


def step(fn):
    STEPS.append(fn)
    return fn


@step
def paint():
    pts = CTX["pad"]("index.03", np.linspace(0.15, 0.85, 8))
    request("drag", path=to_screen(pts), shot="tools_1_paint.png")


@step
def drag():
    record("paint")
    dst = CTX["pad"]("middle.03", [0.5])
    CTX["drag_target"] = dst[0].tolist()
    src = to_screen(np.array(record_a1()))[0]
    path = [src] + [[int(src[0] + (d[0] - src[0]) * t), int(src[1] + (d[1] - src[1]) * t)]
                    for d in to_screen(dst) for t in np.linspace(0.2, 1.0, 5)]
    request("key_then_path", key="shift+alt+d", path=path, click=True, shot="tools_2_drag.png")


def record_a1():
    hand, items = hand_patch()
    p = CTX["patches"].read(hand, items[hand.contact_edit.active_index])
    a = p.mesh.positions(*p.axis_points())
    M = np.array(hand.matrix_world)
    return [(M[:3, :3] @ a[0] + M[:3, 3]).tolist()]


def dial_path(center, normal, radius, a0, a1, n=8):
    t = np.cross(normal, [1.0, 0, 0]) if abs(normal[0]) < 0.9 else np.cross(normal, [0, 1.0, 0])
    t /= np.linalg.norm(t)
    u = np.cross(normal, t)
    ang = np.linspace(a0, a1, n)
    return np.asarray(center) + radius * (np.cos(ang)[:, None] * t + np.sin(ang)[:, None] * u)


@step
def rotate():
    record("drag")
    hand, items = hand_patch()
    p = CTX["patches"].read(hand, items[0])
    st = p.axis_state()
    c = p.mesh.positions(st.faces[:1], st.bary[:1])[0]
    n = p.mesh.normals(st.faces[:1], st.bary[:1])[0]
    h = p.mesh.mean_edge_length
    radius = max(8 * h, 0.004) * bpy.context.scene.contact_edit_ui.disk_size
    pts = dial_path(c, n, radius, 0.0, 1.2)
    request("drag", path=to_screen(pts), shot="tools_3_rotate.png")


@step
def bend():
    record("rotate")
    hand, items = hand_patch()
    p = CTX["patches"].read(hand, items[0])
    st = p.axis_state()
    m = len(st.faces)
    ks = sorted(set(np.linspace(1, m - 2, min(4, m - 2)).astype(int).tolist())) if m >= 3 else []
    if not ks:
        request("noop")
        return
    k = ks[len(ks) // 2]
    c = p.mesh.positions(st.faces[k:k + 1], st.bary[k:k + 1])[0]
    n = p.mesh.normals(st.faces[k:k + 1], st.bary[k:k + 1])[0]
    h = p.mesh.mean_edge_length
    radius = 0.6 * max(8 * h, 0.004) * bpy.context.scene.contact_edit_ui.disk_size
    request("drag", path=to_screen(dial_path(c, n, radius, 0.0, 0.8)), shot="tools_4_bend.png")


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
    # side view of the mug: click on its wall twice
    pts = to_screen(np.array(CTX["mug_clicks"]))
    request("key_then_clicks", key="shift+alt+t", points=pts, shot="tools_5_transfer.png")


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
    S["step"] = "done"


def tick():
    try:
        if S["step"] == "boot":
            if time.time() - T0 < 3.0:
                return 0.2
            setup()
            S["step"] = 0
            CTX["asked"] = 0
        elif isinstance(S["step"], int):
            if S["request"] is None or answered():
                i = S["step"]
                if i < len(STEPS):
                    S["step"] = i + 1
                    STEPS[i]()
        elif S["step"] == "done" and os.path.exists(STATE + ".quit"):
            bpy.ops.wm.quit_blender()
            return None
        save()
    except Exception:
        import traceback
        S["error"] = traceback.format_exc()
        S["step"] = "error"
        save()
        return None
    return 0.25


bpy.app.timers.register(tick, first_interval=1.0)
