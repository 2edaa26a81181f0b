# SPDX-License-Identifier: GPL-3.0-or-later
"""The ContactMPC receding-horizon loop (thesis §7.2-7.3).

The simulation runs the task model at ``sim_timestep`` (1 ms); every
``replan_ms`` of simulated time a planning step (:class:`.sampling.Planner`,
the planning model at ``plan_timestep``, 10 ms) rolls the S samples out over
``horizon`` seconds from the current state and commits the best; between
planning steps the nominal policy's DOF values (Eq. 7.3) are the position
actuators' targets (PD in MuJoCo).  Planning is synchronous: the
simulation waits for the plan (no planning latency in simulated time).
The demonstration is slowed down ``slowdown`` times: sim time t is
demonstration frame ``t * fps / slowdown``; the run lasts the whole
(slowed) demonstration.

Returns a :class:`TrackResult`: qpos per simulation step, the hand-object
contact flag, the time to failure (:mod:`.ttf`), the task's completion
flags and the timings.
"""
import copy
import dataclasses
import time
from dataclasses import dataclass, field

import mujoco
import numpy as np

from ....contact_edit import args
from ....contact_edit.errors import ContactEditError
from .cost import CostWeights
from .pca import joint_curves, pca_curves
from .sampling import STATE, Planner
from .task import MPCTask
from .ttf import TTF, time_to_failure

SPACES = ("pca", "joint")


@dataclass(frozen=True)
class MPCSettings:
    """ContactMPC settings (thesis §7.3 values by default, :data:`THESIS`).

    ``samples`` S; ``horizon`` T (s); ``sim_timestep`` / ``plan_timestep``
    (s); ``replan_ms`` R (ms of simulated time between planning steps);
    ``slowdown`` of the demonstration; ``sigma2`` σ² of the noise on each PC
    control point (PC units², i.e. rad² for angle DOFs); ``sigma_root`` σ
    on the root DOFs' control points (rig units, 0: the wrist follows its
    spline); ``space`` 'pca' (ours) or 'joint' (the ablation: σ =
    ``joint_sigma_deg`` per DOF; the thesis writes "σ² = 60°", read as
    σ = 60°); ``weights`` :class:`~.cost.CostWeights` (λ_c = 0 is the
    no-contact ablation); ``components`` k (None = all hand DOFs);
    ``threads`` for the rollouts; ``seed`` of the sampling noise."""
    samples: int = 128
    horizon: float = 2.5
    sim_timestep: float = 0.001
    plan_timestep: float = 0.01
    replan_ms: float = 10.0
    slowdown: float = 5.0
    sigma2: float = 0.2
    sigma_root: float = 0.0
    space: str = "pca"
    joint_sigma_deg: float = 60.0
    weights: CostWeights = field(default_factory=CostWeights)
    components: int = None
    threads: int = 2
    seed: int = 0

    def __post_init__(self):
        args.number("samples", self.samples, lo=2, hi=100000, integer=True)
        args.number("horizon", self.horizon, lo=0.0, lo_open=True, hi=60.0)
        args.number("sim_timestep", self.sim_timestep, lo=1e-5, hi=0.1)
        args.number("plan_timestep", self.plan_timestep, lo=1e-5, hi=0.1)
        args.number("replan_ms", self.replan_ms, lo=0.0, lo_open=True, hi=10000.0)
        args.number("slowdown", self.slowdown, lo=0.0, lo_open=True, hi=100.0)
        args.number("sigma2", self.sigma2, lo=0.0)
        args.number("sigma_root", self.sigma_root, lo=0.0)
        args.number("joint_sigma_deg", self.joint_sigma_deg, lo=0.0, hi=360.0)
        args.number("threads", self.threads, lo=1, hi=256, integer=True)
        args.number("seed", self.seed, lo=0, integer=True)
        if self.components is not None:
            args.number("components", self.components, lo=1, integer=True)
        if self.space not in SPACES:
            raise ContactEditError(f"The sampling space must be one of {', '.join(SPACES)}, got {self.space!r}")
        if not isinstance(self.weights, CostWeights):
            raise ContactEditError(f"weights must be CostWeights, got {type(self.weights).__name__}")
        if self.horizon < self.plan_timestep:
            raise ContactEditError(f"The horizon ({self.horizon} s) is shorter than one planning step "
                                   f"({self.plan_timestep} s)")
        if self.replan_ms / 1000.0 < self.sim_timestep * (1 - 1e-9):
            raise ContactEditError(f"Replanning every {self.replan_ms} ms is shorter than one simulation step "
                                   f"({self.sim_timestep * 1000} ms)")

    @property
    def sigma(self):
        return float(np.sqrt(self.sigma2))

    @property
    def joint_sigma(self):
        return float(np.radians(self.joint_sigma_deg))

    def replace(self, **kw):
        return dataclasses.replace(self, **kw)

    def estimate(self, sim_seconds, step_seconds):
        """Wall seconds of the planning of a run of ``sim_seconds``, given the
        measured wall time of one planning-model step (per thread)."""
        plans = sim_seconds / (self.replan_ms / 1000.0)
        return plans * self.samples * self.horizon / self.plan_timestep * step_seconds / self.threads


THESIS = MPCSettings()
"""§7.3: 128 samples, 2.5 s horizon, 1 / 10 ms timesteps, σ² = 0.2, slowed 5x;
replanning every 10 ms (one planning timestep)."""

BUDGET = MPCSettings(samples=32, horizon=0.5, replan_ms=50.0, slowdown=2.0)
"""The budget of this machine (bench/contact_mpc.py --study)."""


@dataclass
class TrackResult:
    """A tracked run: ``time`` (N,) s after each simulation step, ``qpos``
    (N, nq), ``ctrl`` (N, nu) targets, ``in_contact`` (N,) bool,
    ``expected`` (N,) expected contacts at the step; ``ttf``; ``completion``
    the task's flags; per planning step ``plan_wall`` (s), ``plan_cost``
    (the committed cost), ``nominal_cost``, ``best``; ``wall`` (s) of the
    whole run, ``stopped`` if stopped early."""
    time: np.ndarray
    qpos: np.ndarray
    ctrl: np.ndarray
    in_contact: np.ndarray
    expected: np.ndarray
    ttf: TTF
    completion: dict
    plan_wall: np.ndarray
    plan_cost: np.ndarray
    nominal_cost: np.ndarray
    best: np.ndarray
    wall: float
    rollout_steps: int
    settings: MPCSettings
    stopped: bool = False

    @property
    def realtime_factor(self):
        """Simulated seconds per wall second."""
        return float(self.time[-1] / self.wall) if len(self.time) and self.wall > 0 else 0.0


def _contact_flags(model, data, hand, obj):
    n = data.ncon
    if not n:
        return False
    g = data.contact.geom[:n]
    return bool(((hand[g[:, 0]] & obj[g[:, 1]]) | (hand[g[:, 1]] & obj[g[:, 0]])).any())


def _check(task, settings, progress, stop):
    if not isinstance(task, MPCTask):
        raise ContactEditError(f"task must be an MPCTask, got {type(task).__name__}")
    if not isinstance(settings, MPCSettings):
        raise ContactEditError(f"settings must be MPCSettings, got {type(settings).__name__}")
    if progress is not None and not callable(progress):
        raise ContactEditError("progress must be callable as progress(done, total)")
    if stop is not None and not callable(getattr(stop, "is_set", None)):
        raise ContactEditError("stop must be a threading.Event (anything with is_set())")


def track(task, settings=THESIS, progress=None, stop=None, duration=None):
    """Track ``task``'s demonstration with ContactMPC; ``duration`` (s of
    simulated time) defaults to the whole slowed demonstration.
    ``progress(done, total)`` is called after each planning step (steps of
    simulation), ``stop.is_set()`` ends the run early (``stopped``)."""
    _check(task, settings, progress, stop)
    model = copy.copy(task.model)
    model.opt.timestep = settings.sim_timestep
    data = mujoco.MjData(model)
    data.qpos[:] = task.qpos0
    mujoco.mj_forward(model, data)
    policy = (pca_curves(task.spline, task.root, settings.components) if settings.space == "pca"
              else joint_curves(task.spline, task.root))
    scale = task.fps / settings.slowdown
    end_frame = task.spline.domain[1]
    total_time = end_frame / scale if duration is None else float(duration)
    N = max(1, int(round(total_time / settings.sim_timestep)))
    every = max(1, int(round(settings.replan_ms / 1000.0 / settings.sim_timestep)))
    hand = np.zeros(model.ngeom, bool)
    hand[task.hand_geoms] = True
    obj = np.zeros(model.ngeom, bool)
    obj[task.object_geoms] = True
    rng = np.random.default_rng(settings.seed)
    times, qpos = np.empty(N), np.empty((N, model.nq))
    ctrl_log, contact = np.empty((N, model.nu)), np.zeros(N, bool)
    walls, costs, nominal, best = [], [], [], []
    state = np.empty(mujoco.mj_stateSize(model, STATE))
    steps_rolled, stopped, n_done = 0, False, 0
    t_start = time.perf_counter()
    with Planner(task, settings.plan_timestep, settings.threads) as planner:
        for i0 in range(0, N, every):
            if stop is not None and stop.is_set():
                stopped = True
                break
            mujoco.mj_getState(model, data, state, STATE)
            plan = planner.plan(state, data.time, policy, settings, rng)
            policy = plan.policy
            walls.append(plan.wall)
            costs.append(plan.costs[plan.best])
            nominal.append(plan.nominal_cost)
            best.append(plan.best)
            steps_rolled += plan.steps
            n = min(every, N - i0)
            t_seg = data.time + settings.sim_timestep * np.arange(n)
            seg = policy.values(t_seg * scale)
            for j in range(n):
                data.ctrl[:] = seg[j]
                mujoco.mj_step(model, data)
                i = i0 + j
                times[i] = data.time
                qpos[i] = data.qpos
                contact[i] = _contact_flags(model, data, hand, obj)
            ctrl_log[i0:i0 + n] = seg
            n_done = i0 + n
            if progress is not None:
                progress(n_done, N)
    wall = time.perf_counter() - t_start
    times, qpos, ctrl_log, contact = times[:n_done], qpos[:n_done], ctrl_log[:n_done], contact[:n_done]
    expected = task.expected_at(times * scale).sum(axis=1)
    ttf = time_to_failure(times, contact, expected, settings.sim_timestep)
    completion = task.completion(qpos) if task.completion is not None and n_done else {}
    return TrackResult(time=times, qpos=qpos, ctrl=ctrl_log, in_contact=contact, expected=expected, ttf=ttf,
                       completion=completion, plan_wall=np.array(walls), plan_cost=np.array(costs),
                       nominal_cost=np.array(nominal), best=np.array(best, np.int64), wall=wall,
                       rollout_steps=steps_rolled, settings=settings, stopped=stopped)
