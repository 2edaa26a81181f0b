# SPDX-License-Identifier: GPL-3.0-or-later
"""Runs one manifest job and returns an :class:`Attempt` (as a plain dict,
so it crosses process and Ray boundaries unchanged).

Two ways to run a job:

* :func:`run_blender`: a Blender binary as a subprocess,
  ``BLENDER -b --command contact_edit <sub> FILE ... --out TMP.json``
  (the extension installed and enabled in that Blender);
* :class:`BpyWorker`: a long-lived worker process that imports the bpy
  module and registers the extension once, then calls the CLI's
  ``main(argv)`` per job, each on a fresh empty scene
  (``read_factory_settings``) or its own .blend, so jobs never see each
  other's scenes.

Per-attempt wall-time limit ``job.timeout_s`` (seconds): the subprocess is
killed; in a bpy worker an alarm interrupts the job at its next Python
line (the engines also kill a Ray worker that does not answer in time)."""
import contextlib
import io
import json
import os
import pathlib
import signal
import socket
import subprocess
import tempfile
import threading
import time
import uuid
from dataclasses import asdict, dataclass

from .manifest import Job

RETRYABLE_CODES = (3,)            # the work itself failed: may pass on another try (exit 1/2 are final)


@dataclass
class Attempt:
    """One try of one job.  ``status``: 'ok' (exit 0), 'failed' (the CLI
    answered with a non-zero exit code), 'timeout' or 'crashed' (no
    answer: the worker died, Blender could not start, ...).  ``seconds``:
    wall time of the try; ``envelope``: the CLI's JSON envelope (None
    without an answer); ``error``: a one-line message for a person."""
    job_id: str
    status: str
    exit_code: int | None
    seconds: float
    worker: str
    envelope: dict | None = None
    error: str | None = None

    @property
    def retryable(self):
        return self.status in ("timeout", "crashed") or self.exit_code in RETRYABLE_CODES

    def to_dict(self):
        return asdict(self)


def worker_name():
    return f"{socket.gethostname()}:{os.getpid()}"


def _job(job):
    return job if isinstance(job, Job) else Job(**{**job, "args": tuple(job.get("args", ()))})


def _read_envelope(out):
    p = pathlib.Path(out)
    if not p.is_file():
        return None
    try:
        return json.loads(p.read_text())
    except (OSError, json.JSONDecodeError):
        return None
    finally:
        with contextlib.suppress(OSError):
            p.unlink()


def _finish(job, code, envelope, t0, stderr_text, name):
    if envelope is not None and envelope.get("exit_code") is not None:
        code = envelope["exit_code"] if code is None else code
    error = None
    if code != 0:
        error = (envelope or {}).get("error") or _last_line(stderr_text) or f"exit code {code}"
    status = "ok" if code == 0 else "failed"
    if envelope is None and code not in (0, 1, 2, 3):
        status = "crashed"                # no JSON and an exit code the CLI never uses: a crash
    return Attempt(job.id, status, code, time.perf_counter() - t0, name, envelope, error).to_dict()


def _last_line(text):
    lines = [ln.strip() for ln in (text or "").splitlines() if ln.strip()]
    mine = [ln for ln in lines if ln.startswith("contact_edit")]
    return (mine or lines or [None])[-1]


# -- a Blender binary per job ---------------------------------------------------------------------

def blender_argv(blender, job, out):
    """``blender -b --command contact_edit <sub> FILE ... --out OUT``."""
    return [str(blender), "-b", "--command", "contact_edit"] + _job(job).argv(out)


def run_blender(job, blender, tmpdir=None):
    """Run ``job`` through the Blender binary ``blender``; an Attempt dict."""
    job = _job(job)
    tmp = pathlib.Path(tmpdir or tempfile.gettempdir())
    out = tmp / f"ce_batch_{uuid.uuid4().hex}.json"
    name, t0 = worker_name(), time.perf_counter()
    try:
        p = subprocess.run(blender_argv(blender, job, out), capture_output=True, text=True,
                           timeout=job.timeout_s, stdin=subprocess.DEVNULL)
    except subprocess.TimeoutExpired:
        _read_envelope(out)
        return Attempt(job.id, "timeout", None, time.perf_counter() - t0, name,
                       error=f"no answer within {job.timeout_s:g} s (Blender was stopped)").to_dict()
    except OSError as e:
        return Attempt(job.id, "crashed", None, time.perf_counter() - t0, name,
                       error=f"cannot start Blender {blender}: {e.strerror or e}").to_dict()
    return _finish(job, p.returncode, _read_envelope(out), t0, p.stderr, name)


# -- the bpy module, imported once per worker process ---------------------------------------------

class JobTimeout(Exception):
    """Raised in a bpy worker when a job overruns its ``timeout_s``."""


class _Alarm:
    """Raises :class:`JobTimeout` in the main thread once ``seconds`` have
    passed, and again every 50 ms until stopped: Blender swallows an
    exception raised inside its own handlers (a load_post handler while a
    file opens), so one signal is not always enough.  ``fired`` tells
    whether the limit was reached."""
    REPEAT_S = 0.05

    def __init__(self):
        self.fired = self.active = False
        self._old = None

    def start(self, seconds):
        if not hasattr(signal, "SIGALRM") or threading.current_thread() is not threading.main_thread():
            return self                              # no alarms here: the engines' outer limits only
        self.active = True
        self._old = signal.signal(signal.SIGALRM, self._fire)
        signal.setitimer(signal.ITIMER_REAL, seconds, self.REPEAT_S)
        return self

    def _fire(self, signum, frame):
        if self.active:
            self.fired = True
            raise JobTimeout()

    def stop(self):
        self.active = False                          # first: a late signal no longer raises
        if self._old is not None:
            signal.setitimer(signal.ITIMER_REAL, 0)
            signal.signal(signal.SIGALRM, self._old)
            self._old = None


class BpyWorker:
    """A worker holding the bpy module with the extension registered.
    Used as the local pool's per-process worker and as the Ray actor."""

    def __init__(self):
        from . import extension
        ext = extension()
        import bpy
        ext.register()
        from contact_edit_ext.operators.cli import app
        self._bpy, self._app = bpy, app
        self.name = worker_name()
        self.tmp = pathlib.Path(tempfile.mkdtemp(prefix="ce_batch_"))
        self.jobs_run = 0

    def commands(self):
        """The sub-commands this worker offers."""
        return sorted(self._app.COMMANDS)

    def run(self, job):
        """Run one job (a :class:`Job` or its dict); an Attempt dict."""
        job = _job(job)
        out = self.tmp / f"{uuid.uuid4().hex}.json"
        t0 = time.perf_counter()
        err = io.StringIO()
        self.jobs_run += 1
        clock, code, crash = _Alarm(), None, None
        try:
            try:
                clock.start(job.timeout_s)
                self._bpy.ops.wm.read_factory_settings(use_empty=True)
                with contextlib.redirect_stderr(err):
                    code = self._app.main(job.argv(out))
            finally:
                clock.stop()
        except JobTimeout:
            pass
        except Exception as e:                  # noqa: BLE001 - a bug in a sub-command: report, keep serving
            crash = " ".join(f"{type(e).__name__}: {e}".split())
        finally:
            clock.stop()                        # again: a signal may have cut the first stop() short
        if clock.fired or crash:
            _read_envelope(out)
            self._reset()
            status, msg = (("timeout", f"no answer within {job.timeout_s:g} s (the job was interrupted)")
                           if clock.fired else ("crashed", f"the worker raised {crash}"))
            return Attempt(job.id, status, None, time.perf_counter() - t0, self.name, error=msg).to_dict()
        return _finish(job, code, _read_envelope(out), t0, err.getvalue(), self.name)

    def _reset(self):
        with contextlib.suppress(Exception):
            self._bpy.ops.wm.read_factory_settings(use_empty=True)

    def ping(self):
        return self.name


_POOL_WORKER = None


def init_pool_worker():
    """ProcessPoolExecutor initializer: import bpy once in this process."""
    global _POOL_WORKER
    _POOL_WORKER = BpyWorker()


def pool_run(job):
    """The local pool's task: run ``job`` in this process's BpyWorker."""
    return _POOL_WORKER.run(job)
