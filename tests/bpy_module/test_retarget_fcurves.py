# SPDX-License-Identifier: GPL-3.0-or-later
"""Tier (b), bpy 5.0 (layered actions): a retargeting spline baked as Bézier
keys reproduces the spline to 1e-6 rad at fractional frames, in the F-curves
and in the evaluated pose, and survives a .blend save + reload.  The scenario
is tests/blender/fcurves_in_blender.py, also run in real Blender 4.3."""
import importlib.util
import pathlib
import sys

import numpy as np
import pytest

bpy = pytest.importorskip("bpy")

import contact_edit_ext  # noqa: E402
from contact_edit_ext.contact_edit import ContactEditError  # noqa: E402

ROOT = pathlib.Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "tests" / "blender"))
from test_fcurves_blender import check_result  # noqa: E402  (the assertions shared with Blender 4.3)


def load_scenario():
    spec = importlib.util.spec_from_file_location("fcurves_in_blender", ROOT / "tests" / "blender" /
                                                  "fcurves_in_blender.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_bake_reproduces_the_spline(tmp_path):
    out = load_scenario().scenario(contact_edit_ext, str(tmp_path))
    print({k: v for k, v in out.items() if k != "report"})
    check_result(out, "layered")


def test_bake_refuses_mismatched_input(tmp_path):
    sc = load_scenario()
    from contact_edit_ext.operators.bridge import rig_from_blender
    from contact_edit_ext.operators.retarget import fcurves
    from contact_edit_ext.solvers.retarget import spline as sp
    arm, me = sc.build_rig()
    rig = rig_from_blender(arm, me)
    s = sp.CubicSpline(sp.uniform_knots(50, 8), np.zeros((8, rig.n_dofs - 1)))
    with pytest.raises(ContactEditError, match="DOFs"):
        fcurves.bake_spline(arm, rig, s)
    s = sp.CubicSpline(sp.uniform_knots(50, 8), np.zeros((8, rig.n_dofs)), dof_names=["x"] * rig.n_dofs)
    with pytest.raises(ContactEditError, match="names differ"):
        fcurves.bake_spline(arm, rig, s)
    with pytest.raises(ContactEditError, match="armature"):
        fcurves.bake_spline(me, rig, s)
    # the artist's own animation is kept (fake user) when a bake replaces it
    s = sp.CubicSpline(sp.uniform_knots(50, 8), np.tile(rig.rest_theta, (8, 1)))
    own = bpy.data.actions.new("Artist")
    (arm.animation_data or arm.animation_data_create()).action = own
    first = fcurves.bake_spline(arm, rig, s, action_name="A")
    assert first["previous_action"] == "Artist" and not first["replaced_previous"]
    assert bpy.data.actions["Artist"].use_fake_user
    # re-baking replaces our own earlier bake: no .001, .002 ... piling up
    n = len(bpy.data.actions)
    for _ in range(3):
        again = fcurves.bake_spline(arm, rig, s, action_name="A")
        assert again["previous_action"] == "A" and again["replaced_previous"] and again["action"] == "A"
    assert len(bpy.data.actions) == n and arm.animation_data.action.name == "A"
    assert again["mode_switches"] == []
    # an earlier bake the artist protected (fake user) is kept
    bpy.data.actions["A"].use_fake_user = True
    kept = fcurves.bake_spline(arm, rig, s, action_name="A")
    assert not kept["replaced_previous"] and kept["action"] != "A" and "A" in bpy.data.actions
    # a bone renamed since the rig was read: refused before any mode switch
    arm.pose.bones["b2"].rotation_mode = "QUATERNION"
    arm.data.bones["b3"].name = "tip"
    with pytest.raises(ContactEditError, match="no bone 'b3'"):
        fcurves.bake_spline(arm, rig, s)
    assert arm.pose.bones["b2"].rotation_mode == "QUATERNION"
