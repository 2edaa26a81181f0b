# SPDX-License-Identifier: GPL-3.0-or-later
"""A retargeting spline baked onto a small armature as Bézier keys, checked
against the spline: F-curve samples and the evaluated pose at fractional
frames, FK parity with Blender's deformed skin, a .blend save + reload.

Shared by tests/bpy_module/test_retarget_fcurves.py (bpy 5.0, layered
actions: ``scenario(ext, tmp_dir)``) and, run with ``blender --background
--python``, by tests/blender/test_fcurves_blender.py (Blender 4.3, the legacy
``Action.fcurves`` path): it then enables the installed extension and prints
one RESULT line."""
import json
import math
import sys
import tempfile

import bpy
import numpy as np

F, N_CONTROL, OFFSET = 700, 80, 1.0


def build_rig():
    """Four bones: root (XYZ Euler + location), a quaternion bone, a ZXY
    bone with Y locked, an axis-angle bone; an icosphere skinned to them."""
    bpy.ops.wm.read_factory_settings(use_empty=True)
    arm = bpy.data.objects.new("Rig", bpy.data.armatures.new("Rig"))
    bpy.context.scene.collection.objects.link(arm)
    bpy.context.view_layer.objects.active = arm
    bpy.ops.object.mode_set(mode="EDIT")
    parent = None
    for i in range(4):
        e = arm.data.edit_bones.new(f"b{i}")
        e.head, e.tail, e.roll = (0, 0, 0.3 * i), (0.05 * i, 0.02, 0.3 * i + 0.3), 0.4 * i
        e.parent = parent
        parent = e
    bpy.ops.object.mode_set(mode="OBJECT")
    for pb, mode in zip(arm.pose.bones, ["XYZ", "QUATERNION", "ZXY", "AXIS_ANGLE"]):
        pb.rotation_mode = mode
    arm.pose.bones["b0"].lock_location = (False, False, False)
    arm.pose.bones["b2"].lock_rotation = (False, True, False)
    bpy.ops.mesh.primitive_ico_sphere_add(subdivisions=2, radius=0.6, location=(0, 0, 0.6))
    me = bpy.context.active_object
    me.parent = arm
    V = np.array([v.co for v in me.data.vertices])
    for i in range(4):
        g = me.vertex_groups.new(name=f"b{i}")
        w = np.exp(-((V[:, 2] + 0.6 - 0.3 * i - 0.15) / 0.2) ** 2)
        for v in np.flatnonzero(w > 0.01):
            g.add([int(v)], float(w[v]), "REPLACE")
    me.modifiers.new("Armature", "ARMATURE").object = arm
    bpy.context.view_layer.update()
    return arm, me


def motion(ext, rig, quantum=None, step=0.25):
    """A random-walk spline inside the rig's bounds (rad / m): with
    ``step`` 0.25 rad between control points ~9 frames apart, a fast hand
    (up to ~0.05 rad per frame, 6 rad/s at 120 fps)."""
    sp = ext.solvers.retarget.spline
    rng = np.random.default_rng(7)
    knots = sp.uniform_knots(F, N_CONTROL, sp.KNOT_QUANTUM if quantum is None else quantum)
    amp = np.array([0.1 if d.kind == "loc" else 1.0 for d in rig.dofs]) * step
    C = rig.rest_theta + np.cumsum(rng.normal(0, 1, (N_CONTROL, rig.n_dofs)), axis=0) * amp
    return sp.CubicSpline(knots, np.clip(C, rig.lower, rig.upper), dof_names=rig.dof_names())


def scene_time(f):
    """Blender evaluates at a float32 scene time (frame + subframe): the
    spline frame it really samples when asked for spline frame ``f``."""
    t = np.float32(np.float32(math.floor(f + OFFSET)) + np.float32(f + OFFSET - math.floor(f + OFFSET)))
    return float(t) - OFFSET


def curve_errors(arm, rig, spline, fc_mod, frames):
    """Max |F-curve(frame + OFFSET) - spline(frame)| over the channels: at
    Blender's float32 evaluation time, and against the float64 frame."""
    t32 = np.array([scene_time(f) for f in frames])
    want, want64 = spline.evaluate(t32), spline.evaluate(frames)
    err = err64 = 0.0
    for ch in fc_mod.channels(rig):
        fc = fc_mod.fcurve_of(arm, ch.data_path, ch.index)
        got = np.array([fc.evaluate(float(f) + OFFSET) for f in frames])
        err = max(err, float(np.abs(got - want[:, ch.dof]).max()))
        err64 = max(err64, float(np.abs(got - want64[:, ch.dof]).max()))
    return err, err64


def pose_errors(ext, arm, me, rig, spline, frames):
    """Max |evaluated pose - spline| and max FK parity error (skin, m)."""
    bridge = ext.operators.bridge
    scene, err, fk = bpy.context.scene, 0.0, 0.0
    for f in frames:
        t = f + OFFSET
        scene.frame_set(int(math.floor(t)), subframe=float(t - math.floor(t)))
        th = spline.evaluate([scene_time(f)])[0]
        err = max(err, float(np.abs(bridge.get_pose(arm, rig) - th).max()))
        V = bridge.world_arrays(me, evaluated=True)[0]
        fk = max(fk, float(np.abs(rig.pose(th)[0] - V).max()))
    return err, fk


def handle_drift(arm, rig, spline, fc_mod):
    """Max |stored handle - wanted| (frames, values), after fcurve.update()."""
    keys, drift = spline.bezier(), 0.0
    for ch in fc_mod.channels(rig):
        kp = fc_mod.fcurve_of(arm, ch.data_path, ch.index).keyframe_points
        for prop, x, y in (("handle_left", keys.left_frames, keys.left_values),
                           ("handle_right", keys.right_frames, keys.right_values)):
            got = np.zeros(2 * len(kp), np.float32)
            kp.foreach_get(prop, got)
            want = np.stack([x + OFFSET, y[:, ch.dof]], -1).astype(np.float32).ravel()
            drift = max(drift, float(np.abs(got - want).max()))
        types = {k.handle_left_type for k in kp} | {k.handle_right_type for k in kp}
        assert types == {"FREE"}, types
    return drift


def scenario(ext, tmp_dir):
    import importlib
    fc_mod = importlib.import_module(ext.__name__ + ".operators.retarget.fcurves")
    importlib.import_module(ext.__name__ + ".solvers.retarget.spline")
    importlib.import_module(ext.__name__ + ".operators.bridge")
    arm, me = build_rig()
    rig = ext.operators.bridge.rig_from_blender(arm, me)
    spline = motion(ext, rig)
    out = {"blender": bpy.app.version_string, "dofs": rig.n_dofs}
    out["report"] = fc_mod.bake_spline(arm, rig, spline, frame_offset=OFFSET, action_name="Retarget")
    rng = np.random.default_rng(3)
    frames = np.concatenate([np.linspace(0, F - 1, 401) + rng.uniform(0, 0.999, 401), [0.0, F - 1.0]])
    frames = np.clip(frames, 0, F - 1)
    out["speed_max"] = float(np.abs(spline.derivative(frames)).max())          # rad per frame
    out["fcurve_err"], out["fcurve_err_f64_time"] = curve_errors(arm, rig, spline, fc_mod, frames)
    out["pose_err"], out["fk_err"] = pose_errors(ext, arm, me, rig, spline, frames[::16])
    out["handle_drift"] = handle_drift(arm, rig, spline, fc_mod)
    out["modes"] = [pb.rotation_mode for pb in arm.pose.bones]
    path = f"{tmp_dir}/baked.blend"
    bpy.ops.wm.save_as_mainfile(filepath=path)
    bpy.ops.wm.open_mainfile(filepath=path)
    arm, me = bpy.data.objects["Rig"], bpy.data.objects["Icosphere"]
    out["reloaded_action"] = arm.animation_data.action.name
    out["reloaded_err"] = curve_errors(arm, rig, spline, fc_mod, frames[::4])[0]
    out["reloaded_pose_err"] = pose_errors(ext, arm, me, rig, spline, frames[::40])[0]
    # the measurement behind spline.KNOT_QUANTUM: the same motion on fractional knots
    arm2, me2 = build_rig()
    rig2 = ext.operators.bridge.rig_from_blender(arm2, me2)
    frac = motion(ext, rig2, quantum=0.0)
    rep = fc_mod.bake_spline(arm2, rig2, frac, frame_offset=OFFSET)
    e32, e64 = curve_errors(arm2, rig2, frac, fc_mod, frames)
    out["fractional"] = {"key_frame_rounding": rep["key_frame_rounding"], "fcurve_err": e32,
                         "speed_max": float(np.abs(frac.derivative(frames)).max())}
    return out


if __name__ == "__main__":
    import addon_utils
    import importlib
    mod = "bl_ext.user_default.contact_edit"
    addon_utils.enable(mod, default_set=True)
    ext = importlib.import_module(mod)
    with tempfile.TemporaryDirectory() as tmp:
        try:
            result = scenario(ext, tmp)
        except Exception as e:       # reported, so the test shows it
            import traceback
            result = {"error": repr(e), "traceback": traceback.format_exc()}
    print("RESULT " + json.dumps(result))
    sys.stdout.flush()
