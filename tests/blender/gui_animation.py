# SPDX-License-Identifier: GPL-3.0-or-later
"""Run in a real Blender 5.x window (Xvfb) with gui_tools.sh driving the keys:
Solve Frame Range over the keyed default contacts (issue 14).

The scene: ``anim_scene.blend`` next to the state file (tests/blender/anim_scene.py,
the bpy module), opened before the step timer starts.  Steps:

b. contact_edit.solve_frame_range invoked in the 3D view (INVOKE_DEFAULT, the
   Animation panel's settings, full solves per frame so the run is long on any
   machine): a modal job whose progress advances frame by frame;
c. Esc (xdotool) mid-run: cancelled, the rig has no action, its pose and the
   frame as before, no report written;
d. invoked again with the panel's own settings (warm starts) and left to finish:
   every frame of 1-60 keyed on the rig, the report written, the frame put
   back; anim_result.png with the sidebar open.

State JSON: the path after '--'."""
import json
import pathlib
import sys
import time

import addon_utils
import bpy

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))
from gui_common import (MOD, WAIT, Runner, action_name, fcurves, job, job_sampler, modal_running,  # noqa: E402
                        pose_state, state_path, view3d)

STATE = state_path("/tmp/ce_gui_anim.json")
DIR = pathlib.Path(STATE).resolve().parent
BLEND = DIR / "anim_scene.blend"
REPORT_CANCEL = DIR / "range_cancelled.json"
REPORT = DIR / "range_report.json"
RIG = "CE_HandRig"
CTX = {"samples": []}
LONG_RUN = {"warm_iterations": 0}        # a full solve per frame: Esc always lands mid-run


def scene_state():
    arm = bpy.data.objects[RIG]
    return {"frame": bpy.context.scene.frame_current, "actions": sorted(a.name for a in bpy.data.actions),
            "rig_action": action_name(arm), "pose": pose_state(arm)}


def setup():
    CTX["before"] = scene_state()
    a = bpy.context.scene.contact_edit_anim
    R.S["records"]["setup"] = {"blender": bpy.app.version_string, "rig_action": CTX["before"]["rig_action"],
                               "range": [a.frame_start, a.frame_end], "frame": CTX["before"]["frame"]}


R = Runner(STATE, setup, boot_delay=1.0)
R.watch.append(job_sampler(CTX))
request, step = R.request, R.step


def invoke(report):
    win, area, region = view3d()
    with bpy.context.temp_override(window=win, area=area, region=region):
        return sorted(bpy.ops.contact_edit.solve_frame_range("INVOKE_DEFAULT", use_panel_settings=True,
                                                              report_path=str(report)))


@step
def b_start():
    a = bpy.context.scene.contact_edit_anim
    CTX["settings"] = {k: getattr(a, k) for k in LONG_RUN}
    for k, v in LONG_RUN.items():
        setattr(a, k, v)
    CTX["t0"] = time.time()
    CTX["samples"].clear()
    R.S["records"]["b_op"] = invoke(REPORT_CANCEL)
    R.S["records"]["b_modal"] = modal_running("solve_frame_range")


@step
def b_progress():
    p = job()
    if not p["running"]:
        raise RuntimeError(f"Solve Frame Range ended before Esc: {p}")
    if p["done"] < 3 and time.time() - CTX["t0"] < 60:
        return WAIT
    R.S["records"]["b"] = {"progress": dict(p), "samples": list(CTX["samples"]),
                           "modal": modal_running("solve_frame_range")}
    request("key", key="Escape")


@step
def c_after():
    p = job()
    if p["running"] and time.time() - CTX["t0"] < 90:
        return WAIT
    now = scene_state()
    before = CTX["before"]
    R.S["records"]["c"] = {"progress": dict(p), "modal": modal_running("solve_frame_range"),
                           "rig_action": now["rig_action"], "actions_same": now["actions"] == before["actions"],
                           "pose_same": now["pose"] == before["pose"], "frame": now["frame"],
                           "frame_before": before["frame"], "report_written": REPORT_CANCEL.exists()}


@step
def d_start():
    a = bpy.context.scene.contact_edit_anim
    for k, v in CTX["settings"].items():
        setattr(a, k, v)
    R.S["records"]["d_settings"] = {k: getattr(a, k) for k in LONG_RUN}
    CTX["t0"] = time.time()
    CTX["samples"].clear()
    R.S["records"]["d_op"] = invoke(REPORT)


@step
def d_wait():
    p = job()
    if p["running"] and time.time() - CTX["t0"] < 240:
        return WAIT
    rep = json.loads(REPORT.read_text()) if REPORT.exists() else None
    arm = bpy.data.objects[RIG]
    ad = arm.animation_data
    act = ad.action if ad is not None else None
    frames = set()
    for fc in fcurves(act) if act is not None else ():
        frames |= {round(k.co[0], 3) for k in fc.keyframe_points}
    R.S["records"]["d"] = {"progress": dict(p), "modal": modal_running("solve_frame_range"),
                           "wall_s": time.time() - CTX["t0"], "samples": list(CTX["samples"]),
                           "frame": bpy.context.scene.frame_current, "frame_before": CTX["before"]["frame"],
                           "keyed_frames": sorted(frames),
                           "report": None if rep is None else {
                               k: rep.get(k) for k in ("frames", "solved_frames", "max_joint_jump", "warm_iterations",
                                                       "contact_distance_mean", "contact_distance_max", "total_s")},
                           "prior_frames": None if rep is None else [r.get("prior_frame")
                                                                     for r in rep.get("per_frame", [])]}
    win, area, region = view3d()
    area.spaces.active.show_region_ui = True
    request("hover", path=[[500, 450]], shot="anim_result.png")


addon_utils.enable(MOD, default_set=True)
bpy.ops.wm.open_mainfile(filepath=str(BLEND), load_ui=False)
bpy.app.timers.register(R.tick, first_interval=1.0, persistent=True)
