# SPDX-License-Identifier: GPL-3.0-or-later
"""Long pipeline operators as generators: one code path for batch and window.

An operator built on :class:`JobOperator` implements ``steps(context)``, a
generator that does the work and yields ``(label, done, total)`` now and
then.  ``execute`` (batch, ``blender --background``) runs it to the end;
``invoke`` in a window runs it on timer ticks (~50 ms of work per tick), with
Blender's progress bar, the step in the status bar, and Esc to cancel.  Work
that holds no Blender data (the solver passes) runs in a worker thread the
generator polls (:func:`in_thread`), so the window stays responsive.  A
cancelled or failed job puts back what the operator snapshots in
``restore(context)``; the scene is left as it was.
"""
import threading
import time

import bpy

from ...contact_edit.errors import ContactEditError
from ..reporting import check_properties

SLICE_S = 0.05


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


class JobOperator:
    """Mixin for bpy.types.Operator subclasses (see the module doc)."""
    _gen = None
    _timer = None

    def steps(self, context):                       # pragma: no cover - overridden
        raise NotImplementedError
        yield

    def restore(self, context):
        """Put back what the job changed (called on Esc or failure)."""

    def _start(self, context):
        check_properties(self)
        self.stop = StopFlag()
        self._gen = self.steps(context)

    def execute(self, context):
        try:
            self._start(context)
            for _ in self._gen:
                pass
        except ContactEditError as e:
            self.restore(context)
            self.report({"ERROR"}, str(e))
            return {"CANCELLED"}
        except Exception as e:
            import traceback
            traceback.print_exc()
            self.restore(context)
            self.report({"ERROR"}, f"Internal error ({type(e).__name__}: {e}); details in the console")
            return {"CANCELLED"}
        return {"FINISHED"}

    def invoke(self, context, event):
        if bpy.app.background or context.window_manager is None or context.window is None:
            return self.execute(context)
        try:
            self._start(context)
        except ContactEditError as e:
            self.report({"WARNING"}, str(e))
            return {"CANCELLED"}
        wm = context.window_manager
        self._timer = wm.event_timer_add(0.05, window=context.window)
        wm.modal_handler_add(self)
        wm.progress_begin(0, 1000)
        return {"RUNNING_MODAL"}

    def _end(self, context):
        wm = context.window_manager
        if self._timer is not None:
            wm.event_timer_remove(self._timer)
            self._timer = None
        wm.progress_end()
        if context.workspace is not None:
            context.workspace.status_text_set(None)

    def modal(self, context, event):
        if event.type == "ESC" or (event.type == "RIGHTMOUSE" and event.value == "PRESS"):
            self.stop.set()
            self._gen.close()
            self._end(context)
            self.restore(context)
            self.report({"WARNING"}, f"{self.bl_label} cancelled: the scene is as it was")
            return {"CANCELLED"}
        if event.type != "TIMER":
            return {"PASS_THROUGH"}
        t_end = time.perf_counter() + SLICE_S
        try:
            while time.perf_counter() < t_end:
                label, done, total = next(self._gen)
                context.window_manager.progress_update(int(1000 * done / max(total, 1)))
                if context.workspace is not None:
                    context.workspace.status_text_set(f"{self.bl_label}: {label} {done}/{total}   Esc: cancel")
        except StopIteration:
            self._end(context)
            return {"FINISHED"}
        except ContactEditError as e:
            self._end(context)
            self.restore(context)
            self.report({"WARNING"}, str(e))
            return {"CANCELLED"}
        except Exception as e:
            import traceback
            traceback.print_exc()
            self._end(context)
            self.restore(context)
            self.report({"ERROR"}, f"Internal error ({type(e).__name__}: {e}); details in the console")
            return {"CANCELLED"}
        return {"RUNNING_MODAL"}
