# SPDX-License-Identifier: GPL-3.0-or-later
"""Grasp operators: solve_grasp (modal with live progress, or EXEC for batch
jobs), contacts_from_pose, reset_prior; and the scene's grasp settings.

Thin operators: the work is in ``solvers.grasp``, ``solvers.contacts`` and
``operators.bridge``; failures are ContactEditError reports and leave the
scene as it was.
"""
import json

import bpy
import numpy as np
from bpy.props import BoolProperty, EnumProperty, FloatProperty, IntProperty, PointerProperty, StringProperty

from ..contact_edit.errors import ContactEditError
from . import bridge, patches
from .reporting import reports_errors

LAST = "contact_edit_last_solution"
METHOD_ITEMS = [
    ("LD_SLSQP", "SLSQP", "NLopt SLSQP with the analytic gradient (default, fastest)"),
    ("LM", "Levenberg-Marquardt", "Least squares on the residuals (mujoco.minimize), analytic Jacobian"),
    ("LD_LBFGS", "L-BFGS", "NLopt L-BFGS with the analytic gradient"),
    ("LD_MMA", "MMA", "NLopt MMA with the analytic gradient"),
    ("LN_BOBYQA", "BOBYQA", "NLopt BOBYQA, derivative-free (slow)"),
]
PRIOR_ITEMS = [
    ("AUTO", "Auto", "Rest pose on the first solve, then the last solution or your edited pose"),
    ("REST", "Rest Pose", "Always the rest pose"),
    ("CURRENT", "Current Pose", "The pose the rig has now"),
]


def _is_armature(self, obj):
    return obj.type == "ARMATURE"


def _is_mesh(self, obj):
    return obj.type == "MESH"


class ContactEditGraspSettings(bpy.types.PropertyGroup):
    rig: PointerProperty(name="Rig", type=bpy.types.Object, poll=_is_armature,
                         description="Armature of the hand (or body) to pose")
    hand: PointerProperty(name="Skin", type=bpy.types.Object, poll=_is_mesh,
                          description="Skinned mesh of the rig that carries the contact patches")
    target: PointerProperty(name="Object", type=bpy.types.Object, poll=_is_mesh,
                            description="Object for Contacts from Pose")
    method: EnumProperty(name="Solver", items=METHOD_ITEMS, default="LD_SLSQP")
    max_iter: IntProperty(name="Max Iterations", default=500, min=1, max=100000,
                          description="Objective evaluations (NLopt) or iterations (LM)")
    weight_distance: FloatProperty(name="Distance", default=1.0, min=0.0,
                                   description="lambda_d: weight of squared contact distances (per cm^2)")
    weight_normal: FloatProperty(name="Normal", default=1.0, min=0.0,
                                 description="lambda_n: weight of normal anti-alignment")
    weight_prior: FloatProperty(name="Prior", default=10.0, min=0.0,
                                description="lambda_p: weight of the pose prior (per rad^2)")
    length_unit: FloatProperty(name="Length Unit", default=0.01, min=1e-6, precision=4,
                               description="Scene units per distance unit of the objective "
                                           "(0.01 = centimetres in a metre scene, as Table 5.1)")
    prior: EnumProperty(name="Prior", items=PRIOR_ITEMS, default="AUTO")
    insert_keyframe: BoolProperty(name="Insert Keyframe", default=False,
                                  description="Key the solved pose at the current frame")
    distance: FloatProperty(name="Distance", default=0.005, min=0.0, subtype="DISTANCE",
                            description="Contacts from Pose: hand regions this close to the object")
    cutoff: FloatProperty(name="Cutoff", default=0.01, min=0.0, subtype="DISTANCE",
                          description="Contacts from Pose: drop pairs farther than this")


def _settings(context):
    return context.scene.contact_edit_grasp


def _resolve(context, arm_name, hand_name):
    """(armature, skin) from explicit names, the scene settings, or the
    selection (an armature and its skinned child)."""
    s = _settings(context)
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


def _dof_set(rig, bones_csv):
    names = [b.strip() for b in bones_csv.split(",") if b.strip()]
    return rig.dof_index(names) if names else None


def rig_of(arm, hand_obj, root=""):
    """The numpy rig: skinned mesh, or a rigid-parts wrapper (make_wrapper).
    ``root``: '' = first root bone, 'object' = the armature object, or a bone."""
    if hand_obj.get("contact_edit_wrapper"):
        return bridge.rig_from_rigid_parts(arm, hand_obj)
    return bridge.rig_from_blender(arm, hand_obj, root=root or None)


def prepare_solve(context, op):
    """Everything a solve needs, read from Blender once: (arm, rig, kwargs,
    original theta, prior kind)."""
    from ..contact_edit.pairing import gather
    from ..solvers import grasp
    if op.use_panel_settings:
        s = _settings(context)
        for k in ("method", "max_iter", "weight_distance", "weight_normal", "weight_prior",
                  "length_unit", "prior", "insert_keyframe"):
            setattr(op, k, getattr(s, k))
    arm, hand_obj = _resolve(context, op.armature, op.hand)
    rig = rig_of(arm, hand_obj, op.root)
    obj, pairs = patches.contact_pairs(hand_obj)      # the paired patches on the skin
    hf, hb, q, m, w = gather(pairs, bridge.surface_mesh(obj))
    current = bridge.get_pose(arm, rig)
    last = arm.get(LAST)
    if op.prior == "REST":
        prior, which = rig.rest_theta.copy(), "rest"
    elif op.prior == "CURRENT":
        prior, which = current.copy(), "current pose"
    else:
        prior, which = grasp.choose_prior(rig.rest_theta, current,
                                          None if last is None else np.array(last, float))
    locked = _dof_set(rig, op.locked_bones)
    if op.only_bones:
        keep = _dof_set(rig, op.only_bones)
        mask = np.ones(rig.n_dofs, bool)
        mask[keep] = False
        if locked is not None:
            mask[locked] = True
        locked = mask
    wp = grasp.default_prior_weights(rig, op.weight_prior)
    kwargs = dict(rig=rig, hand_faces=hf, hand_bary=hb, target_xyz=q, target_normals=m,
                  theta0=current, prior=prior, locked=locked, method=op.method,
                  max_iter=op.max_iter, length_unit=op.length_unit,
                  weights={"distance": op.weight_distance * w, "normal": op.weight_normal * w,
                           "prior": wp})
    return arm, rig, kwargs, current, which, obj


def finish_solve(context, op, arm, rig, result, which, obj, kw):
    bridge.set_pose(arm, rig, result.theta)
    arm[LAST] = [float(v) for v in result.theta]
    if op.insert_keyframe:
        key_pose(arm, rig, context.scene.frame_current)
    context.view_layer.update()
    t = result.objective
    d = result.contact_distance
    op.report({"INFO"}, f"Solved in {result.iterations} evaluations, {result.time:.2f} s ({result.status}); "
                        f"objective {t['total']:.4g} (distance {t['distance']:.4g}, normal {t['normal']:.4g}, "
                        f"prior {t['prior']:.4g}); contact distance mean {d['mean']:.4g}, max {d['max']:.4g}; "
                        f"prior: {which}")
    rep = _report(rig, result, obj, kw["target_xyz"], kw["target_normals"])
    rep["prior"] = which
    arm["contact_edit_report"] = json.dumps(rep)


def _report(rig, result, obj, q, m):
    from ..solvers import quality
    rep = result.summary()
    rep["ferrari_canny"] = quality.grasp_quality(q, m)
    try:
        mesh = bridge.surface_mesh(obj)
        V, _ = rig.pose(result.theta)
        rep["penetration"] = quality.penetration(V, rig.faces, mesh)
    except ContactEditError as e:
        rep["penetration"] = str(e)
    return rep


def key_pose(arm, rig, frame):
    bones = {rig.names[d.bone] for d in rig.dofs}
    for name in bones:
        pb = bridge._owner(arm, name)
        path = {"QUATERNION": "rotation_quaternion", "AXIS_ANGLE": "rotation_axis_angle"}.get(
            pb.rotation_mode, "rotation_euler")
        pb.keyframe_insert(path, frame=frame)
        if any(rig.dofs[k].kind == "loc" for k in rig.dof_index([name])):
            pb.keyframe_insert("location", frame=frame)


class CONTACTEDIT_OT_solve_grasp(bpy.types.Operator):
    """Pose the rig so its contact patches meet their paired object patches (Eq. 5.1)"""
    bl_idname = "contact_edit.solve_grasp"
    bl_label = "Solve Grasp"
    bl_options = {"REGISTER", "UNDO"}

    armature: StringProperty(name="Armature", description="Rig armature (empty: panel setting)")
    hand: StringProperty(name="Skin", description="Skinned mesh with the contact pairs (empty: panel setting)")
    method: EnumProperty(name="Solver", items=METHOD_ITEMS, default="LD_SLSQP")
    max_iter: IntProperty(name="Max Iterations", default=500, min=1)
    weight_distance: FloatProperty(name="Distance Weight", default=1.0, min=0.0)
    weight_normal: FloatProperty(name="Normal Weight", default=1.0, min=0.0)
    weight_prior: FloatProperty(name="Prior Weight", default=10.0, min=0.0)
    length_unit: FloatProperty(name="Length Unit", default=0.01, min=1e-6)
    prior: EnumProperty(name="Prior", items=PRIOR_ITEMS, default="AUTO")
    root: StringProperty(name="Root", description="Bone that carries the root location ('' = first "
                                                  "root bone), or 'object' to move the armature object")
    locked_bones: StringProperty(name="Locked Bones",
                                 description="Comma-separated bones kept as they are (staged solves)")
    only_bones: StringProperty(name="Only Bones",
                               description="Comma-separated bones to solve; every other bone is locked")
    insert_keyframe: BoolProperty(name="Insert Keyframe", default=False)
    use_panel_settings: BoolProperty(name="Use Panel Settings", default=False, options={"SKIP_SAVE"},
                                     description="Take solver, weights and prior from the panel")


    _session = None
    _timer = None

    @reports_errors
    def execute(self, context):
        from ..solvers import grasp
        arm, rig, kw, _, which, obj = prepare_solve(context, self)
        finish_solve(context, self, arm, rig, grasp.solve(**kw), which, obj, kw)
        return {"FINISHED"}

    def invoke(self, context, event):
        if bpy.app.background or context.window_manager is None:
            return self.execute(context)
        from ..solvers import grasp
        from ..solvers.session import SolveSession
        try:
            self._prep = prepare_solve(context, self)
        except ContactEditError as e:
            self.report({"ERROR"}, str(e))
            return {"CANCELLED"}
        self._session = SolveSession(grasp.solve, **self._prep[2]).start()
        wm = context.window_manager
        self._timer = wm.event_timer_add(0.1, window=context.window)
        wm.modal_handler_add(self)
        context.workspace.status_text_set("Solving grasp…  Esc: cancel and restore the pose")
        return {"RUNNING_MODAL"}

    def _cleanup(self, context):
        context.window_manager.event_timer_remove(self._timer)
        context.workspace.status_text_set(None)
        if context.area:
            context.area.header_text_set(None)

    def modal(self, context, event):
        arm, rig, _, original, which, obj = self._prep
        if event.type in {"ESC", "RIGHTMOUSE"} and event.value == "PRESS":
            self._session.cancel()
            self._session.wait(5.0)
            bridge.set_pose(arm, rig, original)
            context.view_layer.update()
            self._cleanup(context)
            self.report({"WARNING"}, "Solve cancelled; pose restored")
            return {"CANCELLED"}
        if event.type != "TIMER":
            return {"PASS_THROUGH"}
        state, latest = self._session.poll()
        if latest is not None and state == "running":
            bridge.set_pose(arm, rig, latest[0])
            context.view_layer.update()
            if context.area:
                context.area.header_text_set(f"Solving grasp: evaluation {latest[2]}, objective {latest[1]:.5g}"
                                             "   (Esc: cancel)")
                context.area.tag_redraw()
            return {"RUNNING_MODAL"}
        if state == "running":
            return {"RUNNING_MODAL"}
        self._cleanup(context)
        if state == "failed":
            bridge.set_pose(arm, rig, original)
            self.report({"ERROR"}, str(self._session.error))
            return {"CANCELLED"}
        finish_solve(context, self, arm, rig, self._session.result, which, obj, self._prep[2])
        return {"FINISHED"}


class CONTACTEDIT_OT_contacts_from_pose(bpy.types.Operator):
    """Pair the hand regions near the object (after a rough pose) into patches per bone"""
    bl_idname = "contact_edit.contacts_from_pose"
    bl_label = "Contacts from Pose"
    bl_options = {"REGISTER", "UNDO"}

    armature: StringProperty(name="Armature")
    hand: StringProperty(name="Skin")
    target: StringProperty(name="Object", description="Object to pair with (empty: panel setting)")
    distance: FloatProperty(name="Distance", default=0.005, min=0.0, subtype="DISTANCE")
    cutoff: FloatProperty(name="Cutoff", default=0.01, min=0.0, subtype="DISTANCE")
    min_points: IntProperty(name="Min Points", default=12, min=2)

    @reports_errors
    def execute(self, context):
        from ..solvers.contacts import contacts_from_pose
        arm, hand_obj = _resolve(context, self.armature, self.hand)
        tgt = bpy.data.objects.get(self.target) if self.target else _settings(context).target
        if tgt is None or tgt.type != "MESH":
            raise ContactEditError("Choose the object to pair with (a mesh)")
        rig = rig_of(arm, hand_obj)
        pairs = contacts_from_pose(rig, bridge.get_pose(arm, rig), bridge.surface_mesh(hand_obj),
                                   bridge.surface_mesh(tgt), self.distance, self.cutoff, self.min_points)
        patches.store_pairs(hand_obj, tgt, pairs, replace=True)
        n = sum(len(p.pairing[0]) for p in pairs)
        self.report({"INFO"}, f"{len(pairs)} paired patches ({n} points): "
                              + ", ".join(p.name for p in pairs))
        return {"FINISHED"}


class CONTACTEDIT_OT_reset_prior(bpy.types.Operator):
    """Forget the last solution: the next solve uses the rest pose as its prior"""
    bl_idname = "contact_edit.reset_prior"
    bl_label = "Reset Prior"
    bl_options = {"REGISTER", "UNDO"}

    armature: StringProperty(name="Armature")

    @reports_errors
    def execute(self, context):
        arm, _ = _resolve(context, self.armature, "")
        if LAST in arm:
            del arm[LAST]
        self.report({"INFO"}, f"{arm.name}: the next solve starts from the rest-pose prior")
        return {"FINISHED"}


class CONTACTEDIT_OT_make_wrapper(bpy.types.Operator):
    """Wrap a rigid multi-part hand (meshes parented to bones) in one manifold mesh that carries the patches"""
    bl_idname = "contact_edit.make_wrapper"
    bl_label = "Make Wrapper"
    bl_options = {"REGISTER", "UNDO"}

    armature: StringProperty(name="Armature", description="Armature with bone-parented parts (empty: panel/active)")
    voxel_size: FloatProperty(name="Voxel Size", default=0.002, min=1e-5, subtype="DISTANCE",
                              description="Remesh resolution: smaller follows the parts closer")
    smooth: IntProperty(name="Smoothing", default=2, min=0, max=20)

    @reports_errors
    def execute(self, context):
        arm = bpy.data.objects.get(self.armature) if self.armature else (
            _settings(context).rig or context.active_object)
        if arm is None or arm.type != "ARMATURE":
            raise ContactEditError("Choose the armature of the rigid hand")
        ob = bridge.make_wrapper(bpy, arm, self.voxel_size, smooth=self.smooth)
        _settings(context).rig, _settings(context).hand = arm, ob
        self.report({"INFO"}, f"{ob.name}: {len(ob.data.polygons)} faces around "
                              f"{len(bridge.rigid_parts(arm))} parts")
        return {"FINISHED"}


class CONTACTEDIT_PT_grasp(bpy.types.Panel):
    bl_idname = "CONTACTEDIT_PT_grasp"
    bl_label = "Grasp"
    bl_space_type = "VIEW_3D"
    bl_region_type = "UI"
    bl_category = "ContactEdit"
    bl_parent_id = "CONTACTEDIT_PT_main"

    def draw(self, context):
        s = _settings(context)
        col = self.layout.column()
        col.use_property_split = True
        col.prop(s, "rig")
        col.prop(s, "hand")
        if patches.has_pairs(s.hand):
            n = sum(it.paired_object is not None for it in s.hand.contact_edit.patches)
            col.label(text=f"{n} paired patches", icon="LINKED")
        col.prop(s, "method")
        col.prop(s, "max_iter")
        sub = col.column(heading="Weights", align=True)
        sub.prop(s, "weight_distance")
        sub.prop(s, "weight_normal")
        sub.prop(s, "weight_prior")
        col.prop(s, "length_unit")
        col.prop(s, "prior")
        col.prop(s, "insert_keyframe")
        row = self.layout.row(align=True)
        op = row.operator(CONTACTEDIT_OT_solve_grasp.bl_idname, icon="PLAY")
        op.use_panel_settings = True
        row.operator(CONTACTEDIT_OT_reset_prior.bl_idname, text="", icon="LOOP_BACK")
        box = self.layout.box()
        box.label(text="Contacts from Pose")
        c = box.column()
        c.use_property_split = True
        c.prop(s, "target")
        c.prop(s, "distance")
        c.prop(s, "cutoff")
        op = box.operator(CONTACTEDIT_OT_contacts_from_pose.bl_idname, icon="SNAP_FACE")
        op.distance, op.cutoff = s.distance, s.cutoff
        self.layout.operator(CONTACTEDIT_OT_make_wrapper.bl_idname, icon="MOD_REMESH")


_classes = (ContactEditGraspSettings, CONTACTEDIT_OT_solve_grasp, CONTACTEDIT_OT_contacts_from_pose,
            CONTACTEDIT_OT_reset_prior, CONTACTEDIT_OT_make_wrapper, CONTACTEDIT_PT_grasp)
_register_classes, _unregister_classes = bpy.utils.register_classes_factory(_classes)
_keymaps = []


def register():
    _register_classes()
    bpy.types.Scene.contact_edit_grasp = PointerProperty(type=ContactEditGraspSettings)
    kc = bpy.context.window_manager.keyconfigs.addon if bpy.context.window_manager else None
    if kc:
        km = kc.keymaps.new(name="3D View", space_type="VIEW_3D")
        kmi = km.keymap_items.new(CONTACTEDIT_OT_solve_grasp.bl_idname, "G", "PRESS", ctrl=True, shift=True)
        kmi.properties.use_panel_settings = True
        _keymaps.append((km, kmi))


def unregister():
    for km, kmi in _keymaps:
        km.keymap_items.remove(kmi)
    _keymaps.clear()
    del bpy.types.Scene.contact_edit_grasp
    _unregister_classes()
