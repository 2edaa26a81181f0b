# SPDX-License-Identifier: GPL-3.0-or-later
"""Run in a real Blender 5.x window (Xvfb) with gui_tools.sh driving the keys:
the Retarget panel (thesis ch. 6).

The scene: ``retarget_demo/retarget_demo.blend`` next to the state file,
written by ``scripts/retarget_demo.py`` with the bpy module (the
vertex-animated source hand lifting the mug over the table, the generating
hand as the target, charts and markers annotated and paired in the panel).
It is opened before the step timer starts (the add-on enabled first).
Steps:

a. the sidebar on the ContactEdit tab, scrolled to the Retarget panel
   (charts and markers listed): retarget_panel.png;
b. contact_edit.retarget_run invoked in the 3D view (INVOKE_DEFAULT, the
   panel's settings): the job runs on its timer, its progress (job.PROGRESS)
   advances; retarget_progress.png while it runs;
c. Esc (xdotool) mid-run: the job ends cancelled, the target rig has no
   action, no action was added, the frame and the pose are as before, no
   report was written;
d. Retarget invoked again and left to finish: the rig has the baked action
   with Bezier keys on every channel, the report is written and matches;
   at the middle frame Blender's deform of the baked action puts the target
   skin on the source hand (the same hand, identity annotations); the 3D
   view there (retarget_result.png) and the action in the Graph Editor,
   normalised (retarget_graph.png).

State JSON: the path after '--'."""
import json
import pathlib
import sys
import time

import addon_utils
import bpy

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))
from gui_common import (MOD, WAIT, Runner, action_name, fcurves, frame_objects, job, job_sampler,  # noqa: E402
                        modal_running, pose_state, state_path, view3d)

STATE = state_path("/tmp/ce_gui_retarget.json")
DIR = pathlib.Path(STATE).resolve().parent
BLEND = DIR / "retarget_demo" / "retarget_demo.blend"
REPORT_CANCEL = DIR / "retarget_cancelled.json"
REPORT = DIR / "retarget_run.json"
RIG, HAND, SOURCE = "CE_HandRig", "CE_Hand", "CE_SourceHand"
CTX = {"samples": []}
RUN_TIMEOUT_S = 150.0


def scene_state():
    arm = bpy.data.objects[RIG]
    return {"frame": bpy.context.scene.frame_current, "actions": sorted(a.name for a in bpy.data.actions),
            "rig_action": action_name(arm), "pose": pose_state(arm)}


def world_vertices(name):
    import numpy as np
    ob = bpy.data.objects[name]
    ev = ob.evaluated_get(bpy.context.evaluated_depsgraph_get())
    me = ev.to_mesh()
    try:
        V = np.empty(3 * len(me.vertices))
        me.vertices.foreach_get("co", V)
    finally:
        ev.to_mesh_clear()
    M = np.array(ev.matrix_world)
    return V.reshape(-1, 3) @ M[:3, :3].T + M[:3, 3]


def skin_gap_mm():
    """Per-vertex distance (mm) of the target skin to the source hand at the
    current frame: max, median."""
    import numpy as np
    d = np.linalg.norm(world_vertices(HAND) - world_vertices(SOURCE), axis=1)
    return {"max": float(1e3 * d.max()), "median": float(1e3 * np.median(d))}


def sidebar(scroll_pages=0, back_steps=0):
    """The sidebar open on the ContactEdit tab, scrolled from the top down
    ``scroll_pages`` then up ``back_steps`` wheel steps (the Retarget panel;
    choosing the tab resets the scroll, so scroll on a later tick)."""
    win, area, region = view3d()
    space = area.spaces.active
    space.show_region_ui = True
    ui = next(r for r in area.regions if r.type == "UI")
    try:
        ui.active_panel_category = "ContactEdit"
    except (AttributeError, TypeError, ValueError):
        pass
    with bpy.context.temp_override(window=win, area=area, region=ui):
        for _ in range(4 if scroll_pages else 0):
            bpy.ops.view2d.scroll_up(page=True)
        for _ in range(scroll_pages):
            bpy.ops.view2d.scroll_down(page=True)
        for _ in range(back_steps):
            bpy.ops.view2d.scroll_up()
    area.tag_redraw()
    return getattr(ui, "active_panel_category", None), ui.width


def setup():
    s = bpy.context.scene.contact_edit_retarget
    sc = bpy.context.scene
    sc.frame_set(sc.frame_start)                     # (the driver's focus click lands on the timeline)
    frame_objects((SOURCE, "CE_Mug", HAND))                   # the source hand, the mug, the target hand
    view3d()[1].spaces.active.show_region_ui = True  # its tabs exist once it has drawn
    CTX["before"] = scene_state()
    R.S["records"]["setup"] = {
        "blender": bpy.app.version_string, "file": bpy.data.filepath,
        "source": getattr(s.source, "name", None), "target_rig": getattr(s.target_rig, "name", None),
        "charts": [[c.source_patch, c.target_patch] for c in s.charts],
        "markers": [[m.source_patch, m.target_patch] for m in s.markers],
        "frames": [bpy.context.scene.frame_start, bpy.context.scene.frame_end],
        "rig_action": CTX["before"]["rig_action"], "frame": CTX["before"]["frame"]}


R = Runner(STATE, setup, boot_delay=1.0)
R.watch.append(job_sampler(CTX))
request, step = R.request, R.step


def invoke(report):
    win, area, region = view3d()
    with bpy.context.temp_override(window=win, area=area, region=region):
        return sorted(bpy.ops.contact_edit.retarget_run("INVOKE_DEFAULT", use_panel_settings=True,
                                                        report_path=str(report)))


PANEL = dict(scroll_pages=1, back_steps=3)        # the objects, charts and markers
BUTTONS = dict(scroll_pages=1)                     # the step buttons, progress bar and last report


@step
def a_tab():
    tab, width = sidebar()
    CTX["tab_tries"] = CTX.get("tab_tries", 0) + 1
    if tab != "ContactEdit" and CTX["tab_tries"] < 20:
        return WAIT                                  # the tabs exist once the sidebar has drawn


@step
def a_panel():
    tab, width = sidebar(**PANEL)
    R.S["records"]["a"] = {"tab": tab, "sidebar_width": width, "tries": CTX["tab_tries"]}
    request("hover", path=[[500, 450]], shot="retarget_panel.png")


# The cancelled run is made long whatever the machine's speed, as an artist
# would by asking for many refinement rounds at a tiny acceleration threshold
# (every frame re-solved each round): Esc always lands while it runs. The
# panel's own values are restored for the run that finishes (d).
LONG_RUN = {"rounds": 1000, "acc_threshold": 0.001}


@step
def b_start():
    s = bpy.context.scene.contact_edit_retarget
    CTX["settings"] = {k: getattr(s, k) for k in LONG_RUN}
    for k, v in LONG_RUN.items():
        setattr(s, k, v)
    CTX["t0"] = time.time()
    CTX["samples"].clear()
    R.S["records"]["b_op"] = invoke(REPORT_CANCEL)
    R.S["records"]["b_modal"] = modal_running("retarget_run")


@step
def b_progress():
    p = job()
    if not p["running"]:
        raise RuntimeError(f"Retarget ended before Esc: {p}")
    if (len(CTX["samples"]) < 3 or p["ticks"] < 3) and time.time() - CTX["t0"] < 30:
        return WAIT
    R.S["records"]["b"] = {"progress": dict(p), "samples": list(CTX["samples"]),
                           "modal": modal_running("retarget_run")}
    sidebar(**BUTTONS)
    request("hover", path=[[520, 460], [500, 450]], shot="retarget_progress.png")


@step
def c_escape():
    p = job()
    R.S["records"]["c_before_esc"] = {"progress": dict(p), "wall_s": time.time() - CTX["t0"]}
    request("key", key="Escape")


@step
def c_after():
    p = job()
    if p["running"] and time.time() - CTX["t0"] < 60:
        return WAIT
    now = scene_state()
    before = CTX["before"]
    R.S["records"]["c"] = {
        "progress": dict(p), "modal": modal_running("retarget_run"), "samples": list(CTX["samples"]),
        "rig_action": now["rig_action"], "actions_same": now["actions"] == before["actions"],
        "frame": now["frame"], "frame_before": before["frame"], "pose_same": now["pose"] == before["pose"],
        "report_written": REPORT_CANCEL.exists(), "wall_s": time.time() - CTX["t0"]}


@step
def d_start():
    s = bpy.context.scene.contact_edit_retarget
    for k, v in CTX["settings"].items():
        setattr(s, k, v)
    R.S["records"]["d_settings"] = {k: getattr(s, k) for k in LONG_RUN}
    CTX["t0"] = time.time()
    CTX["samples"].clear()
    R.S["records"]["d_op"] = invoke(REPORT)


@step
def d_wait():
    p = job()
    if p["running"] and time.time() - CTX["t0"] < RUN_TIMEOUT_S:
        return WAIT
    arm = bpy.data.objects[RIG]
    ad = arm.animation_data
    act = ad.action if ad is not None else None
    fcs = fcurves(act) if act is not None else []
    rep = json.loads(REPORT.read_text()) if REPORT.exists() else None
    sc = bpy.context.scene
    R.S["records"]["d"] = {
        "progress": dict(p), "modal": modal_running("retarget_run"), "wall_s": time.time() - CTX["t0"],
        "samples": list(CTX["samples"]), "labels": list(p["labels"]),
        "action": act.name if act is not None else None, "fcurves": len(fcs),
        "keys": sum(len(fc.keyframe_points) for fc in fcs),
        "bezier": all(k.interpolation == "BEZIER" for fc in fcs for k in fc.keyframe_points),
        "frame": sc.frame_current, "frame_before": CTX["before"]["frame"],
        "last_report": sc.contact_edit_retarget.last_report,
        "report": None if rep is None else {k: rep.get(k) for k in ("operator", "bake", "solve", "refine", "fit",
                                                                    "timings", "contacts")}}
    if act is None:
        return
    # the posed target in the middle of the motion (the mug held): the same hand with identity
    # annotations, so Blender's own deform of the baked action must put its skin on the source's
    sc.frame_set((sc.frame_start + sc.frame_end) // 2)
    R.S["records"]["d"]["shown_frame"] = sc.frame_current
    R.S["records"]["d"]["skin_to_source_mm"] = skin_gap_mm()
    sidebar(**BUTTONS)
    request("hover", path=[[500, 450], [510, 455]], shot="retarget_result.png")


@step
def e_graph():
    """The Graph Editor in place of the 3D view: the rig and all its bones
    selected (the editor lists selected bones' channels), normalised."""
    arm = bpy.data.objects[RIG]
    for ob in bpy.context.view_layer.objects:
        ob.select_set(ob == arm)
    bpy.context.view_layer.objects.active = arm
    for pb in arm.pose.bones:
        if hasattr(pb, "select"):
            pb.select = True                          # Blender 5.0+
        else:
            pb.bone.select = True
    win, area, region = view3d()
    area.ui_type = "FCURVES"
    space = area.spaces.active
    space.use_normalization = True
    region = next(r for r in area.regions if r.type == "WINDOW")
    with bpy.context.temp_override(window=win, area=area, region=region):
        bpy.ops.graph.select_all(action="DESELECT")     # the curves without every key's handles
    CTX["graph_area"] = area
    R.S["records"]["e"] = {"ui_type": area.ui_type}


@step
def e_view_all():
    area = CTX["graph_area"]
    region = next(r for r in area.regions if r.type == "WINDOW")
    win = bpy.context.window_manager.windows[0]
    with bpy.context.temp_override(window=win, area=area, region=region):
        R.S["records"]["e"]["view_all"] = sorted(bpy.ops.graph.view_all())
    request("hover", path=[[500, 450], [505, 452]], shot="retarget_graph.png")


@step
def f_back():
    CTX["graph_area"].ui_type = "VIEW_3D"


def _open():
    addon_utils.enable(MOD, default_set=True)
    if not BLEND.exists():
        raise SystemExit(f"{BLEND} is missing: run scripts/retarget_demo.py --out {BLEND.parent}")
    bpy.ops.wm.open_mainfile(filepath=str(BLEND), load_ui=False)


_open()
bpy.app.timers.register(R.tick, first_interval=1.0, persistent=True)
