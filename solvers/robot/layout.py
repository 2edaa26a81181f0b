# SPDX-License-Identifier: GPL-3.0-or-later
"""The armature layout of a robot hand: one bone per joint (bone X = joint
axis, head at the joint anchor), the joint <-> bone channel map, the numpy
:class:`~solvers.rig.Skeleton` of the imported armature and the couplings
as bone-channel couplings.  World = MuJoCo's world at qpos0, metres,
radians; a bone channel = qpos - qpos0 of its joint (sign +1)."""
from dataclasses import dataclass

import numpy as np

from ...contact_edit.errors import ContactEditError
from .model import HINGE, _ancestors


@dataclass(frozen=True)
class RobotBone:
    """One bone of the imported armature: ``matrix`` (4, 4) world rest frame
    (origin = joint anchor, X = joint axis, Y = toward the link), ``length``
    (m), ``parent`` (index into the bones, -1 = root), ``joint`` (index into
    the joints, -1 for the root), ``bodies`` the MuJoCo bodies riding on it."""
    name: str
    parent: int
    matrix: np.ndarray
    length: float
    joint: int
    bodies: tuple


def _perp(axis, want, fallback):
    """A unit vector perpendicular to ``axis``: ``want`` projected, or the
    column of ``fallback`` (3, 3) least aligned with the axis."""
    for v in ([want] if want is not None else []) + list(fallback[:, np.argsort(np.abs(fallback.T @ axis))].T):
        p = np.asarray(v, float) - axis * (axis @ v)
        n = np.linalg.norm(p)
        if n > 1e-6:
            return p / n
    raise ContactEditError("Internal: no perpendicular direction")   # pragma: no cover


def robot_bones(model):
    """The armature of a :class:`RobotModel`: a root bone (the top body, or
    a virtual ``root`` when the hand has several top bodies, links fused
    into the world, or joints on its top body) carrying the floating base,
    then one bone per joint (a body's last joint's bone is named after the
    body, earlier ones ``body.joint``); jointless bodies ride on their
    parent's bone.  Returns (bones, bone of each body)."""
    B = model.bodies
    tops = [i for i, b in enumerate(B) if b.parent < 0]
    world_links = [mh for mh in model.meshes if mh.body < 0]
    if len(tops) == 1 and not B[tops[0]].joints and not world_links:
        root_name, root_frame, root_bodies = B[tops[0]].name, B[tops[0]].frame, (tops[0],)
    else:
        root_name, root_frame, root_bodies = "root", np.eye(4), ()
    size = _hand_size(model)
    bones = [RobotBone(root_name, -1, root_frame, 0.25 * size, -1, root_bodies)]
    carrier = {b: 0 for b in root_bodies}
    carrier[-1] = 0
    order = sorted(range(len(B)), key=lambda i: len(_ancestors(model, i)))
    pending = []
    for i in order:
        if i in carrier:
            continue
        parent = carrier[B[i].parent]
        if not B[i].joints:
            carrier[i] = parent
            continue
        for n, j in enumerate(B[i].joints):
            name = B[i].name if n == len(B[i].joints) - 1 else f"{B[i].name}.{model.joints[j].name}"
            pending.append((len(bones), i, j))
            bones.append(RobotBone(name, parent, None, 0.0, j, (i,) if n == len(B[i].joints) - 1 else ()))
            parent = len(bones) - 1
        carrier[i] = parent
    body_bone = np.array([carrier[i] for i in range(len(B))], np.int64)
    for k, body, j in pending:                          # frames: toward the link's children / mesh
        jt = model.joints[j]
        target = _link_target(model, body, body_bone, jt.anchor)
        y = _perp(jt.axis, None if target is None else target - jt.anchor, B[body].frame[:3, :3])
        M = np.eye(4)
        M[:3, 0], M[:3, 1], M[:3, 2], M[:3, 3] = jt.axis, y, np.cross(jt.axis, y), jt.anchor
        reach = 0.0 if target is None else float(y @ (target - jt.anchor))
        old = bones[k]
        bones[k] = RobotBone(old.name, old.parent, M, max(reach, 0.1 * size, 0.005), j, old.bodies)
    return bones, body_bone


def _hand_size(model):
    P = np.vstack([mh.V for mh in model.meshes] + [b.frame[None, :3, 3] for b in model.bodies]
                  + [np.zeros((1, 3))])
    return float(np.linalg.norm(P.max(axis=0) - P.min(axis=0))) or 0.1


def _link_target(model, body, body_bone, anchor):
    """Where the link of ``body`` points: the mean of its child joints'
    anchors, else the far end of its meshes, else None."""
    kids = [model.joints[b.joints[0]].anchor for i, b in enumerate(model.bodies)
            if b.parent == body and b.joints]
    kids = [a for a in kids if np.linalg.norm(a - anchor) > 1e-6]
    if kids:
        return np.mean(kids, axis=0)
    riding = {i for i in range(len(model.bodies)) if body_bone[i] == body_bone[body]}
    V = [mh.V for mh in model.meshes if mh.body in riding]
    if not V:
        return None
    V = np.vstack(V)
    return V[np.argmax(np.linalg.norm(V - anchor, axis=1))]


def joint_map(model, bones):
    """{joint name: {bone, channel, index, sign, offset, kind}}: the joint's
    qpos = offset + sign * bone channel[index] (channel 'rotation_euler' for
    hinges, 'location' for slides, bone-local X)."""
    out = {}
    for bone in bones:
        if bone.joint < 0:
            continue
        jt = model.joints[bone.joint]
        out[jt.name] = {"bone": bone.name, "channel": "rotation_euler" if jt.kind == HINGE else "location",
                        "index": 0, "sign": 1.0, "offset": jt.qpos0, "kind": jt.kind}
    return out


def joint_bounds(model, joint, size):
    """(lo, hi) of a bone channel (qpos - qpos0): the joint range, or
    (-pi, pi) / +-2 hand sizes when unlimited."""
    jt = model.joints[joint]
    if jt.range is None:
        return (-np.pi, np.pi) if jt.kind == HINGE else (-2.0 * size, 2.0 * size)
    return jt.range[0] - jt.qpos0, jt.range[1] - jt.qpos0


def robot_skeleton(model, bones=None, locked=(), couplings=()):
    """The numpy :class:`~.rig.Skeleton` of the imported armature (armature
    at the world origin, XYZ Euler): root location + rotation, then one
    DOF per joint (rotation X for hinges, location X for slides), bounds
    from the joint ranges.  ``locked``: joint names left out of the DOFs
    (driven by a coupling); ``couplings``: :class:`~solvers.rig.ChannelCoupling`
    values (:func:`channel_couplings`) attached to their driver DOFs."""
    from ..rig import AXES, Dof, Skeleton, with_couplings
    bones = bones if bones is not None else robot_bones(model)[0]
    size = _hand_size(model)
    dofs, lo, hi, th = [], [], [], []
    for a in range(3):
        dofs.append(Dof(0, "loc", a, f"{bones[0].name}.loc.{AXES[a]}"))
        lo.append(-2.0 * size)
        hi.append(2.0 * size)
    for a in range(3):
        dofs.append(Dof(0, "rot", a, f"{bones[0].name}.rot.{AXES[a]}"))
        lo.append(-np.pi)
        hi.append(np.pi)
    th.extend([0.0] * 6)
    for b, bone in enumerate(bones):
        if bone.joint < 0 or model.joints[bone.joint].name in locked:
            continue
        jt = model.joints[bone.joint]
        kind = "rot" if jt.kind == HINGE else "loc"
        dofs.append(Dof(b, kind, 0, f"{bone.name}.{kind}.X"))
        l, h = joint_bounds(model, bone.joint, size)
        lo.append(l)
        hi.append(h)
        th.append(float(np.clip(0.0, l, h)))
    n = len(bones)
    if couplings:
        dofs, _ = with_couplings(dofs, [b.name for b in bones], couplings)
    z = [np.zeros(3) for _ in range(n)]
    return Skeleton([b.name for b in bones], [b.parent for b in bones], np.array([b.matrix for b in bones]),
                    ["XYZ"] * n, z, [v.copy() for v in z], [np.ones(3) for _ in range(n)], dofs, lo, hi, th)


def joint_dofs(model, bones, skel):
    """[(DOF index, qpos address, qpos0)] of the joints that are DOFs of
    ``skel`` (a :func:`robot_skeleton` of ``bones``): qpos = qpos0 + theta."""
    names = [d.name for d in skel.dofs]
    out = []
    for bone in bones:
        if bone.joint < 0:
            continue
        jt = model.joints[bone.joint]
        nm = f"{bone.name}.{'rot' if jt.kind == HINGE else 'loc'}.X"
        if nm in names:
            out.append((names.index(nm), jt.qposadr, jt.qpos0))
    return out


def qpos_of(model, jmap, channels):
    """MuJoCo qpos (nq,) of bone channel values: ``channels`` {bone name:
    value} (radians / metres, the bone's mapped channel), ``jmap`` from
    :func:`joint_map` (or the armature's stored map); joints whose bone is
    not given stay at qpos0."""
    q = np.array(model.mjmodel.qpos0, float)
    for jt in model.joints:
        e = jmap[jt.name]
        if e["bone"] in channels:
            q[jt.qposadr] = e["offset"] + e["sign"] * float(channels[e["bone"]])
    return q


def channels_of(model, jmap, qpos):
    """{bone name: channel value} of a MuJoCo qpos (the inverse of
    :func:`qpos_of`), e.g. to key a simulated state on the armature."""
    q = np.asarray(qpos, float)
    return {jmap[jt.name]["bone"]: (q[jt.qposadr] - jmap[jt.name]["offset"]) / jmap[jt.name]["sign"]
            for jt in model.joints}


def channel_couplings(jmap, couplings):
    """[:class:`~solvers.rig.ChannelCoupling`] of an import's coupling
    entries (``couplings``: the importer's report entries / the armature's
    stored ``contact_edit_robot['couplings']``: exact joint relations with
    ``in_blender`` 'driver', fitted loop joints under ``fits``), mapped to
    bone channels through ``jmap`` (joint -> bone/channel/index/sign; the
    offset is the joint's qpos0, so a channel = sign x (qpos - qpos0), in
    which MuJoCo states its polynomials).  Entries kept in MuJoCo only are
    not couplings of the rig."""
    from ..rig import ChannelCoupling
    kind = {"rotation_euler": "rot", "location": "loc"}
    rel = []
    for c in couplings:
        if c.get("in_blender") == "driver":
            rel.append((c["driven"], c["driver"], c["polycoef"]))
        elif c.get("in_blender") == "fitted":
            rel.extend((f["joint"], f["driver"], f["polycoef"]) for f in c.get("fits", ()))
    out = []
    for driven, driver, coef in rel:
        if driven not in jmap or driver not in jmap:
            raise ContactEditError(f"The stored robot coupling {driven} <- {driver} names a joint the "
                                   "armature's joint map does not have; import the hand again")
        a, b = jmap[driven], jmap[driver]
        # driven channel = poly(sign_b x driver channel) / sign_a
        c = np.asarray(coef, float) * float(b["sign"]) ** np.arange(len(coef)) / float(a["sign"])
        out.append(ChannelCoupling((a["bone"], kind[a["channel"]], int(a["index"])),
                                   (b["bone"], kind[b["channel"]], int(b["index"])), tuple(map(float, c))))
    return out
