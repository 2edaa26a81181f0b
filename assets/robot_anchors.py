# SPDX-License-Identifier: GPL-3.0-or-later
"""Fingertip contact sets of robot hands on the default objects.

A robot hand's contact set is one fingertip pad per finger (``ROBOT_HANDS``:
the distal bone of each finger and the joint that flexes it, the thumb
last) painted on the manifold wrapper (:func:`fingertip_pads`: the outermost
wrapper surface on the flexion side of the tip, an axis along the finger).
A default object's grasp (``OBJECT_GRASPS``) is a pinch: the grasp point
(object-local, m: the objects' origins are the centres of their bases),
the pinch axis (thumb -> fingers) and the approach (palm -> object), all in
the object's frame.  :func:`grip_pose` closes the hand along its ``grip``
direction until the thumb pad and the finger pads are the object's width
apart, :func:`hand_placement` is the rigid motion that puts those pads on
the grasp point with the hand's pinch and reach axes on the object's, and
the anchors of the transfer (:func:`pinch_pairs`) are the object points
closest to each pad's axis ends there: what an artist does by two clicks
per pad.  The solve (:func:`solve`) is the demo's: wrist first, then all
DOFs, SLSQP, from the rest pose at the placement.

No bpy; world space, metres, radians.
"""
from dataclasses import dataclass, field

import numpy as np


@dataclass(frozen=True)
class RobotHand:
    """A robot hand's pads: ``tips`` {distal bone: joint flexing it} (the
    thumb last), ``grip`` {joint: angle (rad)} the closing direction (scaled
    by :func:`grip_pose`), ``pad_radius`` m of the painted disks, ``inward``:
    pads face the other tips (parallel grippers) instead of the flexion side;
    ``reach`` m: the grasp point moved along the approach (negative: toward
    the palm, for grippers whose inner links would enter the object)."""
    tips: dict
    grip: dict
    pad_radius: float = 0.007
    inward: bool = False
    reach: float = 0.0


@dataclass(frozen=True)
class GraspFrame:
    """A pinch on an object, object-local: ``point`` (m), unit ``pinch``
    (thumb -> fingers) and ``approach`` (palm -> object) axes, the object's
    ``width`` (m) along the pinch axis at the point."""
    point: tuple
    pinch: tuple
    approach: tuple
    width: float


ROBOT_HANDS = {
    # Wonik Allegro (MuJoCo Menagerie MJCF and dex-urdf URDF share the joint names)
    "allegro": RobotHand({"ff_distal": "ffj3", "mf_distal": "mfj3", "rf_distal": "rfj3", "th_distal": "thj3"},
                         {"ffj1": 0.5, "ffj2": 0.6, "ffj3": 0.5, "mfj1": 0.5, "mfj2": 0.6, "mfj3": 0.5,
                          "rfj1": 0.5, "rfj2": 0.6, "rfj3": 0.5,
                          "thj0": 1.3, "thj1": 0.4, "thj2": 0.3, "thj3": 0.5}),
    # the same hand from dex-urdf: joint_<4 finger + k>.0, the thumb's distal link_15.0
    "allegro_urdf": RobotHand({"link_3.0": "joint_3.0", "link_7.0": "joint_7.0", "link_11.0": "joint_11.0",
                               "link_15.0": "joint_15.0"},
                              {"joint_1.0": 0.5, "joint_2.0": 0.6, "joint_3.0": 0.5, "joint_5.0": 0.5,
                               "joint_6.0": 0.6, "joint_7.0": 0.5, "joint_9.0": 0.5, "joint_10.0": 0.6,
                               "joint_11.0": 0.5, "joint_12.0": 1.3, "joint_13.0": 0.4, "joint_14.0": 0.3,
                               "joint_15.0": 0.5}),
    "leap": RobotHand({"if_ds": "if_dip", "mf_ds": "mf_dip", "rf_ds": "rf_dip", "th_ds": "th_ipl"},
                      {"if_mcp": 0.6, "if_pip": 0.6, "if_dip": 0.4, "mf_mcp": 0.6, "mf_pip": 0.6, "mf_dip": 0.4,
                       "rf_mcp": 0.6, "rf_pip": 0.6, "rf_dip": 0.4,
                       "th_cmc": 1.2, "th_axl": 0.6, "th_mcp": 0.3, "th_ipl": 0.4}, pad_radius=0.005),
    # Robotiq 2F-85: one free joint (left_driver); the pads ride on the followers
    "robotiq": RobotHand({"right_follower": "right_follower_joint", "left_follower": "left_follower_joint"},
                         {"left_driver_joint": 0.8}, pad_radius=0.006, inward=True, reach=-0.03),
}

# the default box is 60 x 45 x 100 mm (x, y, z), the cylinder 60 mm across and 120 mm tall
OBJECT_GRASPS = {
    "CE_Box": GraspFrame((0.0, 0.0, 0.06), (0.0, 1.0, 0.0), (0.0, 0.0, -1.0), 0.045),
    "CE_Cylinder": GraspFrame((0.0, 0.0, 0.07), (0.0, 1.0, 0.0), (0.0, 0.0, -1.0), 0.060),
}


def bone_dof(rig, bone):
    """Index of the single DOF of a robot bone (its joint)."""
    k = rig.dof_index([bone])
    if len(k) != 1:
        raise ValueError(f"bone {bone!r} has {len(k)} DOFs")
    return int(k[0])


def fingertip_pads(wm, rig, hand, joint_frames):
    """{bone: (faces, bary, axis)} of the hand's fingertip pads on the
    wrapper ``wm`` (SurfaceMesh, rest pose, world): faces within
    ``hand.pad_radius`` of the outermost wrapper point on the flexion side
    of the tip, facing that way; ``axis`` two surface points along the
    finger.  ``joint_frames`` {joint: (anchor (3,), axis (3,))} world, rest."""
    from contact_edit_ext.contact_edit.pairing import ray_hits
    C = wm.positions(np.arange(wm.n_faces), np.full((wm.n_faces, 3), 1 / 3))
    tipV = {bone: np.vstack([p.V for p in rig.parts if rig.names[p.bone] == bone]) for bone in hand.tips}
    out = {}
    for bone, joint in hand.tips.items():
        anchor, jaxis = (np.asarray(v, float) for v in joint_frames[joint])
        V = tipV[bone]
        c = V.mean(axis=0)
        far = V[np.argmax(np.linalg.norm(V - anchor, axis=1))]
        along = (far - anchor) / np.linalg.norm(far - anchor)
        if hand.inward:
            n = np.mean([tipV[b].mean(axis=0) for b in hand.tips if b != bone], axis=0) - c
            n -= along * (along @ n)
        else:
            n = np.cross(jaxis, c - anchor)
        n /= np.linalg.norm(n)
        origins = np.array([c + 0.3 * (far - c), c]) + 0.05 * n       # toward the tip, else the middle
        f, b, _ = ray_hits(wm, origins, -np.array([n, n]))
        if not (f >= 0).any():
            raise ValueError(f"no wrapper surface on the flexion side of {bone}")
        k = int(np.argmax(f >= 0))
        p = wm.positions(f[k:k + 1], b[k:k + 1])[0]
        r = hand.pad_radius
        sel = np.flatnonzero((np.linalg.norm(C - p, axis=1) < r) & (wm.face_normals @ n > 0.3))
        af, ab = wm.closest_points([p - 0.4 * r * along, p + 0.4 * r * along])
        out[bone] = (sel, np.full((len(sel), 3), 1 / 3), [(af[0], ab[0]), (af[1], ab[1])])
    return out


def _pad_centres(rig, theta, pads):
    return {bone: rig.points(theta, f, b)[0].mean(axis=0) for bone, (f, b, _) in pads.items()}


def grip_pose(rig, hand, pads, width, joint_dof):
    """(theta, pad centres {bone: (3,)}): the rest pose closed along
    ``hand.grip`` (scaled by s in [0, 1.5], bisection) until the thumb pad
    is ``width`` m from the mean of the finger pads (or as close as the
    scale allows).  ``joint_dof`` {joint: DOF index}."""
    thumb = list(hand.tips)[-1]

    def pose(s):
        th = rig.rest_theta.copy()
        for j, v in hand.grip.items():
            k = joint_dof[j]
            th[k] = np.clip(s * v, rig.lower[k], rig.upper[k])
        P = _pad_centres(rig, th, pads)
        gap = np.linalg.norm(np.mean([P[b] for b in hand.tips if b != thumb], axis=0) - P[thumb])
        return th, P, gap

    lo, hi = 0.0, 1.5
    for _ in range(30):                                 # the gap shrinks as the hand closes
        mid = 0.5 * (lo + hi)
        if pose(mid)[2] > width:
            lo = mid
        else:
            hi = mid
    th, P, _ = pose(0.5 * (lo + hi))
    return th, P


def _frame(x, z):
    x = np.asarray(x, float) / np.linalg.norm(x)
    z = np.asarray(z, float) - x * (x @ z)
    z /= np.linalg.norm(z)
    return np.column_stack([x, np.cross(z, x), z])


def hand_placement(rig, hand, pad_centres, grasp, object_matrix):
    """(4, 4) world motion of the hand that puts the grip pads' centre on
    the grasp point, the thumb -> fingers axis on the pinch axis and the
    palm -> pads reach on the approach (``object_matrix`` (4, 4) the
    object's world matrix; the root bone's rest head is the palm)."""
    thumb = list(hand.tips)[-1]
    P = pad_centres
    centre = np.mean([P[b] for b in hand.tips], axis=0)
    u = np.mean([P[b] for b in hand.tips if b != thumb], axis=0) - P[thumb]
    root = int(np.flatnonzero(np.asarray(rig.parent) < 0)[0])
    palm = (rig.arm_world @ rig.rest[root])[:3, 3]
    Mo = np.asarray(object_matrix, float)
    Ho = _frame(Mo[:3, :3] @ grasp.pinch, Mo[:3, :3] @ grasp.approach)
    Hh = _frame(u, centre - palm)
    R = Ho @ Hh.T
    B = np.eye(4)
    B[:3, :3] = R
    point = np.asarray(grasp.point, float) + hand.reach * np.asarray(grasp.approach, float)
    B[:3, 3] = Mo[:3, :3] @ point + Mo[:3, 3] - R @ centre
    return B


def pinch_pairs(rig, theta, pads, obj_mesh):
    """ContactPairs: each pad transferred (mirrored) onto the object at the
    object points closest to its axis ends in the pose ``theta`` (the grip
    at the placement)."""
    from contact_edit_ext.contact_edit import AEPatch
    from contact_edit_ext.contact_edit.pairing import ContactPair
    pairs = []
    for bone, (f, b, axis) in pads.items():
        patch = AEPatch.from_points(rig_surface(rig), f, b, axis=axis, name=bone)
        ends = rig.points(theta, np.array([axis[0][0], axis[1][0]]), np.array([axis[0][1], axis[1][1]]))[0]
        (sf, tf), (sb, tb) = obj_mesh.closest_points(ends)
        pairs.append(ContactPair.from_transfer(patch, patch.transfer(obj_mesh, (sf, sb), (tf, tb), mirror=True)))
    return pairs


def rig_surface(rig):
    """The wrapper of a rigid-parts rig as a SurfaceMesh (world, rest)."""
    from contact_edit_ext.contact_edit.mesh import SurfaceMesh
    if getattr(rig, "_surface", None) is None:
        rig._surface = SurfaceMesh(rig.wrapper_V, rig.faces)
    return rig._surface


INTERSECTION = 30.0    # lambda_i of the pad solve: a rigid pad cannot deform onto its targets, keep it out


def solve(rig, pairs, obj_mesh, theta0=None, intersection=INTERSECTION):
    """The demo's staged SLSQP solve: wrist first (fingers locked), then all
    DOFs with the grasp solver's intersection term (``intersection`` =
    lambda_i, the skin kept out of ``obj_mesh``; 0: Eq. 5.1 alone).  A rigid
    robot pinch needs it: without it the LEAP fingers sink 13-16 mm into
    the default box and cylinder (docs/robots.md)."""
    from contact_edit_ext.contact_edit.pairing import gather
    from contact_edit_ext.solvers import grasp
    from contact_edit_ext.solvers.solid import Solid
    hf, hb, q, m, w = gather(pairs, obj_mesh)
    root = int(np.flatnonzero(np.asarray(rig.parent) < 0)[0])
    wrist = rig.dof_index([rig.names[root]])
    fingers = np.setdiff1d(np.arange(rig.n_dofs), wrist)
    common = dict(weights={"distance": w, "prior": grasp.default_prior_weights(rig)}, method="LD_SLSQP")
    th0 = rig.rest_theta.copy() if theta0 is None else np.asarray(theta0, float)
    s1 = grasp.solve(rig, hf, hb, q, m, theta0=th0, locked=fingers, **common)
    if not intersection:
        return grasp.solve(rig, hf, hb, q, m, theta0=s1.theta, **common)
    common["weights"]["intersection"] = float(intersection)
    return grasp.solve(rig, hf, hb, q, m, theta0=s1.theta, obstacle=Solid(obj_mesh.V, obj_mesh.F), **common)


@dataclass
class RobotGrasp:
    """A robot grasp of a default object: the hand placement (4, 4), the
    grip pose, the pairs and the solver result."""
    placement: np.ndarray
    grip: np.ndarray
    pairs: list
    result: object
    pads: dict = field(default_factory=dict)
