# SPDX-License-Identifier: GPL-3.0-or-later
"""Run in a real Blender *window* (xvfb): the modal Solve Grasp.

A timer-driven state machine builds the default scene, stores the default
mug pairs, then (1) invokes contact_edit.solve_grasp modally with a slow
solver and records the pose while it runs (live updates) until it finishes;
(2) invokes it again with a solve that would run for minutes and waits for
the driver to press Esc (xdotool), then checks the pose was restored.
State goes to the file named after '--' as JSON after every tick."""
import json
import os
import pathlib
import sys
import time

import bpy

ROOT = pathlib.Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "scripts"))
sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))
from gui_common import default_scene, save_state, state_path, view3d  # noqa: E402
STATE = state_path("/tmp/ce_gui_state.json")
S = {"phase": "setup", "samples": [], "log": []}


def save():
    save_state(STATE, S)



def wrist():
    return [round(float(v), 6) for v in bpy.data.objects["CE_HandRig"].pose.bones["wrist"].location] + \
        [round(float(v), 6) for v in bpy.data.objects["CE_HandRig"].pose.bones["index.02"].rotation_euler]


def modal_running():
    win = bpy.context.window_manager.windows[0]
    ops = getattr(win, "modal_operators", None)
    if ops is None:
        return None
    return any(op.bl_idname.lower().endswith("solve_grasp") for op in ops)


def setup():
    pairs = default_scene(pairs=True)
    win, area, region = view3d()
    r3d = area.spaces.active.region_3d
    r3d.view_location = (0.0, 0.09, -0.09)
    r3d.view_distance = 0.42
    S["pairs"] = sum(len(p.pairing[0]) for p in pairs)


def invoke(**kw):
    win, area, region = view3d()
    with bpy.context.temp_override(window=win, area=area, region=region):
        return sorted(bpy.ops.contact_edit.solve_grasp("INVOKE_DEFAULT", armature="CE_HandRig",
                                                       hand="CE_Hand", **kw))


def tick():
    try:
        now = time.time()
        ph = S["phase"]
        if ph == "setup" and now - T_START < 3.0:
            return 0.2                  # let the driver close the splash first
        if ph == "setup":
            setup()
            S["phase"], S["t0"] = "live", now
            S["before_live"] = wrist()
            S["invoke_live"] = invoke(method="LN_BOBYQA", max_iter=2500)
        elif ph == "live":
            S["samples"].append([round(now - S["t0"], 2), modal_running(), wrist()])
            arm = bpy.data.objects["CE_HandRig"]
            if "contact_edit_report" in arm and not modal_running():
                S["live_report"] = json.loads(arm["contact_edit_report"])["status"]
                S["after_live"] = wrist()
                S["phase"], S["t0"] = "cancel", now
                S["before_cancel"] = wrist()
                S["invoke_cancel"] = invoke(method="LN_BOBYQA", max_iter=10 ** 7, prior="REST")
            elif now - S["t0"] > 120:
                S["phase"] = "timeout_live"
        elif ph == "cancel":
            running = modal_running()
            S["samples"].append([round(now - S["t0"], 2), running, wrist()])
            if now - S["t0"] > 1.5:
                S["ready_for_escape"] = True
            if S.get("ready_for_escape") and running is False:
                S["after_cancel"] = wrist()
                S["phase"] = "done"
            elif now - S["t0"] > 90:
                S["phase"] = "timeout_cancel"
        elif ph in ("done", "timeout_live", "timeout_cancel"):
            if os.path.exists(STATE + ".quit"):
                bpy.ops.wm.quit_blender()
                return None
        save()
    except Exception as e:     # recorded for the test, never silent
        import traceback
        S["error"] = traceback.format_exc()
        S["phase"] = "error"
        save()
    return 0.2


T_START = time.time()
bpy.app.timers.register(tick, first_interval=1.0)
