# SPDX-License-Identifier: GPL-3.0-or-later
"""Run in a real Blender window (Xvfb) with gui_tools.sh driving the keys:
the MuJoCo live preview.

Setup: the default scene, the default mug pairs stored and solved (EXEC),
the sidebar open on the ContactEdit tab (no active mesh, so the MuJoCo
Preview panel sits under the short main panel), the view on the grasp.
Steps:

a. contact_edit.sim_live invoked in the 3D view (INVOKE_DEFAULT: the modal
   timer); the driver waits and takes a screenshot (sim_panel.png);
b. the live preview is running, simulated time has advanced and the pose
   and the mug have moved: the driver presses Esc;
c. the preview has ended and the pose bones and the mug are back exactly;
d. the hold test baked (EXEC) and the timeline at the lift (sim_bake.png).

State JSON: the path after '--'."""
import importlib
import pathlib
import sys
import time

import bpy

ROOT = pathlib.Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "scripts"))
sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))
from gui_common import MOD, WAIT, Runner, default_scene, modal_running, state_path, view3d  # noqa: E402

STATE = state_path("/tmp/ce_gui_sim_live.json")
CTX = {}
CHANNELS = ("location", "rotation_euler", "rotation_quaternion", "scale")


def status():
    return dict(importlib.import_module(MOD + ".operators.sim.live").STATUS)


def transforms():
    """Raw channels of every pose bone and of the mug (what Esc restores)."""
    arm, mug = bpy.data.objects["CE_HandRig"], bpy.data.objects["CE_Mug"]
    out = {pb.name: [list(getattr(pb, c)) for c in CHANNELS] for pb in arm.pose.bones}
    out["CE_Mug"] = [list(getattr(mug, c)) for c in CHANNELS]
    return out


def differs(a, b):
    return max(abs(x - y) for k in a for ca, cb in zip(a[k], b[k]) for x, y in zip(ca, cb))


def setup():
    default_scene(pairs=True)
    assert bpy.ops.contact_edit.solve_grasp(armature="CE_HandRig", hand="CE_Hand") == {"FINISHED"}
    s = bpy.context.scene.contact_edit_grasp
    s.rig, s.hand = bpy.data.objects["CE_HandRig"], bpy.data.objects["CE_Hand"]
    for ob in bpy.context.view_layer.objects:
        ob.select_set(False)
    bpy.context.view_layer.objects.active = None
    win, area, region = view3d()
    space = area.spaces.active
    space.show_region_ui = True
    r3d = space.region_3d
    r3d.view_location = (0.0, 0.09, -0.06)
    r3d.view_distance = 0.45
    area.tag_redraw()
    hold = bpy.ops.contact_edit.sim_hold_test(armature="CE_HandRig", hand="CE_Hand")   # verdicts in the panel
    CTX["before"] = transforms()
    R.S["records"]["setup"] = {"blender": bpy.app.version_string, "hold": sorted(hold)}


def sidebar_tab():
    """Show the ContactEdit tab of the sidebar (its tabs exist once it has drawn)."""
    win, area, region = view3d()
    ui = next(r for r in area.regions if r.type == "UI")
    try:
        ui.active_panel_category = "ContactEdit"
    except (AttributeError, TypeError, ValueError) as e:
        return str(e)
    area.tag_redraw()
    return getattr(ui, "active_panel_category", None)


R = Runner(STATE, setup, boot_delay=3.0)
request, step = R.request, R.step


@step
def open_tab():
    R.S["records"]["tab"] = sidebar_tab()
    request("hover", path=[[700, 450]])


def scroll_sidebar(pages=4):
    """Scroll the sidebar down to the MuJoCo Preview panel (the last one)."""
    win, area, region = view3d()
    ui = next(r for r in area.regions if r.type == "UI")
    with bpy.context.temp_override(window=win, area=area, region=ui):
        for _ in range(pages):
            bpy.ops.view2d.scroll_down(page=True)
    area.tag_redraw()


@step
def start_live():
    scroll_sidebar()
    win, area, region = view3d()
    with bpy.context.temp_override(window=win, area=area, region=region):
        op = sorted(bpy.ops.contact_edit.sim_live("INVOKE_DEFAULT", armature="CE_HandRig", hand="CE_Hand"))
    CTX["t0"] = time.time()
    R.S["records"]["a"] = {"op": op, "status": status()}
    request("hover", path=[[700, 450], [720, 460]], shot="sim_panel.png")


@step
def running():
    st = status()
    if st["sim_time"] < 0.5 and time.time() - CTX["t0"] < 30:
        return WAIT                                  # the software renderer is slow: wait for 0.5 s simulated
    now = transforms()
    R.S["records"]["b"] = {"status": st, "modal": modal_running("sim_live"),
                           "moved": differs(now, CTX["before"]),
                           "mug_moved": differs({"m": now["CE_Mug"]}, {"m": CTX["before"]["CE_Mug"]}),
                           "wall_s": time.time() - CTX["t0"]}
    request("key", key="Escape")


@step
def after_escape():
    st = status()
    if st["running"] and time.time() - CTX["t0"] < 60:
        return WAIT
    now = transforms()
    R.S["records"]["c"] = {"status": st, "modal": modal_running("sim_live"),
                           "restored_err": differs(now, CTX["before"])}
    # d. the hold test baked to the timeline, shown during the lift
    op = sorted(bpy.ops.contact_edit.sim_bake(armature="CE_HandRig", hand="CE_Hand", mode="HOLD_TEST"))
    scene = bpy.context.scene
    scene.frame_set(scene.frame_current + 28)
    R.S["records"]["d"] = {"op": op, "frame": scene.frame_current, "frame_end": scene.frame_end,
                           "mug_z": bpy.data.objects["CE_Mug"].matrix_world.translation.z}
    request("hover", path=[[700, 450], [710, 455]], shot="sim_bake.png")


R.start()
