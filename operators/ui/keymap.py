# SPDX-License-Identifier: GPL-3.0-or-later
"""The add-on keymap: every ContactEdit shortcut in one table (editable in
Preferences > Keymap; listed in docs/artist_tools.md).

No entry may collide with Blender's default keymap in the editors it is
added to (tests/blender/test_keymap.py walks ``keyconfigs.default`` of the
real Blender 4.3 and 5.2 for that)."""
import bpy

# (keymap name, space type, operator, key, modifiers, operator properties)
KEYS = [
    ("3D View", "VIEW_3D", "contact_edit.drag", "D", {"shift": True, "alt": True}, {}),
    ("3D View", "VIEW_3D", "contact_edit.transfer", "T", {"shift": True, "alt": True}, {}),
    ("3D View", "VIEW_3D", "contact_edit.new_axis", "A", {"ctrl": True, "shift": True, "alt": True}, {}),
    ("3D View", "VIEW_3D", "contact_edit.solve_grasp", "P", {"shift": True, "alt": True},
     {"use_panel_settings": True}),
]

_items = []


def register():
    wm = bpy.context.window_manager
    kc = wm.keyconfigs.addon if wm else None
    if not kc:                      # no window manager (e.g. while Blender starts up)
        return
    for km_name, space, idname, key, mods, props in KEYS:
        km = kc.keymaps.new(name=km_name, space_type=space)
        kmi = km.keymap_items.new(idname, key, "PRESS", **mods)
        for k, v in props.items():
            setattr(kmi.properties, k, v)
        _items.append((km, kmi))


def unregister():
    for km, kmi in _items:
        km.keymap_items.remove(kmi)
    _items.clear()
