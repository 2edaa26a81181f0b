# SPDX-License-Identifier: GPL-3.0-or-later
"""ContactMPC bottle lift-and-pour task (thesis §7.3, issue 16), from a
demonstration retargeted onto the Allegro hand with our pipeline.

**Bottle** (:func:`bottle_mesh`, made here): a closed lathed solid, origin
at the centre of its base, +Z up: a 3 cm radius, 12 cm body (the default
cylinder ``CE_Cylinder``'s, so the default contact set's cylinder anchors
``assets/contacts.OBJECT_ANCHORS['CE_Cylinder']`` grasp it), a 3 cm
shoulder narrowing to a 1.2 cm radius neck, 4 cm long (19 cm tall).

**Source motion** (:func:`pour_motion`, no bpy): the default hand reaches,
grasps the bottle's body, lifts it by ``lift`` m and tilts hand and bottle
by ``tilt`` (110 deg) about the horizontal axis across the approach through
the bottle's centre (the pour), and holds it there to the end.

**Demonstration**: ``scripts/make_mpc_demos.py --task pour`` (the same
pipeline as the hand-off: Allegro, per-finger axes and fingertip markers,
the little finger's chart empty), committed as
``assets/mpc_demos/pour.npz`` (``assets/mpc_handoff.MPCDemo``).

**Completed** (:func:`pour_completion`): at the end the bottle's axis is
tilted at least ``TILT_DONE`` (90 deg) from the vertical and it was not
dropped (the hand-off's rule: never more than 3 cm below the demonstrated
height while the demonstration holds it at least 3 cm above its resting
height).

World frame, metres, radians.
"""
import numpy as np

from . import mpc_handoff
from .mpc_handoff import DROP_M

DEMO = mpc_handoff.ROOT / "mpc_demos" / "pour.npz"
BODY_R, BODY_H, NECK_R, SHOULDER, NECK_L = 0.03, 0.12, 0.012, 0.03, 0.04
TILT, TILT_DONE = np.radians(110.0), np.radians(90.0)
PHASES = (("approach", "open", "far", 3), ("shape", "half", "far", 2), ("reach", "shape", "pre", 2),
          ("grasp", "grasp", "near", 4), ("lift", "grasp", "up", 4), ("pour", "grasp", "tilt", 9))


def bottle_mesh(sections=64, max_edge=0.006):
    """(V (n, 3), F (m, 3)) of the bottle in its own frame (a closed,
    consistently wound lathe: origin at the base centre, +Z up), its edges
    subdivided to at most ``max_edge`` m (contacts by distance are between
    vertices: the object needs them a few mm apart)."""
    import trimesh
    top = BODY_H + SHOULDER + NECK_L
    profile = np.array([[0.0, 0.0], [BODY_R, 0.0], [BODY_R, BODY_H], [NECK_R, BODY_H + SHOULDER],
                        [NECK_R, top], [0.0, top]])
    m = trimesh.creation.revolve(profile, sections=sections)
    V, F = trimesh.remesh.subdivide_to_size(m.vertices, m.faces, max_edge=max_edge)
    m = trimesh.Trimesh(V, F, process=True)
    return np.asarray(m.vertices, float), np.asarray(m.faces, np.int64)


def pour_motion(rig, theta_grasp, object_matrix, table, solid, fps=24.0, n_frames=96, approach=0.10, lift=0.10,
                tilt=TILT, clearance=0.005):
    """A ``motion.SourceMotion``: reach, grasp, lift by ``lift`` m, tilt by
    ``tilt`` rad about the horizontal axis across the approach through the
    bottle's centre, hold.  Arguments as ``mpc_handoff.handoff_motion``."""
    from scipy.spatial.transform import Rotation
    from .motion import moved_root
    key, away = mpc_handoff.reach_keys(rig, theta_grasp, table, solid, approach, clearance)
    centre = solid.V.mean(axis=0) + [0.0, 0.0, lift]
    up = mpc_handoff._translation([0.0, 0.0, lift])
    T = np.eye(4)
    T[:3, :3] = Rotation.from_rotvec(float(tilt) * np.cross([0.0, 0.0, 1.0], away)).as_matrix()
    T[:3, 3] = centre - T[:3, :3] @ centre
    g = key["near"]
    key.update(up=moved_root(rig, g, up), tilt=moved_root(rig, g, T @ up))
    return mpc_handoff.keyed_motion(rig, g, object_matrix, key, PHASES, fps, n_frames, ("grasp", "pour"),
                                    table=table)


def tilt_of(quats, up):
    """(N,) angles (rad) between world +Z and the body axis ``up`` (3,,
    body frame) of the body quaternions ``quats`` (N, 4) w x y z."""
    from scipy.spatial.transform import Rotation
    q = np.asarray(quats, float)
    R = Rotation.from_quat(q[:, [1, 2, 3, 0]]).as_matrix()
    return np.arccos(np.clip(R[:, 2, :] @ np.asarray(up, float), -1.0, 1.0))


def pour_completion(object_demo, object_qpos, rest_z):
    """callable(qpos (N, nq)) -> ``tilt_deg`` (the bottle's axis from the
    vertical at the end), ``max_tilt_deg``, ``max_drop_m``, ``lift_m``,
    ``final_position_error_m``, ``dropped``, ``completed`` (module doc; the
    rows spread evenly over the demonstration, as in a whole run)."""
    from scipy.spatial.transform import Rotation
    demo = np.asarray(object_demo, float)
    qadr = np.asarray(object_qpos, np.int64)
    up = Rotation.from_quat(demo[0, [4, 5, 6, 3]]).as_matrix().T @ [0.0, 0.0, 1.0]   # body axis upright at rest

    def completion(qpos):
        q = np.asarray(qpos)[:, qadr]
        drop, lift = mpc_handoff.drop_and_lift(q, demo[:, 2], rest_z)
        tilt = tilt_of(q[:, 3:], up)
        dropped = bool(drop > DROP_M)
        return {"tilt_deg": float(np.degrees(tilt[-1])), "max_tilt_deg": float(np.degrees(tilt.max())),
                "max_drop_m": drop, "lift_m": lift,
                "final_position_error_m": float(np.linalg.norm(q[-1, :3] - demo[-1, :3])), "dropped": dropped,
                "completed": bool(tilt[-1] >= TILT_DONE and not dropped)}
    return completion


def pour_task(path=DEMO):
    """The bottle lift-and-pour task from the committed demonstration."""
    demo = mpc_handoff.load_demo(path)
    task = mpc_handoff.task_from_demo(demo, name="pour")
    done = pour_completion(demo.object_demo, task.object_qpos, float(demo.object_demo[0, 2]))
    import dataclasses
    return dataclasses.replace(task, completion=done)
