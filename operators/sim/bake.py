# SPDX-License-Identifier: GPL-3.0-or-later
"""Bake a simulated motion (a hold test's ``SimTrajectory`` or a
``rollout.Recording``) to the timeline: per frame at the scene's frame rate
the pose bones the rig solves (``bridge.key_pose``), the armature object
when it carries the floating base, and the object's location / rotation.

Frame f = ``first`` + k shows the sample nearest to k / fps seconds of
simulated time (the hold test records at the scene's fps, so these are its
samples exactly).  Keys hold the MuJoCo state to float32 precision
(~1e-7 rad, ~1e-8 m at scene sizes)."""
from dataclasses import dataclass

import numpy as np

from ...contact_edit.errors import ContactEditError
from .. import bridge


@dataclass
class BakeResult:
    """Frames keyed (``first``..``last``), the trajectory sample shown at
    each (``samples`` (n,) int64), the poses written (``theta`` (n, D) rig
    units, after folding the base into the root), the keyed objects, and
    how far the keyed channels go beyond the rig's bounds
    (``limit_excess`` (D,) rig units, 0 inside): MuJoCo's joint limits are
    soft, and where a Limit Rotation constraint enforces a bound Blender
    shows that bone clamped (``clamped_bones``)."""
    first: int
    last: int
    samples: np.ndarray
    theta: np.ndarray
    objects: list
    armature_keyed: bool
    wall_s: float
    limit_excess: np.ndarray = None
    clamped_bones: list = None


def scene_fps(scene):
    """Frames per second of a Blender scene (fps / fps_base)."""
    return scene.render.fps / scene.render.fps_base


def frame_samples(times, fps):
    """Index of the trajectory sample nearest to each frame time k / fps,
    k = 0 .. floor(duration x fps) (times (T,) s, starting anywhere)."""
    times = np.asarray(times, float)
    if times.ndim != 1 or len(times) == 0 or not np.isfinite(times).all():
        raise ContactEditError("The simulated trajectory is empty: nothing to bake")
    t = times - times[0]
    n = int(np.floor(t[-1] * fps + 1e-6)) + 1
    ft = np.arange(n) / fps
    i = np.clip(np.searchsorted(t, ft), 0, len(t) - 1)
    prev = np.clip(i - 1, 0, len(t) - 1)
    return np.where(np.abs(t[prev] - ft) <= np.abs(t[i] - ft), prev, i).astype(np.int64)


def _key_object(ob, frame):
    path = {"QUATERNION": "rotation_quaternion", "AXIS_ANGLE": "rotation_axis_angle"}.get(
        ob.rotation_mode, "rotation_euler")
    ob.keyframe_insert("location", frame=frame)
    ob.keyframe_insert(path, frame=frame)


def bake(context, read, traj, first=None):
    """Key ``traj`` (times, theta, object poses as ``object_poses`` or
    ``objects``, optional base) on the
    timeline from frame ``first`` (default the current frame); extends the
    scene's frame range to cover it and returns a :class:`BakeResult`.
    Leaves the scene at frame ``first``."""
    import time
    t0 = time.perf_counter()
    scene = context.scene
    fps = scene_fps(scene)
    first = scene.frame_current if first is None else int(first)
    idx = frame_samples(traj.times, fps)
    theta = np.asarray(traj.theta, float)
    if theta.ndim != 2 or theta.shape[1] != read.rig.n_dofs or len(theta) != len(traj.times):
        raise ContactEditError(f"The trajectory's poses do not fit {read.arm.name} "
                               f"({read.rig.n_dofs} DOFs)")
    base = getattr(traj, "base", None)
    poses = getattr(traj, "object_poses", None) or getattr(traj, "objects", None) or {}
    poses = {n: np.asarray(p, float) for n, p in poses.items() if n in read.objects}
    prev, written, arm_keyed = {}, [], False
    for k, s in enumerate(idx):
        frame = first + k
        th, M_arm = read.write(theta[s], None if base is None else base[s],
                               {n: p[s] for n, p in poses.items()}, prev)
        bridge.key_pose(read.arm, read.rig, frame)
        if M_arm is not None:
            _key_object(read.arm, frame)
            arm_keyed = True
        for n in poses:
            _key_object(read.objects[n], frame)
        written.append(th)
    last = first + len(idx) - 1
    if scene.frame_end < last:
        scene.frame_end = last
    scene.frame_set(first)
    written = np.array(written)
    rig = read.rig
    excess = np.maximum(np.maximum(rig.lower - written, written - rig.upper).max(axis=0), 0.0)
    clamped = sorted({rig.names[rig.dofs[k].bone] for k in np.flatnonzero(excess > 1e-9)})
    return BakeResult(first=first, last=last, samples=idx, theta=written, objects=sorted(poses),
                      armature_keyed=arm_keyed, wall_s=time.perf_counter() - t0, limit_excess=excess,
                      clamped_bones=clamped)
