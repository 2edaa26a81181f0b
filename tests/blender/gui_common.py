# SPDX-License-Identifier: GPL-3.0-or-later
"""Shared by the real-window test scripts (gui_solve.py, gui_tools.py,
gui_posed.py): the 3D view of the first window, an atomic JSON state writer
(read by the xdotool driver and the test), screen <-> world mapping, the
add-on's shortcuts as xdotool key names, and a step runner that asks the
driver (gui_tools.sh) for one input action at a time."""
import json
import os
import time

import bpy
import numpy as np

MOD = "bl_ext.user_default.contact_edit"


def state_path(default):
    """The state file named after '--' on Blender's command line."""
    import sys
    args = sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else []
    return args[0] if args else default


def view3d():
    """(window, VIEW_3D area, its WINDOW region) of the first window."""
    win = bpy.context.window_manager.windows[0]
    area = next(a for a in win.screen.areas if a.type == "VIEW_3D")
    region = next(r for r in area.regions if r.type == "WINDOW")
    return win, area, region


def save_state(path, state):
    with open(path + ".tmp", "w") as f:
        json.dump(state, f)
    os.replace(path + ".tmp", path)


def default_scene(pairs=False):
    """Replace the scene by the default one (assets/build.py, run in this
    Blender with the installed add-on enabled); with ``pairs`` the default
    mug pairs are stored on the hand and the mug.  Returns the pairs (or None)."""
    import importlib
    import addon_utils
    addon_utils.enable(MOD, default_set=True)
    from extpath import load_extension
    load_extension()
    from contact_edit_ext import contact_edit as core
    from contact_edit_ext.operators import bridge
    from assets import build
    from assets.contacts import default_mug_pairs
    for ob in list(bpy.data.objects):
        bpy.data.objects.remove(ob)
    build.build_scene(bpy, core)
    if not pairs:
        return None
    hand, mug = bpy.data.objects["CE_Hand"], bpy.data.objects["CE_Mug"]
    found = default_mug_pairs(bridge.surface_mesh(hand), bridge.surface_mesh(mug), mug.location)
    importlib.import_module(MOD + ".operators.store.patches").store_pairs(hand, mug, found)
    return found


# ---------------------------------------------------------------- screen <-> world
def to_screen(P):
    """World points -> X11 screen pixels (origin top-left; the window sits
    at the screen origin under Xvfb, there is no window manager).  Blender's
    window y runs up from the bottom row: y = height - 1 - Y."""
    from bpy_extras.view3d_utils import location_3d_to_region_2d
    win, area, region = view3d()
    r3d = area.spaces.active.region_3d
    out = []
    for p in np.atleast_2d(np.asarray(P, float)):
        xy = location_3d_to_region_2d(region, r3d, tuple(p))
        out.append([int(round(region.x + xy[0])), int(round(win.height - 1 - (region.y + xy[1])))])
    return out


def region_xy(pixel):
    """The region coordinates of the mouse event Blender gets at an X11 pixel."""
    win, _area, region = view3d()
    return pixel[0] - region.x, win.height - 1 - pixel[1] - region.y


def ray_hits(obj, pixels):
    """World points where the mouse rays through X11 ``pixels`` hit the
    *evaluated* (posed) ``obj`` — what the tools under the mouse see; None
    for a miss."""
    from bpy_extras import view3d_utils
    win, area, region = view3d()
    r3d = area.spaces.active.region_3d
    ev = obj.evaluated_get(bpy.context.evaluated_depsgraph_get())
    M = obj.matrix_world
    Mi = M.inverted()
    out = []
    for px in pixels:
        xy = region_xy(px)
        o = view3d_utils.region_2d_to_origin_3d(region, r3d, xy)
        d = view3d_utils.region_2d_to_vector_3d(region, r3d, xy)
        hit, loc, _n, _i = ev.ray_cast(Mi @ o, (Mi.to_3x3() @ d).normalized())
        out.append(list(M @ loc) if hit else None)
    return out


def empty_pixel():
    """An X11 pixel of the 3D view where the mouse ray hits no object."""
    from bpy_extras import view3d_utils
    win, area, region = view3d()
    r3d = area.spaces.active.region_3d
    dg = bpy.context.evaluated_depsgraph_get()
    for fx, fy in ((0.08, 0.15), (0.92, 0.15), (0.08, 0.85), (0.92, 0.85), (0.5, 0.1), (0.5, 0.9)):
        px = [int(region.x + fx * region.width), int(win.height - (region.y + (1 - fy) * region.height))]
        xy = region_xy(px)
        o = view3d_utils.region_2d_to_origin_3d(region, r3d, xy)
        d = view3d_utils.region_2d_to_vector_3d(region, r3d, xy)
        if not bpy.context.scene.ray_cast(dg, o, d)[0]:
            return px
    raise RuntimeError("no empty pixel in the 3D view")


def look_along(target, direction, up, distance):
    """Perspective view centred on ``target``, looking along ``direction``
    (world), ``up`` (world) pointing up on the screen."""
    from mathutils import Matrix, Vector
    win, area, region = view3d()
    r3d = area.spaces.active.region_3d
    z = -Vector(tuple(direction)).normalized()               # the view's +Z points at the viewer
    y = Vector(tuple(up))
    y = (y - z * y.dot(z)).normalized()
    x = y.cross(z)
    r3d.view_perspective = "PERSP"
    r3d.view_location = tuple(target)
    r3d.view_distance = distance
    r3d.view_rotation = Matrix((x, y, z)).transposed().to_quaternion()
    area.tag_redraw()


def set_tool(idname):
    """Make ``idname`` the active tool of the 3D view (as a toolbar click does)."""
    win, area, region = view3d()
    with bpy.context.temp_override(window=win, area=area, region=region):
        bpy.ops.wm.tool_set_by_id(name=idname)


def dial_path(center, normal, radius, a0, a1, n=8, zero=None):
    """World points on the circle of ``radius`` about ``center`` in the plane
    of ``normal``, from angle a0 to a1 (radians, CCW about the normal),
    angle 0 along ``zero`` (projected into the plane; default: any)."""
    normal = np.asarray(normal, float) / np.linalg.norm(normal)
    if zero is None:
        zero = np.cross(normal, [1.0, 0, 0]) if abs(normal[0]) < 0.9 else np.cross(normal, [0, 1.0, 0])
    t = np.asarray(zero, float) - normal * np.dot(zero, normal)
    t /= np.linalg.norm(t)
    u = np.cross(normal, t)
    ang = np.linspace(a0, a1, n)
    return np.asarray(center, float) + radius * (np.cos(ang)[:, None] * t + np.sin(ang)[:, None] * u)


# ---------------------------------------------------------------- the add-on's keys
_XKEYS = {"ZERO": "0", "ONE": "1", "TWO": "2", "THREE": "3", "FOUR": "4", "FIVE": "5", "SIX": "6",
          "SEVEN": "7", "EIGHT": "8", "NINE": "9", "SPACE": "space", "RET": "Return", "TAB": "Tab",
          "ESC": "Escape", "DEL": "Delete", "BACK_SPACE": "BackSpace", "HOME": "Home", "END": "End"}
_XMODS = (("ctrl", "ctrl"), ("shift", "shift"), ("alt", "alt"), ("oskey", "super"))


def addon_key(idname):
    """(xdotool key string, KEYS row) of the add-on shortcut of operator
    ``idname``, read from the installed operators/ui/keymap.py at run time,
    e.g. 'shift+alt+d'."""
    import importlib
    keys = importlib.import_module(MOD + ".operators.ui.keymap").KEYS
    row = next(r for r in keys if r[2] == idname)
    key, mods = row[3], row[4]
    name = _XKEYS.get(key, key.lower() if len(key) == 1 else key)
    return "+".join([x for m, x in _XMODS if mods.get(m)] + [name]), row


def addon_keymap_item(idname):
    """The registered add-on keymap item of ``idname`` (as 'Shift+Alt+D' and
    its keymap), for the record: what Blender really bound."""
    kc = bpy.context.window_manager.keyconfigs.addon
    for km in kc.keymaps:
        for kmi in km.keymap_items:
            if kmi.idname == idname:
                mods = [n for m, n in (("ctrl", "Ctrl"), ("shift", "Shift"), ("alt", "Alt"), ("oskey", "OS"))
                        if getattr(kmi, m)]
                return {"keymap": km.name, "key": "+".join(mods + [kmi.type]), "active": kmi.active}
    return None


def modal_running(idname_suffix):
    """True while a modal operator whose idname ends with ``idname_suffix``
    runs in the first window (None where Window.modal_operators is missing)."""
    win = bpy.context.window_manager.windows[0]
    ops = getattr(win, "modal_operators", None)
    if ops is None:
        return None
    return any(op.bl_idname.lower().endswith(idname_suffix) for op in ops)


# ---------------------------------------------------------------- the step runner
WAIT = "wait"        # a step returns this to be called again on the next tick


class Runner:
    """A timer state machine: ``setup()`` once the window is up, then each
    step in turn; a step may ``request`` one input action from the driver
    (gui_tools.sh), and the next step runs once the driver has performed it
    (its ``STATE.done<id>`` file exists).  ``watch`` functions run on every
    tick (e.g. to sample a modal operator).  ``S`` is written to the state
    file after every tick: step ('boot', i, 'done' or 'error'), request,
    records, error."""

    def __init__(self, state, setup, boot_delay=3.0):
        self.state = state
        self.setup = setup
        self.steps = []
        self.watch = []
        self.S = {"step": "boot", "records": {}, "log": [], "request": None}
        self.t0 = time.time()
        self.asked = 0.0
        self.boot_delay = boot_delay

    def step(self, fn):
        self.steps.append(fn)
        return fn

    def request(self, kind, **kw):
        self.S["request"] = dict(id=len(self.S["log"]) + 1, kind=kind, **kw)
        self.S["log"].append(self.S["request"]["id"])
        self.asked = time.time()

    def answered(self):
        r = self.S["request"]
        return r is not None and os.path.exists(f"{self.state}.done{r['id']}") and time.time() - self.asked > 0.5

    def save(self):
        save_state(self.state, self.S)

    def tick(self):
        S = self.S
        try:
            for w in self.watch:
                w()
            if S["step"] == "boot":
                if time.time() - self.t0 < self.boot_delay:
                    return 0.2
                self.setup()
                S["step"] = 0
            elif isinstance(S["step"], int):
                if S["request"] is None or self.answered():
                    i = S["step"]
                    if i < len(self.steps):
                        S["request"] = None
                        if self.steps[i]() == WAIT:
                            S["request"] = None
                        else:
                            S["step"] = i + 1
                    else:
                        S["step"] = "done"
            elif S["step"] == "done" and os.path.exists(self.state + ".quit"):
                bpy.ops.wm.quit_blender()
                return None
            self.save()
        except Exception:
            import traceback
            S["error"] = traceback.format_exc()
            S["failed_step"] = S["step"]
            S["step"] = "error"
            self.save()
            return None
        return 0.25

    def start(self):
        bpy.app.timers.register(self.tick, first_interval=1.0)


def count_edits(log):
    """Wrap the installed core's AEPatch.rotate / bend so every call the
    disks make is appended to ``log`` as [name, k, angle] (diagnostics)."""
    import importlib
    AEPatch = importlib.import_module(MOD + ".contact_edit.ae").AEPatch
    if getattr(AEPatch, "_gui_counted", False):
        return
    rotate, bend = AEPatch.rotate, AEPatch.bend

    def rot(self, angle):
        log.append(["rotate", 0, round(float(angle), 4)])
        return rotate(self, angle)

    def bnd(self, k, angle):
        log.append(["bend", int(k), round(float(angle), 4)])
        return bend(self, k, angle)
    AEPatch.rotate, AEPatch.bend, AEPatch._gui_counted = rot, bnd, True


# ---------------------------------------------------------------- the disks
def disks(obj):
    """[(k, centre, normal, world radius)] of the active patch's rotate disk
    (k = 0) and bend disks (intermediate axis points k), placed by the
    installed gizmos.disk_layout on the posed surface, radius from
    gizmos.disk_radius."""
    import importlib
    patches = importlib.import_module(MOD + ".operators.store.patches")
    gizmos = importlib.import_module(MOD + ".operators.ui.gizmos")
    PosedSurface = importlib.import_module(MOD + ".operators.bridge.surfaces").PosedSurface
    p = patches.read(obj, patches.item_at(obj, -1))
    st = p.axis_state()
    posed = PosedSurface(obj)
    C = posed.world(st.faces, st.bary)
    M = np.array(obj.matrix_world)[:3, :3]
    N = posed.face_normals(st.faces) @ M.T
    N /= np.linalg.norm(N, axis=1, keepdims=True)
    r = gizmos.disk_radius(p, bpy.context.scene.contact_edit_ui.disk_size, posed.scale)
    return [(k, C[k], N[k], rk) for k, rk in gizmos.disk_layout(C, r)]


def free_angle(disk, others, n=72):
    """The angle on ``disk``'s ring (dial_path convention, default zero)
    farthest from the rings of ``others`` (where a press grabs this disk and
    no other); returns (angle, clearance in world units)."""
    _k, c, nrm, r = disk
    best = (0.0, -1.0)
    for a in np.linspace(0, 2 * np.pi, n, endpoint=False):
        clear = ring_clearance(dial_path(c, nrm, r, a, a, n=1)[0], others)
        if clear > best[1]:
            best = (float(a), clear)
    return best


def ring_clearance(p, rings):
    """Distance (world) of point p to the nearest ring of ``rings``
    [(k, centre, normal, radius)] (inf for none)."""
    out = np.inf
    for _j, c, nrm, r in rings:
        d = np.asarray(p, float) - c
        h = float(np.dot(d, nrm))
        out = min(out, float(np.hypot(h, np.linalg.norm(d - h * nrm) - r)))
    return out


# ---------------------------------------------------------------- pipeline jobs (retarget, range solve, track)
def job():
    """The running JobOperator's progress (operators/retarget/job.py PROGRESS)."""
    import importlib
    return importlib.import_module(MOD + ".operators.retarget.job").PROGRESS


def job_sampler(ctx):
    """A Runner.watch function appending [seconds since ctx['t0'], label,
    done, total, ticks] to ctx['samples'] whenever the job's step changes."""
    def sample():
        p = job()
        if p["running"]:
            s = ctx["samples"]
            rec = [round(time.time() - ctx.get("t0", time.time()), 2), p["label"], p["done"], p["total"], p["ticks"]]
            if not s or s[-1][1:4] != rec[1:4]:
                s.append(rec)
    return sample


def pose_state(arm):
    """Every pose bone's location and rotation channels, rounded (a pose
    compared before and after a job)."""
    return {pb.name: [round(v, 9) for c in ("location", "rotation_euler", "rotation_quaternion")
                      for v in getattr(pb, c)] for pb in arm.pose.bones}


def action_name(ob):
    ad = ob.animation_data
    return ad.action.name if ad is not None and ad.action is not None else None


def fcurves(action):
    """Every F-curve of ``action`` (layered actions in 4.4+, legacy before)."""
    if hasattr(action, "layers") and len(action.layers):
        return [fc for layer in action.layers for strip in layer.strips for bag in strip.channelbags
                for fc in bag.fcurves]
    return list(getattr(action, "fcurves", ()))


def frame_objects(names):
    """Frame the 3D view on the objects called ``names`` (nothing left selected)."""
    win, area, region = view3d()
    with bpy.context.temp_override(window=win, area=area, region=region):
        for ob in bpy.context.view_layer.objects:
            ob.select_set(ob.name in names)
        bpy.ops.view3d.view_selected()
        for ob in bpy.context.view_layer.objects:
            ob.select_set(False)
    bpy.context.view_layer.objects.active = None
