# SPDX-License-Identifier: GPL-3.0-or-later
"""Run in a real Blender 5.x window (Xvfb) with gui_tools.sh driving the keys:
Track Motion (ContactMPC) in the MuJoCo Preview panel.

The scene: ``retarget_demo/retarget_demo.blend`` next to the state file,
written by ``scripts/retarget_demo.py`` with the bpy module (the Retarget
panel set up on frames 10-21).  Setup: Retarget run (EXEC) -- the session's
fitted result; the sidebar on the ContactEdit tab.  Steps:

a. contact_edit.sim_track_motion invoked in the 3D view (INVOKE_DEFAULT)
   with a long run (64 samples, 0.3 s horizon, slowed 10x): the job runs on
   its timer and its progress advances (track_progress.png);
b. Esc (xdotool) mid-run: cancelled, no action added, the rig's retargeted
   action, its pose, the mug and the frame as before, no report;
c. Track Motion invoked again with the panel's settings set short and left
   to finish: the rig and the mug have their ``_tracked`` actions, the
   report is written (track_result.png).

State JSON: the path after '--'."""
import json
import pathlib
import sys
import time

import addon_utils
import bpy

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))
from gui_common import (MOD, WAIT, Runner, action_name, frame_objects, job, job_sampler, modal_running,  # noqa: E402
                        pose_state, state_path, view3d)

STATE = state_path("/tmp/ce_gui_sim_track.json")
DIR = pathlib.Path(STATE).resolve().parent
BLEND = DIR / "retarget_demo" / "retarget_demo.blend"
REPORT_CANCEL = DIR / "track_cancelled.json"
REPORT = DIR / "track_run.json"
RIG, MUG = "CE_HandRig", "CE_Mug"
CTX = {"samples": []}
LONG = dict(samples=64, horizon=0.3, replan_ms=20.0, slowdown=10.0, seed=1)
SHORT = dict(samples=8, horizon=0.05, replan_ms=20.0, slowdown=2.0, seed=1)
RUN_TIMEOUT_S = 120.0


def scene_state():
    arm, mug = bpy.data.objects[RIG], bpy.data.objects[MUG]
    return {"frame": bpy.context.scene.frame_current, "actions": sorted(a.name for a in bpy.data.actions),
            "rig_action": action_name(arm), "mug_action": action_name(mug), "pose": pose_state(arm),
            "mug": [round(v, 9) for c in ("location", "rotation_euler", "scale") for v in getattr(mug, c)]}


def sidebar():
    win, area, region = view3d()
    area.spaces.active.show_region_ui = True
    ui = next(r for r in area.regions if r.type == "UI")
    try:
        ui.active_panel_category = "ContactEdit"
    except (AttributeError, TypeError, ValueError):
        pass
    with bpy.context.temp_override(window=win, area=area, region=ui):
        for _ in range(6):
            bpy.ops.view2d.scroll_down(page=True)      # the MuJoCo Preview panel's end: Track Motion
    area.tag_redraw()
    return getattr(ui, "active_panel_category", None)


def setup():
    sc = bpy.context.scene
    s = sc.contact_edit_retarget
    retarget = bpy.ops.contact_edit.retarget_run(use_panel_settings=True)
    sc.frame_set(s.frame_start)
    frame_objects(("CE_Hand", MUG))                           # the target hand and the mug
    view3d()[1].spaces.active.show_region_ui = True
    CTX["before"] = scene_state()
    R.S["records"]["setup"] = {"blender": bpy.app.version_string, "retarget": sorted(retarget),
                               "frames": [s.frame_start, s.frame_end], "before": CTX["before"]}


R = Runner(STATE, setup, boot_delay=1.0)
R.watch.append(job_sampler(CTX))
request, step = R.request, R.step


def invoke(report, values):
    s = bpy.context.scene.contact_edit_sim
    for k, v in values.items():
        setattr(s, f"track_{k}", v)
    win, area, region = view3d()
    with bpy.context.temp_override(window=win, area=area, region=region):
        return sorted(bpy.ops.contact_edit.sim_track_motion("INVOKE_DEFAULT", **values, report_path=str(report)))


@step
def a_tab():
    CTX["tries"] = CTX.get("tries", 0) + 1
    if sidebar() != "ContactEdit" and CTX["tries"] < 20:
        return WAIT


@step
def a_start():
    sidebar()
    CTX["t0"] = time.time()
    CTX["samples"].clear()
    R.S["records"]["a_op"] = invoke(REPORT_CANCEL, LONG)


@step
def a_progress():
    p = job()
    if not p["running"]:
        raise RuntimeError(f"Track Motion ended before Esc: {p}")
    moving = [s for s in CTX["samples"] if s[1] == "tracking" and s[2] > 0]
    if (len(moving) < 2 or p["ticks"] < 3) and time.time() - CTX["t0"] < 60:
        return WAIT
    R.S["records"]["a"] = {"progress": dict(p), "samples": list(CTX["samples"]),
                           "modal": modal_running("sim_track_motion")}
    request("hover", path=[[520, 460], [500, 450]], shot="track_progress.png")


@step
def b_escape():
    R.S["records"]["b_before_esc"] = {"progress": dict(job()), "wall_s": time.time() - CTX["t0"]}
    request("key", key="Escape")


@step
def b_after():
    p = job()
    if p["running"] and time.time() - CTX["t0"] < 90:
        return WAIT
    now = scene_state()
    R.S["records"]["b"] = {"progress": dict(p), "modal": modal_running("sim_track_motion"),
                           "same": {k: now[k] == v for k, v in CTX["before"].items()},
                           "report_written": REPORT_CANCEL.exists()}


@step
def c_start():
    CTX["t0"] = time.time()
    CTX["samples"].clear()
    R.S["records"]["c_op"] = invoke(REPORT, SHORT)


@step
def c_wait():
    p = job()
    if p["running"] and time.time() - CTX["t0"] < RUN_TIMEOUT_S:
        return WAIT
    rep = json.loads(REPORT.read_text()) if REPORT.exists() else None
    now = scene_state()
    R.S["records"]["c"] = {"progress": dict(p), "labels": list(p["labels"]), "wall_s": time.time() - CTX["t0"],
                           "state": {k: now[k] for k in ("rig_action", "mug_action", "actions", "frame")},
                           "last_report": bpy.context.scene.contact_edit_sim.track_last_report,
                           "report": rep}
    sidebar()
    request("hover", path=[[500, 450], [510, 455]], shot="track_result.png")


def _open():
    addon_utils.enable(MOD, default_set=True)
    if not BLEND.exists():
        raise SystemExit(f"{BLEND} is missing: run scripts/retarget_demo.py --out {BLEND.parent}")
    bpy.ops.wm.open_mainfile(filepath=str(BLEND), load_ui=False)


_open()
bpy.app.timers.register(R.tick, first_interval=1.0, persistent=True)
