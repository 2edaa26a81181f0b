# SPDX-License-Identifier: GPL-3.0-or-later
"""What a grasp solve reads from Blender and writes back: the rig and skin,
the paired patches, the prior, a ``solvers.grasp.SolveRequest``; the solved
pose, its keyframes and the JSON report."""
import json
from dataclasses import dataclass

import bpy
import numpy as np

from ...contact_edit.errors import ContactEditError
from ...solvers import jsonable
from .. import bridge
from ..store import patches
from .settings import settings

LAST = "contact_edit_last_solution"
REPORT = "contact_edit_report"
SOLVER_FIELDS = ("method", "max_iter", "weight_distance", "weight_normal", "weight_prior", "length_unit",
                 "prior", "insert_keyframe")


def resolve(context, arm_name, hand_name):
    """(armature, skin) from explicit names, the scene settings, or the
    selection (an armature and its skinned child)."""
    s = settings(context)
    arm = bpy.data.objects.get(arm_name) if arm_name else s.rig
    hand = bpy.data.objects.get(hand_name) if hand_name else s.hand
    if arm_name and arm is None:
        raise ContactEditError(f"No object named {arm_name!r}")
    if hand_name and hand is None:
        raise ContactEditError(f"No object named {hand_name!r}")
    if arm is None:
        ob = context.active_object
        if ob is not None and ob.type == "ARMATURE":
            arm = ob
        elif ob is not None and ob.type == "MESH" and ob.find_armature():
            arm, hand = ob.find_armature(), hand or ob
    if arm is None:
        raise ContactEditError("Choose the rig in the ContactEdit panel (or select the armature)")
    if hand is None:
        kids = [c for c in arm.children if patches.has_pairs(c)]
        kids = kids or [c for c in arm.children if c.type == "MESH"]
        if not kids:
            raise ContactEditError(f"{arm.name} has no skinned mesh child; choose the skin in the panel")
        hand = kids[0]
    return arm, hand


def rig_of(arm, hand_obj, root="", controls=""):
    """The numpy rig: skinned mesh, a rigid-parts wrapper (make_wrapper), or
    a production rig (Rigify, constraints, drivers) solved through its
    control bones (``controls``: comma-separated names; default Rigify's
    finger FK controls).  ``root``: '' = first root bone (for control rigs:
    Rigify's hand control), 'object' = the armature object, or a bone."""
    if hand_obj.get("contact_edit_wrapper"):
        return bridge.rig_from_rigid_parts(arm, hand_obj)
    names = [c.strip() for c in controls.split(",") if c.strip()]
    if names or bridge.needs_controls(arm):
        return bridge.control_rig_from_blender(arm, hand_obj, controls=names or None,
                                               root=root or None)
    return bridge.rig_from_blender(arm, hand_obj, root=root or None)


def measuring(rig, mute=True):
    """Context for a solve on ``rig``: a control rig's depsgraph session
    (the skin's modifiers muted unless ``mute`` is off, the controls
    restored afterwards); nothing for numpy rigs."""
    from contextlib import nullcontext
    model = getattr(rig, "model", None)
    return model.session(mute) if hasattr(model, "session") else nullcontext()


def is_measured(rig):
    return hasattr(getattr(rig, "model", None), "session")


def _dof_set(rig, bones_csv):
    names = [b.strip() for b in bones_csv.split(",") if b.strip()]
    return rig.dof_index(names) if names else None


@dataclass
class PreparedSolve:
    """A solve read from Blender: the armature, its numpy rig, the request,
    the pose before solving (Esc restores it), which prior was used, the
    object the patches are paired with, and the solver settings in force."""
    arm: object
    rig: object
    request: object
    original: np.ndarray
    prior_kind: str
    target: object
    options: dict


def _refresh(op, hand_obj):
    """Re-project the stale patches of the hand and of the objects it is
    paired with (reported on the operator) before the pairs are read."""
    seen = []
    for ob in [hand_obj] + [it.paired_object for it in hand_obj.contact_edit.patches]:
        if ob is not None and ob not in seen:
            seen.append(ob)
            message = patches.refresh(ob)
            if message:
                op.report({"WARNING"}, message)


def paired_target(context, name, hand_obj):
    """The object to solve against: ``name`` (the operator's Object), else
    None when the skin is paired with one object only, else the Grasp panel's
    Object if the skin is paired with it."""
    if name:
        ob = bpy.data.objects.get(name)
        if ob is None:
            raise ContactEditError(f"No object named {name!r}")
        return ob
    if len(patches.paired_objects(hand_obj)) > 1:
        t = settings(context).target
        if t is not None and t.name in patches.paired_objects(hand_obj):
            return t
    return None


def prepare(context, op):
    """Read everything a solve needs, once.  The solver settings come from
    the operator's properties, or from the Grasp panel when the operator's
    ``use_panel_settings`` is on (the panel button and the shortcut)."""
    from ...contact_edit.pairing import gather
    from ...solvers import grasp
    src = settings(context) if op.use_panel_settings else op
    opt = {k: getattr(src, k) for k in SOLVER_FIELDS}
    arm, hand_obj = resolve(context, op.armature, op.hand)
    rig = rig_of(arm, hand_obj, op.root, getattr(op, "control_bones", ""))
    _refresh(op, hand_obj)
    obj, pairs = patches.contact_pairs(hand_obj, paired_target(context, getattr(op, "object", ""), hand_obj))
    hf, hb, q, m, w = gather(pairs, bridge.surface_mesh(obj))
    current = bridge.get_pose(arm, rig)
    prior, which = choose_prior(arm, rig, opt["prior"], current)
    locked = locked_mask(rig, op.locked_bones, op.only_bones)
    request = build_request(rig, (hf, hb, q, m, w), current, prior, locked, opt)
    return PreparedSolve(arm, rig, request, current, which, obj, opt)


def choose_prior(arm, rig, kind, current):
    """theta_P for the Grasp panel's prior ``kind`` (AUTO / REST / CURRENT)
    -> (theta, label): AUTO is the rest pose on the first solve, then the last
    solution or the artist's edit of it."""
    from ...solvers import grasp
    if kind == "REST":
        return rig.rest_theta.copy(), "rest"
    if kind == "CURRENT":
        return current.copy(), "current pose"
    last = arm.get(LAST)
    return grasp.choose_prior(rig.rest_theta, current, None if last is None else np.array(last, float))


def locked_mask(rig, locked_bones="", only_bones=""):
    """The locked DOFs (bool (D,) or None) from the operator's Locked Bones and
    Only Bones fields (comma-separated bone names)."""
    locked = _dof_set(rig, locked_bones)
    if only_bones:
        keep = _dof_set(rig, only_bones)
        mask = np.ones(rig.n_dofs, bool)
        mask[keep] = False
        if locked is not None:
            mask[locked] = True
        locked = mask
    return locked


def build_request(rig, contacts, theta0, prior, locked, opt):
    """The solver request of Eq. 5.1: ``contacts`` = (hand faces, hand bary,
    target points, target normals, per-pair weights w_i) as
    ``contact_edit.pairing.gather`` returns them; weights lambda_d w_i,
    lambda_n w_i and the default per-DOF prior weights (lambda_p); ``opt``
    the solver fields (method, max_iter, weights, length_unit)."""
    from ...solvers import grasp
    hf, hb, q, m, w = contacts
    return grasp.SolveRequest(
        rig=rig, hand_faces=hf, hand_bary=hb, target_xyz=q, target_normals=m, theta0=theta0, prior=prior,
        locked=locked, method=opt["method"], max_iter=opt["max_iter"], length_unit=opt["length_unit"],
        weights={"distance": opt["weight_distance"] * w, "normal": opt["weight_normal"] * w,
                 "prior": grasp.default_prior_weights(rig, opt["weight_prior"])})


def finish(context, prep, result, report_path=""):
    """Write the report (first: a path that cannot be written leaves the
    scene as it was), then the solved pose and keys; returns the report."""
    rep = report(prep, result)
    write_report(report_path, rep)
    bridge.set_pose(prep.arm, prep.rig, result.theta)
    prep.arm[LAST] = [float(v) for v in result.theta]
    prep.arm[REPORT] = json.dumps(rep)
    if prep.options["insert_keyframe"]:
        bridge.key_pose(prep.arm, prep.rig, context.scene.frame_current)
    context.view_layer.update()
    return rep


def summary(result, prior_kind):
    t, d = result.objective, result.contact_distance
    return (f"Solved in {result.iterations} evaluations, {result.time:.2f} s ({result.status}); "
            f"objective {t['total']:.4g} (distance {t['distance']:.4g}, normal {t['normal']:.4g}, "
            f"prior {t['prior']:.4g}); contact distance mean {d['mean']:.4g}, max {d['max']:.4g}; "
            f"prior: {prior_kind}")


def report(prep, result):
    """The solve's JSON report: the solver summary, prior, grasp quality and
    penetration of the posed skin into the object."""
    from ...solvers import quality
    rep = result.summary()
    rep["prior"] = prep.prior_kind
    if is_measured(prep.rig):
        model = prep.rig.model
        rep["forward_model"] = {"kind": "measured through the depsgraph", "controls": prep.rig.names,
                                "dofs": prep.rig.n_dofs, "deform_units": len(model.units),
                                "updates": model.updates, "ms_per_update": 1000.0 * model.cost(),
                                "updates_per_gradient": 1 + len(getattr(model, "_colors", []) or [])}
    else:
        rep["forward_model"] = {"kind": "numpy kinematics", "dofs": prep.rig.n_dofs}
    rep["armature"] = prep.arm.name
    rep["object"] = prep.target.name
    rep["pairs"] = int(len(prep.request.target_xyz))
    rep["ferrari_canny"] = quality.grasp_quality(prep.request.target_xyz, prep.request.target_normals)
    try:
        V, _ = prep.rig.pose(result.theta)
        rep["penetration"] = quality.penetration(V, prep.rig.faces, bridge.surface_mesh(prep.target))
    except ContactEditError as e:
        rep["penetration"] = str(e)
    return rep


def write_report(path, rep):
    """Write a JSON report to ``path`` ('' = nowhere; '//' = next to the
    .blend file); a path that cannot be written is a ContactEditError."""
    if not path:
        return
    import os
    full = bpy.path.abspath(path)
    try:
        os.makedirs(os.path.dirname(os.path.abspath(full)), exist_ok=True)
        with open(full + ".tmp", "w") as f:
            json.dump(rep, f, indent=1, default=jsonable.default)
        os.replace(full + ".tmp", full)
    except OSError as e:
        raise ContactEditError(f"Cannot write the report to {full}: {e.strerror or e}") from None

