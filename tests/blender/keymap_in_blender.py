# SPDX-License-Identifier: GPL-3.0-or-later
"""Runs inside a real Blender: enable the installed extension, read its
shortcuts from the add-on keyconfig and check none of them is taken by an item
of Blender's own default keymap that is live while the mouse is over a 3D
View's main region in Object Mode, Pose Mode, Edit Mode (mesh) or
Weight/Vertex Paint.  Prints one ``RESULT <json>`` line.

``keyconfigs.default`` under ``--background``: Blender creates the keymaps
(~100 empty ones) but never runs the "Blender" keyconfig preset that fills
them (12 items in 4.3 and 5.2); ``bpy.utils.keyconfig_init()`` -- the call
the window manager makes at startup with a window -- fills it.  Measured:
the result is item-for-item identical to a real window under Xvfb (4.3.2:
244 keymaps / 2905 items, 5.2.2: 280 / 3228), so the walk runs in
--background.  Without ``--background`` the script does its work on a timer
in the real window and quits.

Which keymaps are live over the 3D View main region comes from Blender's
handler setup: ``view3d_main_region_init`` (space_view3d.cc) adds the mode
keymaps (each gated by its poll), "Object Non-modal", "Frames",
"3D View Generic" and "3D View"; the region type flags add the tool
(ED_KEYMAP_TOOL: the active tool's "3D View Tool: ..." / "Generic Tool: ..."
keymap), gizmo (ED_KEYMAP_GIZMO) and annotation (ED_KEYMAP_GPENCIL:
"Grease Pencil") keymaps; the area adds "Screen Editing", the window
"Window" and "Screen".  "User Interface" (buttons, e.g. of our own gizmos
and overlays) is included too, and every non-modal VIEW_3D keymap, so the
set errs on the side of more collisions.  Modal keymaps only act inside a
running modal operator and are left out.

Options (after ``--``): ``--standalone`` (walk the default keyconfig only,
no extension), ``--dump PATH`` (write every walked combination as JSON),
``--out PATH`` (also write the RESULT json there).
"""
import json
import sys

import bpy

MOD = "bl_ext.user_default.contact_edit"
PREFIX = "contact_edit."

WINDOW_LEVEL = ("Window", "Screen", "Screen Editing")
REGION_COMMON = ("User Interface", "Grease Pencil", "Object Non-modal", "Frames",
                 "3D View Generic", "3D View")
_PAINT_MASKS = ("Paint Face Mask (Weight, Vertex, Texture)", "Paint Vertex Selection (Weight, Vertex)")
MODES = {
    "OBJECT": ("Object Mode",),
    "POSE": ("Pose",),
    "EDIT_MESH": ("Mesh",),
    "PAINT_WEIGHT": ("Weight Paint",) + _PAINT_MASKS,
    "PAINT_VERTEX": ("Vertex Paint",) + _PAINT_MASKS,
}
REGION_PREFIXES = ("3D View Tool: ", "Generic Tool: ", "Generic Gizmo")
MODS = ("shift", "ctrl", "alt", "oskey", "hyper")      # "hyper" exists from 4.4 on


def _argv():
    return sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else []


def combo(kmi):
    c = {"type": kmi.type, "value": kmi.value, "any": bool(kmi.any), "key_modifier": kmi.key_modifier}
    for m in MODS:
        if hasattr(kmi, m):
            c[m] = int(getattr(kmi, m))               # 1 held, 0 not, -1 (KM_ANY) either
    return c


def label(c):
    mods = [n for m, n in (("ctrl", "Ctrl"), ("shift", "Shift"), ("alt", "Alt"), ("oskey", "OS"),
                           ("hyper", "Hyper")) if c.get(m) == 1]
    if c.get("any"):
        mods = ["Any"]
    key = c["type"] if c["key_modifier"] == "NONE" else c["key_modifier"] + "+" + c["type"]
    return "+".join(mods + [key])


def collides(ours, theirs):
    """Same key (and held key_modifier) with compatible modifiers.  The event
    value is deliberately ignored: a PRESS of ours and a CLICK/RELEASE/ANY of
    theirs on the same combination both fire on one keystroke."""
    if theirs["type"] != ours["type"] or theirs["key_modifier"] != ours["key_modifier"]:
        return False
    if theirs["any"] or ours["any"]:
        return True
    for m in MODS:
        t, o = theirs.get(m, 0), ours.get(m, 0)
        if t != -1 and o != -1 and t != o:
            return False
    return True


def live_keymaps(kc):
    """(names wanted, names missing) of the default keyconfig's keymaps that
    act over the 3D View main region in the modes of MODES."""
    wanted = list(WINDOW_LEVEL) + list(REGION_COMMON)
    for names in MODES.values():
        wanted += [n for n in names if n not in wanted]
    wanted += sorted(km.name for km in kc.keymaps if not km.is_modal and km.name not in wanted and (
        km.space_type == "VIEW_3D" or (km.space_type == "EMPTY" and km.name.startswith(REGION_PREFIXES))))
    have = {km.name for km in kc.keymaps}
    return [n for n in wanted if n in have], [n for n in wanted if n not in have]


def walk_default(out):
    wm = bpy.context.window_manager
    kc = wm.keyconfigs.default
    out["default_items_at_start"] = sum(len(km.keymap_items) for km in kc.keymaps)
    out["keyconfig_init_called"] = False
    if out["default_items_at_start"] < 500:          # --background: keymaps exist but are unfilled
        bpy.utils.keyconfig_init()
        kc = wm.keyconfigs.default
        out["keyconfig_init_called"] = True
    out["n_default_total"] = sum(len(km.keymap_items) for km in kc.keymaps)
    names, out["missing_keymaps"] = live_keymaps(kc)
    out["keymaps"] = names
    items = []
    for name in names:
        for kmi in kc.keymaps[name].keymap_items:
            if not kmi.active:
                continue
            menu = getattr(kmi.properties, "name", "") if kmi.idname.startswith("wm.call") else ""
            items.append((name, kmi.idname, menu, combo(kmi)))
    out["n_default_items"] = len(items)
    return items


def addon_keys():
    """(shortcuts, tool keys) of ours in the add-on keyconfig.  Shortcuts are
    items added to an editor keymap ("3D View"): they are merged into it and
    live beside Blender's items.  Tool keys sit in the keymap of one of our
    workspace tools ("3D View Tool: Object, Paint Contact"; only in a window,
    where the tool system creates it), are live only while that tool is active
    and bind the mouse by design: reported, not checked."""
    keys, tool_keys = [], []
    for km in bpy.context.window_manager.keyconfigs.addon.keymaps:
        for kmi in km.keymap_items:
            if kmi.idname.startswith(PREFIX):
                (tool_keys if " Tool: " in km.name else keys).append(
                    {"keymap": km.name, "space_type": km.space_type, "idname": kmi.idname,
                     "key": label(combo(kmi)), "combo": combo(kmi)})
    return keys, tool_keys


def main():
    args = _argv()
    out = {"blender": bpy.app.version_string, "background": bool(bpy.app.background)}
    items = walk_default(out)
    if "--standalone" not in args:
        import addon_utils
        addon_utils.enable(MOD, default_set=True)
        out["addon_keys"], out["tool_keys"] = addon_keys()
    else:
        out["addon_keys"], out["tool_keys"] = [], []
    out["collisions"], out["collision_details"] = [], []
    for ours in out["addon_keys"]:
        for km_name, idname, menu, theirs in items:
            if collides(ours["combo"], theirs):
                out["collisions"].append([ours["key"], km_name, idname])
                out["collision_details"].append({"ours": ours["idname"], "theirs": theirs, "menu": menu,
                                                 "keymap": km_name})
    # the old Solve Grasp key: the walk must see Blender's own item on it
    probe = {"type": "G", "key_modifier": "NONE", "any": False, "shift": 1, "ctrl": 1}
    out["probe_ctrl_shift_g"] = [[km_name, idname] for km_name, idname, _m, theirs in items
                                 if collides(probe, theirs)]
    if "--dump" in args:
        with open(args[args.index("--dump") + 1], "w") as f:
            json.dump({"blender": out["blender"], "items": items}, f)
    line = "RESULT " + json.dumps(out)
    if "--out" in args:
        with open(args[args.index("--out") + 1], "w") as f:
            f.write(line[7:])
    print(line, flush=True)


if bpy.app.background:
    main()
else:                                                    # a real window: run once it is up, then quit
    def _later():
        try:
            main()
        finally:
            bpy.ops.wm.quit_blender()
        return None
    bpy.app.timers.register(_later, first_interval=1.0)
