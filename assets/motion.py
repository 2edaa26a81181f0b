# SPDX-License-Identifier: GPL-3.0-or-later
"""The scripted source motion of the retargeting test data (thesis 6.3).

``reach_grasp_lift(rig, theta_grasp, object_matrix, ...)`` animates a rig
(any ``solvers`` Rig) through reach, grasp, lift, hold, lower, release and
retreat of an object standing on a table: the hand comes in from
``approach`` metres away (horizontally, along the line from the object to
the hand), opening out of the rest pose into a pre-shape on the way (the
grasp pushed clear of the object, :func:`push_out`, so neither the closing
nor the opening passes through it), closes to ``theta_grasp``, lifts hand
and object by ``lift``
metres (world +Z) while turning them by ``tilt`` about a horizontal axis
through the object's centre (so the object's rotation changes, which the
GRAB importer's sign test needs), holds, lowers back, opens and retreats.
While the fingers are closed the object follows the root bone rigidly.

theta(t) is one clamped uniform cubic B-spline per DOF on
``spline.uniform_knots(n_frames, n_control)`` (the retargeting fit's own
knots), so a fit with the same knots represents it exactly — the recovery
test.  Control points hold each key pose over several consecutive knots;
the grasp and lower plateaus span at least 4 control points, so there the
spline equals the grasp pose exactly.

No bpy.  World space, metres; frames 0..F-1 at ``fps``; theta in the rig's
units (radians, metres).  The Blender scene is built from a
:class:`SourceMotion` by ``operators.retarget.importer.build_source_motion``.
"""
from dataclasses import dataclass, field

import numpy as np

from contact_edit_ext.contact_edit.errors import ContactEditError
from contact_edit_ext.solvers.retarget import spline as bspline
from contact_edit_ext.solvers.solid import Hull, Solid  # noqa: F401  (re-exported: the generators' solids)

# phase name -> (fingers 'open'/'shape'/'grasp', root 'far'/'pre'/'near'/'up', weight in control points)
PHASES = (("approach", "open", "far", 3), ("shape", "half", "far", 2), ("reach", "shape", "pre", 2),
          ("grasp", "grasp", "near", 4), ("lift", "grasp", "up", 5), ("lower", "grasp", "near", 4),
          ("release", "shape", "pre", 2), ("unshape", "half", "far", 2), ("retreat", "open", "far", 3))
MIN_CONTROL = 18


@dataclass
class SourceMotion:
    """A generated hand-object motion (world metres, frames 0..F-1).

    ``theta`` (F, D) the rig's DOFs per frame, ``spline`` the
    ``spline.CubicSpline`` they are sampled from (knots in frames),
    ``vertices`` (F, V, 3) the rig's skin per frame, ``faces`` (T, 3),
    ``object_matrices`` (F, 4, 4) world <- object, ``table`` a
    ``problem.Box`` or None, ``attached`` (first, last) frames (floats)
    between which the object rides with the hand, ``phases`` name ->
    (first, last) frame of each key pose's plateau."""
    theta: np.ndarray
    spline: object
    vertices: np.ndarray
    faces: np.ndarray
    object_matrices: np.ndarray
    fps: float
    table: object = None
    attached: tuple = (0.0, 0.0)
    phases: dict = field(default_factory=dict)
    dof_names: list = None

    @property
    def n_frames(self):
        return len(self.theta)

    @property
    def hand_vertices(self):
        return self.vertices

    @property
    def table_matrices(self):
        """(F, 4, 4) the table's matrix per frame (it stands still), or None."""
        return None if self.table is None else np.repeat(self.table.matrix[None], self.n_frames, axis=0)

    @property
    def grasp_frames(self):
        """Frames (int64) on which the fingers hold the grasp pose exactly."""
        f = np.arange(self.n_frames)
        return f[(f >= self.attached[0]) & (f <= self.attached[1])]


def _counts(n_control):
    """Control points per phase: weights scaled to n_control (largest remainder),
    plateaus of the closed hand at the object ('grasp', 'lower') at least 4,
    and the top of the 'lift' too when there are MIN_CONTROL + 4 or more."""
    plateaus = ("grasp", "lower", "lift") if n_control >= MIN_CONTROL + 4 else ("grasp", "lower")
    need = np.array([4 if p[0] in plateaus else 1 for p in PHASES])
    w = np.array([p[3] for p in PHASES], float)
    raw = w * n_control / w.sum()
    c = np.floor(raw).astype(int)
    c[np.argsort(raw - c)[::-1][:n_control - c.sum()]] += 1
    for i in range(len(PHASES)):
        while c[i] < need[i]:
            j = int(np.argmax(c - need))
            c[j] -= 1
            c[i] += 1
    return c


def root_dofs(rig):
    """Indices of the DOFs of the rig's root bones (parentless)."""
    return np.array([k for k, d in enumerate(rig.dofs) if rig.parent[d.bone] < 0], np.int64)


def moved_root(rig, theta, W):
    """theta with the root bone's location and rotation DOFs changed so that
    the whole hand moves by the world rigid transform ``W`` (4, 4)."""
    from scipy.spatial.transform import Rotation
    roots = root_dofs(rig)
    bones = {rig.dofs[k].bone for k in roots}
    kinds = sorted((rig.dofs[k].kind, rig.dofs[k].axis) for k in roots)
    if len(bones) != 1 or kinds != [("loc", 0), ("loc", 1), ("loc", 2), ("rot", 0), ("rot", 1), ("rot", 2)]:
        raise ContactEditError("The source rig's root bone needs free location and rotation (6 DOFs) to move the hand")
    b = bones.pop()
    A = rig.arm_world
    K = rig.skin_matrices(theta)[0][b]
    pose = np.linalg.inv(A) @ W @ K @ A @ rig.rest[b]          # the root's new armature-space pose
    basis = np.linalg.inv(rig.rel[b]) @ pose
    out = np.array(theta, float).copy()
    scale = rig.scale0[b]
    euler = Rotation.from_matrix(basis[:3, :3] / scale).as_euler(rig.order[b].lower())
    angles = dict(zip(rig.order[b], euler))
    for k in roots:
        d = rig.dofs[k]
        if d.kind == "loc":
            out[k] = basis[d.axis, 3]
        else:
            v = angles["XYZ"[d.axis]]
            out[k] = v + 2 * np.pi * np.round((theta[k] - v) / (2 * np.pi))
    err = np.abs(rig.skin_matrices(out)[0][b] - W @ K).max()
    if err > 1e-9:
        raise ContactEditError(f"Could not move the source rig's root exactly (error {err:.2g})")
    return out


def reach_grasp_lift(rig, theta_grasp, object_matrix, table=None, fps=120.0, n_frames=96, n_control=24,
                     approach=0.10, lift=0.10, tilt=np.radians(30.0), theta_open=None, object_center=None,
                     solid=None, clearance=0.005):
    """A :class:`SourceMotion` (see the module doc).

    ``theta_grasp`` (D,) the grasp pose (root included), ``object_matrix``
    (4, 4) the object's world matrix at the grasp (it stands there before
    and after), ``table`` a ``problem.Box`` or None, ``theta_open`` the open
    hand's finger DOFs (default the rig's rest pose), ``object_center``
    (3,) world (default the object's origin): the approach comes from the
    hand's side of it, and at the top of the lift hand and object turn by
    ``tilt`` radians about the horizontal axis through it across the
    approach (so the object's rotation changes over the motion).
    ``solid`` (a :class:`Solid`, world, the object at ``object_matrix``):
    the hand reaches and releases in a pre-shape, the grasp pushed out of
    the solid until it is ``clearance`` m clear (:func:`push_out`: fingers
    opened and root backed off along the way out), so neither closing nor
    opening passes through the object (the default thumb's rest pose lies
    inside the mug) and the hand stays ``clearance`` above the ``table``;
    without ``solid`` the hand opens to ``theta_open`` at
    the grasp's root."""
    theta_grasp = rig.check_theta(np.asarray(theta_grasp, float)).copy()
    n_frames = int(n_frames)
    n_control = int(n_control)
    if n_control < MIN_CONTROL or n_frames < 2 * n_control:
        raise ContactEditError(f"The source motion needs at least {MIN_CONTROL} control points and two frames "
                               f"per control point (got {n_control} control points, {n_frames} frames)")
    M0 = np.asarray(object_matrix, float)
    roots = root_dofs(rig)
    fingers = np.setdiff1d(np.arange(rig.n_dofs), roots)
    opened = np.clip(rig.rest_theta if theta_open is None else np.asarray(theta_open, float),
                     rig.lower, rig.upper)
    centre = M0[:3, 3] if object_center is None else np.asarray(object_center, float)
    away = rig.skin(theta_grasp)[0].mean(axis=0) - centre
    away[2] = 0.0
    away = away / max(np.linalg.norm(away), 1e-12)
    far = np.eye(4)
    far[:3, 3] = approach * away
    from scipy.spatial.transform import Rotation
    up = np.eye(4)
    up[:3, :3] = Rotation.from_rotvec(tilt * np.cross([0.0, 0.0, 1.0], away)).as_matrix()
    up[:3, 3] = centre + [0.0, 0.0, lift] - up[:3, :3] @ centre
    pre = theta_grasp if solid is None else push_out(rig, theta_grasp, solid if table is None else
                                                     solid.with_fill(box_corners(table)), clearance).theta
    roots_at = {"near": theta_grasp, "far": moved_root(rig, pre, far), "up": moved_root(rig, theta_grasp, up),
                "pre": pre}
    shaped = opened if solid is None else roots_at["pre"]
    counts = _counts(n_control)
    control, spans = [], {}
    for (name, hand_pose, where, _), c in zip(PHASES, counts):
        th = roots_at[where].copy()
        if hand_pose != "grasp":
            th[fingers] = {"open": opened, "half": 0.5 * (opened + shaped), "shape": shaped}[hand_pose][fingers]
        spans[name] = (len(control), len(control) + c)
        control += [th] * c
    control = np.clip(np.array(control), rig.lower, rig.upper)
    knots = bspline.uniform_knots(n_frames, n_control)
    spl = bspline.CubicSpline(knots, control, frames=n_frames, dof_names=rig.dof_names())
    frames = np.arange(n_frames, dtype=float)
    theta = spl.evaluate(frames)
    # where each key pose holds exactly: spans j with control j..j+3 all in the plateau
    phases = {n: (float(knots[s + 3]), float(knots[e])) for n, (s, e) in spans.items() if e - s >= 4}
    first, last = float(knots[spans["grasp"][0] + 3]), float(knots[spans["lower"][1]])
    V = np.empty((n_frames, len(rig.X), 3))
    Mo = np.repeat(M0[None], n_frames, axis=0)
    root_bone = rig.dofs[roots[0]].bone
    K0 = rig.skin_matrices(theta_grasp)[0][root_bone]
    inv0 = np.linalg.inv(K0) @ M0
    for f in range(n_frames):
        V[f] = rig.skin(theta[f])[0]
        if first <= f <= last:
            Mo[f] = rig.skin_matrices(theta[f])[0][root_bone] @ inv0
    return SourceMotion(theta=theta, spline=spl, vertices=V, faces=rig.faces, object_matrices=Mo, fps=float(fps),
                        table=table, attached=(first, last), phases=phases, dof_names=rig.dof_names())


def box_corners(box):
    """(8, 3) world corners of a ``problem.Box``."""
    c = np.array(np.meshgrid([-1, 1], [-1, 1], [-1, 1], indexing="ij")).reshape(3, -1).T * box.half_extents
    return c @ box.matrix[:3, :3].T + box.matrix[:3, 3]


def table_under(object_vertices_world, hand_vertices=None, half_extents=(0.30, 0.25, 0.02)):
    """A ``problem.Box`` whose top face touches the lowest object vertex,
    under the object.  With ``hand_vertices`` (the grasping hand, world),
    the object stands near the table's edge: the box turns about world Z so
    that the hand vertices lower than the top hang beyond its edge (halfway
    between the object and them), as when a mug is picked up at the edge."""
    from contact_edit_ext.solvers.retarget.problem import Box
    P = np.asarray(object_vertices_world, float)
    h = np.asarray(half_extents, float)
    c = 0.5 * (P.min(axis=0) + P.max(axis=0))
    top = P[:, 2].min()
    M = np.eye(4)
    M[:3, 3] = (c[0], c[1], top - h[2])
    low = None if hand_vertices is None else np.asarray(hand_vertices, float)
    if low is not None:
        low = low[low[:, 2] < top]
    if low is not None and len(low):
        u = np.append((low[:, :2] - c[:2]).mean(axis=0), 0.0)
        u /= max(np.linalg.norm(u), 1e-12)
        reach = float(((P - c) @ u).max())
        hang = float(((low - c) @ u).min())
        if hang <= reach:
            raise ContactEditError("The hand reaches under the object: no table edge can pass between them")
        edge = 0.5 * (reach + hang)
        M[:3, :3] = np.column_stack([u, np.cross([0.0, 0.0, 1.0], u), [0.0, 0.0, 1.0]])
        M[:3, 3] = c + u * (edge - h[0])
        M[2, 3] = top - h[2]
    return Box(M, h)


def contacts_by_distance(motion, object_vertices, object_faces, threshold=0.003):
    """Per-frame contacts by distance (thesis 6.2.1 item 2): (object, hand)
    lists of F int64 arrays — object vertices (indices into
    ``object_vertices``, object frame) within ``threshold`` metres of a
    posed hand vertex, and hand vertices within ``threshold`` of the object
    surface or inside it (the side of the closest face)."""
    import igl
    from scipy.spatial import cKDTree
    Xo = np.ascontiguousarray(object_vertices, float)
    Fo = np.ascontiguousarray(object_faces, np.int64)
    tree_o = igl.AABB()
    tree_o.init(Xo, Fo)
    n = np.cross(Xo[Fo[:, 1]] - Xo[Fo[:, 0]], Xo[Fo[:, 2]] - Xo[Fo[:, 0]])
    lo, hi = Xo.min(axis=0) - threshold, Xo.max(axis=0) + threshold
    obj_c, hand_c = [], []
    for f in range(motion.n_frames):
        M = motion.object_matrices[f]
        H = (motion.vertices[f] - M[:3, 3]) @ M[:3, :3]          # the hand in the object's frame
        cand = np.flatnonzero(((H >= lo) & (H <= hi)).all(axis=1))
        if not len(cand):
            obj_c.append(np.zeros(0, np.int64))
            hand_c.append(np.zeros(0, np.int64))
            continue
        Q = np.ascontiguousarray(H[cand])
        d2, face, C = tree_o.squared_distance(Xo, Fo, Q)
        inside = ((Q - C) * n[face]).sum(axis=1) < 0
        hand_c.append(cand[(d2 <= threshold ** 2) | inside].astype(np.int64))
        near = np.flatnonzero(((Xo >= Q.min(axis=0) - threshold) & (Xo <= Q.max(axis=0) + threshold)).all(axis=1))
        d, _ = cKDTree(Q).query(Xo[near], distance_upper_bound=threshold)
        obj_c.append(near[d <= threshold].astype(np.int64))
    return obj_c, hand_c


def penetration_counts(motion, object_vertices, object_faces):
    """Hand vertices inside the object per frame (F,) int (closest-face side)."""
    import igl
    Xo = np.ascontiguousarray(object_vertices, float)
    Fo = np.ascontiguousarray(object_faces, np.int64)
    tree = igl.AABB()
    tree.init(Xo, Fo)
    n = np.cross(Xo[Fo[:, 1]] - Xo[Fo[:, 0]], Xo[Fo[:, 2]] - Xo[Fo[:, 0]])
    lo, hi = Xo.min(axis=0), Xo.max(axis=0)
    out = np.zeros(motion.n_frames, np.int64)
    for f in range(motion.n_frames):
        M = motion.object_matrices[f]
        H = (motion.vertices[f] - M[:3, 3]) @ M[:3, :3]
        Q = np.ascontiguousarray(H[((H >= lo) & (H <= hi)).all(axis=1)])
        if len(Q):
            _, face, C = tree.squared_distance(Xo, Fo, Q)
            out[f] = int((((Q - C) * n[face]).sum(axis=1) < 0).sum())
    return out


@dataclass
class Cylinder:
    """A solid upright cylinder fill (a cup with its cavity filled): axis
    through ``center`` (3,) world along +Z from ``z0`` to ``z1`` (m),
    ``radius`` m; ``depth`` as :meth:`Solid.depth`."""
    center: np.ndarray
    radius: float
    z0: float
    z1: float

    def transformed(self, M):
        M = np.asarray(M, float)
        if np.abs(M[:3, :3] - np.eye(3)).max() > 1e-12:
            raise ContactEditError("A cylinder fill can only be translated")
        c = np.asarray(self.center, float) + M[:3, 3]
        return Cylinder(c, self.radius, self.z0 + M[2, 3], self.z1 + M[2, 3])

    def depth(self, Q):
        xy = Q[:, :2] - np.asarray(self.center, float)[:2]
        r = np.linalg.norm(xy, axis=1)
        side = np.column_stack([xy / np.maximum(r, 1e-12)[:, None], np.zeros(len(Q))])
        ways = np.stack([self.radius - r, Q[:, 2] - self.z0, self.z1 - Q[:, 2]], axis=1)
        k = np.argmin(ways, axis=1)
        n = np.where((k == 0)[:, None], side, np.where((k == 1)[:, None], [0.0, 0.0, -1.0], [0.0, 0.0, 1.0]))
        return ways[np.arange(len(Q)), k], n


@dataclass
class PushOut:
    """What :func:`push_out` did: ``theta`` the pose, ``depth`` its deepest
    point (m, < 0: clear by that much), ``iterations``, ``retreat`` the
    mean displacement of the skin (world m), ``finger_change`` the largest
    finger DOF change (rig units)."""
    theta: np.ndarray
    depth: float
    iterations: int
    retreat: np.ndarray
    finger_change: float


def push_out(rig, theta, solid, clearance=0.0, margin=2e-4, step=0.002, iterations=200, damping=0.05, moving=None,
             start=None):
    """The pose ``theta`` pushed out of ``solid`` until every skin vertex is
    at least ``clearance`` m outside it (0: touching, the deepest point at
    most 0 m in).  The idea of the hold test's opening
    (``solvers/sim/hold.open_pose``) on the skin mesh: per iteration the DOF
    change x taking every vertex within ``margin`` of the surface its depth
    + ``margin`` out along its outward normal (at most ``step`` m), i.e.
    J x = b with J the normal rows of the skin Jacobian, solved as bounded
    damped least squares (``damping`` per rad, per cm for locations; the
    joint bounds hold, so a finger at its bound leaves the way out to the
    others and to the root).  As in the hold test the root only backs off
    (translates): a turned wrist would swing the far side of the hand into
    the table.  ``moving`` (D,) bool: the DOFs that may move (default all
    but the root's rotation); ``start`` (D,): the pose the iterations start
    from (default ``theta``; the result's offset and finger change are
    measured from ``theta``).  A :class:`PushOut`."""
    from contact_edit_ext.solvers.sim.hold import bounded_step
    roots = root_dofs(rig)
    fingers = np.setdiff1d(np.arange(rig.n_dofs), roots)
    scale = np.array([100.0 if d.kind == "loc" else 1.0 for d in rig.dofs])     # per cm / per rad
    th0 = rig.check_theta(np.asarray(theta, float)).copy()
    th = th0.copy() if start is None else rig.check_theta(np.asarray(start, float)).copy()
    lo, hi = np.asarray(rig.lower, float), np.asarray(rig.upper, float)
    if moving is None:
        turn = np.ones(rig.n_dofs, bool)           # the DOFs that move: all but the root's rotation
        turn[[k for k in roots if rig.dofs[k].kind == "rot"]] = False
    else:
        turn = np.asarray(moving, bool)
    worst = np.inf
    for it in range(iterations):
        P = rig.skin(th)[0]
        d, n = solid.depth(P, band=clearance + 0.02)
        d = d + clearance
        worst = float(d.max())
        if worst <= 0.0:
            return PushOut(th, worst - clearance, it, rig.skin(th)[0].mean(axis=0) - rig.skin(th0)[0].mean(axis=0),
                           float(np.abs(th - th0)[fingers].max()) if len(fingers) else 0.0)
        bad = np.flatnonzero(d > -margin)
        _, _, JP, _ = rig.jacobians(th, rig.vertex_binding(bad))
        A = np.einsum("kc,kdc->kd", n[bad], JP)
        b = np.clip(d[bad] + margin, 0.0, step)
        lower = np.where(turn, np.minimum(lo - th, 0.0), 0.0)
        upper = np.where(turn, np.maximum(hi - th, 0.0), 0.0)
        th = th + bounded_step(A, b, lower, upper, damping * step * np.where(turn, scale, 1.0))
    raise ContactEditError(f"The hand could not be moved out of the object in {iterations} steps "
                           f"(still {worst * 1e3:.2f} mm in)")
