# SPDX-License-Identifier: GPL-3.0-or-later
"""ContactMPC (thesis ch. 7, issue 16): PCA curves (Eq. 7.3), predictive
sampling, the cost (Eq. 7.2), time to failure, the doorknob model and a
short controller run.  Real MuJoCo, real rollouts."""
import copy
import threading

import mujoco
import numpy as np
import pytest

from contact_edit_ext.assets import mpc_tasks
from contact_edit_ext.contact_edit.errors import ContactEditError
from contact_edit_ext.solvers.retarget.spline import basis_matrix, fit
from contact_edit_ext.solvers.sim import mpc
from contact_edit_ext.solvers.sim.mpc.sampling import STATE


@pytest.fixture(scope="module")
def task():
    """The doorknob task with its scripted demonstration (the numbers below are that demonstration's;
    the retargeted default is tested in test_mpc_doorknob_demo.py)."""
    return mpc_tasks.doorknob_task(demo="scripted")


@pytest.fixture(scope="module")
def motion():
    """A correlated 8-DOF motion (2 root + 6 hand DOFs driven by 2 synergies
    plus a small independent part), fitted like a retargeting result."""
    rng = np.random.default_rng(3)
    t = np.linspace(0, 1, 90)
    syn = np.column_stack([np.sin(2 * np.pi * t), t ** 2])
    hand = syn @ rng.normal(size=(2, 6)) + 0.01 * np.cos(5 * np.pi * t)[:, None] * rng.normal(size=6)
    root = np.column_stack([0.3 * t, np.cos(t)])
    return fit(np.column_stack([root, hand]), n_control=20)


# --- PCA curves ------------------------------------------------------------------------------------------

def test_pca_all_components_reconstruct_the_motion(motion):
    pol = mpc.pca_curves(motion, root=[0, 1])
    f = np.linspace(0, motion.domain[1], 301)
    assert np.abs(pol.values(f) - motion.evaluate(f)).max() < 1e-10
    assert pol.components.shape == (6, 6) and pol.n_control == motion.n_control
    assert np.allclose(pol.components @ pol.components.T, np.eye(6), atol=1e-12)
    assert abs(pol.explained.sum() - 1) < 1e-12 and (np.diff(pol.explained) <= 1e-15).all()
    # two synergies carry nearly all the variance; k=2 reconstructs to the small independent part
    err = [np.abs(mpc.pca_curves(motion, [0, 1], k).values(f) - motion.evaluate(f)).max() for k in (1, 2, 6)]
    assert err[0] > 0.05 and err[1] < 0.03 and err[2] < 1e-10
    assert pol.explained[:2].sum() > 0.99


def test_eq_7_3_round_trip(motion):
    pol = mpc.pca_curves(motion, root=[0, 1])
    f = np.array([0.0, 13.3, 50.5, motion.domain[1]])
    B = basis_matrix(motion.knots, f)
    u = (pol.components.T @ (B @ pol.control).T).T + pol.mean                    # Eq. 7.3
    assert np.allclose(u, motion.evaluate(f)[:, 2:], atol=1e-10)
    # the PC control points are the retargeted ones projected: the fit is exact on the same knots
    assert np.allclose(pol.control, (motion.control[:, 2:] - pol.mean) @ pol.components.T, atol=1e-9)
    assert np.array_equal(pol.root_control, motion.control[:, :2])
    joint = mpc.joint_curves(motion, root=[0, 1])
    assert np.abs(joint.values(f) - motion.evaluate(f)).max() < 1e-12
    # a batch of control points: one curve set per sample
    batch = pol.values(f, np.stack([pol.control, pol.control + 1.0]), np.stack([pol.root_control] * 2))
    assert batch.shape == (2, 4, 8)
    assert np.allclose(batch[1, :, 2:] - batch[0, :, 2:], pol.components.sum(axis=0), atol=1e-10)


# --- sampling --------------------------------------------------------------------------------------------

@pytest.mark.parametrize("window", [(0.0, 5.0), (12.2, 30.0), (40.0, 95.0), (88.0, 89.0), (100.0, 120.0)])
def test_perturbed_control_points_are_those_whose_support_meets_the_horizon(motion, window):
    lo, hi = window
    mask = mpc.affected_control(motion.knots, lo, hi)
    x = np.linspace(min(lo, motion.domain[1]), min(hi, motion.domain[1]), 4001)
    dense = (basis_matrix(motion.knots, x) != 0).any(axis=0)
    assert np.array_equal(mask, dense)
    assert 1 <= mask.sum() < motion.n_control
    pol = mpc.pca_curves(motion, root=[0, 1])
    s = mpc.perturb(pol, lo, hi, 16, 0.5, 0.0, np.random.default_rng(1))
    assert np.array_equal(s.control[0], pol.control)                       # the nominal is sample 0
    changed = (s.control != pol.control[None]).any(axis=(0, 2))
    assert np.array_equal(changed, mask)
    assert (s.root_control == pol.root_control[None]).all()                # root sigma 0
    assert 0.8 < (s.control[1:, mask] - pol.control[mask]).std() / 0.5 < 1.2


def test_committed_plan_never_costs_more_than_the_nominal(task):
    s = mpc.BUDGET.replace(samples=8, horizon=0.2, threads=2)
    model = copy.copy(task.model)
    data = mujoco.MjData(model)
    data.qpos[:] = task.qpos0
    scale = task.fps / s.slowdown
    for _ in range(1500):                                                 # into the grasp
        data.ctrl[:] = task.spline.evaluate([data.time * scale])[0]
        mujoco.mj_step(model, data)
    state = np.empty(mujoco.mj_stateSize(model, STATE))
    mujoco.mj_getState(model, data, state, STATE)
    pol = mpc.pca_curves(task.spline, task.root)
    with mpc.Planner(task, s.plan_timestep, s.threads) as planner:
        plan = planner.plan(state, data.time, pol, s, np.random.default_rng(5))
        # the nominal's cost, rolled out again on one thread, is costs[0]
        H = int(round(s.horizon / s.plan_timestep))
        frames = (data.time + s.plan_timestep * np.arange(H)) * scale
        st, sens = planner.rollout(state, pol.values(frames)[None])
    assert plan.costs.shape == (8,) and np.isfinite(plan.costs).all()
    assert plan.costs[plan.best] <= plan.nominal_cost == plan.costs[0]
    assert plan.costs.max() > plan.costs.min()                            # the samples differ
    q = st[0, :, 1:1 + model.nq]
    after = frames + s.plan_timestep * scale
    e = q[:, task.object_qpos] - task.object_target(after)
    assert plan.costs[0] >= s.weights.object * (e * e).sum() * s.plan_timestep - 1e-12
    if plan.best:
        assert not np.array_equal(plan.policy.control, pol.control)
    assert plan.steps == 8 * H


def test_rollout_matches_a_python_mj_step_loop_and_threads(task):
    """mujoco.rollout from a state equals mj_step from it, bit for bit (cold warmstart), on 1 or 2 threads."""
    pol = mpc.pca_curves(task.spline, task.root)
    frames = 30.0 + 0.15 * np.arange(12)
    smp = mpc.perturb(pol, frames[0], frames[-1], 3, 0.4, 0.0, np.random.default_rng(2))
    ctrl = pol.values(frames, smp.control, smp.root_control)
    with mpc.Planner(task, 0.01, 1) as one, mpc.Planner(task, 0.01, 2) as two:
        m, d = one.model, one.datas[0]
        d.qpos[:] = task.qpos0
        d.qpos[task.model.joint("wrist_ty").qposadr[0]] = 0.0
        mujoco.mj_forward(m, d)
        state = np.empty(one.nstate)
        mujoco.mj_getState(m, d, state, STATE)
        a, _ = one.rollout(state, ctrl)
        b, _ = two.rollout(state, ctrl)
        loop = np.empty_like(a)
        for s_ in range(3):
            mujoco.mj_setState(m, d, state, STATE)
            d.qacc_warmstart[:] = 0.0
            for h in range(12):
                d.ctrl[:] = ctrl[s_, h]
                mujoco.mj_step(m, d)
                mujoco.mj_getState(m, d, loop[s_, h], STATE)
    assert np.array_equal(a, loop) and np.array_equal(a, b)
    assert np.abs(a[1] - a[0]).max() > 1e-4                                # the samples differ


# --- cost ------------------------------------------------------------------------------------------------

def test_cost_terms_against_hand_computed_values():
    w = mpc.CostWeights(object=2.0, contact=10.0, velocity=0.5)
    q_obj = np.array([[[0.1, 0.0], [0.3, 0.2]]])                          # S=1, H=2, n_o=2
    target = np.array([[0.0, 0.0], [0.1, 0.1]])
    hp = np.zeros((1, 2, 2, 3))
    op = np.zeros((1, 2, 2, 3))
    hp[0, 0, 0] = [0.01, 0, 0]       # active, 1 cm
    hp[0, 0, 1] = [0, 0.5, 0]        # inactive at step 0
    hp[0, 1, 1] = [0, 0.02, 0.02]    # active
    active = np.array([[True, False], [True, True]])
    vel = np.array([[[1.0, -1.0], [0.0, 2.0]]])
    c = mpc.rollout_cost(q_obj, target, hp, op, active, vel, w, dt=0.01)
    assert c.object[0] == pytest.approx(2.0 * (0.01 + 0.04 + 0.01) * 0.01)
    assert c.contact[0] == pytest.approx(10.0 * (1e-4 + 8e-4) * 0.01)
    assert c.velocity[0] == pytest.approx(0.5 * (1 + 1 + 4) * 0.01)
    assert c.total[0] == pytest.approx(c.object[0] + c.contact[0] + c.velocity[0])
    with pytest.raises(ContactEditError, match="cost weight contact"):
        mpc.CostWeights(contact=-1.0)


# --- time to failure -------------------------------------------------------------------------------------

def _run(gap_ms, expected=8, start_ms=1000, total_ms=4000):
    dt = 0.001
    t = dt * np.arange(1, total_ms + 1)
    contact = np.ones(total_ms, bool)
    contact[start_ms:start_ms + gap_ms] = False
    n = np.zeros(total_ms, int)
    n[500:3500] = expected
    return mpc.time_to_failure(t, contact, n, dt)


def test_time_to_failure_on_synthetic_contact_sequences():
    r = _run(300)
    assert r.failed and r.fail_time == pytest.approx(1.001)
    assert r.first == pytest.approx(0.501) and r.last == pytest.approx(3.5)
    assert r.percent == pytest.approx(100 * 0.5 / 2.999, abs=1e-9)
    assert not _run(299).failed and _run(299).percent == 100.0
    assert not _run(500, expected=6).failed                                # "more than six"
    assert _run(300, expected=7).failed
    # a gap outside the expected span does not count; before the span the TTF is 0 %
    assert not _run(400, start_ms=3600).failed
    r = _run(600, start_ms=200)
    assert r.failed and r.fail_time == pytest.approx(0.501) and r.percent == 0.0
    with pytest.raises(ContactEditError, match="differ in length"):
        mpc.time_to_failure([0.0, 1.0], [True], [1, 1], 0.001)


# --- the doorknob model ----------------------------------------------------------------------------------

def _pull(knob_deg, torque=1.5, seconds=0.6):
    m = mpc_tasks.build_spec(hand=False).compile()
    d = mujoco.MjData(m)
    door, knob = m.joint("door"), m.joint("knob")
    for _ in range(int(seconds / m.opt.timestep)):
        d.qpos[knob.qposadr[0]], d.qvel[knob.dofadr[0]] = np.radians(knob_deg), 0.0     # the hand holds the knob
        d.qfrc_applied[door.dofadr[0]] = torque                                          # pulling the door open
        mujoco.mj_step(m, d)
    return np.degrees(d.qpos[door.qposadr[0]])


def test_doorknob_latch_holds_below_the_latch_angle_and_opens_above():
    latch = np.degrees(mpc_tasks.latch_angle())
    assert 30 < latch < 40
    for held in (0.0, 20.0, -20.0, latch - 3):
        assert _pull(held) < 1.5                                           # the lever hits the strike
    for free in (latch + 3, 60.0, -60.0):
        assert _pull(free) > 20.0                                          # swings open


def test_doorknob_task_demonstration(task):
    assert task.model.nu == 22 and task.spline.n_dofs == 22 and list(task.root) == list(range(6))
    assert len(task.hand_sensor) > 6                                       # > six expected contacts in the grasp
    assert task.spline.info["rms"].max() < 0.01
    frames = np.arange(task.n_frames)
    assert not task.expected[0].any() and task.expected[-1].all()
    assert np.degrees(task.object_demo[-1]) == pytest.approx([35.0, 60.0])
    # the demonstrated contact points coincide at the grasp (closest points within the reach)
    m = copy.copy(task.model)
    d = mujoco.MjData(m)
    f = int(round(mpc_tasks.PHASES["grasp"][1] * task.fps))
    mpc_tasks._set_pose(m, d, task.spline.evaluate([f])[0], task.object_demo[f])
    xyz = np.arange(3)
    gap = d.sensordata[task.hand_sensor[:, None] + xyz] - d.sensordata[task.object_sensor[:, None] + xyz]
    assert np.linalg.norm(gap, axis=1).max() < mpc_tasks.CONTACT_REACH + 0.004
    # every chain just touches the knob at the grasp (the kinematic demonstration: no squeeze)
    theta, _ = mpc_tasks.demonstration(closing=mpc_tasks.touch_closing(m))
    mpc_tasks._set_pose(m, d, theta[f], (0.0, 0.0))
    fromto, knob = np.zeros(6), [m.geom("knob_rim").id, m.geom("knob_stem").id]
    for chain in mpc_tasks.CHAINS:
        geoms = [g for g in task.hand_geoms if m.body(m.geom_bodyid[g]).name.startswith("hand/" + chain)]
        gap = min(mujoco.mj_geomDistance(m, d, g, k, 0.1, fromto) for g in geoms for k in knob)
        assert 0 < gap < 2e-4, chain
    assert len(frames) == task.expected.shape[0] == len(theta)


def test_the_touch_only_demonstration_fails_open_loop_and_a_squeeze_completes():
    """The kinematic demonstration (fingers touch, no squeeze) slips on the knob when replayed open loop;
    3 % more closing turns the knob past the latch and opens the door: there is something to plan."""
    open_loop = mpc.BUDGET.replace(samples=2, sigma2=0.0, horizon=0.01, threads=1)
    touch = mpc.track(mpc_tasks.doorknob_task(demo="scripted"), open_loop)
    squeeze = mpc.track(mpc_tasks.doorknob_task(squeeze=0.03, demo="scripted"), open_loop)
    assert not touch.completion["completed"] and touch.completion["knob_max_deg"] < 20
    assert touch.ttf.failed and touch.ttf.percent < 50
    assert squeeze.completion["completed"] and squeeze.completion["door_max_deg"] > 30
    assert not squeeze.ttf.failed and squeeze.ttf.percent == 100.0
    assert (touch.best == 0).all()                                         # identical samples: the nominal


# --- the controller --------------------------------------------------------------------------------------

def test_short_controller_run_advances_and_is_deterministic(task):
    s = mpc.BUDGET.replace(samples=4, horizon=0.1, replan_ms=50.0, threads=2, seed=7)
    calls = []
    a = mpc.track(task, s, progress=lambda done, total: calls.append((done, total)), duration=0.4)
    b = mpc.track(task, s, duration=0.4)
    assert len(a.time) == 400 and a.time[-1] == pytest.approx(0.4)
    assert np.array_equal(a.qpos, b.qpos) and np.array_equal(a.best, b.best)
    assert len(a.plan_wall) == 8 and calls[-1] == (400, 400)
    assert (a.plan_cost <= a.nominal_cost).all()
    ty = task.model.joint("wrist_ty").qposadr[0]
    wrist, target = a.qpos[:, ty], a.ctrl[:, 1]
    assert wrist[-1] - wrist[0] > 0.01                                     # the approach moved the hand
    assert abs(wrist[-1] - target[-1]) < 0.01                              # towards the demonstration
    assert a.rollout_steps == 8 * 4 * 10 and a.realtime_factor > 0
    stop = threading.Event()
    stop.set()
    c = mpc.track(task, s, stop=stop, duration=0.4)
    assert c.stopped and len(c.time) == 0
    later = threading.Event()                                              # Esc after the second plan
    d = mpc.track(task, s, progress=lambda done, total: done >= 100 and later.set(), stop=later, duration=0.4)
    assert d.stopped and len(d.time) == 100 and np.array_equal(d.qpos, a.qpos[:100])


@pytest.mark.parametrize("bad, message", [
    (dict(samples=1), "samples"), (dict(space="dof"), "sampling space"), (dict(horizon=0.001), "shorter than one"),
    (dict(sigma2=-0.1), "sigma2"), (dict(replan_ms=0.0), "replan_ms"), (dict(threads=0), "threads"),
    (dict(slowdown=float("nan")), "slowdown"), (dict(components=0), "components")])
def test_bad_settings_are_refused(bad, message):
    with pytest.raises(ContactEditError, match=message):
        mpc.MPCSettings(**bad)


def test_bad_inputs_are_refused(task, motion):
    with pytest.raises(ContactEditError, match="MPCTask"):
        mpc.track("door", mpc.BUDGET)
    with pytest.raises(ContactEditError, match="MPCSettings"):
        mpc.track(task, {"samples": 8})
    with pytest.raises(ContactEditError, match="principal components"):
        mpc.pca_curves(motion, [0, 1], k=7)
    with pytest.raises(ContactEditError, match="Root DOF"):
        mpc.pca_curves(motion, [9])
    with pytest.raises(ContactEditError, match="CubicSpline"):
        mpc.pca_curves(np.zeros((10, 3)), [0])


def test_thesis_and_budget_settings():
    t = mpc.THESIS
    assert (t.samples, t.horizon, t.sim_timestep, t.plan_timestep, t.sigma2, t.sigma_root) == (128, 2.5, 0.001, 0.01,
                                                                                            0.2, 0.0)
    assert 5 <= t.slowdown <= 10 and t.space == "pca" and t.joint_sigma == pytest.approx(np.pi / 3)
    # 100 plans per simulated second x 128 x 250 steps x 100 us on 2 threads
    assert t.estimate(1.0, 1e-4) == pytest.approx(160.0)
    b = mpc.BUDGET
    per_second = [s.samples * s.horizon / s.plan_timestep * (1000 / s.replan_ms) for s in (b, t)]
    assert per_second == pytest.approx([32000, 3200000])  # sample-steps per sim second
