# SPDX-License-Identifier: GPL-3.0-or-later
"""The MuJoCo scene of an imported robot hand from its original file.

The generic builder (``solvers.sim.build_scene``) makes one body per bone
with a joint per rig DOF and hull colliders from the rigid parts: enough
for open-chain hands (Allegro, LEAP), whose rig DOFs are all the joints.  A
coupled hand is not: a driven bone has no DOF, so the generic model welds
it, and a closed loop (the Robotiq 2F-85's four-bars) is exact only as the
file's own connect constraints.  :func:`robot_scene` therefore builds the
scene from the original URDF / MJCF (``compile_robot``): its bodies, joints,
collision geoms, equality constraints and tendons exactly, attached with
``MjSpec.attach`` under the same floating base and root-bone joints the
generic builder makes; the file's actuators are replaced by one position
actuator per rig DOF (the hold test drives the rig's DOFs), its colliding
geoms get the hand's collision filter (its own friction and solref stay).

The result is a :class:`RobotSimScene`, a ``solvers.sim.SimScene`` whose
``qpos`` also poses the driven joints by the rig's couplings (the hold
test's opened and closed poses start consistent with the constraints).
World space, metres, radians; a rig DOF's qpos = its joint's qpos0 + theta
(``dof_offset``).
"""
import os
from dataclasses import dataclass, field

import mujoco
import numpy as np

from ...contact_edit.errors import ContactEditError
from ..rig import AXES
from ..sim.model import _add_joint, quat, reference_frames, rigid
from ..sim.objects import HAND_CONAFFINITY, HAND_CONTYPE, SimSettings, add_ground, add_object
from ..sim.scene import SimScene
from .model import compile_robot

PREFIX = "robot/"


@dataclass
class RobotSimScene(SimScene):
    """A :class:`~solvers.sim.SimScene` of a robot file: ``dof_offset`` (D,)
    qpos0 of each DOF's joint (0 for the base / root-bone joints);
    ``driven_qpos`` (C,) qpos addresses and ``driven_offset`` (C,) qpos0 of
    the rig's coupled channels (``rig.driven``), posed by the rig."""
    rig: object = None
    dof_offset: np.ndarray = field(default_factory=lambda: np.zeros(0))
    driven_qpos: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    driven_offset: np.ndarray = field(default_factory=lambda: np.zeros(0))
    driven_joint: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))

    def qpos(self, theta, base=None):
        q = super().qpos(theta, base)
        theta = np.asarray(theta, float).reshape(-1)
        q[self.dof_qpos] += self.dof_offset
        if len(self.driven_qpos):
            loc, rot, _ = self.rig.channels(theta)
            v = np.array([(loc if c.kind == "loc" else rot)[c.bone, c.axis] for c in self.rig.driven])
            q[self.driven_qpos] = self.driven_offset + v
        return q

    def ctrl(self, theta, base=None):
        u = super().ctrl(theta, base)
        u[self.dof_actuator] += self.dof_offset
        return u

    def theta_of(self, data=None):
        d = self.data if data is None else data
        return (d.qpos[self.dof_qpos] - self.dof_offset) / self.dof_scale

    def dof_jacobian(self, data, point, body):
        """(3, D) d(world point)/d theta of a point moving with ``body``
        (after ``mj_kinematics``), the coupled joints included by the chain
        rule (``rig.chain``): what ``mj_jac`` over the DOF joints alone
        misses (a gripper finger driven by the other finger's joint)."""
        m = self.model
        jacp = np.zeros((3, m.nv))
        mujoco.mj_jac(m, data, jacp, None, np.asarray(point, float), int(body))
        cols = m.jnt_dofadr[self.dof_joint]
        if not len(self.driven_qpos):
            return jacp[:, cols] / self.dof_scale
        dcols = m.jnt_dofadr[self.driven_joint]
        T = self.rig.chain(self.theta_of(data))
        return np.hstack([jacp[:, cols] / self.dof_scale, jacp[:, dcols]]) @ T


def _robot_spec(path, settings):
    """The robot file's MjSpec with its actuators and keyframes removed
    (the scene adds its own), a free base joint dropped, colliding geoms
    on the hand's collision filter, hand bodies gravity-compensated and
    asset files made absolute (an exported scene finds its meshes)."""
    spec, _ = compile_robot(path)
    root = os.path.dirname(os.path.abspath(os.fspath(path)))
    for kind, folder in (("meshes", spec.compiler.meshdir), ("textures", spec.compiler.texturedir),
                         ("hfields", spec.compiler.meshdir)):
        for asset in getattr(spec, kind):                  # absolute: the scene (and its export) lives elsewhere
            if getattr(asset, "file", "") and not os.path.isabs(asset.file):
                asset.file = os.path.normpath(os.path.join(root, folder or "", asset.file))
    for a in list(spec.actuators):
        spec.delete(a)
    for k in list(spec.keys):
        spec.delete(k)
    for j in list(spec.joints):
        if j.type == mujoco.mjtJoint.mjJNT_FREE:
            spec.delete(j)
    for g in spec.geoms:
        if g.contype or g.conaffinity:
            g.contype, g.conaffinity = HAND_CONTYPE, HAND_CONAFFINITY
    for b in spec.bodies:
        b.gravcomp = settings.gravcomp
    return spec


def robot_scene(path, rig, theta, jmap, objects=(), settings=None):
    """Build the scene of the robot file ``path`` driven by ``rig`` (the
    imported armature's rig, armature space = the file's world at qpos0)
    at ``theta``; ``jmap`` the stored joint -> bone channel map; objects and
    ground as in ``build_scene``.  Returns a :class:`RobotSimScene`."""
    settings = (SimSettings() if settings is None else settings).check()
    theta = rig.check_theta(theta)
    root = int(np.flatnonzero(np.asarray(rig.parent) < 0)[0])
    kind = {"rotation_euler": "rot", "location": "loc"}
    chan_joint = {(e["bone"], kind[e["channel"]], int(e["index"])): name for name, e in jmap.items()}
    spec = mujoco.MjSpec()
    spec.modelname = "contact_edit_robot_scene"
    spec.compiler.degree = False
    spec.compiler.boundmass, spec.compiler.boundinertia = 1e-5, 1e-10
    settings.apply(spec)
    J, _ = reference_frames(rig)
    s = settings
    base = spec.worldbody.add_body(name="hand.base", pos=J[root][:3, 3])
    base.gravcomp = s.gravcomp
    base_joints = [_add_joint(spec, base, f"hand.base.slide.{AXES[a]}", mujoco.mjtJoint.mjJNT_SLIDE, np.eye(3)[a],
                              -np.inf, np.inf, 1.0, s.base_kp, s.base_kv, 0.0, s.base_armature) for a in range(3)]
    base_joints += [_add_joint(spec, base, f"hand.base.hinge.{AXES[a]}", mujoco.mjtJoint.mjJNT_HINGE, np.eye(3)[a],
                               -np.inf, np.inf, 1.0, s.base_kp_rot, s.base_kv_rot, 0.0, s.base_armature)
                    for a in range(3)]
    Rj = rigid(J[root])                                    # the base sits at the root's head
    root_body = base.add_body(name=f"bone.{rig.names[root]}", quat=quat(Rj))
    root_body.gravcomp = s.gravcomp
    dof_joints, offsets = [None] * rig.D, np.zeros(rig.D)
    for k, d in enumerate(rig.dofs):                       # the root bone's DOFs, as the generic builder
        if d.bone == root and d.kind == "loc":
            dof_joints[k] = _add_joint(spec, root_body, f"dof.{k}.{d.name}", mujoco.mjtJoint.mjJNT_SLIDE,
                                       np.eye(3)[d.axis], rig.lower[k], rig.upper[k], 1.0, s.kp_slide,
                                       s.kv_slide, s.damping, s.armature)
    for c in rig.order[root][::-1]:
        for k, d in enumerate(rig.dofs):
            if d.bone == root and d.kind == "rot" and AXES[d.axis] == c:
                dof_joints[k] = _add_joint(spec, root_body, f"dof.{k}.{d.name}", mujoco.mjtJoint.mjJNT_HINGE,
                                           np.eye(3)[d.axis], rig.lower[k], rig.upper[k], 1.0, s.kp, s.kv,
                                           s.damping, s.armature)
    # the robot: its world (= armature space) placed in the root bone's rest frame
    child = _robot_spec(path, settings)
    place = np.linalg.inv(Rj) @ rig.arm_world
    frame = root_body.add_frame(pos=place[:3, 3], quat=quat(place))
    spec.attach(child, prefix=PREFIX, frame=frame)
    robot_joint = {}
    for k, d in enumerate(rig.dofs):
        if d.bone == root:
            continue
        name = chan_joint.get((rig.names[d.bone], d.kind, d.axis))
        if name is None:
            raise ContactEditError(f"DOF {d.name} has no joint in the robot's joint map; import the hand again")
        act = spec.add_actuator(name=f"dof.{k}.{d.name}.pd", target=PREFIX + name, trntype=mujoco.mjtTrn.mjTRN_JOINT)
        kp, kv = (s.kp, s.kv) if d.kind == "rot" else (s.kp_slide, s.kv_slide)
        act.set_to_position(kp=kp, kv=kv)
        robot_joint[k] = (name, act.name)
    volumes = {}
    for o in objects:
        _, volumes[o.name] = add_object(spec, o, settings)
    if settings.ground_height is not None:
        add_ground(spec, settings)
    try:
        model = spec.compile()
    except ValueError as e:
        raise ContactEditError(f"MuJoCo could not compile the robot scene: {e}") from None
    jid, aid = np.zeros(rig.D, np.int64), np.zeros(rig.D, np.int64)
    for k in range(rig.D):
        if k in robot_joint:
            name, act = robot_joint[k]
            jid[k] = model.joint(PREFIX + name).id
            aid[k] = model.actuator(act).id
            offsets[k] = float(model.qpos0[model.jnt_qposadr[jid[k]]])
        else:
            jid[k] = model.joint(dof_joints[k].name).id
            aid[k] = model.actuator(dof_joints[k].actuator).id
    driven = [chan_joint.get((rig.names[c.bone], c.kind, c.axis)) for c in rig.driven]
    if None in driven:
        raise ContactEditError("A coupled bone has no joint in the robot's joint map; import the hand again")
    djid = np.array([model.joint(PREFIX + n).id for n in driven], np.int64)
    dq = model.jnt_qposadr[djid].astype(np.int64)
    bid = np.array([model.joint(j.name).id for j in base_joints], np.int64)
    bodies = []
    for i, n in enumerate(rig.names):                      # bone "body.joint" (a body's earlier joint): body
        name = next((PREFIX + c for c in (n, n.rsplit(".", 1)[0])
                     if mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, PREFIX + c) >= 0), None)
        bodies.append(root_body.name if name is None else name)   # the root: the file's top body (the palm)
    scene = RobotSimScene(
        spec=spec, model=model, data=mujoco.MjData(model), settings=settings, theta=theta, dof_joint=jid,
        dof_qpos=model.jnt_qposadr[jid].astype(np.int64), dof_scale=np.ones(rig.D), dof_actuator=aid,
        base_joint=bid, base_qpos=model.jnt_qposadr[bid].astype(np.int64),
        base_actuator=np.array([model.actuator(j.actuator).id for j in base_joints], np.int64),
        bone_body=np.array([model.body(n).id for n in bodies], np.int64), bone_names=bodies,
        object_volume=volumes, rig=rig, dof_offset=offsets, driven_qpos=dq,
        driven_offset=model.qpos0[dq].copy(), driven_joint=djid)
    scene.root_bone = root
    scene.root_dofs = np.array([k for k, d in enumerate(rig.dofs) if d.bone == root], np.int64)
    for o in objects:
        scene.object_body[o.name] = model.body(o.name).id
        if not o.static:
            scene.object_qpos[o.name] = int(model.jnt_qposadr[model.joint(f"{o.name}.free").id])
    spec.add_key(name="pose", qpos=scene.qpos(theta), ctrl=scene.ctrl(theta))   # an export starts at the grasp
    scene.model = spec.compile()
    for k in robot_joint:                                  # the file's joint ranges bound the targets
        if scene.model.jnt_limited[jid[k]]:
            scene.model.actuator_ctrllimited[aid[k]] = 1
            scene.model.actuator_ctrlrange[aid[k]] = scene.model.jnt_range[jid[k]]
    scene.data = mujoco.MjData(scene.model)
    scene.set_pose(theta)
    return scene
