# SPDX-License-Identifier: GPL-3.0-or-later
"""Live preview: ``contact_edit.sim_live`` steps the MuJoCo scene on a
window timer in real time and writes the hand's pose and the object's
transform every tick.  It starts as the hold test does: the fingers
opened clear of the object, closed onto it (object held) over the Close
time, then the object released under gravity; Esc or right-click stops and restores the pose bones,
the armature object and the object exactly (their raw channels).

In batch (EXEC, or no window) it simulates ``duration`` seconds in ticks of
1/30 s of simulated time, writing the state each tick as the window would,
and leaves the final state in the scene: a batch run has nobody to press
Esc, so nothing is restored (undo restores it interactively).  Its report
gives the simulated time, steps, wall time and the mean frame time (step +
write + depsgraph update per tick)."""
import time

import bpy
from bpy.props import FloatProperty

from ...contact_edit.errors import ContactEditError
from ..grasp.solve import write_report
from ..reporting import check_properties, reports_errors
from . import scene as sc
from .ops import common_props, read
from .rollout import Stepper, grasp_start
from .settings import hold_settings, settings

TICK_S = 1.0 / 30.0

# the running live session, read by the panel and by the real-window test
STATUS = {"running": False, "sim_time": 0.0, "ticks": 0, "steps": 0}


class LiveSession:
    """A live run: the scene read once, the transforms before it
    (:meth:`restore`), a real-time :class:`~.rollout.Stepper` that starts
    as the hold test does (the hand opened clear of the object, closed
    onto it over the panel's Close time with the object held, then
    released under gravity)."""

    def __init__(self, context, op):
        self.read, self.build_s = read(context, op)
        self.snap = sc.take_transforms(self.read)
        r = self.read
        pin = grasp_start(r.sim, r.theta, r.target, hold_settings(settings(context)))
        self.stepper = Stepper(r.sim, pin=pin)
        self.prev = {}
        self.frame_s = 0.0

    def tick(self, context, until=None):
        """Step (to ``until`` s, default real time), write the state, update
        the depsgraph; returns the steps taken."""
        t = time.perf_counter()
        n = self.stepper.advance(until)
        theta, base, poses = self.read.data_state()
        self.read.write(theta, base, poses, self.prev)
        context.view_layer.update()
        self.frame_s += time.perf_counter() - t
        STATUS.update(sim_time=self.stepper.sim_time, ticks=self.stepper.ticks, steps=self.stepper.steps)
        return n

    def restore(self, context):
        sc.restore(self.read, self.snap)
        context.view_layer.update()

    def report(self):
        st = self.stepper
        return {"armature": self.read.arm.name, "object": self.read.target, "sim_time_s": st.sim_time,
                "steps": st.steps, "ticks": st.ticks, "step_wall_s": st.wall,
                "realtime_factor": st.sim_time / st.wall if st.wall > 0 else None,
                "frame_ms": 1000.0 * self.frame_s / max(st.ticks, 1), "build_s": self.build_s}


class CONTACTEDIT_OT_sim_live(bpy.types.Operator):
    """Simulate the grasp live in the viewport in real time (Esc / right-click: stop and restore)"""
    bl_idname = "contact_edit.sim_live"
    bl_label = "Live"
    bl_options = {"REGISTER", "UNDO"}
    __annotations__ = {
        **common_props(),
        "duration": FloatProperty(name="Duration", default=0.0, min=0.0, max=600.0, unit="TIME_ABSOLUTE",
                                  description="Batch runs: simulated seconds (0: the panel's Duration)"),
    }

    _timer = None
    _session = None

    @reports_errors
    def execute(self, context):
        duration = self.duration or settings(context).duration
        sess = LiveSession(context, self)
        n = max(1, int(round(duration / TICK_S)))
        try:
            for k in range(1, n + 1):
                sess.tick(context, until=min(k * TICK_S, duration))
        except ContactEditError:
            sess.restore(context)
            raise
        rep = sess.report()
        write_report(self.report_path, rep)
        self.report({"INFO"}, f"Simulated {rep['sim_time_s']:.2f} s in {rep['step_wall_s']:.2f} s "
                              f"({rep['frame_ms']:.1f} ms per frame)")
        return {"FINISHED"}

    def invoke(self, context, event):
        if bpy.app.background or context.window_manager is None or context.window is None:
            return self.execute(context)
        try:
            check_properties(self)
            self._session = LiveSession(context, self)
        except ContactEditError as e:
            self.report({"WARNING"}, str(e))
            return {"CANCELLED"}
        self._session.stepper.start()
        wm = context.window_manager
        self._timer = wm.event_timer_add(TICK_S, window=context.window)
        wm.modal_handler_add(self)
        STATUS.update(running=True, sim_time=0.0, ticks=0, steps=0)
        context.workspace.status_text_set("MuJoCo live preview…  Esc / right-click: stop and restore")
        return {"RUNNING_MODAL"}

    def _end(self, context, message, kind="INFO"):
        context.window_manager.event_timer_remove(self._timer)
        context.workspace.status_text_set(None)
        if context.area:
            context.area.header_text_set(None)
        self._session.restore(context)
        STATUS["running"] = False
        rep = self._session.report()
        try:
            write_report(self.report_path, rep)
        except ContactEditError as e:
            message, kind = str(e), "WARNING"
        self.report({kind}, message)
        return {"CANCELLED"}

    def modal(self, context, event):
        if event.type in {"ESC", "RIGHTMOUSE"} and event.value == "PRESS":
            st = self._session.stepper
            return self._end(context, f"Live preview stopped after {st.sim_time:.2f} s; pose restored")
        if event.type != "TIMER":
            return {"PASS_THROUGH"}
        try:
            self._session.tick(context)
        except ContactEditError as e:
            return self._end(context, str(e), "WARNING")
        if context.area:
            st = self._session.stepper
            context.area.header_text_set(f"MuJoCo live: {st.sim_time:.2f} s simulated   "
                                         "(Esc: stop and restore)")
            context.area.tag_redraw()
        return {"RUNNING_MODAL"}


_classes = (CONTACTEDIT_OT_sim_live,)
register, unregister = bpy.utils.register_classes_factory(_classes)
