# SPDX-License-Identifier: GPL-3.0-or-later
"""The two estimation passes of the retargeting (thesis 6.2.4, Eq. 6.8).

* :func:`pass1_root`: the root DOFs only, frames in order, each frame seeded
  by the previous frame's solution, the other DOFs at rest;
* :func:`pass2`: the full pose of every frame from its pass-1 root (prior:
  that seed, i.e. the fingers at rest), frames independent, optionally in a
  process pool;
* :func:`resolve`: re-solve given frames from given seeds (prior = the
  seed), for the refinement.

Process pool: ``concurrent.futures.ProcessPoolExecutor`` with the 'spawn'
context (threads do not help: the objective holds the GIL).  Each worker
loads the extension root BY PATH under the parent's package name
(``contact_edit_ext`` in the tests, ``bl_ext.<repo>.contact_edit`` in
Blender), so the problem pickled once per worker resolves; its initializer
is the builtin ``exec`` of a small bootstrap (no module of ours needs to be
importable by name in the child).  Work goes out in chunks of frames;
``progress(done, total)`` is called and ``stop.is_set()`` checked between
chunks (Esc in Blender): a set stop raises :class:`Stopped` carrying the
frames solved so far.  ``workers=1`` runs inline.
"""
import math
import pathlib
import pickle
import sys
import time
from dataclasses import dataclass, field

import numpy as np

from ...contact_edit import args
from ...contact_edit.errors import ContactEditError
from . import pose

PACKAGE = __package__.rsplit(".", 2)[0]            # the extension root package (parent of 'solvers')
ROOT = pathlib.Path(__file__).resolve().parents[2]


class Stopped(ContactEditError):
    """The passes were stopped (Esc); ``thetas`` (F, D) holds the frames
    solved so far (``solved`` (F,) bool), the others keep their seeds."""

    def __init__(self, message, thetas, solved):
        super().__init__(message)
        self.thetas, self.solved = thetas, solved


@dataclass
class PassResult:
    """Per-frame results of a pass: ``thetas`` (k, D) and per frame the LM
    ``iterations``, solve ``times`` (s, wall), ``contact_mean`` (scene
    units, NaN without contacts), objective ``totals`` and ``cpu`` seconds;
    ``wall`` the pass's wall time."""
    thetas: np.ndarray
    iterations: np.ndarray
    times: np.ndarray
    contact_mean: np.ndarray
    totals: np.ndarray
    cpu: np.ndarray
    wall: float = 0.0
    workers: int = 1
    frames: np.ndarray = field(default=None)


def _check(problem, progress, stop):
    from .problem import RetargetProblem
    if not isinstance(problem, RetargetProblem):
        raise ContactEditError(f"problem must be a RetargetProblem, got {type(problem).__name__}")
    if progress is not None and not callable(progress):
        raise ContactEditError("progress must be callable as progress(done, total)")
    if stop is not None and not callable(getattr(stop, "is_set", None)):
        raise ContactEditError("stop must be a threading.Event (anything with is_set())")


def _seeds(problem, a, n, name):
    a = args.array(name, a, (n, problem.rig.n_dofs))
    return a




def _start_pose(problem, seed, max_iter=12):
    """The start of frame 0: the root solved on the markers alone from
    ``seed``; when their RMS error stays above a tenth of the hand's size
    (a wrong orientation: the target's rest pose can face anywhere relative
    to the source motion), also from 63 other root orientations (Euler
    steps of 90 degrees, within the bounds), the lowest marker objective
    kept."""
    rig = problem.rig
    rot = [k for k in problem.root_dofs if rig.dofs[k].kind == "rot"][:3]
    m = len(problem.marker_faces)
    if m < 3:
        return seed
    from .problem import FrameContacts
    markers = problem.variant(contacts=[FrameContacts.empty()] * problem.n_frames, table=None,
                              table_vertices=None, key_vectors=None)
    bind = rig.binding(problem.marker_faces, problem.marker_bary)

    def solve(th):
        r = pose.solve_frame(markers, 0, th, th, free=problem.root_dofs, max_iter=max_iter, ftol=1e-6)
        rms = np.sqrt(((rig.skin(r.theta, bind)[0] - problem.marker_xyz[0]) ** 2).sum(axis=1).mean())
        return r.theta, r.terms["total"], rms

    best, best_f, rms = solve(seed)
    if rms <= 0.1 * rig.bounding_size() or not rot:
        return best
    grid = np.array(np.meshgrid(*[[0.0, 0.5 * np.pi, np.pi, -0.5 * np.pi]] * len(rot))).reshape(len(rot), -1).T
    for g in grid[1:]:
        th = seed.copy()
        th[rot] = np.clip(seed[rot] + g, rig.lower[rot], rig.upper[rot])
        t, f, _ = solve(th)
        if f < best_f - 1e-12:
            best, best_f = t, f
    return best


PASS1 = {"max_iter": 12, "ftol": 1e-6, "max_pairs": 64,   # a seed only: fewer pairs, looser stop,
         "loss": "l2"}                                    # no L1 re-solve (the root of a seed)


def pass1_root(problem, progress=None, stop=None, theta_start=None, restarts=True, **options):
    """Root-only solves in frame order; returns (F, D) with the non-root
    DOFs at rest.  Frame 0 starts from ``theta_start`` (default the rig's
    rest pose; with ``restarts`` the best of 64 root orientations on the
    markers, see :func:`_start_pose`) with three times the iterations.
    ``options`` override ``PASS1`` (max_iter, ftol, max_pairs, loss) and go to
    ``pose.solve_frame``."""
    options = {**PASS1, **options}
    max_iter = options.pop("max_iter")
    _check(problem, progress, stop)
    rig = problem.rig
    F = problem.n_frames
    seed = rig.rest_theta.copy() if theta_start is None else rig.check_theta(theta_start).copy()
    if args.flag("restarts", restarts):
        seed = _start_pose(problem, seed, max_iter=max_iter)
    out = np.empty((F, rig.n_dofs))
    rest = rig.rest_theta
    for f in range(F):
        if stop is not None and stop.is_set():
            solved = np.zeros(F, bool)
            solved[:f] = True
            out[f:] = out[f - 1] if f else seed
            raise Stopped(f"Retargeting stopped after {f} of {F} frames (pass 1)", out, solved)
        th0 = rest.copy()
        th0[problem.root_dofs] = seed[problem.root_dofs]
        r = pose.solve_frame(problem, f, th0, th0, free=problem.root_dofs,
                             max_iter=max_iter * (3 if f == 0 else 1), **options)
        out[f] = seed = r.theta
        if progress is not None:
            progress(f + 1, F)
    return out


def _solve_chunk(problem, frames, seeds, priors, options):
    k, D = len(frames), problem.rig.n_dofs
    th = np.empty((k, D))
    it, tm, cm, tot, cpu = (np.empty(k) for _ in range(5))
    for i, f in enumerate(frames):
        r = pose.solve_frame(problem, int(f), seeds[i], priors[i], **options)
        th[i], it[i], tm[i], cm[i], tot[i], cpu[i] = (r.theta, r.iterations, r.time, r.contact_distance["mean"],
                                                       r.terms["total"], r.cpu)
    return th, it, tm, cm, tot, cpu


# ---------------------------------------------------------------- the pool
_WORKER = {}

_BOOT = """
import importlib.util, os, sys, types
for v in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(v, "1")
parts = name.split(".")
for i in range(1, len(parts)):
    parent = ".".join(parts[:i])
    if parent not in sys.modules:
        try:
            importlib.import_module(parent)
        except ImportError:
            mod = types.ModuleType(parent)
            mod.__path__ = []
            sys.modules[parent] = mod
if name not in sys.modules:
    spec = importlib.util.spec_from_file_location(name, os.path.join(root, "__init__.py"),
                                                  submodule_search_locations=[root])
    mod = importlib.util.module_from_spec(spec)
    sys.modules[name] = mod
    spec.loader.exec_module(mod)
importlib.import_module(name + ".solvers.retarget.passes")._worker_setup(payload)
"""


def _worker_setup(payload):
    _WORKER["problem"] = pickle.loads(payload)


def _worker_chunk(frames, seeds, priors, options):
    return _solve_chunk(_WORKER["problem"], frames, seeds, priors, options)


def _pool(problem, workers):
    import concurrent.futures as cf
    import multiprocessing as mp
    import copy
    rig = copy.copy(problem.rig)
    rig.__dict__.pop("_vb", None)              # a cached whole-skin binding: rebuilt on demand, not shipped
    light = copy.copy(problem)
    light.rig = rig
    payload = pickle.dumps(light, protocol=pickle.HIGHEST_PROTOCOL)
    init = {"name": PACKAGE, "root": str(ROOT), "payload": payload}
    return cf.ProcessPoolExecutor(max_workers=workers, mp_context=mp.get_context("spawn"),
                                  initializer=exec, initargs=(_BOOT, init))


def _main_guard():
    """The spawn context re-runs the parent's ``__main__`` file in each
    worker (a bpy script inside Blender, any unguarded script elsewhere);
    the workers need nothing from it, so hide it while they start (the
    caller restores it)."""
    main = sys.modules.get("__main__")
    if main is None:
        return None
    saved = {k: getattr(main, k) for k in ("__file__", "__spec__") if hasattr(main, k)}
    for k in saved:
        if k == "__spec__":
            main.__spec__ = None
        else:
            delattr(main, k)
    return main, saved


IN_PROCESS_FRAMES = 48     # fewer frames are solved here: a spawned pool takes ~3-4 s to start, which
                           # is more than 48 frames cost on one core (a refinement round re-solves ~15)


def run_frames(problem, frames, seeds, priors, workers=1, chunk=None, progress=None, stop=None, **options):
    """Solve ``frames`` (k,) from ``seeds`` (k, D) with ``priors`` (k, D),
    frames independent; returns a :class:`PassResult` in the order given.
    Up to :data:`IN_PROCESS_FRAMES` frames are solved in this process
    whatever ``workers`` says (the result is the same)."""
    _check(problem, progress, stop)
    frames = args.indices("frames", np.reshape(frames, -1), problem.n_frames, "frames")
    k = len(frames)
    seeds = _seeds(problem, seeds, k, "seeds")
    priors = _seeds(problem, priors, k, "priors")
    workers = args.number("workers", workers, lo=1, hi=256, integer=True)
    if chunk is None:
        chunk = max(1, min(16, math.ceil(k / (4 * workers))))
    chunk = args.number("chunk", chunk, lo=1, integer=True)
    t0 = time.perf_counter()
    D = problem.rig.n_dofs
    out = [None] * 6
    out[0] = seeds.copy()
    for i in range(1, 6):
        out[i] = np.full(k, np.nan)
    solved = np.zeros(k, bool)
    pieces = [np.arange(s, min(s + chunk, k)) for s in range(0, k, chunk)]

    def store(idx, res):
        for j, a in enumerate(res):
            out[j][idx] = a
        solved[idx] = True
        if progress is not None:
            progress(int(solved.sum()), k)

    def stopped():
        full = np.asarray(out[0]).reshape(k, D)
        return Stopped(f"Retargeting stopped after {int(solved.sum())} of {k} frames", full, solved.copy())

    if workers == 1 or k <= max(chunk, IN_PROCESS_FRAMES):
        for idx in pieces:
            if stop is not None and stop.is_set():
                raise stopped()
            store(idx, _solve_chunk(problem, frames[idx], seeds[idx], priors[idx], options))
        workers = 1
    else:
        import concurrent.futures as cf
        from concurrent.futures.process import BrokenProcessPool
        guard = _main_guard()
        ex = _pool(problem, workers)
        try:
            futs = {ex.submit(_worker_chunk, frames[idx], seeds[idx], priors[idx], options): idx for idx in pieces}
        finally:
            if guard is not None:
                for key, v in guard[1].items():
                    setattr(guard[0], key, v)
        try:
            for fut in cf.as_completed(futs):
                store(futs[fut], fut.result())
                if stop is not None and stop.is_set() and not solved.all():
                    for other in futs:
                        other.cancel()
                    raise stopped()
        except BrokenProcessPool as e:
            raise ContactEditError(f"A retargeting worker process died ({e}); run with workers=1") from e
        finally:
            ex.shutdown(wait=True, cancel_futures=True)
    return PassResult(*out, wall=time.perf_counter() - t0, workers=workers, frames=frames)


def pass2(problem, root_thetas, workers=1, chunk=None, progress=None, stop=None, result=False, **options):
    """Full-pose solves of every frame from its pass-1 root ``root_thetas``
    (F, D) (the seed is also the prior); returns (F, D), or the
    :class:`PassResult` with ``result=True``."""
    F = problem.n_frames
    roots = _seeds(problem, root_thetas, F, "root_thetas")
    r = run_frames(problem, np.arange(F), roots, roots, workers, chunk, progress, stop, **options)
    return r if result else r.thetas


REFINE_PRIOR = 3.0     # per rad^2 (per u^2 for locations): the prior weight of a refinement re-solve


def resolve(problem, frames, seeds, workers=1, progress=None, stop=None, prior=REFINE_PRIOR, **options):
    """Re-solve ``frames`` (k,) from ``seeds`` (k, D) (e.g. interpolated by
    the refinement), each with its seed as the prior; returns (k, D).
    ``prior``: the prior weight of these solves (at least the problem's):
    an interpolated seed is a trusted pose, so the re-solve stays near it
    rather than falling back into the minimum that made the frame jump
    (with the problem's weak prior, 0.01, a re-solved frame returns to that
    minimum).  Measured on the proportion variant (48 frames, 22 DOF, 20
    rounds): invalid samples 145 -> 133 of 1056 and the fitted contact
    distance 5.66 -> 5.40 mm with 3; 10 leaves 51 invalid but holds a seed
    that is 0.05 rad off to within 0.022 rad instead of 0.02."""
    seeds = np.asarray(seeds, float)
    w = args.number("prior", prior, lo=0.0)
    if w > problem.weights["prior"]:
        problem = problem.variant(weights={**problem.weights, "prior": w})
    return run_frames(problem, frames, seeds, seeds, workers, None, progress, stop, **options).thetas
