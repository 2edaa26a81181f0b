# SPDX-License-Identifier: GPL-3.0-or-later
"""Track Motion (thesis ch. 7): ContactMPC tracks the retargeted motion in
MuJoCo and bakes what the simulation did.

``contact_edit.sim_track_motion`` takes the Retarget panel's result (this
session's fitted result, else the panel's Result file), its target rig and
skin and its object (and table, else the MuJoCo panel's), reads the
object's world matrix at each retargeted frame, builds the MuJoCo scene
with the MuJoCo panel's model settings at the first retargeted frame, and
the tracking task (``solvers.sim.mpc.from_retarget``).  The controller
(``solvers.sim.mpc.track``) runs in a worker thread; in a window the job
shows its progress and stops on Esc (``retarget.job.JobOperator``).  The
tracked motion -- the rig (the floating base folded into the root when it
has six DOFs, else onto the armature object) and the object -- is baked
at the demonstration's timing (simulated time / slow-down) from the first
retarget frame into new actions ``<rig>_tracked`` / ``<object>_tracked``
(the retargeted action is kept, unassigned, with a fake user; a new track
replaces the last tracked actions).  Esc or a failure restores
everything.  ``report_path``: JSON with the time to failure, the
completion flags, the settings and the timings."""
import time
from types import SimpleNamespace

import bpy
import numpy as np
from bpy.props import EnumProperty, FloatProperty, IntProperty

from ...contact_edit.errors import ContactEditError
from ...solvers.sim.mpc import BUDGET, CostWeights
from ..grasp.solve import write_report
from ..retarget import state
from ..retarget.job import JobOperator, in_thread
from ..retarget.settings import settings as retarget_settings
from ..grasp.ops import REPORT_PATH

VARIANTS = [("OURS", "ContactMPC", "PCA control points and the contact term (thesis §7.2)"),
            ("NO_CONTACT", "No Contact Term", "Ablation: the contact-correspondence weight at 0"),
            ("JOINT", "Joint Space", "Ablation: sampling each DOF's control points (σ = 60°) instead of PCs")]


def track_props():
    """The tracking settings (annotations), defaults = ``mpc.BUDGET``."""
    b = BUDGET
    return {
        "samples": IntProperty(name="Samples", default=b.samples, min=2, max=4096,
                               description="Sampled policies per planning step (thesis: 128)"),
        "horizon": FloatProperty(name="Horizon", default=b.horizon, min=0.01, max=10.0, unit="TIME_ABSOLUTE",
                                 description="Planning horizon (s of simulated time; thesis: 2.5)"),
        "replan_ms": FloatProperty(name="Replan (ms)", default=b.replan_ms, min=1.0, max=1000.0,
                                   description="Simulated milliseconds between planning steps (thesis: 10)"),
        "slowdown": FloatProperty(name="Slow-Down", default=b.slowdown, min=1.0, max=20.0,
                                  description="How many times slower the simulation plays the demonstration "
                                              "(thesis: 5-10)"),
        "seed": IntProperty(name="Seed", default=b.seed, min=0, description="Seed of the sampling noise"),
        "variant": EnumProperty(name="Variant", items=VARIANTS, default="OURS"),
        "duration": FloatProperty(name="Duration", default=0.0, min=0.0, max=600.0, unit="TIME_ABSOLUTE",
                                  description="Simulated seconds to track (0: the whole slowed demonstration)"),
    }


def mpc_settings(src):
    """``mpc.MPCSettings`` from the operator's (or panel's) values."""
    v = src.variant
    return BUDGET.replace(samples=int(src.samples), horizon=float(src.horizon), replan_ms=float(src.replan_ms),
                          slowdown=float(src.slowdown), seed=int(src.seed),
                          space="joint" if v == "JOINT" else "pca",
                          weights=CostWeights(contact=0.0) if v == "NO_CONTACT" else CostWeights())


def retarget_result(context):
    """(RetargetResult, where from): the session's fitted result, else the
    Retarget panel's Result file."""
    from ...solvers.retarget.pipeline import RetargetResult
    sess = state.session(context)
    if sess.result is not None and getattr(sess.result, "spline", None) is not None and "fit" in sess.done:
        return sess.result, "session"
    path = retarget_settings(context).result_path
    if path:
        import os
        full = bpy.path.abspath(path)
        if os.path.isfile(full):
            return RetargetResult.load(full), full
    raise ContactEditError("No retargeting result: run Retarget (Retarget panel) or set its Result file")


def object_matrices(context, obj, frames):
    """(F, 4, 4) rigid world matrices (scale removed) of ``obj`` at scene
    frames; the scene is left at ``frames[0]``."""
    from ..retarget.sequence import _rigid
    scene = context.scene
    out = []
    for f in frames:
        scene.frame_set(int(f))
        out.append(_rigid(np.array(obj.matrix_world))[0])
    scene.frame_set(int(frames[0]))
    return np.array(out)


def _num(x):
    """A float for JSON (None for NaN)."""
    return None if not np.isfinite(x) else float(x)


def summary(rep):
    t = rep["ttf"]
    return (f"Tracked {rep['simulated_s']:.2f} s: time to failure {t['percent']:.0f} %"
            f"{' (failed)' if t['failed'] else ''}, object end error "
            f"{100 * rep['completion'].get('final_position_error_m', float('nan')):.1f} cm")


class CONTACTEDIT_OT_sim_track_motion(JobOperator, bpy.types.Operator):
    """Track the retargeted motion in MuJoCo with ContactMPC (predictive sampling over PCA curves) and bake
    the simulated hand and object"""
    bl_idname = "contact_edit.sim_track_motion"
    bl_label = "Track Motion"
    bl_options = {"REGISTER", "UNDO"}
    __annotations__ = {**track_props(), "report_path": REPORT_PATH}

    _read = None
    _transforms = None

    def steps(self, context):
        from ...solvers.sim.mpc import track
        from ...solvers.sim.mpc.from_retarget import task_from_retarget
        from . import bake as bk
        from . import scene as sc
        from .settings import settings, sim_settings
        t0 = time.perf_counter()
        timings = {}
        res, source = retarget_result(context)
        rs = retarget_settings(context)
        arm, hand, obj = rs.target_rig, rs.target_hand, rs.object
        if arm is None or hand is None:
            raise ContactEditError("Choose the target rig and skin in the Retarget panel")
        if obj is None:
            raise ContactEditError("Choose the object in the Retarget panel")
        sess = state.session(context)
        if source == "session" and sess.target and sess.target != arm.name:
            raise ContactEditError(f"The retargeting result is for {sess.target}, not {arm.name}: retarget again")
        mpc = mpc_settings(self)                      # bad settings fail before anything changes
        frames = np.asarray(res.frames, np.int64)
        yield "reading the object's motion", 0, len(frames)
        M = object_matrices(context, obj, frames)
        s = settings(context)
        t = time.perf_counter()
        self._read = read = sc.read_scene(context, arm.name, hand.name, obj.name, sim_settings(s),
                                          rs.table if rs.table is not None else s.table)
        self._transforms = sc.take_transforms(read)
        task, tmap = task_from_retarget(res, read.sim, read.rig, obj.name, M, name=f"{arm.name} tracking")
        timings["build_s"] = time.perf_counter() - t
        box = {}
        t = time.perf_counter()
        out = yield from in_thread(lambda: track(task, mpc, progress=lambda d, n: box.update(done=d, total=n),
                                                 stop=self.stop, duration=self.duration or None),
                                   box, "tracking")
        timings["track_s"] = time.perf_counter() - t
        if out.stopped:
            raise ContactEditError("Tracking stopped")
        yield "baking", 0, 1
        t = time.perf_counter()
        names = {read.arm.name: f"{read.arm.name}_tracked", obj.name: f"{obj.name}_tracked"}
        for ob in (read.arm, obj):
            ad = ob.animation_data
            if ad is not None and ad.action is not None:
                if ad.action.name != names[ob.name]:
                    ad.action.use_fake_user = True                  # the retargeted motion stays in the file
                ad.action = None
        qpos = np.vstack([task.qpos0[None], out.qpos])            # the initial state shows at the first frame
        times = np.concatenate([[0.0], out.time]) / mpc.slowdown
        traj = SimpleNamespace(times=times, theta=tmap.theta(qpos), base=tmap.base(qpos),
                               object_poses={obj.name: tmap.object_pose(qpos)})
        baked = bk.bake(context, read, traj, first=int(frames[0]))
        timings["bake_s"] = time.perf_counter() - t
        timings["total_s"] = time.perf_counter() - t0
        ttf = out.ttf
        rep = {"operator": "contact_edit.sim_track_motion", "result": source, "armature": read.arm.name,
               "object": obj.name, "variant": self.variant, "frames": [int(frames[0]), int(frames[-1])],
               "simulated_s": float(out.time[-1]) if len(out.time) else 0.0,
               "ttf": {"percent": float(ttf.percent), "failed": bool(ttf.failed), "fail_time_s": _num(ttf.fail_time),
                       "first_expected_s": _num(ttf.first), "last_expected_s": _num(ttf.last)},
               "completion": out.completion, "pairs": int(tmap.pairs), "contacts": int(tmap.contacts),
               "settings": {"samples": mpc.samples, "horizon_s": mpc.horizon, "replan_ms": mpc.replan_ms,
                            "slowdown": mpc.slowdown, "seed": mpc.seed, "space": mpc.space,
                            "sigma2": mpc.sigma2, "joint_sigma_deg": mpc.joint_sigma_deg,
                            "sim_timestep_s": mpc.sim_timestep, "plan_timestep_s": mpc.plan_timestep,
                            "threads": mpc.threads, "weights": vars(mpc.weights)},
               "timings": dict(timings, plans=int(len(out.plan_wall)),
                               plan_mean_s=float(out.plan_wall.mean()) if len(out.plan_wall) else 0.0,
                               realtime_factor=out.realtime_factor, rollout_steps=int(out.rollout_steps)),
               "bake": {"first": baked.first, "last": baked.last, "armature_keyed": baked.armature_keyed,
                        "objects": baked.objects,
                        "actions": {ob.name: names[ob.name] for ob in (read.arm, obj)
                                    if ob.animation_data is not None and ob.animation_data.action is not None}}}
        write_report(self.report_path, rep)
        for ob in (read.arm, obj):                 # last (nothing fails after it): a new track replaces the last one
            new, old = ob.animation_data.action if ob.animation_data else None, bpy.data.actions.get(names[ob.name])
            if new is not None:
                if old is not None and old != new:
                    bpy.data.actions.remove(old)
                new.name = names[ob.name]
        s.track_last_report = summary(rep)
        self.report({"INFO"}, s.track_last_report)          # the job ends here: no Esc after the renaming

    def restore(self, context):
        from . import scene as sc
        if self._read is not None and self._transforms is not None:
            sc.restore(self._read, self._transforms)


classes = (CONTACTEDIT_OT_sim_track_motion,)
register, unregister = bpy.utils.register_classes_factory(classes)
