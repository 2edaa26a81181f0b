# SPDX-License-Identifier: GPL-3.0-or-later
"""The hold test: would a solved grasp hold the object in MuJoCo?

``hold_test(scene, theta_solved, object_name, settings)`` on a built
:class:`~.scene.SimScene` (world space, metres, seconds):

1. **open**: solved poses penetrate slightly (and the collision hulls are a
   little larger than the skin: up to 12 mm on the default mug), so the
   grasp is opened along the pose Jacobian — the finger DOFs by the
   minimum-norm change that takes every penetrating contact out along its
   normal, the wrist backed off along the palm's contact normal — one
   small step per ``mj_fwdPosition`` collision check, until no hand hull
   touches the object (:func:`open_pose`).  Opening toward the rest pose
   in joint space does not work for a wrap: the default thumb's rest pose
   lies inside the mug;
2. **close** (object held in place, a kinematic weld): the position
   actuators are driven from the opened pose to the solved pose plus a
   squeeze of ``squeeze_m`` along the contact normals (finger targets
   ``theta_solved + J^+ (squeeze n)``, J the normal rows of the contact
   points' Jacobian over the finger DOFs; the wrist to where the palm
   touches plus the squeeze) over ``close_ramp`` of the phase; then the
   **grip**: the finger targets are reset to where the fingers stopped
   plus the same squeeze, so the grip force comes from the squeeze, not
   from how deep the solved pose sits inside the collision hulls;
3. release; **settle** under gravity; **lift** the wrist by ``lift_m``;
   **disturb**: the wrist fixed, gravity turned along each axis in turn.

Verdict per phase from the object's pose relative to the hand (the root
bone's body) against its pose at the release: ``held`` (moved <
``held_m`` and turned < ``held_deg``), ``slipped`` (more, still touching),
``dropped`` (no hand contact).  Between monitor / record samples the
simulation runs in ``mujoco.mj_step(model, data, n)`` C loops; only the
welded close phase steps one step at a time.
"""
import time

import mujoco
import numpy as np

from ...contact_edit.errors import ContactEditError
from .phases import (AXIS_DIRECTIONS, HoldResult, HoldSettings, PhaseResult, SimTrajectory, drift,
                     relative_pose, verdict)

__all__ = ["HoldResult", "HoldSettings", "PhaseResult", "SimTrajectory", "bounded_step", "hold_test", "open_pose",
           "squeeze_targets", "object_contacts"]


class _Stopped(Exception):
    pass


def _hand_geom_mask(model):
    """(ngeom,) bool: geoms of the hand (the hand's collision filter)."""
    from .objects import HAND_CONTYPE
    return model.geom_contype == HAND_CONTYPE


def object_contacts(model, data, body, hand_mask):
    """Hand-object contacts now: (n (k, 3) normals pointing from the hand
    into the object, pos (k, 3) world, dist (k,) m (< 0: penetration),
    hand geom ids (k,))."""
    k = data.ncon
    if k == 0:
        return np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0), np.zeros(0, np.int64)
    g = data.contact.geom[:k]
    gb = model.geom_bodyid[g]
    h1, h2 = hand_mask[g[:, 0]] & (gb[:, 1] == body), hand_mask[g[:, 1]] & (gb[:, 0] == body)
    sel = h1 | h2
    n = data.contact.frame[:k, :3].copy()
    n[h2] *= -1.0                                   # frame normal points from geom1 to geom2
    hand_geom = np.where(h1, g[:, 0], g[:, 1])
    return n[sel], data.contact.pos[:k][sel].copy(), data.contact.dist[:k][sel].copy(), hand_geom[sel]


def _finger_dofs(scene):
    root = set(np.asarray(scene.root_dofs, np.int64).tolist())
    return np.array([k for k in range(len(scene.dof_joint)) if k not in root], np.int64)


def _dof_bounds(scene):
    """(lo, hi) (D,) rig units: the DOF joints' ranges (unlimited: -inf, inf)."""
    m = scene.model
    lim = m.jnt_limited[scene.dof_joint].astype(bool)
    lo = np.where(lim, m.jnt_range[scene.dof_joint, 0] / scene.dof_scale, -np.inf)
    hi = np.where(lim, m.jnt_range[scene.dof_joint, 1] / scene.dof_scale, np.inf)
    return lo, hi


def _clip_theta(scene, theta):
    return np.clip(theta, *_dof_bounds(scene))


def _dof_jacobian(scene, data, point, body):
    """(3, D) d point / d theta over the rig DOFs: the scene's own
    ``dof_jacobian`` when it has one (a robot built from its file), else the
    DOF joints' columns plus, for coupled joints (mimic, four-bar loops),
    their columns times d q_coupled / d q_driver on the driver's column."""
    fn = getattr(scene, "dof_jacobian", None)
    if fn is not None:
        return fn(data, point, body)
    m = scene.model
    jacp = np.zeros((3, m.nv))
    mujoco.mj_jac(m, data, jacp, None, point, int(body))
    J = jacp[:, m.jnt_dofadr[scene.dof_joint]] * scene.dof_scale      # qpos = theta * dof_scale
    cj = np.asarray(getattr(scene, "coupled_joint", ()), np.int64)
    if len(cj):
        k = np.asarray(scene.coupled_dof, np.int64)
        x = data.qpos[scene.dof_qpos[k]]
        c = np.asarray(scene.coupled_poly, float)
        i = np.arange(1, c.shape[1])
        dq = (c[:, 1:] * i * x[:, None] ** (i - 1)).sum(axis=1)
        np.add.at(J.T, k, (jacp[:, m.jnt_dofadr[cj]] * dq).T * scene.dof_scale[k, None])
    return J


def _normal_rows(scene, data, n, pos, geom, dofs):
    """(k, len(dofs)) rows n_i . dp_i/dtheta over the rig DOFs ``dofs``: how
    fast each contact point moves along its normal per unit theta."""
    m = scene.model
    rows = np.empty((len(n), len(dofs)))
    for i in range(len(n)):                                   # one row per contact (tens)
        rows[i] = n[i] @ _dof_jacobian(scene, data, pos[i], m.geom_bodyid[geom[i]])[:, dofs]
    return rows


def _open_wrist_first(scene, data, theta, body, settings):
    """The first opening: (theta_open, base_open, retreat, palm normal), or
    None when it cannot clear the pose in ``open_iterations`` checks.  Each check
    (``mj_fwdPosition``) either backs the wrist off along the palm's
    contact normal (while the palm penetrates, or along the remaining
    contacts' normals when the fingers stop getting out: at their bounds)
    or moves the finger DOFs by the minimum-norm change J^+ b that takes
    every penetrating finger contact its depth + ``open_margin_m`` out
    along its normal (at most ``open_step_m`` per check), J the normal
    rows of the pose Jacobian.  ``data`` is used as scratch."""
    m, s = scene.model, settings
    mask, fingers = _hand_geom_mask(m), _finger_dofs(scene)
    root_body = scene.bone_body[scene.root_bone]
    th, retreat, normal = theta.copy(), np.zeros(3), np.zeros(3)
    last, stuck = np.inf, False
    for _ in range(s.open_iterations):
        base = np.concatenate([retreat, np.zeros(3)])
        data.qpos[:] = scene.qpos(th, base)
        mujoco.mj_fwdPosition(m, data)
        n, pos, dist, geom = object_contacts(m, data, body, mask)
        if len(dist) == 0:
            return th, base, retreat, normal
        palm = m.geom_bodyid[geom] == root_body
        stuck = (not palm.any()) and dist.min() > last - 0.1 * s.open_step_m    # fingers at their bounds
        last = dist.min()
        if stuck and len(fingers) and np.linalg.norm(n.sum(axis=0)) < 0.5 * len(n):
            stuck = False           # a pinch: opposed normals give the wrist no way out, open the fingers
        if palm.any() or stuck or len(fingers) == 0:
            w = n[palm] if palm.any() else n
            normal = w.sum(axis=0) / max(np.linalg.norm(w.sum(axis=0)), 1e-12)
            retreat = retreat - min(s.open_step_m, s.open_margin_m - dist.min()) * normal
            continue
        A = _normal_rows(scene, data, n, pos, geom, fingers)
        b = np.clip(dist - s.open_margin_m, -s.open_step_m, 0.0)
        dtheta, *_ = np.linalg.lstsq(A, b, rcond=1e-3)
        th[fingers] += dtheta
        th = _clip_theta(scene, th)
    return None


def bounded_step(A, b, lower, upper, scale):
    """The bounded damped least-squares step x of A x = b: lower <= x <=
    upper, damping ``scale`` (per unit of x) on each x (the minimum-norm
    change when the rows can be met).  The openings' step: the fallback
    here and ``assets.motion.push_out``."""
    from scipy.optimize import lsq_linear
    M = np.vstack([A, np.diag(scale)])
    return lsq_linear(M, np.concatenate([b, np.zeros(len(scale))]), bounds=(lower, upper + 1e-15),
                      lsmr_tol="auto").x


def _open_least_squares(scene, data, theta, body, settings):
    """The fallback opening, or None: every check takes every contact the
    hand hulls see within ``open_margin_m + open_step_m`` (their collision
    margin widened meanwhile, then restored) toward ``open_margin_m`` of
    clearance, at most ``open_step_m`` per check, by one bounded damped
    least-squares step over the finger DOFs and the wrist's translation
    (the joint ranges hold; 1 cm of wrist motion is damped as 1 rad of a
    finger).  Opposed contacts seen one side at a time (a fingertip pinch:
    one tip inside, the other just out) open the fingers, where the first
    opening sends the wrist back and forth between them."""
    m, s = scene.model, settings
    mask, fingers = _hand_geom_mask(m), _finger_dofs(scene)
    lo, hi = _dof_bounds(scene)
    th, retreat = _clip_theta(scene, np.asarray(theta, float)).copy(), np.zeros(3)
    margin0 = m.geom_margin.copy()
    damp = np.concatenate([np.full(len(fingers), 0.05 * s.open_step_m), np.full(3, 5.0 * s.open_step_m)])
    try:
        for _ in range(s.open_iterations):
            base = np.concatenate([retreat, np.zeros(3)])
            data.qpos[:] = scene.qpos(th, base)
            m.geom_margin[mask] = s.open_margin_m + s.open_step_m
            mujoco.mj_fwdPosition(m, data)
            n, pos, dist, geom = object_contacts(m, data, body, mask)
            if len(dist) == 0 or dist.min() >= 0.0:
                m.geom_margin[:] = margin0
                mujoco.mj_fwdPosition(m, data)
                if len(object_contacts(m, data, body, mask)[2]) == 0:
                    norm = float(np.linalg.norm(retreat))
                    return th, base, retreat, (-retreat / norm if norm > 0 else np.zeros(3))
            b = np.clip(s.open_margin_m - dist, 0.0, s.open_step_m)      # clearance to gain per contact
            A = np.hstack([-_normal_rows(scene, data, n, pos, geom, fingers), -n])    # d clearance / d x
            x = bounded_step(A, b, np.concatenate([np.minimum(lo[fingers] - th[fingers], 0.0),
                                                    np.full(3, -s.open_step_m)]),
                              np.concatenate([np.maximum(hi[fingers] - th[fingers], 0.0),
                                              np.full(3, s.open_step_m)]), damp)
            th[fingers] += x[:len(fingers)]
            retreat = retreat + x[len(fingers):]
            th = _clip_theta(scene, th)
    finally:
        m.geom_margin[:] = margin0
    return None


def open_pose(scene, data, theta, body, settings):
    """(theta_open (D,), base_open (6,), retreat (3,) m, retreat normal (3,)):
    the grasp opened along the pose Jacobian until no hand hull penetrates
    the object: the wrist-first opening (:func:`_open_wrist_first`), and
    where it cannot clear the pose, the least-squares opening
    (:func:`_open_least_squares`).  ``data`` is used as scratch."""
    for opening in (_open_wrist_first, _open_least_squares):
        out = opening(scene, data, theta, body, settings)
        if out is not None:
            return out
    raise ContactEditError(f"Hold test: the hand cannot be opened clear of the object in "
                           f"{settings.open_iterations} steps (it is too deep inside it); move the hand out "
                           "of the object, or solve the grasp again")


def squeeze_targets(scene, data, theta, body, settings):
    """Finger targets theta + J^+ (squeeze n): the minimum-norm DOF change
    moving every finger contact point of the pose ``theta`` (already in
    ``data`` after ``mj_fwdPosition``) ``squeeze_m`` into the object along
    its contact normal."""
    m = scene.model
    fingers = _finger_dofs(scene)
    n, pos, _, geom = object_contacts(m, data, body, _hand_geom_mask(m))
    keep = m.geom_bodyid[geom] != scene.bone_body[scene.root_bone]
    out = theta.copy()
    if not keep.any() or len(fingers) == 0:
        return out
    A = _normal_rows(scene, data, n[keep], pos[keep], geom[keep], fingers)
    dtheta, *_ = np.linalg.lstsq(A, np.full(len(A), settings.squeeze_m), rcond=1e-3)
    out[fingers] += dtheta
    return _clip_theta(scene, out)


def _smooth(u):
    u = np.clip(u, 0.0, 1.0)
    return u * u * (3.0 - 2.0 * u)


def hold_test(scene, theta_solved, object_name, settings=None, progress=None, stop=None, record=True):
    """Run the hold test of the grasp ``theta_solved`` (D,) on the free
    object ``object_name`` of ``scene``.  ``progress(fraction)`` is called
    between samples, ``stop()`` returning True ends the test early (the
    result then has ``stopped``).  ``record``: sample a
    :class:`SimTrajectory` at ``settings.record_fps``.  The scene's model
    options are restored and ``scene.data`` is left untouched (the test runs
    on its own MjData).  Returns a :class:`HoldResult`."""
    s = (HoldSettings() if settings is None else settings).check()
    if object_name not in scene.object_qpos:
        known = sorted(scene.object_qpos)
        raise ContactEditError(f"Hold test: {object_name!r} is not a free object of the scene "
                               f"(free objects: {known or 'none'})")
    theta = np.asarray(theta_solved, float).reshape(-1)
    if theta.shape != (len(scene.dof_joint),) or not np.isfinite(theta).all():
        raise ContactEditError(f"Hold test: the pose needs {len(scene.dof_joint)} finite values")
    m = scene.model
    d = mujoco.MjData(m)
    body, oq = scene.object_body[object_name], scene.object_qpos[object_name]
    ov = int(m.jnt_dofadr[m.body_jntadr[body]])
    mask = _hand_geom_mask(m)
    hand_body = scene.bone_body[scene.root_bone]
    t0 = time.perf_counter()
    theta = _clip_theta(scene, theta)
    mujoco.mj_resetData(m, d)
    d.qpos[:] = scene.qpos(theta)
    mujoco.mj_fwdPosition(m, d)
    close = squeeze_targets(scene, d, theta, body, s)
    target = close
    th_open, base_open, retreat, palm_n = open_pose(scene, d, theta, body, s)
    base_touch = base_open.copy()
    base_touch[:3] += s.squeeze_m * palm_n if retreat.any() else 0.0
    t_open = time.perf_counter() - t0

    mujoco.mj_resetData(m, d)
    d.qpos[:] = scene.qpos(th_open, base_open)
    d.ctrl[:] = scene.ctrl(th_open, base_open)
    mujoco.mj_forward(m, d)
    obj0 = d.qpos[oq:oq + 7].copy()
    dt = m.opt.timestep
    plan = s.phase_plan()
    ends = np.cumsum([int(round(dur / dt)) for _, dur in plan]).astype(int)
    total = int(ends[-1])
    rec = []
    if record and s.record_fps is not None:
        rec = [int(round(k / s.record_fps / dt)) for k in range(int(np.floor(total * dt * s.record_fps + 1e-9)) + 1)]
    monitor = max(1, int(round(s.monitor_s / dt)))
    samples = np.unique(np.concatenate([np.arange(0, total + 1, monitor), rec, ends, [0, total]]).astype(int))
    rec_set = set(rec)
    frames = [(0, d.qpos.copy())] if 0 in rec_set else []
    gravity = m.opt.gravity.copy()
    g_mag = float(np.linalg.norm(gravity)) if s.disturb_accel is None else float(s.disturb_accel)
    lift_base = base_touch.copy()
    lift_base[2] += s.lift_m
    ramp = max(1, int(round(s.close_ramp * s.close_s / dt)))
    phases, ref, stopped, step = [], None, False, 0
    t1 = time.perf_counter()
    try:
        for pi, (name, _) in enumerate(plan):
            begin, end, pen = step, int(ends[pi]), 0.0
            if name == "settle":
                d.ctrl[:] = scene.ctrl(target, base_touch)
            elif name.startswith("disturb"):
                d.ctrl[:] = scene.ctrl(target, lift_base)
                m.opt.gravity[:] = g_mag * np.asarray(AXIS_DIRECTIONS[name.split()[1]], float)
            while step < end:
                nxt = int(min(end, samples[np.searchsorted(samples, step, side="right")]))
                if name == "close":
                    for k in range(step, nxt):                   # the welded object: one step at a time
                        if k < ramp:
                            u = (k + 1) / ramp
                            d.ctrl[:] = scene.ctrl(th_open + u * (close - th_open),
                                                   base_open + u * (base_touch - base_open))
                        elif k == ramp:                          # grip: squeeze from where the fingers stopped
                            mujoco.mj_fwdPosition(m, d)
                            target = squeeze_targets(scene, d, scene.theta_of(d), body, s)
                            d.ctrl[:] = scene.ctrl(target, base_touch)
                        mujoco.mj_step(m, d)
                        d.qpos[oq:oq + 7] = obj0
                        d.qvel[ov:ov + 6] = 0.0
                    mujoco.mj_forward(m, d)
                else:
                    if name == "lift":
                        u = _smooth((nxt - begin) / max(1, end - begin))
                        d.ctrl[:] = scene.ctrl(target, base_touch + u * (lift_base - base_touch))
                    mujoco.mj_step(m, d, nxt - step)
                step = nxt
                _, _, dist, _ = object_contacts(m, d, body, mask)
                pen = max(pen, float(-dist.min()) if len(dist) else 0.0)
                if step in rec_set:
                    frames.append((step, d.qpos.copy()))
                if progress is not None:
                    progress(step / max(total, 1))
                if stop is not None and stop():
                    raise _Stopped
            now = relative_pose(d.xpos[hand_body], d.xmat[hand_body], d.xpos[body], d.xmat[body])
            ref = now if ref is None else ref                    # the object in the hand at the release
            disp, rot = drift(ref, now)
            k = len(object_contacts(m, d, body, mask)[2])
            phases.append(PhaseResult(name, verdict(disp, rot, k, s), disp, rot, k, pen, begin * dt, step * dt))
    except _Stopped:
        stopped = True
    finally:
        m.opt.gravity[:] = gravity
    t_sim = time.perf_counter() - t1
    traj = None
    if record and s.record_fps is not None:
        traj = _trajectory(scene, frames, dt)
    sim_s = step * dt
    timings = {"open_s": t_open, "simulate_s": t_sim, "total_s": time.perf_counter() - t0,
               "simulated_s": sim_s, "realtime_factor": sim_s / max(t_sim, 1e-9)}
    held = (not stopped) and len(phases) == len(plan) and all(p.verdict == "held" for p in phases)
    fingers = _finger_dofs(scene)
    opened = float(np.abs(th_open - theta)[fingers].max()) if len(fingers) else 0.0
    return HoldResult(phases, held, timings, traj, opened, float(np.linalg.norm(retreat)), stopped)


def _trajectory(scene, frames, dt):
    Q = np.array([q for _, q in frames]) if frames else np.zeros((0, scene.model.nq))
    times = np.array([k * dt for k, _ in frames])
    theta = Q[:, scene.dof_qpos] / scene.dof_scale
    objects = {name: Q[:, a:a + 7].copy() for name, a in scene.object_qpos.items()}
    return SimTrajectory(times, theta, Q[:, scene.base_qpos].copy(), Q, objects)
