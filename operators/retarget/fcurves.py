# SPDX-License-Identifier: GPL-3.0-or-later
"""Bake a retargeting spline (``solvers.retarget.spline.CubicSpline``) to an
Action on the target armature as Bézier keys that reproduce it exactly.

One key per distinct knot, FREE handles at 1/3 and 2/3 of each segment
(``CubicSpline.bezier``): each Blender Bézier segment then *is* the spline's
cubic, so the result stays editable in the Graph Editor with few keys.
Channels: ``pose.bones["name"].rotation_euler`` / ``.location`` per rig DOF
(``solvers.rig.Dof``: bone, kind, axis), or the armature object's own
``rotation_euler`` / ``location`` for the ``OBJECT_ROOT`` bone.  Bones (or
the object) in QUATERNION / AXIS_ANGLE mode are switched to the rig's Euler
order (XYZ, the order their DOFs are expressed in) and the report says so.

One writer for both F-curve APIs: Blender 4.2-4.3 (legacy
``Action.fcurves.new``) and 4.4+ (layered actions: a slot and a channelbag,
through ``Action.fcurve_ensure_for_datablock``; the legacy API is gone in
5.0).  Keys are written in bulk (``keyframe_points.add`` + ``foreach_set``),
handle types set before positions; ``FCurve.update()`` keeps FREE handles
where they are.  Frames: spline frame ``t`` is scene frame
``t + frame_offset``.

Accuracy (measured in Blender 4.3 and 5.0 on a 700-frame stress curve up to
0.2 rad per frame): the F-curves and the evaluated pose match the spline to
5.3e-7 rad at Blender's own (float32) scene time.  Against the float64
frame the difference adds ``slope x`` the float32 rounding of the frame
(up to 3e-5 frames near frame 700: 1.5e-6 rad at 0.2 rad per frame), which
no key layout can remove.
"""
from dataclasses import dataclass

import numpy as np

from ...contact_edit import args
from ...contact_edit.errors import ContactEditError
from ..bridge.rig import EULER, OBJECT_ROOT


@dataclass
class Channel:
    """One F-curve: spline column ``dof`` -> ``data_path``[``index``] in
    ``group`` (the bone's name, or 'Object Transforms')."""
    dof: int
    data_path: str
    index: int
    group: str
    bone: str


def channels(rig):
    """The F-curve :class:`Channel` of each rig DOF, in DOF order."""
    import bpy
    out = []
    for k, d in enumerate(rig.dofs):
        name = rig.names[d.bone]
        prop = "location" if d.kind == "loc" else "rotation_euler"
        if name == OBJECT_ROOT:
            out.append(Channel(k, prop, d.axis, "Object Transforms", name))
        else:
            path = f'pose.bones["{bpy.utils.escape_identifier(name)}"].{prop}'
            out.append(Channel(k, path, d.axis, name, name))
    return out


def layered():
    """True in Blender 4.4+ (slotted actions)."""
    import bpy
    return "fcurve_ensure_for_datablock" in bpy.types.Action.bl_rna.functions


def fcurve_of(arm_obj, data_path, index, action=None):
    """The F-curve of ``arm_obj``'s action (or ``action``, for its slot) for
    a channel, or None; works with both APIs."""
    ad = arm_obj.animation_data
    action = action or (ad.action if ad else None)
    if action is None:
        return None
    if not layered():
        return action.fcurves.find(data_path, index=index)
    slot = ad.action_slot if ad is not None and ad.action is action else None
    for layer in action.layers:
        for strip in layer.strips:
            for bag in strip.channelbags:
                if slot is None or bag.slot == slot:
                    fc = bag.fcurves.find(data_path, index=index)
                    if fc is not None:
                        return fc
    return None


def _mode_switches(arm_obj, rig):
    """The Euler rotation mode each rotating bone needs, checked before
    anything changes: [(owner, switch dict)]."""
    plan = []
    for b in sorted({d.bone for d in rig.dofs if d.kind == "rot"}):
        name = rig.names[b]
        owner = arm_obj if name == OBJECT_ROOT else arm_obj.pose.bones.get(name)
        if owner is None:
            raise ContactEditError(f"{arm_obj.name} has no bone {name!r} of the retargeted rig")
        if owner.rotation_mode not in EULER:
            to = rig.order[b] if rig.order[b] in EULER else "XYZ"
            plan.append((owner, {"bone": name, "from": owner.rotation_mode, "to": to}))
        elif owner.rotation_mode != rig.order[b]:
            raise ContactEditError(f"Bone {name}: rotation mode {owner.rotation_mode} differs from the rig's "
                                   f"{rig.order[b]}; read the rig again before baking")
    return plan


def _new_fcurve(action, arm_obj, ch):
    if layered():
        return action.fcurve_ensure_for_datablock(arm_obj, ch.data_path, index=ch.index, group_name=ch.group)
    return action.fcurves.new(ch.data_path, index=ch.index, action_group=ch.group)


def _enum(prop, item):
    import bpy
    return bpy.types.Keyframe.bl_rna.properties[prop].enum_items[item].value


def write_keys(fc, keys, frame_offset=0.0):
    """Write :class:`BezierKeys` (one DOF) into an empty F-curve: BEZIER
    interpolation, FREE handles.  Returns the largest float32 rounding of
    a key or handle frame (0 for knots on the 1/256-frame grid)."""
    x = np.stack([keys.frames, keys.left_frames, keys.right_frames]) + frame_offset
    y = np.stack([keys.values, keys.left_values, keys.right_values])
    n = len(keys.frames)
    kp = fc.keyframe_points
    kp.add(n)
    kp.foreach_set("interpolation", np.full(n, _enum("interpolation", "BEZIER"), np.int32))
    for side in ("handle_left_type", "handle_right_type"):
        kp.foreach_set(side, np.full(n, _enum(side, "FREE"), np.int32))
    xy = np.stack([x, y], axis=-1).astype(np.float32)          # (3, n, 2)
    kp.foreach_set("co", xy[0].ravel())
    kp.foreach_set("handle_left", xy[1].ravel())
    kp.foreach_set("handle_right", xy[2].ravel())
    fc.extrapolation = "CONSTANT"
    fc.update()
    return float(np.abs(xy[..., 0].astype(float) - x).max())


def write_spline(action, arm_obj, chans, spline, frame_offset=0.0):
    """Write the Bézier keys of ``spline`` for each :class:`Channel` into
    ``action`` (assigned to ``arm_obj``; new, empty F-curves).  Returns
    (keys written, largest float32 rounding of a key/handle frame)."""
    keys = spline.bezier()
    rounding, total = 0.0, 0
    for ch in chans:
        fc = _new_fcurve(action, arm_obj, ch)
        if len(fc.keyframe_points):
            raise ContactEditError(f"{ch.data_path}[{ch.index}] is driven by two DOFs of the rig")
        one = type(keys)(keys.frames, keys.values[:, ch.dof], keys.left_frames, keys.left_values[:, ch.dof],
                         keys.right_frames, keys.right_values[:, ch.dof])
        rounding = max(rounding, write_keys(fc, one, frame_offset))
        total += len(keys.frames)
    return total, rounding


BAKED_TAG = "contact_edit_retarget_bake"     # custom property on the actions bake_spline makes


def bake_spline(arm_obj, rig, spline, frame_offset=0.0, action_name=None):
    """Bake ``spline`` (columns = ``rig.dofs``) to a new Action assigned to
    ``arm_obj``; spline frame t lands on scene frame ``t + frame_offset``.

    Returns a JSON-safe report: action, api ('layered' / 'legacy'),
    channels, keys (total) and keys_per_channel, frame_range (scene
    frames), mode_switches (bones switched from quaternion / axis-angle to
    Euler), previous_action (kept with a fake user if nothing else uses it;
    an earlier retarget bake that nothing else uses is replaced instead:
    ``replaced_previous``),
    key_frame_rounding (frames, float32).  Refuses (before changing
    anything) a spline of other DOFs and bones missing from the armature."""
    import bpy
    if arm_obj is None or arm_obj.type != "ARMATURE":
        raise ContactEditError("Choose the target armature to bake the retargeted motion on")
    frame_offset = args.number("frame_offset", frame_offset)
    if spline.n_dofs != rig.n_dofs:
        raise ContactEditError(f"The spline has {spline.n_dofs} DOFs but the rig has {rig.n_dofs}; "
                               "fit the spline on this rig's solved poses")
    if spline.dof_names is not None and list(spline.dof_names) != rig.dof_names():
        raise ContactEditError("The spline was fitted for other DOFs than this rig's (names differ); "
                               "fit it again on this rig")
    chans = channels(rig)
    plan = _mode_switches(arm_obj, rig)
    for owner, sw in plan:
        owner.rotation_mode = sw["to"]
    switched = [sw for _, sw in plan]
    ad = arm_obj.animation_data or arm_obj.animation_data_create()
    previous = ad.action
    name = action_name or f"{arm_obj.name}_retarget"
    # an earlier bake of ours that nothing else uses is replaced (re-baking
    # does not pile up .001, .002 ...); any other animation is kept
    replaced = previous is not None and previous.get(BAKED_TAG) and previous.users <= 1 \
        and not previous.use_fake_user
    if previous is not None and not replaced and previous.users <= 1 and not previous.use_fake_user:
        previous.use_fake_user = True          # keep the replaced animation in the .blend
    prev_name = previous.name if previous is not None else None
    action = bpy.data.actions.new(name)
    action[BAKED_TAG] = True
    ad.action = action
    if replaced:
        bpy.data.actions.remove(previous)
        if action.name != name and name not in bpy.data.actions:
            action.name = name
    previous = prev_name
    total, rounding = write_spline(action, arm_obj, chans, spline, frame_offset)
    keys_per = len(spline.breakpoints)
    lo, hi = spline.domain
    return {"action": action.name, "api": "layered" if layered() else "legacy", "channels": len(chans),
            "keys": total, "keys_per_channel": keys_per,
            "frame_range": [lo + frame_offset, hi + frame_offset], "frame_offset": frame_offset,
            "mode_switches": switched, "previous_action": previous, "replaced_previous": bool(replaced),
            "key_frame_rounding": rounding,
            "message": _message(action.name, len(chans), keys_per, switched)}


def _message(action, n_ch, n_keys, switched):
    text = f"Baked {n_ch} channels x {n_keys} Bézier keys into action {action}"
    if switched:
        text += "; switched to Euler: " + ", ".join(f"{s['bone']} ({s['from']} -> {s['to']})" for s in switched)
    return text
