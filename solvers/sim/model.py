# SPDX-License-Identifier: GPL-3.0-or-later
"""The hand rig as MuJoCo bodies, joints, actuators and collision hulls.

World space, scene units = metres, radians.  Structure (``add_hand``):

* ``hand.base``: a body at the root bone's head with world-aligned axes and
  three slide (world X, Y, Z) + three hinge joints (X, Y, Z, applied in that
  order) with position actuators: the floating base ContactMPC also uses.
* one body per bone, parents first (bones without DOFs are jointless bodies,
  welded to their parent).  The body frame of bone b is the rigid part of its
  posed frame ``arm_world @ pose_b``: same origin, rotation = the polar
  factor of its linear part.  Exact when the armature and bone scales are
  uniform, and for a bone with a non-uniform scale channel and its children;
  from its grandchildren on the rig's motion is no longer rigid (the polar
  factor then depends on the pose) and the model, MuJoCo bodies being
  rigid, reproduces it only at theta = 0.
* per location DOF a slide joint along the bone's parent-space axis, per
  rotation DOF a hinge about the bone-local axis.  Blender's Euler 'ABC'
  means matrix = R_C @ R_B @ R_A, and MuJoCo composes the joints of a body
  left to right, so hinges are added in the order C, B, A (slides first:
  Blender's basis is T(loc) @ R(rot)).  A nonzero locked rotation channel
  after a DOF hinge gets its own jointless sub-body.  qpos = theta for
  hinges, qpos = theta x (world length of the bone's unit location axis) for
  slides (``Joint.scale``).  Joint ranges = the DOF bounds, their limits
  as stiff as MuJoCo allows (``SimSettings.solref_limit``, ``solimp_limit``).
* position actuators (PD) per DOF, control = the qpos target.
* coupled channels (a rig DOF's ``drives``: URDF mimic, MuJoCo joint
  equalities, fitted closed loops) get their own unlimited hinge / slide
  without an actuator, tied to the driver's joint by a MuJoCo joint
  equality ``q_driven = sum c_i q_driver^i`` (the rig's polynomial in qpos
  units, degree <= 4), as stiff as the joint limits.  The reference frames
  are taken with every channel at 0 (coupled ones too), so qpos = 0 is the
  channel-zero pose and qpos = the channel values reproduces the rig.
* collision hulls from the skin in the bone's body frame: skin vertices
  split by dominant bone weight, ``hulls.region_hulls`` per bone; for a
  :class:`~solvers.wrapper.RigidPartsRig` the parts themselves.  Geometry is
  taken at theta = 0 (the model's reference pose).
"""
import copy
from dataclasses import dataclass

import mujoco
import numpy as np

from ...contact_edit.errors import ContactEditError
from ..rig import AXES, axis_rotation
from .hulls import region_hulls
from .objects import add_mesh_geom


@dataclass
class Joint:
    """One MuJoCo joint made for a rig DOF or the base: its name, ``scale``
    (qpos per unit of theta) and actuator name."""
    name: str
    scale: float
    actuator: str


@dataclass
class CoupledJoint:
    """The joint of a coupled channel: its name, the driving DOF's index
    and ``poly`` (5,) the coupling in qpos units: q = sum poly[i] q_driver^i."""
    name: str
    driver: int
    poly: tuple


MAX_DEGREE = 4                      # MuJoCo's joint equality: polycoef of 5 values


def rigid(A):
    """(4, 4) rigid frame of an affine (4, 4) A: A's origin, the polar
    factor of its linear part."""
    U, _, Vt = np.linalg.svd(A[:3, :3])
    R = U @ Vt
    if np.linalg.det(R) < 0:
        raise ContactEditError("A bone or armature frame is mirrored (negative scale): "
                               "apply the scale in Blender first")
    M = np.eye(4)
    M[:3, :3], M[:3, 3] = R, A[:3, 3]
    return M


def quat(R):
    """MuJoCo quaternion (w, x, y, z) of a rotation matrix."""
    q = np.empty(4)
    mujoco.mju_mat2Quat(q, np.ascontiguousarray(R[:3, :3], float).ravel())
    return q


def _range(lo, hi, scale):
    """(limited, range) of a joint from DOF bounds (infinite: unlimited)."""
    if np.isfinite(lo) and np.isfinite(hi):
        return True, [lo * scale, hi * scale]
    return False, [0.0, 0.0]


def _add_joint(spec, body, name, jtype, axis, lo, hi, scale, kp, kv, damping, armature, settings=None):
    """A joint with its range (DOF bounds lo, hi x ``scale``; the limit's
    solref / solimp from ``settings``, None: MuJoCo's) and its position
    actuator (kp, kv; None: no actuator); ctrlrange = the range."""
    limited, rng = _range(lo, hi, scale)
    j = body.add_joint(name=name, type=jtype, axis=np.asarray(axis, float))
    j.limited = mujoco.mjtLimited.mjLIMITED_TRUE if limited else mujoco.mjtLimited.mjLIMITED_FALSE
    if limited:
        j.range = rng
        if settings is not None:
            j.solref_limit = settings.joint_limit_solref()
            j.solimp_limit = np.r_[np.asarray(settings.solimp_limit, float), 0.5, 2.0]   # midpoint, power
    j.damping[0] = damping
    j.armature = armature
    if kp is None:
        return Joint(name, scale, None)
    act = spec.add_actuator(name=f"{name}.pd", target=name, trntype=mujoco.mjtTrn.mjTRN_JOINT)
    act.set_to_position(kp=kp, kv=kv)
    if limited:
        act.ctrllimited = mujoco.mjtLimited.mjLIMITED_TRUE
        act.ctrlrange = rng
    return Joint(name, scale, act.name)


def _channel_zero(rig):
    """The rig with its coupled channels at 0 whatever their drivers (a
    shallow copy; the rig itself when it has none)."""
    if not getattr(rig, "driven", None):
        return rig
    out = copy.copy(rig)
    out._poly = [np.zeros(1) for _ in rig._poly]
    return out


def reference_frames(rig):
    """(J (B, 4, 4), P (B, 4, 4)) at theta = 0 with the coupled channels at
    0 too, world space: J_b the frame in which bone b's channels act
    (parent pose @ rest offset, locked location applied), P_b = arm_world @
    pose_b the posed bone frame."""
    rig = _channel_zero(rig)
    theta = np.zeros(rig.D)
    pose, _ = rig._fk(theta)
    loc, _, _ = rig.channels(theta)
    J = np.empty_like(pose)
    for b in range(len(rig.names)):
        p = rig.parent[b]
        base = rig.rel[b] if p < 0 else pose[p] @ rig.rel[b]
        M = base.copy()
        M[:3, 3] += base[:3, :3] @ loc[b]
        J[b] = rig.arm_world @ M
    return J, rig.arm_world @ pose


def add_hand(spec, rig, settings):
    """Add the rig under the world body.  Returns (dof_joints [Joint] per DOF,
    base_joints [Joint] x 6, bone_bodies [name] per bone, model frames
    F0 (B, 4, 4): the bone body frames at qpos = 0, world, coupled
    [CoupledJoint] per coupled channel)."""
    J, _ = reference_frames(rig)
    s = settings
    root = int(np.flatnonzero(rig.parent < 0)[0])
    base = spec.worldbody.add_body(name="hand.base", pos=J[root][:3, 3])
    base.gravcomp = s.gravcomp
    base_joints = []
    for a in range(3):
        base_joints.append(_add_joint(spec, base, f"hand.base.slide.{AXES[a]}", mujoco.mjtJoint.mjJNT_SLIDE,
                                      np.eye(3)[a], -np.inf, np.inf, 1.0, s.base_kp, s.base_kv, 0.0,
                                      s.base_armature))
    for a in range(3):
        base_joints.append(_add_joint(spec, base, f"hand.base.hinge.{AXES[a]}", mujoco.mjtJoint.mjJNT_HINGE,
                                      np.eye(3)[a], -np.inf, np.inf, 1.0, s.base_kp_rot, s.base_kv_rot, 0.0,
                                      s.base_armature))
    F0 = np.empty_like(J)
    F0_base = np.eye(4)
    F0_base[:3, 3] = J[root][:3, 3]
    bodies, names = [None] * len(rig.names), [None] * len(rig.names)
    dof_joints = [None] * rig.D
    dof_of = {}
    for k, d in enumerate(rig.dofs):
        dof_of[(d.bone, d.kind, d.axis)] = k
    driven = getattr(rig, "driven", [])
    driven_of = {(c.bone, c.kind, c.axis): (i, c) for i, c in enumerate(driven)}
    coupled_joints = [None] * len(driven)
    for b, bname in enumerate(rig.names):
        p = rig.parent[b]
        parent_body, parent_frame = (base, F0_base) if p < 0 else (bodies[p], F0[p])
        Rj = rigid(J[b])
        rel = np.linalg.inv(parent_frame) @ Rj
        body = parent_body.add_body(name=f"bone.{bname}", pos=rel[:3, 3], quat=quat(rel))
        body.gravcomp = s.gravcomp
        frame, local, has_joints = Rj.copy(), rel, False
        for a in range(3):                                   # slides: T(loc) before R(rot)
            k = dof_of.get((b, "loc", a))
            if k is None and (b, "loc", a) not in driven_of:
                continue
            col = Rj[:3, :3].T @ (J[b][:3, :3] @ np.eye(3)[a])
            scale = float(np.linalg.norm(col))
            if k is None:
                i, ch = driven_of[(b, "loc", a)]
                coupled_joints[i] = _add_joint(spec, body, f"coupled.{i}.{ch.name}", mujoco.mjtJoint.mjJNT_SLIDE,
                                               col / scale, -np.inf, np.inf, scale, None, None, s.damping,
                                               s.armature)
            else:
                dof_joints[k] = _add_joint(spec, body, f"dof.{k}.{rig.dofs[k].name}", mujoco.mjtJoint.mjJNT_SLIDE,
                                           col / scale, rig.lower[k], rig.upper[k], scale, s.kp_slide,
                                           s.kv_slide, s.damping, s.armature, s)
            has_joints = True
        for c in rig.order[b][::-1]:                         # hinges: C, B, A for Blender 'ABC'
            a = AXES.index(c)
            k = dof_of.get((b, "rot", a))
            if k is not None:
                dof_joints[k] = _add_joint(spec, body, f"dof.{k}.{rig.dofs[k].name}", mujoco.mjtJoint.mjJNT_HINGE,
                                           np.eye(3)[a], rig.lower[k], rig.upper[k], 1.0, s.kp, s.kv,
                                           s.damping, s.armature, s)
                has_joints = True
                continue
            if (b, "rot", a) in driven_of:
                i, ch = driven_of[(b, "rot", a)]
                coupled_joints[i] = _add_joint(spec, body, f"coupled.{i}.{ch.name}", mujoco.mjtJoint.mjJNT_HINGE,
                                               np.eye(3)[a], -np.inf, np.inf, 1.0, None, None, s.damping,
                                               s.armature)
                has_joints = True
                continue
            angle = float(rig.rot0[b, a])
            if angle == 0.0:
                continue
            Ra = axis_rotation(a, angle)
            if has_joints:                                   # a fixed rotation after a joint
                body = body.add_body(name=f"bone.{bname}.{c}", quat=quat(Ra))
                body.gravcomp = s.gravcomp
                local, has_joints = Ra, False
            else:
                local = local @ Ra
                body.quat = quat(local)
            frame = frame @ Ra
        bodies[b], names[b], F0[b] = body, body.name, frame
    _add_colliders(spec, rig, bodies, F0, settings)
    coupled = [_add_coupling(spec, rig, i, j, dof_joints, s) for i, j in enumerate(coupled_joints)]
    return dof_joints, base_joints, names, F0, coupled


def _add_coupling(spec, rig, i, joint, dof_joints, settings):
    """The joint equality tying coupled channel i's ``joint`` to its driver:
    the rig's polynomial in qpos units (q = s_c x P(q_driver / s_driver))."""
    c, k = rig.driven[i], int(rig._driver[i])
    coef = np.trim_zeros(np.asarray(c.polycoef, float), "b")
    if len(coef) > MAX_DEGREE + 1:
        raise ContactEditError(f"The coupling of {c.name} on {rig.dofs[k].name} is a degree-{len(coef) - 1} "
                               f"polynomial: MuJoCo couples joints by polynomials up to degree {MAX_DEGREE}")
    poly = np.zeros(MAX_DEGREE + 1)
    poly[:len(coef)] = joint.scale * coef / dof_joints[k].scale ** np.arange(len(coef))
    eq = spec.add_equality(name=f"{joint.name}.coupling", type=mujoco.mjtEq.mjEQ_JOINT,
                           objtype=mujoco.mjtObj.mjOBJ_JOINT, name1=joint.name, name2=dof_joints[k].name)
    eq.data[:MAX_DEGREE + 1] = poly
    eq.solref = settings.joint_limit_solref()
    eq.solimp = np.r_[np.asarray(settings.solimp_limit, float), 0.5, 2.0]
    return CoupledJoint(joint.name, k, tuple(map(float, poly)))


def _add_colliders(spec, rig, bodies, F0, settings):
    """Hull mesh geoms per bone body, in the body frames F0 (theta = 0, the
    coupled channels at 0 as F0)."""
    s = settings
    rig = _channel_zero(rig)
    parts = getattr(rig, "parts", None)
    if parts is not None:
        K, _ = rig.skin_matrices(np.zeros(rig.D))
        regions = []
        for part in parts:
            Vw = part.V @ K[part.bone][:3, :3].T + K[part.bone][:3, 3]
            regions.append((part.bone, Vw, part.F))
    else:
        Vw, _ = rig.skin(np.zeros(rig.D))
        dom = rig.dominant_bone()
        regions = []
        for b in range(len(rig.names)):
            sel = np.flatnonzero(dom == b)
            F = None
            if rig.faces is not None and len(sel):
                remap = np.full(len(Vw), -1, np.int64)
                remap[sel] = np.arange(len(sel))
                Fb = remap[rig.faces]
                F = Fb[(Fb >= 0).all(axis=1)]
            regions.append((b, Vw[sel], F))
    count = {}
    for b, Vw, F in regions:
        inv = np.linalg.inv(F0[b])
        Vl = Vw @ inv[:3, :3].T + inv[:3, 3]
        for HV, HF in region_hulls(Vl, F, s.max_hull_vertices, s.split_ratio):
            i = count[b] = count.get(b, -1) + 1
            add_mesh_geom(spec, bodies[b], f"hull.{rig.names[b]}.{i}", HV, HF, s, hand=True,
                          density=s.hand_density)


def bone_frames(model, data, bone_bodies):
    """(B, 4, 4) world frames of the bone bodies from ``data.xpos``/``xmat``
    (after ``mj_kinematics``)."""
    ids = [model.body(n).id for n in bone_bodies]
    M = np.tile(np.eye(4), (len(ids), 1, 1))
    M[:, :3, :3] = data.xmat[ids].reshape(-1, 3, 3)
    M[:, :3, 3] = data.xpos[ids]
    return M


def rig_frames(rig, theta):
    """(B, 4, 4) rigid parts of the rig's posed bone frames, world space: what
    the MuJoCo bone bodies reproduce (see the module docstring)."""
    pose, _ = rig._fk(rig.check_theta(theta))
    return np.array([rigid(rig.arm_world @ P) for P in pose])

