# SPDX-License-Identifier: GPL-3.0-or-later
"""Scene -> MuJoCo model: the hand rig, objects and ground as one MjSpec.

``build_scene(rig, theta, objects, settings)`` returns a :class:`SimScene`
holding the MjSpec, the compiled MjModel, an MjData posed at theta (qpos and
actuator targets), and the maps between the rig and the model.  World space,
scene units = metres; theta in the rig's units (radians / scene units).
"""
from dataclasses import dataclass, field

import mujoco
import numpy as np

from ...contact_edit.errors import ContactEditError
from .model import add_hand, bone_frames
from .objects import SimObject, SimSettings, add_ground, add_object


@dataclass
class SimScene:
    """A built scene.  Index maps (all numpy int64 unless noted):

    * ``dof_joint`` (D,) joint id, ``dof_qpos`` (D,) qpos address,
      ``dof_scale`` (D,) float qpos per unit theta, ``dof_actuator`` (D,)
      actuator id of rig DOF k;
    * ``base_joint``/``base_qpos``/``base_actuator`` (6,): the floating base
      (slides X, Y, Z then hinges X, Y, Z; qpos 0 = the rig's own root pose);
    * ``bone_body`` (B,) body id of each bone (the body whose frame is the
      bone's rigid posed frame), ``bone_names`` their body names;
    * ``object_body``/``object_qpos`` dict name -> body id / free-joint qpos
      address (7 values: position m, quaternion w x y z; absent for static
      objects), ``object_volume`` dict name -> hull volume m^3;
    * ``root_bone`` index of the root bone (its body is the hand frame of
      the hold test), ``root_dofs`` (k,) the rig DOFs of the root bone (the
      wrist; the hold test squeezes and opens with the others).
    """
    spec: mujoco.MjSpec
    model: mujoco.MjModel
    data: mujoco.MjData
    settings: SimSettings
    theta: np.ndarray
    dof_joint: np.ndarray
    dof_qpos: np.ndarray
    dof_scale: np.ndarray
    dof_actuator: np.ndarray
    base_joint: np.ndarray
    base_qpos: np.ndarray
    base_actuator: np.ndarray
    bone_body: np.ndarray
    bone_names: list
    object_body: dict = field(default_factory=dict)
    object_qpos: dict = field(default_factory=dict)
    object_volume: dict = field(default_factory=dict)
    root_bone: int = 0
    root_dofs: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))

    def qpos(self, theta, base=None):
        """Full qpos: the hand at theta (and base (6,) offsets, default 0),
        the objects at their initial poses (``model.qpos0``)."""
        q = self.model.qpos0.copy()
        q[self.dof_qpos] = np.asarray(theta, float).reshape(-1) * self.dof_scale
        q[self.base_qpos] = 0.0 if base is None else np.asarray(base, float)
        return q

    def ctrl(self, theta, base=None):
        """Actuator targets (nu,) that hold the hand at theta (and base)."""
        u = np.zeros(self.model.nu)
        u[self.dof_actuator] = np.asarray(theta, float).reshape(-1) * self.dof_scale
        u[self.base_actuator] = 0.0 if base is None else np.asarray(base, float)
        return u

    def theta_of(self, data=None):
        """The rig's theta (D,) read back from ``data.qpos``."""
        d = self.data if data is None else data
        return d.qpos[self.dof_qpos] / self.dof_scale

    def set_pose(self, theta, data=None, base=None):
        """Pose ``data`` (default ``self.data``) at theta: qpos, ctrl, zero
        velocities, then ``mj_kinematics``."""
        d = self.data if data is None else data
        mujoco.mj_resetData(self.model, d)
        d.qpos[:] = self.qpos(theta, base)
        d.ctrl[:] = self.ctrl(theta, base)
        mujoco.mj_kinematics(self.model, d)
        return d

    def bone_frames(self, data=None):
        """(B, 4, 4) world frames of the bone bodies in ``data``."""
        return bone_frames(self.model, self.data if data is None else data, self.bone_names)


def build_scene(rig, theta, objects=(), settings=None):
    """Build the MuJoCo scene of ``rig`` (a :class:`~solvers.rig.Rig` or
    :class:`~solvers.wrapper.RigidPartsRig`) posed at ``theta`` (D,), the
    :class:`SimObject` s (convex hulls for now; the convex decomposition is a
    later slice) and, when ``settings.ground_height`` is set, a ground plane.
    The spec carries a keyframe ``pose`` (qpos + ctrl at theta), so an
    exported MJCF starts at the grasp."""
    settings = (SimSettings() if settings is None else settings).check()
    theta = rig.check_theta(theta)
    names = [o.name for o in objects]
    if len(set(names)) != len(names):
        raise ContactEditError("Simulated objects need distinct names")
    for o in objects:
        if not isinstance(o, SimObject):
            raise ContactEditError(f"Objects must be SimObject values, got {type(o).__name__}")
    spec = mujoco.MjSpec()
    spec.modelname = "contact_edit_scene"
    spec.compiler.degree = False
    spec.compiler.boundmass = 1e-5           # bodies without colliders (the base, sub-bodies)
    spec.compiler.boundinertia = 1e-10
    settings.apply(spec)
    dof_joints, base_joints, bone_names, _ = add_hand(spec, rig, settings)
    volumes = {}
    for o in objects:
        _, volumes[o.name] = add_object(spec, o, settings)
    if settings.ground_height is not None:
        add_ground(spec, settings)
    try:
        model = spec.compile()
    except ValueError as e:
        raise ContactEditError(f"MuJoCo could not compile the scene: {e}") from None
    jid = np.array([model.joint(j.name).id for j in dof_joints], np.int64)
    bid = np.array([model.joint(j.name).id for j in base_joints], np.int64)
    scene = SimScene(
        spec=spec, model=model, data=mujoco.MjData(model), settings=settings, theta=theta,
        dof_joint=jid, dof_qpos=model.jnt_qposadr[jid].astype(np.int64),
        dof_scale=np.array([j.scale for j in dof_joints], float),
        dof_actuator=np.array([model.actuator(j.actuator).id for j in dof_joints], np.int64),
        base_joint=bid, base_qpos=model.jnt_qposadr[bid].astype(np.int64),
        base_actuator=np.array([model.actuator(j.actuator).id for j in base_joints], np.int64),
        bone_body=np.array([model.body(n).id for n in bone_names], np.int64), bone_names=bone_names,
        object_volume=volumes)
    scene.root_bone = int(np.flatnonzero(np.asarray(rig.parent) < 0)[0])
    scene.root_dofs = np.array([k for k, d in enumerate(rig.dofs) if d.bone == scene.root_bone], np.int64)
    for o in objects:
        scene.object_body[o.name] = model.body(o.name).id
        if not o.static:
            scene.object_qpos[o.name] = int(model.jnt_qposadr[model.joint(f"{o.name}.free").id])
    spec.add_key(name="pose", qpos=scene.qpos(theta), ctrl=scene.ctrl(theta))
    scene.model = spec.compile()
    scene.data = mujoco.MjData(scene.model)
    scene.set_pose(theta)
    return scene
