# SPDX-License-Identifier: GPL-3.0-or-later
"""A ContactMPC task (:class:`.task.MPCTask`) from a retargeting result.

Inputs: a ``solvers.retarget.pipeline.RetargetResult`` (its ``spline``,
one column per rig DOF, x = frame index 0..F-1 of ``frames``, and its
per-frame transferred ``contacts``), the :class:`~solvers.sim.scene.SimScene`
of the target rig and the object (``build_scene``, posed with the object
where it is at the result's first frame), the rig, the object's name and
its rigid world matrices per result frame (world <- object frame, scale
removed: the frame the contacts' object points are in).  World frame,
metres, radians.

* **Actuators**: the scene's actuators are the rig DOFs' position
  actuators plus the six of the floating base (``hand.base``: slides X, Y,
  Z, hinges X, Y, Z).  The task's spline has one column per actuator in
  actuator order: a DOF's column is its retargeted curve times the
  joint's qpos scale; the base's six columns are 0 (the retargeted root
  motion is on the root bone's own DOFs).  The root (the columns that
  follow their spline, σ_root = 0 by default) = the root bone's DOFs and
  the base.  A rig whose root bone has no DOFs is held at the base.
* **Object**: q_o = the object's free joint (position m + quaternion w x y
  z), the demonstration ``X(f) = M(f) M(0)^-1 X0`` (X0 its body pose in the
  scene), quaternion signs kept continuous.
* **Expected contacts**: all transferred contacts of all frames, each a
  (hand point, object point) pair, are down-sampled to at most
  ``max_pairs`` representatives by farthest-point sampling on (hand point
  posed at frame 0, object point) (6-vectors, m); every contact goes to its
  nearest representative, and pair p is expected at frame f when a contact
  of frame f went to it.  A pair's hand point becomes a site on the body of
  its dominant bone (posed at the representative's frame, expressed in the
  bone body's frame), its object point a site on the object body; each
  site gets a framepos sensor.
* **Completion**: the final object pose against the demonstration's last
  (``final_position_error_m``, ``final_rotation_error_deg``); ``followed``
  when within ``FOLLOW_M`` and ``FOLLOW_DEG``.
"""
from dataclasses import dataclass

import mujoco
import numpy as np

from ....contact_edit.errors import ContactEditError
from ...retarget.spline import CubicSpline
from .task import MPCTask

MAX_PAIRS = 32
FOLLOW_M, FOLLOW_DEG = 0.02, 20.0


@dataclass(frozen=True)
class TrackMap:
    """How the task's model maps back to the rig: ``dof_qpos`` (D,) and
    ``dof_scale`` (D,) (theta = qpos[dof_qpos] / dof_scale), ``base_qpos``
    (6,), ``object_qpos`` the object's 7 qpos addresses, ``pairs`` the
    number of expected pairs, ``contacts`` the contacts they stand for,
    ``picks`` (P,) each pair's contact in the result's contacts stacked
    frame by frame."""
    dof_qpos: np.ndarray
    dof_scale: np.ndarray
    base_qpos: np.ndarray
    object_qpos: np.ndarray
    pairs: int
    contacts: int
    picks: np.ndarray = None

    def theta(self, qpos):
        """(N, D) rig poses of qpos rows (N, nq)."""
        return np.asarray(qpos)[:, self.dof_qpos] / self.dof_scale

    def base(self, qpos):
        return np.asarray(qpos)[:, self.base_qpos]

    def object_pose(self, qpos):
        """(N, 7) object body poses (position, quaternion w x y z)."""
        return np.asarray(qpos)[:, self.object_qpos]


def _quat(R):
    q = np.empty(4)
    mujoco.mju_mat2Quat(q, np.ascontiguousarray(R, float).reshape(-1))
    return q


def _pose(p):
    """(4, 4) of a pose (7,)."""
    R = np.empty(9)
    mujoco.mju_quat2Mat(R, np.asarray(p[3:7], float) / np.linalg.norm(p[3:7]))
    M = np.eye(4)
    M[:3, :3], M[:3, 3] = R.reshape(3, 3), p[:3]
    return M


def object_trajectory(X0, matrices):
    """(F, 7) body poses ``M(f) M(0)^-1 X0`` with continuous quaternion signs
    (the first one's sign as X0's quaternion ``X0q``); X0 (4, 4)."""
    M = np.asarray(matrices, float)
    rel = M @ np.linalg.inv(M[0])
    X = rel @ X0
    q = np.array([_quat(x[:3, :3]) for x in X])
    q0 = _quat(X0[:3, :3])
    sign = np.sign(np.einsum("fi,fi->f", q[1:], q[:-1]))
    sign = np.cumprod(np.concatenate([[np.sign(q[0] @ q0) or 1.0], np.where(sign == 0, 1.0, sign)]))
    return np.column_stack([X[:, :3, 3], q * sign[:, None]])


def farthest_points(X, k):
    """Indices of ``k`` rows of X (n, d) by farthest-point sampling from row
    0 (deterministic), and the index of each row's nearest pick (n,)."""
    n = len(X)
    k = min(k, n)
    picks = [0]
    d = np.linalg.norm(X - X[0], axis=1)
    for _ in range(k - 1):
        i = int(np.argmax(d))
        if d[i] <= 0:
            break
        picks.append(i)
        d = np.minimum(d, np.linalg.norm(X - X[i], axis=1))
    picks = np.array(picks, np.int64)
    nearest = np.argmin(np.linalg.norm(X[:, None] - X[picks][None], axis=2), axis=1)
    return picks, nearest


def _check(result, sim, rig, object_name, matrices):
    if getattr(result, "spline", None) is None:
        raise ContactEditError("The retargeting result has no fitted curves: run Retarget (or Fit Curves) first")
    if getattr(result, "contacts", None) is None:
        raise ContactEditError("The retargeting result has no transferred contacts: run Retarget first")
    if object_name not in sim.object_qpos:
        raise ContactEditError(f"{object_name} is not a free object of the MuJoCo scene")
    missing = [d.name for d in rig.dofs if d.name not in result.dof_names]
    if missing:
        raise ContactEditError(f"The retargeting result was made for another rig: it lacks the DOFs "
                               f"{missing[:3]} of this one")
    F = len(result.frames)
    M = np.asarray(matrices, float)
    if M.shape != (F, 4, 4) or not np.isfinite(M).all():
        raise ContactEditError(f"Need the object's world matrix at each of the {F} retargeted frames")
    if sim.spec is None:
        raise ContactEditError("The MuJoCo scene has no spec: build it from the rig (build_scene)")
    n_act = len(sim.dof_actuator) + len(sim.base_actuator)
    if sim.model.nu != n_act:
        raise ContactEditError(f"The MuJoCo scene has {sim.model.nu} actuators, expected {n_act} (rig DOFs + base)")
    return M


def _contact_arrays(result, rig, theta0):
    """Stacked contacts: frame (c,), faces (c,), bary (c,3), object points
    (c,3), hand points posed at frame 0 (c,3), dominant bone (c,)."""
    c = result.contacts
    n = np.array([len(f) for f in c.hand_faces])
    if n.sum() == 0:
        raise ContactEditError("The retargeted motion has no transferred contacts: nothing to track against")
    frame = np.repeat(np.arange(len(n)), n)
    faces = np.concatenate(c.hand_faces).astype(np.int64)
    bary = np.concatenate(c.hand_bary).astype(float)
    obj = np.concatenate(c.object_local).astype(float)
    bnd = rig.binding(faces, bary)
    hand0, _ = rig.skin(theta0, bnd)
    return frame, faces, bary, obj, hand0, np.argmax(bnd.W, axis=1)


ROOT_MARGIN_M = 0.01


def cover_root(spec, sim, rig, theta):
    """Widen the root bone's slide joints of ``spec`` (a copy of the scene's)
    so their ranges and their position actuators' control ranges hold the
    retargeted root locations ``theta`` (F, D, rig units) with
    ``ROOT_MARGIN_M`` to spare.  The scene gives the root the rig's box about
    the armature (the grasp preview's workspace); the retargeting lets the
    floating root follow the source past it (``retarget.pose.root_window``),
    and a tracked motion clipped to the box would leave its contacts."""
    from ...retarget.problem import default_root_dofs
    for k in default_root_dofs(rig):
        if rig.dofs[k].kind != "loc" or sim.dof_scale[k] == 0:
            continue
        j = spec.joint(sim.model.joint(int(sim.dof_joint[k])).name)
        if j.limited != mujoco.mjtLimited.mjLIMITED_TRUE:
            continue
        q = theta[:, k] * sim.dof_scale[k]
        rng = [min(j.range[0], q.min() - ROOT_MARGIN_M), max(j.range[1], q.max() + ROOT_MARGIN_M)]
        j.range = rng
        act = spec.actuator(sim.model.actuator(int(sim.dof_actuator[k])).name)
        if act.ctrllimited == mujoco.mjtLimited.mjLIMITED_TRUE:
            act.ctrlrange = rng


def task_from_retarget(result, sim, rig, object_name, matrices, max_pairs=MAX_PAIRS, name="retarget"):
    """(:class:`MPCTask`, :class:`TrackMap`) -- see the module doc.
    ``matrices`` (F, 4, 4) the object's rigid world matrices at the result's
    frames; the scene ``sim`` must have been built with the object at
    ``matrices[0]`` and the rig at any pose (the task starts at frame 0)."""
    from ..model import rig_frames
    M = _check(result, sim, rig, object_name, matrices)
    F = len(result.frames)
    col = np.array([result.dof_names.index(d.name) for d in rig.dofs], np.int64)
    theta_f = result.spline.evaluate(np.arange(F))[:, col]              # (F, D) rig units
    frame, faces, bary, obj, hand0, bone = _contact_arrays(result, rig, theta_f[0])
    picks, nearest = farthest_points(np.hstack([hand0, obj]), int(max_pairs))
    expected = np.zeros((F, len(picks)), bool)
    expected[frame, nearest] = True
    spec = sim.spec.copy()
    cover_root(spec, sim, rig, theta_f)
    adr = sim.object_qpos[object_name]
    X0 = _pose(sim.model.qpos0[adr:adr + 7])
    obj_frame = np.linalg.inv(X0) @ M[0]                                # body <- object frame
    body_names = [sim.model.body(int(b)).name for b in sim.bone_body]
    obj_body = sim.model.body(sim.object_body[object_name]).name
    for p, i in enumerate(picks):
        th = theta_f[frame[i]]
        P, _ = rig.skin(th, rig.binding(faces[i:i + 1], bary[i:i + 1]))
        B = rig_frames(rig, th)[bone[i]]
        local = np.linalg.solve(B, np.append(P[0], 1.0))[:3]
        spec.body(body_names[bone[i]]).add_site(name=f"mpc.c{p}.hand", pos=local.tolist(), size=[0.003, 0, 0],
                                                group=4)
        spec.body(obj_body).add_site(name=f"mpc.c{p}.object", pos=(obj_frame @ np.append(obj[i], 1.0))[:3].tolist(),
                                     size=[0.003, 0, 0], group=4)
    for p in range(len(picks)):
        for side in ("hand", "object"):
            spec.add_sensor(name=f"mpc.c{p}.{side}", type=mujoco.mjtSensor.mjSENS_FRAMEPOS,
                            objtype=mujoco.mjtObj.mjOBJ_SITE, objname=f"mpc.c{p}.{side}")
    try:
        model = spec.compile()
    except ValueError as e:
        raise ContactEditError(f"MuJoCo could not compile the tracking model: {e}") from None
    sens = np.array([model.sensor_adr[model.sensor(f"mpc.c{p}.{s}").id] for p in range(len(picks))
                     for s in ("hand", "object")], np.int64).reshape(-1, 2)
    # the task's spline: one column per actuator (DOF curves in qpos units, the base at 0)
    ctrl = np.zeros((result.spline.n_control, model.nu))
    ctrl[:, sim.dof_actuator] = result.spline.control[:, col] * sim.dof_scale
    spline = CubicSpline(result.spline.knots.copy(), ctrl)
    root = np.concatenate([sim.dof_actuator[np.asarray(sim.root_dofs, np.int64)], sim.base_actuator]).astype(np.int64)
    bone_bodies = set(int(b) for b in sim.bone_body) | {model.body("hand.base").id}
    hand_geoms = np.array([g for g in range(model.ngeom) if int(model.geom_bodyid[g]) in bone_bodies
                           and (model.geom_contype[g] or model.geom_conaffinity[g])], np.int64)
    object_geoms = np.flatnonzero(model.geom_bodyid == sim.object_body[object_name]).astype(np.int64)
    joints = np.concatenate([sim.dof_joint, sim.base_joint])
    hand_dofs = model.jnt_dofadr[joints].astype(np.int64)
    demo = object_trajectory(X0, M)
    q0 = sim.qpos(theta_f[0])
    qadr = np.arange(adr, adr + 7)

    def completion(qpos):
        end = qpos[-1, qadr]
        err = float(np.linalg.norm(end[:3] - demo[-1, :3]))
        dot = abs(float(end[3:] @ demo[-1, 3:]) / max(np.linalg.norm(end[3:]), 1e-12))
        ang = float(np.degrees(2 * np.arccos(min(1.0, dot))))
        return {"final_position_error_m": err, "final_rotation_error_deg": ang,
                "followed": bool(err <= FOLLOW_M and ang <= FOLLOW_DEG)}

    task = MPCTask(name=name, model=model, qpos0=q0, spline=spline, root=root, fps=float(result.fps),
                   object_qpos=qadr, object_demo=demo, hand_sensor=sens[:, 0], object_sensor=sens[:, 1],
                   expected=expected, hand_geoms=hand_geoms, object_geoms=object_geoms, hand_dofs=hand_dofs,
                   completion=completion)
    tmap = TrackMap(dof_qpos=sim.dof_qpos.copy(), dof_scale=sim.dof_scale.copy(), base_qpos=sim.base_qpos.copy(),
                    object_qpos=qadr, pairs=len(picks), contacts=len(frame), picks=picks)
    return task, tmap
