# SPDX-License-Identifier: GPL-3.0-or-later
"""Tier (c): the add-on's shortcuts (operators/ui/keymap.py KEYS) against the
default keymap of the real Blender 4.3 and 5.2.  keymap_in_blender.py walks
``keyconfigs.default`` (filled with bpy.utils.keyconfig_init() under
--background, which gives the same items as a real window) over every keymap
live in a 3D View's main region in Object/Pose/Edit Mesh/Weight and Vertex
Paint mode.  Skipped when a chroot is absent, like test_real_blender.py."""
import ast

import pytest

from test_real_blender import ALL, ROOT, _background, _install, _run, present  # noqa: F401

KEYMAP_PY = ROOT / "operators" / "ui" / "keymap.py"


def _table():
    """KEYS of operators/ui/keymap.py, read without importing bpy."""
    for node in ast.parse(KEYMAP_PY.read_text()).body:
        if isinstance(node, ast.Assign) and any(getattr(t, "id", None) == "KEYS" for t in node.targets):
            return ast.literal_eval(node.value)
    raise AssertionError(f"no KEYS table in {KEYMAP_PY}")


def _label(key, mods):
    """The same spelling as keymap_in_blender.label()."""
    names = [n for m, n in (("ctrl", "Ctrl"), ("shift", "Shift"), ("alt", "Alt"), ("oskey", "OS"),
                            ("hyper", "Hyper")) if mods.get(m)]
    return "+".join(names + [key])


@pytest.mark.parametrize("version", ALL)
def test_addon_keys_do_not_collide_with_default_keymap(version, chroot_zip, tmp_path):
    root, env = _install(version, chroot_zip, tmp_path)
    out = _background(root, env, "keymap_in_blender.py")
    assert out["blender"].startswith(version)
    table = _table()
    want = sorted((km, idname, _label(key, mods)) for km, _space, idname, key, mods, _props in table)
    got = sorted((k["keymap"], k["idname"], k["key"]) for k in out["addon_keys"])
    assert got == want, "add-on keys registered in Blender differ from KEYS"
    assert len(got) == len(table) >= 4
    assert out["missing_keymaps"] == []                  # every keymap the walk expects exists
    assert out["n_default_items"] > 500, out["n_default_items"]  # it really saw Blender's defaults
    assert ["Object Mode", "collection.objects_add_active"] in out["probe_ctrl_shift_g"]  # and matches
    assert out["collisions"] == [], "\n".join(
        f"{ours} is taken by {idname} in '{km}'" for ours, km, idname in out["collisions"])
