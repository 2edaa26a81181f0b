# SPDX-License-Identifier: GPL-3.0-or-later
"""Grasp operators: solve_grasp (modal with live progress, or EXEC for batch
jobs), contacts_from_pose, reset_prior, make_wrapper.  Thin: the work is in
``solvers`` and ``operators.grasp.solve``; failures are ContactEditError
reports and leave the scene as it was.  Pipeline operators write their JSON
report to ``report_path`` when it is set."""
import bpy
from bpy.props import BoolProperty, FloatProperty, IntProperty, StringProperty

from ...contact_edit.errors import ContactEditError
from ...solvers.defaults import CONTACTS
from .. import bridge
from ..reporting import check_properties, reports_errors, roll_back, snapshot
from ..store import patches
from . import solve as gs
from .settings import contact_props, settings, solver_props

REPORT_PATH = StringProperty(name="Report Path", subtype="FILE_PATH", default="",
                             description="Write the JSON report here ('//' = next to the .blend file)")


class MeasuredSession:
    """The modal solve of a rig Blender evaluates (constraints, drivers,
    B-Bones): LM one iteration per timer tick in the main thread, inside the
    rig's measuring session; the same poll/cancel/wait/result interface as
    ``solvers.session.SolveSession``."""

    def __init__(self, prep):
        from ...solvers.live import LMStepper
        self._measure = gs.measuring(prep.rig, mute=False)      # the artist watches the skin
        self._measure.__enter__()
        try:
            self._lm = LMStepper(prep.request.objective(), max_iter=prep.request.max_iter)
        except Exception:
            self._close()
            raise
        self.state, self.latest, self.result, self.error = "running", None, None, None

    def _close(self):
        if self._measure is not None:
            self._measure.__exit__(None, None, None)
            self._measure = None

    def tick(self):
        if self.state != "running":
            return
        try:
            status = self._lm.iterate()
        except ContactEditError as e:
            self.error, self.state = e, "failed"
            self._close()
            return
        self.latest = (self._lm.theta, self._lm.f, self._lm.iterations)
        if status != "running":
            self.result = self._lm.result()
            self.state = "done"
            self._close()

    def poll(self):
        return self.state, self.latest

    def cancel(self):
        self.state = "cancelled"
        self._close()

    def wait(self, timeout=None):
        return self.state


class CONTACTEDIT_OT_solve_grasp(bpy.types.Operator):
    """Pose the rig so its contact patches meet their paired object patches (Eq. 5.1)"""
    bl_idname = "contact_edit.solve_grasp"
    bl_label = "Solve Grasp"
    bl_options = {"REGISTER", "UNDO"}
    __annotations__ = {
        "armature": StringProperty(name="Armature", description="Rig armature (empty: panel setting)"),
        "hand": StringProperty(name="Skin", description="Skinned mesh with the contact pairs (empty: panel setting)"),
        "object": StringProperty(name="Object", description="The paired object to solve against when the skin is "
                                                             "paired with several (empty: the only one, or the "
                                                             "panel's Object)"),
        **solver_props(),
        "root": StringProperty(name="Root", description="Bone that carries the root location ('' = first "
                                                         "root bone), or 'object' to move the armature object"),
        "locked_bones": StringProperty(name="Locked Bones",
                                       description="Comma-separated bones kept as they are (staged solves)"),
        "only_bones": StringProperty(name="Only Bones",
                                     description="Comma-separated bones to solve; every other bone is locked"),
        "control_bones": StringProperty(name="Control Bones",
                                        description="Comma-separated control bones to solve for a rig driven by "
                                                    "constraints or drivers (empty: Rigify's finger FK controls)"),
        "use_panel_settings": BoolProperty(name="Use Panel Settings", default=False, options={"SKIP_SAVE"},
                                           description="Take solver, weights and prior from the Grasp panel"),
        "report_path": REPORT_PATH,
    }

    _session = None
    _timer = None

    @reports_errors
    def execute(self, context):
        prep = gs.prepare(context, self)
        with gs.measuring(prep.rig):
            result = prep.request.solve()
        gs.finish(context, prep, result, self.report_path)
        self.report({"INFO"}, gs.summary(result, prep.prior_kind))
        return {"FINISHED"}

    def invoke(self, context, event):
        if bpy.app.background or context.window_manager is None:
            return self.execute(context)
        return self.start_modal(context)

    def start_modal(self, context):
        """Read the solve and start it on a worker thread, polled by
        :meth:`modal` from a timer.  The stored patches are snapshot first:
        preparing may re-project stale ones, which Esc or a failure undoes
        (:meth:`_abandon`)."""
        from ...solvers.session import SolveSession
        self._snap = snapshot()
        try:
            check_properties(self)
            self._prep = gs.prepare(context, self)
        except Exception as e:
            roll_back(self._snap)
            if not isinstance(e, ContactEditError):
                raise
            self.report({"WARNING"}, str(e))
            return {"CANCELLED"}
        self._prepared = snapshot()        # what the re-projection wrote (kept if edited meanwhile)
        if gs.is_measured(self._prep.rig):
            # Blender evaluates this rig: no worker thread; one LM iteration per timer tick
            self._session = MeasuredSession(self._prep)
        else:
            self._session = SolveSession(self._prep.request.solve).start()
        wm = context.window_manager
        self._timer = wm.event_timer_add(0.1, window=context.window)
        wm.modal_handler_add(self)
        wm.progress_begin(0, max(1, self._prep.request.max_iter))
        context.workspace.status_text_set("Solving grasp…  Esc: cancel and restore the pose")
        return {"RUNNING_MODAL"}

    def _abandon(self, context, message):
        """Esc or a failure: the pose before the solve and the stored patches
        as they were before :meth:`start_modal` (a re-projection of stale
        patches is undone, unless the artist edited those objects while the
        solve ran); a WARNING report and CANCELLED."""
        prep = self._prep
        bridge.set_pose(prep.arm, prep.rig, prep.original)
        roll_back(self._snap, unchanged_since=self._prepared)
        context.view_layer.update()
        self.report({"WARNING"}, message)
        return {"CANCELLED"}

    def _cleanup(self, context):
        wm = context.window_manager
        wm.event_timer_remove(self._timer)
        wm.progress_end()
        context.workspace.status_text_set(None)
        if context.area:
            context.area.header_text_set(None)

    def modal(self, context, event):
        prep = self._prep
        if event.type in {"ESC", "RIGHTMOUSE"} and event.value == "PRESS":
            self._session.cancel()
            self._session.wait(5.0)
            self._cleanup(context)
            return self._abandon(context, "Solve cancelled; pose restored")
        if event.type != "TIMER":
            return {"PASS_THROUGH"}
        if isinstance(self._session, MeasuredSession):
            self._session.tick()
        state, latest = self._session.poll()
        if state == "running":
            if latest is not None:
                bridge.set_pose(prep.arm, prep.rig, latest[0])
                context.view_layer.update()
                context.window_manager.progress_update(min(latest[2], prep.request.max_iter))
                if context.area:
                    context.area.header_text_set(f"Solving grasp: evaluation {latest[2]}, objective "
                                                 f"{latest[1]:.5g}   (Esc: cancel)")
                    context.area.tag_redraw()
            return {"RUNNING_MODAL"}
        self._cleanup(context)
        if state == "failed":
            return self._abandon(context, str(self._session.error))
        try:
            gs.finish(context, prep, self._session.result, self.report_path)
        except ContactEditError as e:
            return self._abandon(context, str(e))
        self.report({"INFO"}, gs.summary(self._session.result, prep.prior_kind))
        return {"FINISHED"}


class CONTACTEDIT_OT_contacts_from_pose(bpy.types.Operator):
    """Pair the hand regions near the object (after a rough pose) into patches per bone"""
    bl_idname = "contact_edit.contacts_from_pose"
    bl_label = "Contacts from Pose"
    bl_options = {"REGISTER", "UNDO"}
    __annotations__ = {
        "armature": StringProperty(name="Armature"),
        "hand": StringProperty(name="Skin"),
        "target": StringProperty(name="Object", description="Object to pair with (empty: panel setting)"),
        **contact_props(),
        "min_points": IntProperty(name="Min Points", default=CONTACTS.min_points, min=2, max=100000),
        "use_panel_settings": BoolProperty(name="Use Panel Settings", default=False, options={"SKIP_SAVE"},
                                           description="Take distance and cutoff from the Grasp panel"),
        "report_path": REPORT_PATH,
    }

    @reports_errors
    def execute(self, context):
        from ...solvers.contacts import contacts_from_pose
        arm, hand_obj = gs.resolve(context, self.armature, self.hand)
        s = settings(context)
        tgt = bpy.data.objects.get(self.target) if self.target else s.target
        if tgt is None or tgt.type != "MESH":
            raise ContactEditError("Choose the object to pair with (a mesh)")
        src = s if self.use_panel_settings else self
        rig = gs.rig_of(arm, hand_obj)
        pairs = contacts_from_pose(rig, bridge.get_pose(arm, rig), bridge.surface_mesh(hand_obj),
                                   bridge.surface_mesh(tgt), src.distance, src.cutoff, self.min_points)
        n = sum(len(p.pairing[0]) for p in pairs)
        gs.write_report(self.report_path, {                 # before anything is stored
            "armature": arm.name, "hand": hand_obj.name, "object": tgt.name, "distance": src.distance,
            "cutoff": src.cutoff, "patches": [{"name": p.name, "pairs": int(len(p.pairing[0]))} for p in pairs],
            "pairs": int(n)})
        patches.store_pairs(hand_obj, tgt, pairs, replace=True)
        self.report({"INFO"}, f"{len(pairs)} paired patches ({n} points): " + ", ".join(p.name for p in pairs))
        return {"FINISHED"}


class CONTACTEDIT_OT_reset_prior(bpy.types.Operator):
    """Forget the last solution: the next solve uses the rest pose as its prior"""
    bl_idname = "contact_edit.reset_prior"
    bl_label = "Reset Prior"
    bl_options = {"REGISTER", "UNDO"}

    armature: StringProperty(name="Armature")

    @reports_errors
    def execute(self, context):
        arm, _ = gs.resolve(context, self.armature, "")
        if gs.LAST in arm:
            del arm[gs.LAST]
        self.report({"INFO"}, f"{arm.name}: the next solve starts from the rest-pose prior")
        return {"FINISHED"}


class CONTACTEDIT_OT_make_wrapper(bpy.types.Operator):
    """Wrap a rigid multi-part hand (meshes parented to bones) in one manifold mesh that carries the patches"""
    bl_idname = "contact_edit.make_wrapper"
    bl_label = "Make Wrapper"
    bl_options = {"REGISTER", "UNDO"}

    armature: StringProperty(name="Armature", description="Armature with bone-parented parts (empty: panel/active)")
    voxel_size: FloatProperty(name="Voxel Size", default=0.002, min=1e-5, max=1.0, subtype="DISTANCE",
                              description="Remesh resolution: smaller follows the parts closer")
    smooth: IntProperty(name="Smoothing", default=2, min=0, max=20)

    @reports_errors
    def execute(self, context):
        s = settings(context)
        arm = bpy.data.objects.get(self.armature) if self.armature else (s.rig or context.active_object)
        if arm is None or arm.type != "ARMATURE":
            raise ContactEditError("Choose the armature of the rigid hand")
        ob = bridge.make_wrapper(bpy, arm, self.voxel_size, smooth=self.smooth)
        s.rig, s.hand = arm, ob
        self.report({"INFO"}, f"{ob.name}: {len(ob.data.polygons)} faces around "
                              f"{len(bridge.rigid_parts(arm))} parts")
        return {"FINISHED"}


_classes = (CONTACTEDIT_OT_solve_grasp, CONTACTEDIT_OT_contacts_from_pose, CONTACTEDIT_OT_reset_prior,
            CONTACTEDIT_OT_make_wrapper)
register, unregister = bpy.utils.register_classes_factory(_classes)
