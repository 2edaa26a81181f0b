# SPDX-License-Identifier: GPL-3.0-or-later
"""Production rigs (Rigify and other constraint- or driver-driven rigs) as
a :class:`~solvers.units.UnitRig`: the DOFs are the *control* bones an
animator keys, the skin deforms by the *deform* bones (B-Bones split into
their joints), and Blender itself is the pose model in between.

:class:`MeasuredPose` writes the control channels, lets the depsgraph
evaluate every constraint, driver and B-Bone, and reads the deform units'
matrices back; their derivatives are measured by forward differences, one
depsgraph update per DOF per gradient (the skin's own modifiers are muted
meanwhile, so only the armature evaluates).  The skinning itself is
Blender's, reproduced in numpy (:mod:`solvers.units`): parity with the
evaluated mesh is ~1e-7 (float32).

World space, scene units; theta holds radians (rotations, bone-local axes
of the control's Euler channels; quaternion controls as XYZ Euler) and scene
units (locations).
"""
import time
from contextlib import contextmanager

import numpy as np

from ...contact_edit.errors import ContactEditError
from ...solvers.rig import AXES, Dof
from ...solvers.units import UnitRig, joint_weights, normalize_weights
from .mesh import mesh_triangles, transform
from .rig import _euler_channels, _limits, _rest_size, _weights, check_skin, write_channels

PREFIXES = ("DEF-", "ORG-", "MCH-", "VIS-")


# ---------------------------------------------------------------- which bones
def deform_bones(arm_obj, mesh_obj):
    """Names of the deforming bones with a non-empty vertex group on the skin."""
    names = {b.name for b in arm_obj.data.bones if b.use_deform}
    used = set()
    groups = {g.index: g.name for g in mesh_obj.vertex_groups if g.name in names}
    for v in mesh_obj.data.vertices:
        for g in v.groups:
            if g.weight > 0 and g.group in groups:
                used.add(groups[g.group])
    return [b.name for b in arm_obj.data.bones if b.name in used]


def is_rigify(arm_obj):
    return "rig_id" in arm_obj.data.keys()


def needs_controls(arm_obj):
    """True for rigs whose deform bones follow control bones: Rigify rigs,
    and any armature with constraints other than Limit Rotation or with
    drivers on its pose."""
    if arm_obj is None or arm_obj.type != "ARMATURE":
        return False
    if is_rigify(arm_obj):
        return True
    ad = arm_obj.animation_data
    if ad is not None and any(d.data_path.startswith("pose.bones") for d in ad.drivers):
        return True
    return any(c.enabled and c.type != "LIMIT_ROTATION" for pb in arm_obj.pose.bones for c in pb.constraints)


def rigify_controls(arm_obj, deform):
    """(control bone names, root name, root moves) of a Rigify rig's hand(s).

    Fingers: the FK control of each deforming finger bone (``DEF-f_index.01.L``
    -> ``f_index.01.L``).  Root: the hand's IK control (location + rotation)
    when the arm is in IK mode (``IK_FK`` < 0.5 on ``upper_arm_parent``), the
    FK hand control (rotation) otherwise."""
    pose = arm_obj.pose.bones
    fingers, root, moves = [], None, False
    for name in deform:
        base = name[4:] if name.startswith("DEF-") else name
        if base.startswith(("f_", "thumb")) and base in pose:
            fingers.append(base)
        if base.startswith("hand.") and root is None:
            side = base[len("hand"):]
            parent = pose.get(f"upper_arm_parent{side}")
            ik = parent is None or float(parent.get("IK_FK", 0.0)) < 0.5
            cand = f"hand_ik{side}" if ik else f"hand_fk{side}"
            if cand in pose:
                root, moves = cand, ik
    if not fingers:
        raise ContactEditError(f"{arm_obj.name}: no finger FK controls drive the skin's deform bones "
                               "(expected Rigify names like f_index.01.L)")
    return fingers, root, moves


# ---------------------------------------------------------------- the pose model
class MeasuredPose:
    """Blender's depsgraph as the pose model of a :class:`UnitRig`.

    ``units`` = [(deform bone name, joint index or -1)]; ``step`` = the finite
    difference step (radians; for locations ``step`` x ``size``, the rig's
    size in scene units: float32 matrices need steps well above 1e-7 x size).
    Counts ``updates`` and their total ``seconds``.
    """

    def __init__(self, arm_obj, names, dofs, loc0, rot0, units, step=1e-3, size=0.2,
                 mute=()):
        self.arm = arm_obj
        self.names, self.dofs = names, dofs
        self.loc0, self.rot0 = np.array(loc0, float), np.array(rot0, float)
        self.units = units
        self.steps = np.array([step * size if d.kind == "loc" else step for d in dofs])
        self.A = np.array(arm_obj.matrix_world)
        self.Ainv = np.linalg.inv(self.A)
        pose = arm_obj.pose.bones
        self._pbs = [pose[b] for b, _ in units]
        rest = []
        for (b, j), pb in zip(units, self._pbs):
            R = np.array(pb.bone.matrix_local)
            if j >= 0:
                R = R @ np.array(pb.bbone_segment_matrix(j, rest=True))
            rest.append(np.linalg.inv(R))
        self.rest_inv = np.array(rest)
        self.mute = list(mute)
        self.updates, self.seconds = 0, 0.0
        self._K = {}
        self._dK = {}

    def channels(self, theta):
        loc, rot = self.loc0.copy(), self.rot0.copy()
        for d, v in zip(self.dofs, theta):
            (loc if d.kind == "loc" else rot)[d.bone, d.axis] = v
        return loc, rot

    def write(self, theta):
        loc, rot = self.channels(theta)
        for b, name in enumerate(self.names):
            write_channels(self.arm.pose.bones[name], loc[b], rot[b])

    def _evaluate(self, theta):
        import bpy
        self.write(theta)
        t = time.perf_counter()
        bpy.context.view_layer.update()
        self.seconds += time.perf_counter() - t
        self.updates += 1
        D = np.empty((len(self.units), 4, 4))
        for i, ((_, j), pb) in enumerate(zip(self.units, self._pbs)):
            M = np.array(pb.matrix)
            if j >= 0:
                M = M @ np.array(pb.bbone_segment_matrix(j, rest=False))
            D[i] = M
        return self.A @ (D @ self.rest_inv) @ self.Ainv

    def matrices(self, theta):
        key = np.asarray(theta, float).tobytes()
        K = self._K.get(key)
        if K is None:
            if len(self._K) > 64:
                self._K.clear()
            K = self._K[key] = self._evaluate(theta)
        return K

    def pattern(self, theta):
        """(D, U) bool: which deform units each DOF moves, measured once at
        ``theta`` with a 0.05 step (one update per DOF).  A DOF that moves
        nothing is refused, naming its control bone."""
        if getattr(self, "_pattern", None) is None:
            theta = np.asarray(theta, float)
            K = self.matrices(theta)
            pat = np.zeros((len(self.dofs), len(self.units)), bool)
            for k, d in enumerate(self.dofs):
                th = theta.copy()
                th[k] += 500.0 * self.steps[k]
                pat[k] = np.abs(self._evaluate(th) - K).max(axis=(1, 2)) > 1e-7
                if not pat[k].any():
                    raise ContactEditError(
                        f"Bone {self.names[d.bone]}: its {'location' if d.kind == 'loc' else 'rotation'} "
                        f"{AXES[d.axis]} does not move the skin (a constraint or driver overrides it, "
                        "or its axis is locked by the rig): lock it or pick other control bones")
            self._pattern = pat
            self._colors = _colors(pat)
        return self._pattern

    def derivatives(self, theta):
        """dK/dtheta (D, U, 4, 4) by forward differences.  DOFs that move
        disjoint sets of units (different fingers) share one update
        (:meth:`pattern`): ~one update per DOF of one finger plus the root."""
        theta = np.asarray(theta, float)
        key = theta.tobytes()
        dK = self._dK.get(key)
        if dK is None:
            pat = self.pattern(theta)
            K = self.matrices(theta)
            dK = np.zeros((len(self.dofs),) + K.shape)
            for group in self._colors:
                th = theta.copy()
                th[group] += self.steps[group]
                diff = self._evaluate(th) - K
                for k in group:
                    dK[k, pat[k]] = diff[pat[k]] / self.steps[k]
            if len(self._dK) > 16:
                self._dK.clear()
            self._dK[key] = dK
        return dK

    @contextmanager
    def session(self, mute=True):
        """Measure inside this: the skin's modifiers muted (``mute``: only the
        armature then evaluates; a modal solve that shows its progress keeps
        them), the control channels restored afterwards."""
        import bpy
        keep = [(m, m.show_viewport) for m in self.mute] if mute else []
        saved = [(pb, tuple(pb.location), tuple(pb.rotation_euler), tuple(pb.rotation_quaternion),
                  tuple(pb.rotation_axis_angle)) for pb in (self.arm.pose.bones[n] for n in self.names)]
        for m, _ in keep:
            m.show_viewport = False
        try:
            yield self
        finally:
            for pb, loc, eul, q, aa in saved:
                pb.location, pb.rotation_euler, pb.rotation_quaternion, pb.rotation_axis_angle = loc, eul, q, aa
            for m, v in keep:
                m.show_viewport = v
            bpy.context.view_layer.update()
            self._K.clear()
            self._dK.clear()

    def cost(self):
        """Mean seconds per depsgraph update so far."""
        return self.seconds / max(self.updates, 1)


def _colors(pattern):
    """Greedy grouping of DOFs whose unit sets are pairwise disjoint (a
    colouring of the column-intersection graph, largest sets first)."""
    order = np.argsort(-pattern.sum(axis=1), kind="stable")
    groups, used = [], []
    for k in order:
        for g, u in zip(groups, used):
            if not (u & pattern[k]).any():
                g.append(int(k))
                u |= pattern[k]
                break
        else:
            groups.append([int(k)])
            used.append(pattern[k].copy())
    return [np.array(g) for g in groups]


# ---------------------------------------------------------------- the rig
def control_rig_from_blender(arm_obj, mesh_obj, controls=None, root=None, root_location=True,
                             step=1e-3):
    """A :class:`UnitRig` of a constraint-driven rig and its skin.

    ``controls``: control bone names whose rotations are solved (default:
    Rigify's finger FK controls of the skin's deform bones); ``root``: the
    bone that places the hand (default: Rigify's IK hand control in IK mode,
    its FK hand control otherwise), with its unlocked location when
    ``root_location``.  Bounds: LOCAL Limit Rotation constraints on the
    controls, else +-pi around the current value; locations +-2 rig sizes.
    ``rest_theta`` is the current pose of the controls."""
    import bpy
    bpy.context.view_layer.update()
    if arm_obj is None or arm_obj.type != "ARMATURE":
        raise ContactEditError(f"{getattr(arm_obj, 'name', 'Nothing')} is not an armature")
    check_skin(arm_obj, mesh_obj)
    deform = deform_bones(arm_obj, mesh_obj)
    if not deform:
        raise ContactEditError(f"{mesh_obj.name} has no vertex groups of {arm_obj.name}'s deform bones")
    if controls is None:
        if not is_rigify(arm_obj):
            raise ContactEditError(f"{arm_obj.name} is not a Rigify rig: name the control bones to solve")
        controls, auto_root, moves = rigify_controls(arm_obj, deform)
        if root is None:
            root, root_location = auto_root, root_location and moves
    pose = arm_obj.pose.bones
    names = ([root] if root else []) + [c for c in controls if c != root]
    for n in names:
        if n not in pose:
            raise ContactEditError(f"{arm_obj.name} has no bone named {n!r}")
    size = _rest_size(mesh_obj)
    dofs, lo, hi, loc0, rot0 = [], [], [], [], []
    for b, name in enumerate(names):
        pb = pose[name]
        _, rv = _euler_channels(pb)
        loc0.append(np.array(pb.location))
        rot0.append(rv)
        if name == root and root_location:
            for a in range(3):
                if not pb.lock_location[a]:
                    dofs.append(Dof(b, "loc", a, f"{name}.loc.{AXES[a]}"))
                    lo.append(loc0[-1][a] - 2.0 * size)
                    hi.append(loc0[-1][a] + 2.0 * size)
        lim = _limits(pb)
        four = pb.rotation_mode in {"QUATERNION", "AXIS_ANGLE"}
        for a in range(3):
            if (all(pb.lock_rotation) and pb.lock_rotation_w) if four else pb.lock_rotation[a]:
                continue
            dofs.append(Dof(b, "rot", a, f"{name}.rot.{AXES[a]}"))
            l, h = lim.get(a, (rv[a] - np.pi, rv[a] + np.pi))
            lo.append(min(l, rv[a]))
            hi.append(max(h, rv[a]))
    theta0 = np.array([loc0[d.bone][d.axis] if d.kind == "loc" else rot0[d.bone][d.axis] for d in dofs])
    # skin: rest positions (the Armature modifier deforms the undeformed data)
    V, F, _ = mesh_triangles(mesh_obj.data)
    X = transform(np.array(mesh_obj.matrix_world), V)
    from ...contact_edit.mesh import SurfaceMesh
    try:
        Nrm = SurfaceMesh(X, F).vertex_normals
    except ContactEditError as e:
        raise ContactEditError(f"{mesh_obj.name}: {e}") from None
    Wb = _weights(mesh_obj, deform, len(V))
    units, cols = _units(arm_obj, deform, Wb, X)
    W = normalize_weights(np.column_stack(cols))
    mute = [m for m in mesh_obj.modifiers if m.show_viewport]
    model = MeasuredPose(arm_obj, names, dofs, loc0, rot0, units, step, size, mute)
    return UnitRig(names, dofs, lo, hi, theta0, model, X, Nrm, W, faces=F,
                   unit_names=[b if j < 0 else f"{b}[{j}]" for b, j in units], loc0=loc0, rot0=rot0,
                   unit_bones=[b for b, _ in units])


def _units(arm_obj, deform, Wb, X_world):
    """Deform units and their weight columns: one per plain bone, s + 1 per
    B-Bone of s segments (Blender's joint blend by the rest position along
    the bone)."""
    Xa = transform(np.linalg.inv(np.array(arm_obj.matrix_world)), X_world)
    units, cols = [], []
    for i, name in enumerate(deform):
        bone = arm_obj.data.bones[name]
        w = Wb[:, i]
        s = bone.bbone_segments
        if s <= 1:
            units.append((name, -1))
            cols.append(w)
            continue
        if getattr(bone, "bbone_mapping_mode", "STRAIGHT") != "STRAIGHT":
            raise ContactEditError(f"Bone {name}: B-Bone vertex mapping {bone.bbone_mapping_mode!r} is "
                                   "not supported (use Straight)")
        y = transform(np.linalg.inv(np.array(bone.matrix_local)), Xa)[:, 1] / bone.length
        k, blend = joint_weights(y, s)
        for j in range(s + 1):
            units.append((name, j))
            cols.append(w * (np.where(k == j, 1.0 - blend, 0.0) + np.where(k + 1 == j, blend, 0.0)))
    return units, cols
