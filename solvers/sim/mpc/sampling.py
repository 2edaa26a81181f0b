# SPDX-License-Identifier: GPL-3.0-or-later
"""Max-selection predictive sampling (thesis §7.2.2) over spline control points.

At a planning step at demonstration frame f(t) with horizon [t, t + T]:
the control points whose B-spline support ``[knots[j], knots[j+4])`` meets
the horizon's frames are perturbed with N(0, σ²) (σ per sampled curve
coordinate: PC units, or radians for the joint-space ablation; the root
DOFs with ``sigma_root``, 0 by default); sample 0 is the unperturbed
nominal, so the committed plan never costs more than the nominal.  All S
samples are rolled out over the horizon with ``mujoco.rollout`` from the
current simulation state on the planning model (its own timestep, 10 ms
in the thesis), one MjData per thread; the lowest-cost sample's control
points are committed.
"""
import copy
import time
from dataclasses import dataclass

import mujoco
import numpy as np
from mujoco import rollout as mj_rollout

from ....contact_edit.errors import ContactEditError
from ...retarget.spline import basis_matrix
from .cost import rollout_cost

STATE = mujoco.mjtState.mjSTATE_FULLPHYSICS


def affected_control(knots, lo, hi, degree=3):
    """(M,) bool: control points j whose basis support
    ``[knots[j], knots[j+degree+1])`` meets the frames ``[lo, hi]``."""
    k = np.asarray(knots, float)
    M = len(k) - degree - 1
    start, end = k[:M], k[degree + 1:degree + 1 + M]
    if hi < lo:
        raise ContactEditError(f"The horizon ends before it starts ({lo} > {hi} frames)")
    a, b = k[degree], k[M]
    lo, hi = min(max(lo, a), b), min(max(hi, a), b)
    if hi > lo:
        return (start < hi) & (end > lo)
    # a point (the horizon entirely before / after the curve: its held end value)
    return basis_matrix(k, [lo], degree)[0] != 0


@dataclass(frozen=True)
class SampleSet:
    """``control`` (S, M, k) and ``root_control`` (S, M, Dr) per sample
    (sample 0 the nominal), ``mask`` (M,) the perturbed control points."""
    control: np.ndarray
    root_control: np.ndarray
    mask: np.ndarray


def perturb(policy, lo, hi, samples, sigma, sigma_root, rng):
    """``samples`` perturbed copies of ``policy``'s control points over the
    horizon frames [lo, hi] (sample 0 unperturbed)."""
    mask = affected_control(policy.knots, lo, hi)
    S, (M, k), r = samples, policy.control.shape, policy.root_control.shape[1]
    c = np.repeat(policy.control[None], S, axis=0)
    rc = np.repeat(policy.root_control[None], S, axis=0)
    m = int(mask.sum())
    if m and sigma > 0:
        c[1:, mask] += sigma * rng.standard_normal((S - 1, m, k))
    if m and sigma_root > 0:
        rc[1:, mask] += sigma_root * rng.standard_normal((S - 1, m, r))
    return SampleSet(c, rc, mask)


@dataclass(frozen=True)
class PlanResult:
    """One planning step: the committed ``policy``, ``best`` sample index,
    ``costs`` (S,) totals, ``nominal_cost``, ``wall`` (s), ``steps``
    rolled out (S x H)."""
    policy: object
    best: int
    costs: np.ndarray
    nominal_cost: float
    wall: float
    steps: int


class Planner:
    """Rollouts on a copy of ``task.model`` with ``plan_timestep``; one
    MjData per thread (``threads`` >= 1, a persistent mujoco.rollout pool
    when > 1).  Call :meth:`close` (or use as a context manager)."""

    def __init__(self, task, plan_timestep, threads=1):
        self.task = task
        self.model = copy.copy(task.model)
        self.model.opt.timestep = plan_timestep
        self.threads = int(threads)
        self.datas = [mujoco.MjData(self.model) for _ in range(self.threads)]
        self.pool = mj_rollout.Rollout(nthread=self.threads) if self.threads > 1 else None
        m = self.model
        self.nstate = mujoco.mj_stateSize(m, STATE)
        self.qpos_at = 1                                   # mjSTATE_FULLPHYSICS: time, qpos, qvel, ...
        self.qvel_at = 1 + m.nq

    def close(self):
        if self.pool is not None:
            self.pool.close()
            self.pool = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def rollout(self, state, control):
        """States (S, H, nstate) and sensordata (S, H, ns) of ``control``
        (S, H, nu) from ``state`` (nstate,)."""
        init = np.asarray(state, float).reshape(1, -1)
        ctrl = np.ascontiguousarray(control, float)
        warm = np.zeros((1, self.model.nv))            # every sample starts cold: independent of the thread
        if self.pool is not None:
            return self.pool.rollout(self.model, self.datas, init, ctrl, initial_warmstart=warm)
        return mj_rollout.rollout(self.model, self.datas[0], init, ctrl, initial_warmstart=warm)

    def plan(self, state, t, policy, settings, rng):
        """One max-selection step from ``state`` at sim time ``t`` (s)."""
        task, dt = self.task, self.model.opt.timestep
        H = max(1, int(round(settings.horizon / dt)))
        scale = task.fps / settings.slowdown                # frames per simulated second
        times = t + dt * np.arange(H)
        frames = times * scale
        sigma = settings.sigma if policy.space == "pca" else settings.joint_sigma
        samples = perturb(policy, frames[0], frames[-1] + dt * scale, settings.samples, sigma, settings.sigma_root,
                          rng)
        t0 = time.perf_counter()
        ctrl = policy.values(frames, samples.control, samples.root_control)       # (S, H, nu)
        states, sens = self.rollout(state, ctrl)
        # rollout state k is after step k, i.e. at time t + (k+1) dt
        after = frames + dt * scale
        q = states[:, :, self.qpos_at:self.qpos_at + self.model.nq]
        v = states[:, :, self.qvel_at:self.qvel_at + self.model.nv]
        hp = sens[:, :, task.hand_sensor[:, None] + np.arange(3)]
        op = sens[:, :, task.object_sensor[:, None] + np.arange(3)]
        terms = rollout_cost(q[:, :, task.object_qpos], task.object_target(after), hp, op, task.expected_at(after),
                             v[:, :, task.hand_dofs], settings.weights, dt)
        costs = terms.total
        costs = np.where(np.isfinite(costs), costs, np.inf)
        best = int(np.argmin(costs))
        wall = time.perf_counter() - t0
        chosen = policy.with_control(samples.control[best], samples.root_control[best])
        return PlanResult(chosen, best, costs, float(costs[0]), wall, settings.samples * H)
