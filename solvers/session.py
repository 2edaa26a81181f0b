# SPDX-License-Identifier: GPL-3.0-or-later
"""A grasp solve running in a worker thread, polled by a modal operator.

Plain Python (no bpy), so the modal operator's state machine is tested
without a window: ``start()``, then ``poll()`` from a timer until ``done``;
``cancel()`` stops NLopt at its next evaluation (the best point is kept,
the operator restores the previous pose).
"""
import threading

from ..contact_edit.errors import ContactEditError


class SolveSession:
    def __init__(self, solve_fn, **kwargs):
        self._fn = solve_fn
        self._kwargs = kwargs
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread = None
        self.latest = None          # (theta, objective, evaluation)
        self.result = None
        self.error = None
        self.state = "idle"         # idle -> running -> done | failed | cancelled

    def _callback(self, theta, f, n):
        with self._lock:
            self.latest = (theta.copy(), float(f), int(n))
        return self._stop.is_set()

    def _run(self):
        try:
            res = self._fn(callback=self._callback, stop_flag=self._stop, **self._kwargs)
            with self._lock:
                self.result = res
                self.state = "cancelled" if self._stop.is_set() else "done"
        except ContactEditError as e:
            with self._lock:
                self.error, self.state = e, "failed"
        except Exception as e:      # surfaced as a report, never as a traceback
            with self._lock:
                self.error, self.state = ContactEditError(f"The solver failed: {e}"), "failed"

    def start(self):
        if self.state != "idle":
            raise ContactEditError("This solve has already started")
        self.state = "running"
        self._thread = threading.Thread(target=self._run, name="contact_edit_solve", daemon=True)
        self._thread.start()
        return self

    def poll(self):
        """(state, latest) snapshot; ``latest`` is None before the first evaluation."""
        with self._lock:
            return self.state, self.latest

    def cancel(self):
        self._stop.set()

    def wait(self, timeout=None):
        if self._thread is not None:
            self._thread.join(timeout)
        return self.state
