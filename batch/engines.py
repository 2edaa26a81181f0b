# SPDX-License-Identifier: GPL-3.0-or-later
"""Fan a manifest out to workers and gather the answers: a local process
pool (the default) or Ray (a local instance or a cluster address).

Both engines share the retry rule (:class:`_Book`): a try that timed out,
crashed or failed with exit code 3 runs again, up to ``retries`` more
times; exit codes 1 (a check found a regression) and 2 (a usage error: a
missing object, a bad flag) are final.  A failed job is reported in the
results, never fatal to the batch."""
import multiprocessing
import time
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, ThreadPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from functools import partial

from . import ROOT, BatchError
from . import worker as W
from .results import JobOutcome, Results

ENGINES = ("local", "ray")
HARD_GRACE_S = 30.0           # Ray: a worker silent this long past a job's timeout is killed and replaced


class _Book:
    """Attempts per job and the retry decision."""

    def __init__(self, jobs, retries):
        self.jobs = {j.id: j for j in jobs}
        self.retries = int(retries)
        self.attempts = {j.id: [] for j in jobs}
        self.final = {}

    def record(self, attempt):
        """Store an attempt dict; True when the job should run again."""
        a = dict(attempt)
        tries = self.attempts[a["job_id"]]
        tries.append(a)
        retry = (a["status"] in ("timeout", "crashed") or a["exit_code"] in W.RETRYABLE_CODES) \
            and len(tries) <= self.retries
        if not retry:
            self.final[a["job_id"]] = a
        return retry

    def outcomes(self):
        return [JobOutcome.from_attempts(self.jobs[jid], self.attempts[jid]) for jid in self.jobs]


def run(manifest, engine="local", workers=2, retries=1, blender=None, ray_address=None, progress=None):
    """Run every job of ``manifest``; a :class:`Results`.  ``workers``:
    processes (local) or actors (Ray; None: one per CPU of the cluster);
    ``blender``: a Blender binary to run each job in (None: the bpy module);
    ``progress(attempt_dict)`` is called after every try."""
    if engine not in ENGINES:
        raise BatchError(f"unknown engine {engine!r} (use one of: {', '.join(ENGINES)})")
    if workers is not None and int(workers) < 1:
        raise BatchError(f"--workers must be at least 1 (got {workers})")
    if int(retries) < 0:
        raise BatchError(f"--retries must be 0 or more (got {retries})")
    book = _Book(manifest.jobs, retries)
    t0 = time.perf_counter()
    if engine == "local":
        n = int(workers or 2)
        _run_local(manifest.jobs, book, n, blender, progress)
    else:
        n = _run_ray(manifest.jobs, book, workers, blender, ray_address, progress)
    return Results(engine=engine, workers=n, wall_s=time.perf_counter() - t0, outcomes=book.outcomes(),
                   manifest=manifest.source, retries=int(retries), blender=blender)


# -- local -----------------------------------------------------------------------------------------

def _local_executor(n, blender):
    if blender:
        return ThreadPoolExecutor(n), partial(W.run_blender, blender=blender)
    ctx = multiprocessing.get_context("spawn")        # bpy must not be forked; each worker imports it once
    return ProcessPoolExecutor(n, mp_context=ctx, initializer=W.init_pool_worker), W.pool_run


def _run_local(jobs, book, n, blender, progress):
    ex, fn = _local_executor(n, blender)
    pending = {ex.submit(fn, j.to_dict()): j for j in jobs}
    try:
        while pending:
            done, _ = wait(pending, return_when=FIRST_COMPLETED)
            broken = []
            for fut in done:
                job = pending.pop(fut)
                try:
                    att = fut.result()
                except BrokenProcessPool:
                    broken.append(job)
                    continue
                except Exception as e:             # noqa: BLE001 - pickling, a worker bug: report it
                    att = W.Attempt(job.id, "crashed", None, 0.0, "local", error=f"{type(e).__name__}: {e}").to_dict()
                _note(att, progress)
                if book.record(att):
                    pending[ex.submit(fn, job.to_dict())] = job
            if broken:
                # a worker process died: the pool is unusable; every job it still held costs an attempt
                for fut, job in list(pending.items()):
                    fut.cancel()
                    broken.append(job)
                pending.clear()
                ex.shutdown(wait=False, cancel_futures=True)
                ex, fn = _local_executor(n, blender)
                for job in broken:
                    att = W.Attempt(job.id, "crashed", None, 0.0, "local",
                                    error="a worker process died (Blender crashed or ran out of memory)").to_dict()
                    _note(att, progress)
                    if book.record(att):
                        pending[ex.submit(fn, job.to_dict())] = job
    finally:
        ex.shutdown(wait=True, cancel_futures=True)


def _note(att, progress):
    if progress is not None:
        progress(att)


# -- Ray ------------------------------------------------------------------------------------------

def _ray():
    try:
        import ray
    except ImportError:
        raise BatchError("--engine ray needs Ray: pip install 'ray' (see requirements-dev.txt)") from None
    return ray


class BlenderWorker:
    """The Ray actor for ``--blender``: runs each job in that Blender binary."""

    def __init__(self, blender):
        self.blender = blender
        self.name = W.worker_name()

    def run(self, job):
        return W.run_blender(job, self.blender)

    def ping(self):
        return self.name


def _run_ray(jobs, book, workers, blender, address, progress):
    ray = _ray()
    started = False
    if not ray.is_initialized():
        env = {"env_vars": {"PYTHONPATH": str(ROOT)}}        # workers import batch/ and the extension by path
        kw = dict(runtime_env=env, log_to_driver=False)
        if address:
            ray.init(address=address, **kw)
        else:
            ray.init(num_cpus=int(workers or 2), include_dashboard=False, **kw)
        started = True
    try:
        n = int(workers or max(1, int(ray.cluster_resources().get("CPU", 1))))
        actor_cls = ray.remote(num_cpus=1)(BlenderWorker if blender else W.BpyWorker)

        def new_actor():
            return actor_cls.remote(blender) if blender else actor_cls.remote()

        idle = [new_actor() for _ in range(min(n, len(jobs)))]
        queue = list(jobs)
        running = {}                              # ref -> (actor, job, start time)
        while queue or running:
            while queue and idle:
                actor, job = idle.pop(), queue.pop(0)
                running[actor.run.remote(job.to_dict())] = (actor, job, time.perf_counter())
            ready, _ = ray.wait(list(running), num_returns=1, timeout=1.0)
            now = time.perf_counter()
            for ref in ready:
                actor, job, t = running.pop(ref)
                try:
                    att = ray.get(ref)
                    idle.append(actor)
                except ray.exceptions.RayActorError as e:
                    att = W.Attempt(job.id, "crashed", None, now - t, "ray",
                                    error=f"the Ray worker died: {_first_line(e)}").to_dict()
                    idle.append(new_actor())
                except ray.exceptions.RayError as e:
                    att = W.Attempt(job.id, "crashed", None, now - t, "ray", error=_first_line(e)).to_dict()
                    idle.append(actor)
                _note(att, progress)
                if book.record(att):
                    queue.append(job)
            for ref, (actor, job, t) in list(running.items()):
                if now - t > job.timeout_s + HARD_GRACE_S:          # stuck in C code: the alarm cannot fire
                    running.pop(ref)
                    ray.kill(actor)
                    idle.append(new_actor())
                    att = W.Attempt(job.id, "timeout", None, now - t, "ray",
                                    error=f"no answer within {job.timeout_s:g} s (the Ray worker was killed)").to_dict()
                    _note(att, progress)
                    if book.record(att):
                        queue.append(job)
        for a in idle:
            ray.kill(a)
        return n
    finally:
        if started:
            ray.shutdown()


def _first_line(e):
    return " ".join(str(e).strip().splitlines()[:1]) or type(e).__name__
