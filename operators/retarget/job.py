# SPDX-License-Identifier: GPL-3.0-or-later
"""Long pipeline operators as generators: one code path for batch and window.

An operator built on :class:`JobOperator` implements ``steps(context)``, a
generator that does the work and yields ``(label, done, total)`` now and
then.  ``execute`` (batch, ``blender --background``) runs it to the end;
``invoke`` in a window runs it on timer ticks (50-500 ms of work per tick: twice the window's
redraw time), with
Blender's progress bar, the step in the status bar, and Esc to cancel.  Work
that holds no Blender data (the solver passes) runs in a worker thread the
generator polls (:func:`in_thread`), so the window stays responsive.  A
cancelled or failed job puts back what the operator snapshots in
``restore(context)`` and what :class:`Snapshot` took before it started
(the frame, every object's action, new actions removed, armature poses and
rotation modes); the scene is left as it was.  :data:`PROGRESS` tells the
panel (and tests) what the running job is doing.
"""
import threading
import time
from dataclasses import dataclass, field

import bpy

from ...contact_edit.errors import ContactEditError
from ..reporting import check_properties

SLICE_S = 0.05          # work per timer tick at least (s)...
SLICE_MAX_S = 0.5       # ...and at most: twice what the window spent between ticks (redraws), so a
                        # slow redraw (software GL, a heavy scene) does not starve the job; Esc waits <= this
PROGRESS = {"running": False, "operator": "", "label": "", "done": 0, "total": 1, "fraction": 0.0,
            "ticks": 0, "result": "", "labels": []}
"""The window job's state: operator idname, step label, done/total of the
step (fraction 0..1), timer ticks so far, the step labels seen in order;
``result`` FINISHED / CANCELLED once it ended.  One job at a time per session (a second invoke is refused)."""
CHANNELS = ("location", "rotation_euler", "rotation_quaternion", "rotation_axis_angle", "scale")


class Cancelled(ContactEditError):
    pass


class StopFlag:
    """A threading.Event the solvers poll (``is_set``), also callable."""

    def __init__(self):
        self._e = threading.Event()

    def set(self):
        self._e.set()

    def is_set(self):
        return self._e.is_set()

    __call__ = is_set


def in_thread(fn, progress_box, label):
    """Run ``fn()`` in a worker thread; yield ``(label, done, total)`` from
    ``progress_box`` (a dict the work updates) until it ends; return its
    value (re-raise its exception)."""
    out = {}

    def run():
        try:
            out["value"] = fn()
        except BaseException as e:          # re-raised in the main thread
            out["error"] = e

    t = threading.Thread(target=run, daemon=True)
    t.start()
    while t.is_alive():
        t.join(0.02)
        yield label, progress_box.get("done", 0), progress_box.get("total", 1)
    if "error" in out:
        raise out["error"]
    return out.get("value")


def _transform(owner):
    """An object's or pose bone's raw transform channels and rotation mode."""
    return owner.rotation_mode, [tuple(getattr(owner, c)) for c in CHANNELS]


def _set_transform(owner, saved):
    mode, values = saved
    if owner.rotation_mode != mode:
        owner.rotation_mode = mode
    for c, v in zip(CHANNELS, values):
        if tuple(getattr(owner, c)) != v:
            setattr(owner, c, v)


@dataclass
class Snapshot:
    """What a job may change in the scene, taken before it starts: the
    current frame, the set of actions (with their fake-user flags), every
    object's assigned action (and slot, Blender 4.4+), the transforms and
    rotation modes of the armatures and of their pose bones."""
    frame: tuple = (1, 0.0)
    actions: set = field(default_factory=set)
    fake_users: dict = field(default_factory=dict)
    assigned: dict = field(default_factory=dict)
    poses: dict = field(default_factory=dict)

    @classmethod
    def take(cls, context):
        sc = context.scene
        snap = cls(frame=(sc.frame_current, sc.frame_subframe),
                   actions={a.as_pointer() for a in bpy.data.actions},
                   fake_users={a.as_pointer(): a.use_fake_user for a in bpy.data.actions})
        for ob in bpy.data.objects:
            ad = ob.animation_data
            if ad is not None:
                snap.assigned[ob.name_full] = (ad.action, getattr(ad, "action_slot", None))
            elif ob.type == "ARMATURE":
                snap.assigned[ob.name_full] = None
            if ob.type == "ARMATURE":
                snap.poses[ob.name_full] = (_transform(ob), {pb.name: _transform(pb) for pb in ob.pose.bones})
        return snap

    def restore(self, context):
        """Put the snapshot back: actions, poses, then the frame."""
        for name, was in self.assigned.items():
            ob = bpy.data.objects.get(name)
            if ob is None:
                continue
            if was is None:
                if ob.animation_data is not None and ob.animation_data.action is not None:
                    ob.animation_data.action = None
                continue
            ad = ob.animation_data or ob.animation_data_create()
            if ad.action != was[0]:
                ad.action = was[0]
            if was[1] is not None and getattr(ad, "action_slot", None) != was[1]:
                try:
                    ad.action_slot = was[1]
                except (AttributeError, TypeError, RuntimeError):
                    pass
        for a in list(bpy.data.actions):
            p = a.as_pointer()
            if p not in self.actions:
                bpy.data.actions.remove(a)
            elif a.use_fake_user != self.fake_users.get(p, a.use_fake_user):
                a.use_fake_user = self.fake_users[p]
        for name, (own, bones) in self.poses.items():
            ob = bpy.data.objects.get(name)
            if ob is None:
                continue
            _set_transform(ob, own)
            for pb in ob.pose.bones:
                if pb.name in bones:
                    _set_transform(pb, bones[pb.name])
        sc = context.scene
        if (sc.frame_current, sc.frame_subframe) != self.frame:
            sc.frame_set(self.frame[0], subframe=self.frame[1])
        else:
            context.view_layer.update()


def _redraw(context):
    """Redraw the 3D views' sidebars (the panel's progress bar)."""
    screen = context.window.screen if context.window is not None else None
    for area in (screen.areas if screen is not None else ()):
        if area.type == "VIEW_3D":
            for region in area.regions:
                if region.type == "UI":
                    region.tag_redraw()


class JobOperator:
    """Mixin for bpy.types.Operator subclasses (see the module doc)."""
    _gen = None
    _timer = None
    stop = None

    def steps(self, context):                       # pragma: no cover - overridden
        raise NotImplementedError
        yield

    def restore(self, context):
        """Put back what the job changed (called on Esc or failure)."""

    def _start(self, context):
        check_properties(self)
        self.stop = StopFlag()
        self._snapshot = Snapshot.take(context)
        self._gen = self.steps(context)

    def _put_back(self, context):
        """The operator's own restore, then the snapshot."""
        try:
            self.restore(context)
        finally:
            snap = getattr(self, "_snapshot", None)
            if snap is not None:
                snap.restore(context)

    def execute(self, context):
        try:
            self._start(context)
            for _ in self._gen:
                pass
        except ContactEditError as e:
            self._put_back(context)
            self.report({"ERROR"}, str(e))
            return {"CANCELLED"}
        except Exception as e:
            import traceback
            traceback.print_exc()
            self._put_back(context)
            self.report({"ERROR"}, f"Internal error ({type(e).__name__}: {e}); details in the console")
            return {"CANCELLED"}
        return {"FINISHED"}

    def invoke(self, context, event):
        if bpy.app.background or context.window_manager is None or context.window is None:
            return self.execute(context)
        if PROGRESS["running"]:
            self.report({"WARNING"}, f"{PROGRESS['operator']} is still running: wait for it or press Esc")
            return {"CANCELLED"}
        try:
            self._start(context)
        except ContactEditError as e:
            self.report({"WARNING"}, str(e))
            return {"CANCELLED"}
        wm = context.window_manager
        self._timer = wm.event_timer_add(0.05, window=context.window)
        wm.modal_handler_add(self)
        wm.progress_begin(0, 1000)
        PROGRESS.update(running=True, operator=self.bl_idname, label="starting", done=0, total=1, fraction=0.0,
                        ticks=0, result="", labels=[])
        return {"RUNNING_MODAL"}

    def _end(self, context, result="FINISHED"):
        wm = context.window_manager
        if self._timer is not None:
            wm.event_timer_remove(self._timer)
            self._timer = None
        wm.progress_end()
        if context.workspace is not None:
            context.workspace.status_text_set(None)
        PROGRESS.update(running=False, result=result)
        _redraw(context)

    def cancel(self, context):
        """Blender ends the modal job itself (a file load, the window
        closing): stop the work and free the progress state; the scene is
        going away, so nothing is put back."""
        if self.stop is not None:
            self.stop.set()
        if self._gen is not None:
            self._gen.close()
        self._end(context, "CANCELLED")

    def modal(self, context, event):
        if event.type == "ESC" or (event.type == "RIGHTMOUSE" and event.value == "PRESS"):
            self.stop.set()
            self._gen.close()
            self._end(context, "CANCELLED")
            self._put_back(context)
            self.report({"WARNING"}, f"{self.bl_label} cancelled: the scene is as it was")
            return {"CANCELLED"}
        if event.type != "TIMER":
            return {"PASS_THROUGH"}
        now = time.perf_counter()
        ui = now - getattr(self, "_tick_end", now)          # the window's own time since the last slice
        t_end = now + min(SLICE_MAX_S, max(SLICE_S, 2.0 * ui))
        PROGRESS["ticks"] += 1
        try:
            while time.perf_counter() < t_end:
                label, done, total = next(self._gen)
                frac = min(1.0, max(0.0, done / max(total, 1)))
                PROGRESS.update(label=label, done=int(done), total=int(total), fraction=frac)
                if not PROGRESS["labels"] or PROGRESS["labels"][-1] != label:
                    PROGRESS["labels"].append(label)
                context.window_manager.progress_update(int(1000 * frac))
                if context.workspace is not None:
                    context.workspace.status_text_set(f"{self.bl_label}: {label} {done}/{total}   Esc: cancel")
            _redraw(context)
            self._tick_end = time.perf_counter()
        except StopIteration:
            self._end(context)
            return {"FINISHED"}
        except ContactEditError as e:
            self._end(context, "CANCELLED")
            self._put_back(context)
            self.report({"WARNING"}, str(e))
            return {"CANCELLED"}
        except Exception as e:
            import traceback
            traceback.print_exc()
            self._end(context, "CANCELLED")
            self._put_back(context)
            self.report({"ERROR"}, f"Internal error ({type(e).__name__}: {e}); details in the console")
            return {"CANCELLED"}
        return {"RUNNING_MODAL"}
