# SPDX-License-Identifier: GPL-3.0-or-later
"""The Blender scene as a MuJoCo scene, and MuJoCo states back into Blender.

:func:`read_scene` reads the hand the way Solve Grasp does (``armature`` /
``hand`` names, the panel's rig, or the selection; ``grasp.solve.rig_of``),
its current pose as the solved theta, the object its patches are paired with
(or ``target``), a fixed table from a box object, and builds
``solvers.sim.build_scene``.  World space, scene units = metres.

Writing back (:meth:`SceneRead.write`): the hand at theta and, when the
floating base moved, the base motion folded into the root bone's location
and rotation (exact when the root has all six channels free; otherwise the
armature object carries it); each object's ``matrix_world`` follows its
body: ``M(t) = X(t) @ X0^-1 @ M0`` (X the body's world frame, at build X0)."""
from dataclasses import dataclass, field

import bpy
import numpy as np

from ...contact_edit.errors import ContactEditError
from .. import bridge
from ..grasp import solve as gs
from ..store import patches


@dataclass
class SceneRead:
    """What the preview read from Blender: the armature and skin, the numpy
    rig, the pose simulated (``theta`` (D,)), the simulated Blender objects
    (``objects`` name -> Object, free bodies only), the held object's name
    (``target``), the built ``solvers.sim.SimScene`` and each object's
    ``offset`` = X0^-1 @ M0 (4, 4)."""
    arm: object
    hand: object
    rig: object
    theta: np.ndarray
    target: str
    objects: dict
    sim: object
    offset: dict = field(default_factory=dict)
    decomposition: dict = field(default_factory=dict)     # object name -> convex.object_parts' info

    # ------------------------------------------------------------ MuJoCo -> Blender
    def hand_motion(self, theta, base=None):
        """(theta', arm_matrix): the rig pose showing the MuJoCo hand at
        theta with the floating base at ``base`` (6,) (slides m, hinges rad;
        None = 0), and the armature object's world matrix (None: unchanged).
        The base is folded into the root bone when its six channels are DOFs,
        else onto the armature object."""
        theta = np.asarray(theta, float).copy()
        if base is None or not np.any(base):
            return theta, None
        B = base_transform(self.sim, base)
        folded = fold_root(self.rig, theta, B)
        if folded is not None:
            return folded, None
        return theta, B @ self.arm_matrix0

    def object_matrices(self, poses):
        """{name: (4, 4) world matrix} of the Blender objects for MuJoCo body
        poses {name: (7,) pos + quat wxyz}."""
        return {n: pose_matrix(p) @ self.offset[n] for n, p in poses.items() if n in self.offset}

    def write(self, theta, base=None, object_poses=None, prev=None):
        """Show a MuJoCo state in Blender: the pose bones, the armature
        object when the base cannot be folded, the objects' transforms.
        ``prev`` (dict) keeps Euler continuity between calls."""
        th, M_arm = self.hand_motion(theta, base)
        bridge.set_pose(self.arm, self.rig, th)
        if M_arm is not None:
            set_matrix(self.arm, M_arm, prev)
        for n, M in self.object_matrices(object_poses or {}).items():
            set_matrix(self.objects[n], M, prev)
        return th, M_arm

    def data_state(self, data=None):
        """(theta (D,), base (6,), {name: (7,)}) of MuJoCo data (default the
        scene's own)."""
        d = self.sim.data if data is None else data
        poses = {n: d.qpos[a:a + 7].copy() for n, a in self.sim.object_qpos.items()}
        return self.sim.theta_of(d).copy(), d.qpos[self.sim.base_qpos].copy(), poses

    @property
    def arm_matrix0(self):
        return self._arm0

    def __post_init__(self):
        self._arm0 = np.array(self.arm.matrix_world)


def base_transform(sim, base):
    """(4, 4) world motion of the floating base at ``base`` = (slides X, Y, Z
    (m), hinges X, Y, Z (rad)): ``T(p0) T(s) Rx Ry Rz T(-p0)``, p0 the base
    body's origin (MuJoCo composes a body's joints in their order)."""
    from ...solvers.rig import axis_rotation
    p0 = np.array(sim.model.body("hand.base").pos, float)
    base = np.asarray(base, float)
    R = np.eye(4)
    for a in range(3):
        R = R @ axis_rotation(a, float(base[3 + a]))
    T = np.eye(4)
    T[:3, 3] = p0 + base[:3]
    Ti = np.eye(4)
    Ti[:3, 3] = -p0
    return T @ R @ Ti


def fold_root(rig, theta, B):
    """theta with the world motion B (4, 4, rigid) applied to the root bone
    through its location and Euler rotation DOFs, or None when the root's
    six channels are not all DOFs.  Exact for armatures with uniform scale:
    ``rel @ T(loc') @ R(rot') = A^-1 @ B @ A @ T(loc) @ R(rot)`` with
    ``A = arm_world @ rel`` (the root's scale stays on the right)."""
    import mathutils
    root = int(np.flatnonzero(np.asarray(rig.parent) < 0)[0])
    idx = {(d.kind, d.axis): k for k, d in enumerate(rig.dofs) if d.bone == root}
    if len(idx) != 6:
        return None
    loc, rot, _ = rig.channels(theta)
    order = rig.order[root]
    R0 = np.array(mathutils.Euler(rot[root], order).to_matrix())
    C = np.eye(4)
    C[:3, :3], C[:3, 3] = R0, loc[root]
    A = rig.arm_world @ rig.rel[root]
    M = np.linalg.inv(A) @ B @ A @ C
    U, _, Vt = np.linalg.svd(M[:3, :3])
    e = mathutils.Matrix((U @ Vt).tolist()).to_euler(order, mathutils.Euler(rot[root], order))
    out = np.asarray(theta, float).copy()
    for a in range(3):
        out[idx[("loc", a)]] = M[a, 3]
        out[idx[("rot", a)]] = e[a]
    return out


def pose_matrix(p):
    """(4, 4) world matrix of a MuJoCo pose (7,): position + quaternion wxyz."""
    import mujoco
    R = np.empty(9)
    q = np.asarray(p[3:7], float)
    mujoco.mju_quat2Mat(R, q / np.linalg.norm(q))
    M = np.eye(4)
    M[:3, :3], M[:3, 3] = R.reshape(3, 3), p[:3]
    return M


def set_matrix(ob, M, prev=None):
    """Set an object's location / rotation / scale channels so its world
    matrix is M (4, 4), the Euler angles continuous with ``prev[ob.name]``."""
    import mathutils
    parent = np.eye(4) if ob.parent is None else np.array(ob.parent.matrix_world) @ np.array(
        ob.matrix_parent_inverse)
    basis = mathutils.Matrix((np.linalg.inv(parent) @ M).tolist())
    loc, q, scale = basis.decompose()
    ob.location = loc
    mode = ob.rotation_mode
    if mode == "QUATERNION":
        ob.rotation_quaternion = q
    elif mode == "AXIS_ANGLE":
        ax, ang = q.to_axis_angle()
        ob.rotation_axis_angle = (ang, *ax)
    else:
        compat = None if prev is None else prev.get(ob.name)
        e = q.to_euler(mode, compat) if compat is not None else q.to_euler(mode)
        ob.rotation_euler = e
        if prev is not None:
            prev[ob.name] = e.copy()
    ob.scale = scale


# ------------------------------------------------------------ Blender -> MuJoCo
def _mesh_object(name, what):
    ob = bpy.data.objects.get(name)
    if ob is None:
        raise ContactEditError(f"No object named {name!r} ({what})")
    if ob.type != "MESH":
        raise ContactEditError(f"{name} is not a mesh: it cannot be simulated as the {what}")
    return ob


def held_object(hand_obj, target=""):
    """The object the hold test holds: ``target`` (a name) or the object the
    hand's patches are paired with."""
    if target:
        return _mesh_object(target, "held object")
    if not patches.has_pairs(hand_obj):
        raise ContactEditError(f"{hand_obj.name} has no paired patches: transfer some onto an object "
                               "or name the object to simulate (target)")
    obj, _ = patches.contact_pairs(hand_obj)
    return obj


def sim_object(ob, density=None, static=False, settings=None, info=None):
    """``solvers.sim.SimObject`` of a Blender mesh object (world space,
    evaluated: modifiers applied); a free object is split into its convex
    parts per ``settings.decompose`` (``convex.object_parts``: cached on
    the object).  ``info``: a dict that receives the decomposition's
    {"parts", "convex", "cached", "time_s"} under the object's name."""
    from ...solvers.sim import SimObject, SimSettings
    from .convex import local_mesh, object_parts
    local = local_mesh(ob)                          # the evaluated mesh, read once
    V, F = bridge.transform(local[2], local[0]), local[1]
    if len(V) < 4:
        raise ContactEditError(f"{ob.name} has fewer than 4 vertices: it cannot be simulated")
    parts = None
    if not static:
        parts, got = object_parts(ob, (SimSettings() if settings is None else settings).check(), local)
        if info is not None:
            info[ob.name] = got
    return SimObject(ob.name, V, F, density=density, static=static, parts=parts)


def read_scene(context, armature="", hand="", target="", settings=None, table=None):
    """Read the hand, the held object (and a table) from Blender and build
    the MuJoCo scene (``settings``: ``solvers.sim.SimSettings``; ``table``:
    a box mesh object simulated as a fixed body, or None): an imported
    robot hand with coupled joints from the file it was imported from
    (``operators.robots.sim.robot_scene_for``: its joints, equality
    constraints and collision geoms exactly), any other rig by the generic
    builder.  Raises ContactEditError with what to change."""
    from ...solvers.sim import build_scene
    arm, hand_obj = gs.resolve(context, armature, hand)
    rig = gs.rig_of(arm, hand_obj)
    if gs.is_measured(rig):
        raise ContactEditError(f"{arm.name} is driven by constraints or drivers: the MuJoCo preview "
                               "simulates rigs whose bones carry the motion (deform rigs, rigid parts)")
    obj = held_object(hand_obj, target)
    if obj is hand_obj or obj is arm:
        raise ContactEditError("The simulated object must not be the hand itself")
    parts = {}
    objects = [sim_object(obj, settings=settings, info=parts)]
    if table is not None:
        if table is obj:
            raise ContactEditError(f"{obj.name} cannot be both the held object and the table")
        objects.append(sim_object(table, static=True))
    theta = bridge.get_pose(arm, rig)
    from ..robots.sim import robot_scene_for
    # an imported hand with coupled joints (mimic, closed loops) is simulated from its own file
    sim = robot_scene_for(arm, rig, theta, objects, settings) or build_scene(rig, theta, objects, settings)
    read = SceneRead(arm=arm, hand=hand_obj, rig=rig, theta=theta, target=obj.name,
                     objects={obj.name: obj}, sim=sim, decomposition=parts)
    X0 = pose_matrix(sim.data.qpos[sim.object_qpos[obj.name]:][:7])
    read.offset[obj.name] = np.linalg.inv(X0) @ np.array(obj.matrix_world)
    return read


# ------------------------------------------------------------ snapshot / restore
_CHANNELS = ("location", "rotation_euler", "rotation_quaternion", "rotation_axis_angle", "scale")


def _channels(owner):
    return {c: tuple(getattr(owner, c)) for c in _CHANNELS}


def take_transforms(read):
    """The raw transform channels of the armature object, every pose bone
    and the simulated objects (restored bit-exactly by :func:`restore`)."""
    return {"arm": _channels(read.arm),
            "bones": {pb.name: _channels(pb) for pb in read.arm.pose.bones},
            "objects": {n: _channels(ob) for n, ob in read.objects.items()}}


def restore(read, snap):
    for c, v in snap["arm"].items():
        setattr(read.arm, c, v)
    for name, ch in snap["bones"].items():
        pb = read.arm.pose.bones.get(name)
        if pb is not None:
            for c, v in ch.items():
                setattr(pb, c, v)
    for n, ch in snap["objects"].items():
        ob = read.objects.get(n)
        if ob is not None:
            for c, v in ch.items():
                setattr(ob, c, v)
