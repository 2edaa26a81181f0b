# SPDX-License-Identifier: GPL-3.0-or-later
"""Solve Frame Range (thesis 5.4.4): pose the rig at every frame of a range
from the animated contacts, keying the pose on the rig.

Per frame: the scene is set to the frame (Blender evaluates the patches'
channel F-curves and the object's transform), every paired patch is
evaluated by the AE model's own operations (``channels.evaluated``), pairs
of a released patch (weight 0 on either side) are left out and a partial
weight scales its pairs' terms, and the same ``solvers.grasp.SolveRequest``
Solve Grasp builds is solved with the previous frame's solution as the
prior (thesis 5.3.4; the first frame: the Grasp panel's prior) and, with
``warm_start``, as the start.  ``mode`` KEYED_FRAMES solves only the
frames where a patch channel (or the object's transform) has a key and lets
the rig's F-curves interpolate in joint space between them (the thesis'
cheaper mode).  Units: contact distances in scene units, joint jumps in
radians (rotation DOFs), times in seconds.
"""
import time
from dataclasses import dataclass, field

import numpy as np

from ...contact_edit.errors import ContactEditError
from .. import bridge
from ..grasp import solve as gs
from ..grasp.settings import settings
from ..store import patches
from . import channels

TRANSFORM_PATHS = ("location", "rotation_euler", "rotation_quaternion", "rotation_axis_angle", "scale",
                   "delta_location", "delta_rotation_euler", "delta_scale")


@dataclass(frozen=True)
class Link:
    """One stored pairing: the hand patch uid, the object patch uid, its
    name and the pair indices (hand points, object points)."""
    name: str
    hand_uid: int
    obj_uid: int
    hand_idx: np.ndarray
    obj_idx: np.ndarray


@dataclass
class FrameContacts:
    """The solver's input at one frame (as ``contact_edit.pairing.gather``):
    hand faces (n,) / bary (n, 3) on the rest skin, object points and
    outward normals (n, 3) in world space, per-pair weights (n,), and the
    names of the active and released patches."""
    hand_faces: np.ndarray
    hand_bary: np.ndarray
    target_xyz: np.ndarray
    target_normals: np.ndarray
    weights: np.ndarray
    active: list
    released: list


@dataclass
class RangePlan:
    """A frame-range solve read from Blender once (everything that can be
    refused is checked here, before anything changes)."""
    arm: object
    hand: object
    target: object
    rig: object
    links: list
    frames: list
    options: dict
    locked: object
    warm_start: bool
    mode: str
    warm_iterations: int = 0
    _world: dict = field(default_factory=dict)


def links_of(hand_obj):
    """The stored pairings of ``hand_obj`` (one object, as Solve Grasp):
    (target object, [Link])."""
    target, pairs = patches.contact_pairs(hand_obj)         # validates: pairs exist, one object, readable
    out = []
    for item in hand_obj.contact_edit.patches:
        if item.paired_object is not target:
            continue
        _, oit = patches.find(target, item.paired_uid)
        if oit is None:
            continue
        pi = patches.pair_indices(item)
        ok = np.flatnonzero(pi >= 0)
        out.append(Link(item.name, int(item.uid), int(oit.uid), ok, pi[ok]))
    return target, out


def _transform_keys(obj):
    from .remap import object_fcurves
    frames = set()
    for fc in object_fcurves(obj):
        if fc.data_path in TRANSFORM_PATHS:
            co = np.empty(2 * len(fc.keyframe_points), np.float32)
            fc.keyframe_points.foreach_get("co", co)
            frames.update(float(x) for x in co[0::2])
    return frames


def animated_keys(hand_obj, target, links):
    """Key frames of the paired patches' channels (both sides) and of the
    object's transform; empty when nothing of the contacts is animated."""
    hand_idx = {patches.find(hand_obj, ln.hand_uid)[0] for ln in links}
    obj_idx = {patches.find(target, ln.obj_uid)[0] for ln in links}
    frames = set(channels.key_frames(hand_obj, hand_idx)) | set(channels.key_frames(target, obj_idx))
    return sorted(frames | _transform_keys(target))


def world_surface(plan):
    """The object's world-space SurfaceMesh at the current frame (cached
    per world matrix: an object that does not move is built once)."""
    M = np.array(plan.target.matrix_world, float)
    key = M.round(12).tobytes()
    mesh = plan._world.get(key)
    if mesh is None:
        if len(plan._world) > 4:
            plan._world.clear()
        mesh = plan._world[key] = bridge.surface_mesh(plan.target)
    return mesh


def frame_contacts(plan):
    """:class:`FrameContacts` at the current frame: every link's evaluated
    patches; a link whose weight (hand x object patch weight) is 0 is left out."""
    mesh = world_surface(plan)
    hf, hb, q, m, w, active, released = [], [], [], [], [], [], []
    for ln in plan.links:
        hit, oit = patches.find(plan.hand, ln.hand_uid)[1], patches.find(plan.target, ln.obj_uid)[1]
        if hit is None or oit is None:
            raise ContactEditError(f"Patch '{ln.name}' was deleted while the frame range was solved")
        ch, co = channels.channels_of(hit), channels.channels_of(oit)
        weight = ch.weight * co.weight
        if weight <= 0.0:
            released.append(ln.name)
            continue
        eh, eo = channels.evaluated(plan.hand, hit, ch), channels.evaluated(plan.target, oit, co)
        if len(ln.hand_idx) and (ln.hand_idx.max() >= len(eh.faces) or ln.obj_idx.max() >= len(eo.faces)):
            raise ContactEditError(f"{ln.name}: the pairing refers to points the patches no longer have; "
                                   "break the pairing and transfer again")
        of, ob = eo.faces[ln.obj_idx], eo.bary[ln.obj_idx]
        hf.append(eh.faces[ln.hand_idx])
        hb.append(eh.bary[ln.hand_idx])
        q.append(mesh.positions(of, ob))
        m.append(mesh.normals(of, ob))
        w.append(np.full(len(ln.hand_idx), float(weight)))
        active.append(ln.name)
    if not active:
        return FrameContacts(np.zeros(0, np.int64), np.zeros((0, 3)), np.zeros((0, 3)), np.zeros((0, 3)),
                             np.zeros(0), active, released)
    return FrameContacts(*(np.concatenate(a) for a in (hf, hb, q, m, w)), active, released)


def request(plan, contacts, start, prior):
    """The SolveRequest of one frame, built by Solve Grasp's own
    ``build_request`` (operators/grasp/solve.py); ``start`` theta0, ``prior`` theta_P."""
    return gs.build_request(plan.rig, (contacts.hand_faces, contacts.hand_bary, contacts.target_xyz,
                                       contacts.target_normals, contacts.weights),
                            start, prior, plan.locked, plan.options)


def solve_frame(plan, contacts, prior, start=None, iterations=0):
    """Solve one frame from ``prior`` (theta_P; also the start unless
    ``start`` is given); returns the GraspResult.  ``iterations`` > 0: that
    many projected Levenberg-Marquardt iterations on the same objective
    (``solvers.live.LMStepper``, as Live Solve) instead of a full solve with
    the chosen method — for warm starts, where the optimum is near."""
    req = request(plan, contacts, prior if start is None else start, prior)
    with gs.measuring(plan.rig):
        if iterations <= 0:
            return req.solve()
        from ...solvers.live import LMStepper
        lm = LMStepper(req.objective(), max_iter=iterations)
        while lm.iterate() == "running":
            pass
        return lm.result()


def first_prior(plan, opt, current):
    """theta_P of the first frame: the Grasp panel's prior (AUTO / REST /
    CURRENT, as Solve Grasp) -> (theta, label)."""
    return gs.choose_prior(plan.arm, plan.rig, opt["prior"], current)


def frames_of(start, end, step, mode, keyed):
    """The frames to solve: every ``step``-th frame of [start, end] (the end
    included), or for KEYED_FRAMES the keyed frames inside the range plus
    both ends."""
    if end < start:
        raise ContactEditError(f"The frame range ends ({end}) before it starts ({start})")
    if step < 1:
        raise ContactEditError(f"The frame step must be 1 or more, got {step}")
    if mode == "KEYED_FRAMES":
        inside = {int(round(f)) for f in keyed if start <= f <= end}
        return sorted(inside | {start, end})
    frames = list(range(start, end + 1, step))
    if frames[-1] != end:
        frames.append(end)
    return frames


def joint_jump(rig, a, b):
    """Largest change of a rotation DOF between two poses (radians)."""
    rot = np.array([d.kind != "loc" for d in rig.dofs])
    return float(np.abs(np.asarray(a) - np.asarray(b))[rot].max()) if rot.any() else 0.0


def plan_of(context, op):
    """Read and check everything the frame-range solve needs (nothing changes)."""
    src = settings(context) if op.use_panel_settings else op
    opt = {k: getattr(src, k) for k in gs.SOLVER_FIELDS if k != "insert_keyframe"}
    arm, hand_obj = gs.resolve(context, op.armature, op.hand)
    rig = gs.rig_of(arm, hand_obj, op.root, "")
    target, links = links_of(hand_obj)
    keyed = animated_keys(hand_obj, target, links)
    if not keyed:
        raise ContactEditError(f"None of {hand_obj.name}'s contacts is animated: key a patch channel "
                               "(hover over it in the Animation panel and press I) or the object, "
                               "or use Solve Grasp for one pose")
    sc = context.scene
    start = op.frame_start if op.properties.is_property_set("frame_start") else sc.frame_start
    end = op.frame_end if op.properties.is_property_set("frame_end") else sc.frame_end
    frames = frames_of(int(start), int(end), int(op.frame_step), op.mode, keyed)
    locked = gs.locked_mask(rig, op.locked_bones)
    return RangePlan(arm, hand_obj, target, rig, links, frames, opt, locked, bool(op.warm_start), op.mode,
                     int(getattr(op, "warm_iterations", 0)))


def run(context, plan, stop=None):
    """Generator: solve and key every frame of ``plan`` (yields (label,
    done, total)); returns the JSON report."""
    sc = context.scene
    rows, prev, prev_frame = [], None, None
    t_all = time.perf_counter()
    n = len(plan.frames)
    for i, f in enumerate(plan.frames):
        yield f"frame {f}", i, n
        if stop is not None and stop.is_set():
            break
        sc.frame_set(f)
        t0 = time.perf_counter()
        contacts = frame_contacts(plan)
        t_contacts = time.perf_counter() - t0
        if prev is None:
            prior, prior_label = first_prior(plan, plan.options, bridge.get_pose(plan.arm, plan.rig))
        else:
            prior, prior_label = prev, f"frame {prev_frame}"
        row = {"frame": f, "prior": prior_label, "prior_frame": prev_frame, "warm": bool(plan.warm_start),
               "active": contacts.active, "released": contacts.released, "pairs": int(len(contacts.weights)),
               "contacts_s": t_contacts}
        if not contacts.active:             # every contact released: hold the pose
            theta = prior.copy()
            row.update(status="held (no active contacts)", time_s=0.0, cpu_s=0.0, iterations=0,
                       contact_distance=None)
        else:
            warm = plan.warm_start and prev is not None
            cpu = time.process_time()
            res = solve_frame(plan, contacts, prior, None if plan.warm_start else plan.rig.rest_theta,
                              plan.warm_iterations if warm else 0)
            theta = res.theta
            row.update(method=res.method, status=res.status, time_s=res.time, cpu_s=time.process_time() - cpu,
                       iterations=res.iterations,
                       contact_distance=res.contact_distance, objective=res.objective["total"])
        row["joint_jump"] = 0.0 if prev is None else joint_jump(plan.rig, prev, theta)
        row["theta"] = [float(v) for v in theta]
        bridge.set_pose(plan.arm, plan.rig, theta)
        bridge.key_pose(plan.arm, plan.rig, f)
        rows.append(row)
        prev, prev_frame = theta, f
    yield "done", n, n
    return summary_of(plan, rows, time.perf_counter() - t_all)


def summary_of(plan, rows, total_s):
    solved = [r for r in rows if r["contact_distance"] is not None]
    return {
        "armature": plan.arm.name, "hand": plan.hand.name, "object": plan.target.name, "mode": plan.mode,
        "warm_start": plan.warm_start, "warm_iterations": plan.warm_iterations, "method": plan.options["method"],
        "frames": [r["frame"] for r in rows],
        "solved_frames": len(solved), "total_s": total_s,
        "time_per_frame_s": float(np.mean([r["time_s"] for r in solved])) if solved else 0.0,
        "max_joint_jump": max((r["joint_jump"] for r in rows), default=0.0),
        "contact_distance_mean": float(np.mean([r["contact_distance"]["mean"] for r in solved])) if solved else None,
        "contact_distance_max": max((r["contact_distance"]["max"] for r in solved), default=None),
        "per_frame": rows}

