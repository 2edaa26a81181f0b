# SPDX-License-Identifier: GPL-3.0-or-later
"""MuJoCo Preview operators: sim_build (build and check the model),
sim_hold_test (the hold test; modal with a progress bar and Esc in a window,
EXEC in batch), sim_bake (the simulated motion keyed on the timeline) and
sim_export (MJCF).  They take Solve Grasp's ``armature`` / ``hand`` names,
the object from the stored pairs (``target`` overrides), the model settings
from the scene's MuJoCo Preview settings, and write their JSON report to
``report_path`` when it is set.  Failures are ContactEditError reports and
leave the scene as it was.  Live mode is in ``live.py``."""
import json
import threading
import time

import bpy
import mujoco
import numpy as np
from bpy.props import EnumProperty, FloatProperty, StringProperty

from ...contact_edit.errors import ContactEditError
from ..grasp.solve import write_report
from ..reporting import check_properties, reports_errors
from . import bake as bk
from . import scene as sc
from .settings import hold_settings, settings, sim_settings

REPORT_PATH = StringProperty(name="Report Path", subtype="FILE_PATH", default="",
                             description="Write the JSON report here ('//' = next to the .blend file)")


def common_props():
    return {
        "armature": StringProperty(name="Armature", description="Hand armature (empty: Grasp panel setting)"),
        "hand": StringProperty(name="Skin", description="Skin with the contact pairs (empty: Grasp panel setting)"),
        "target": StringProperty(name="Object", description="Object to simulate (empty: the paired object)"),
        "report_path": REPORT_PATH,
    }


def read(context, op):
    """The scene read with the panel's model settings (timed)."""
    s = settings(context)
    t0 = time.perf_counter()
    r = sc.read_scene(context, op.armature, op.hand, op.target, sim_settings(s), s.table)
    return r, time.perf_counter() - t0


def model_summary(r, build_s):
    """sim_build's report: where the model came from (``model``: 'rig', the
    generic builder, or 'robot file', an imported hand with coupled joints),
    model counts, masses, contacts and penetration at the posed grasp (after
    ``mj_forward``)."""
    from ...solvers.robot.sim import RobotSimScene
    sim = r.sim
    m = sim.model
    d = mujoco.MjData(m)
    sim.set_pose(sim.theta, d)
    mujoco.mj_forward(m, d)
    names = [m.geom(i).name for i in range(m.ngeom)]
    hand_bodies = set(sim.bone_body.tolist())
    dist = d.contact.dist[:d.ncon] if d.ncon else np.zeros(0)
    hulls = [n for n in names if n.startswith("hull.")]
    return {
        "armature": r.arm.name, "hand": r.hand.name, "object": r.target,
        "model": "robot file" if isinstance(sim, RobotSimScene) else "rig",
        "bodies": int(m.nbody), "joints": int(m.njnt), "dofs": int(r.rig.n_dofs), "actuators": int(m.nu),
        "equality_constraints": int(m.neq),
        "geoms": int(m.ngeom), "hand_hulls": len(hulls),
        "bodies_with_hulls": len({int(m.geom_bodyid[m.geom(n).id]) for n in hulls} & hand_bodies),
        "mass_kg": {n: float(m.body_subtreemass[b]) for n, b in sim.object_body.items()}
        | {"hand": float(m.body_subtreemass[m.body("hand.base").id])},
        "volume_m3": {n: float(v) for n, v in sim.object_volume.items()},
        "decomposition": r.decomposition,
        "contacts": int(d.ncon),
        "initial_penetration_m": float(max(0.0, -dist.min())) if len(dist) else 0.0,
        "timestep_s": float(m.opt.timestep),
        "friction": [float(x) for x in sim.settings.friction], "condim": int(sim.settings.condim),
        "cone": sim.settings.cone, "build_s": build_s,
    }


class CONTACTEDIT_OT_sim_build(bpy.types.Operator):
    """Build the MuJoCo model of the hand and the paired object and check it (bodies, hulls, mass, penetration)"""
    bl_idname = "contact_edit.sim_build"
    bl_label = "Build Model"
    bl_options = {"REGISTER", "UNDO"}
    __annotations__ = common_props()

    @reports_errors
    def execute(self, context):
        r, build_s = read(context, self)
        rep = model_summary(r, build_s)
        write_report(self.report_path, rep)
        self.report({"INFO"}, f"MuJoCo model: {rep['bodies']} bodies, {rep['joints']} joints, "
                              f"{rep['hand_hulls']} hand hulls; {r.target} "
                              f"{rep['mass_kg'][r.target] * 1000:.0f} g; {rep['contacts']} contacts, "
                              f"penetration {rep['initial_penetration_m'] * 1000:.2f} mm "
                              f"(built in {build_s:.2f} s)")
        return {"FINISHED"}


def hold_summary(result, r, build_s):
    rep = result.to_dict()
    rep["armature"], rep["object"] = r.arm.name, r.target
    rep.setdefault("timings", {})["build_s"] = build_s
    return rep


def verdict_line(rep):
    return ("Held" if rep.get("held") else "Not held") + ": " + ", ".join(
        f"{p['name']} {p['verdict']}" for p in rep.get("phases", []))


def _hold_test():
    try:
        from ...solvers.sim.hold import hold_test
    except ImportError:
        raise ContactEditError("The hold test is not available in this build") from None
    return hold_test


class CONTACTEDIT_OT_sim_hold_test(bpy.types.Operator):
    """Simulate the posed grasp: close, settle, lift and shake; verdict per phase (held / slipped / dropped)"""
    bl_idname = "contact_edit.sim_hold_test"
    bl_label = "Hold Test"
    bl_options = {"REGISTER", "UNDO"}
    __annotations__ = common_props()

    _timer = None

    def _finish(self, context, result, r, build_s):
        rep = hold_summary(result, r, build_s)
        write_report(self.report_path, rep)
        settings(context).last_report = json.dumps(rep)
        self.report({"INFO"}, verdict_line(rep))
        return {"FINISHED"}

    @reports_errors
    def execute(self, context):
        hold_test = _hold_test()
        r, build_s = read(context, self)
        result = hold_test(r.sim, r.theta, r.target, hold_settings(settings(context)), record=False)
        return self._finish(context, result, r, build_s)

    def invoke(self, context, event):
        if bpy.app.background or context.window_manager is None or context.window is None:
            return self.execute(context)
        return self.start_modal(context)

    def start_modal(self, context):
        """Read the scene, run the hold test on a worker thread (bpy-free:
        MuJoCo only), poll it from a timer in :meth:`modal`."""
        try:
            check_properties(self)
            hold_test = _hold_test()
            self._read, self._build_s = read(context, self)
            hs = hold_settings(settings(context))
        except ContactEditError as e:
            self.report({"WARNING"}, str(e))
            return {"CANCELLED"}
        self._stop, self._t, self._out = threading.Event(), [0.0], {}
        r = self._read

        def work():
            try:
                self._out["result"] = hold_test(r.sim, r.theta, r.target, hs, progress=self._progress,
                                                stop=self._stop.is_set, record=False)
            except Exception as e:        # reported by modal()
                self._out["error"] = e
        self._total = 100.0
        self._thread = threading.Thread(target=work, daemon=True)
        self._thread.start()
        wm = context.window_manager
        self._timer = wm.event_timer_add(0.1, window=context.window)
        wm.modal_handler_add(self)
        wm.progress_begin(0, 100)
        context.workspace.status_text_set("Hold test…  Esc: cancel")
        return {"RUNNING_MODAL"}

    def _progress(self, *args):
        """HOLD's progress callback: a fraction in [0, 1] (or anything
        numeric); kept for the progress bar."""
        try:
            self._t[0] = float(args[0])
        except (TypeError, ValueError, IndexError):
            pass

    def _cleanup(self, context):
        wm = context.window_manager
        wm.event_timer_remove(self._timer)
        wm.progress_end()
        context.workspace.status_text_set(None)

    def modal(self, context, event):
        if event.type in {"ESC", "RIGHTMOUSE"} and event.value == "PRESS":
            self._stop.set()
            self._thread.join(5.0)
            self._cleanup(context)
            self.report({"WARNING"}, "Hold test cancelled")
            return {"CANCELLED"}
        if event.type != "TIMER":
            return {"PASS_THROUGH"}
        if self._thread.is_alive():
            f = self._t[0]
            context.window_manager.progress_update(int(100 * min(max(f if f <= 1.0 else 0.0, 0.0), 1.0)))
            return {"RUNNING_MODAL"}
        self._cleanup(context)
        err = self._out.get("error")
        if err is not None:
            self.report({"WARNING"} if isinstance(err, ContactEditError) else {"ERROR"}, str(err))
            return {"CANCELLED"}
        try:
            return self._finish(context, self._out["result"], self._read, self._build_s)
        except ContactEditError as e:
            self.report({"WARNING"}, str(e))
            return {"CANCELLED"}


class CONTACTEDIT_OT_sim_bake(bpy.types.Operator):
    """Simulate and key the motion on the timeline (bones and object per frame at the scene's frame rate)"""
    bl_idname = "contact_edit.sim_bake"
    bl_label = "Bake"
    bl_options = {"REGISTER", "UNDO"}
    __annotations__ = {
        **common_props(),
        "mode": EnumProperty(name="Motion", default="PANEL", items=[
            ("PANEL", "Panel", "The MuJoCo Preview panel's choice"),
            ("HOLD_TEST", "Hold Test", "The hold test's motion"),
            ("SIMULATE", "Simulate", "The hand holding its pose for Duration while the object moves freely")]),
        "duration": FloatProperty(name="Duration", default=0.0, min=0.0, max=600.0, unit="TIME_ABSOLUTE",
                                  description="Simulated seconds of a Simulate bake (0: panel setting)"),
    }

    @reports_errors
    def execute(self, context):
        from .rollout import simulate
        s = settings(context)
        mode = s.bake_mode if self.mode == "PANEL" else self.mode
        r, build_s = read(context, self)
        fps = bk.scene_fps(context.scene)
        t0 = time.perf_counter()
        rep = {"armature": r.arm.name, "object": r.target, "mode": mode, "fps": fps}
        if mode == "HOLD_TEST":
            hs = hold_settings(s, record_fps=fps)
            result = _hold_test()(r.sim, r.theta, r.target, hs, record=True)
            traj = result.trajectory
            rep["hold_test"] = hold_summary(result, r, build_s)
            s.last_report = json.dumps(rep["hold_test"])
        else:
            traj, _ = simulate(r.sim, self.duration or s.duration, fps)
        sim_s = time.perf_counter() - t0
        write_report(self.report_path, dict(rep, frames=len(bk.frame_samples(traj.times, fps))))
        res = bk.bake(context, r, traj)
        rep.update(first_frame=res.first, last_frame=res.last, frames=int(res.last - res.first + 1),
                   armature_keyed=res.armature_keyed, objects=res.objects,
                   limit_excess_rad=float(res.limit_excess.max(initial=0.0)), clamped_bones=res.clamped_bones,
                   timings={"build_s": build_s, "simulate_s": sim_s, "bake_s": res.wall_s})
        write_report(self.report_path, rep)
        msg = (f"Baked {rep['frames']} frames ({res.first}-{res.last}) of {mode.lower().replace('_', ' ')} "
               f"motion at {fps:g} fps")
        if res.clamped_bones:
            msg += (f"; the simulation went up to {np.degrees(rep['limit_excess_rad']):.1f}° past the rotation "
                    f"limits of {', '.join(res.clamped_bones)} (shown clamped by their constraints)")
        self.report({"INFO"}, msg)
        return {"FINISHED"}


class CONTACTEDIT_OT_sim_export(bpy.types.Operator):
    """Write the MuJoCo scene as MJCF (one XML with its meshes) to run it outside Blender"""
    bl_idname = "contact_edit.sim_export"
    bl_label = "Export MJCF"
    bl_options = {"REGISTER", "UNDO"}
    __annotations__ = {
        **common_props(),
        "filepath": StringProperty(name="File Path", subtype="FILE_PATH", default="",
                                   description="The .xml file to write ('//' = next to the .blend file)"),
        "filter_glob": StringProperty(default="*.xml", options={"HIDDEN"}),
    }

    @reports_errors
    def execute(self, context):
        from ...solvers.sim import export_mjcf
        if not self.filepath:
            raise ContactEditError("Choose the .xml file to export to")
        path = bpy.path.abspath(self.filepath)
        r, build_s = read(context, self)
        out = export_mjcf(r.sim, path)
        try:
            again = mujoco.MjModel.from_xml_path(str(out))
        except ValueError as e:
            raise ContactEditError(f"The exported MJCF does not reload in MuJoCo: {e}") from None
        m = r.sim.model
        rep = {"path": str(out), "armature": r.arm.name, "object": r.target, "bytes": out.stat().st_size,
               "bodies": int(m.nbody), "joints": int(m.njnt), "actuators": int(m.nu), "geoms": int(m.ngeom),
               "keyframes": int(m.nkey),
               "reload": {"bodies": int(again.nbody), "joints": int(again.njnt), "actuators": int(again.nu),
                          "geoms": int(again.ngeom), "keyframes": int(again.nkey)},
               "build_s": build_s}
        write_report(self.report_path, rep)
        self.report({"INFO"}, f"Wrote {out} ({rep['bodies']} bodies, {rep['geoms']} geoms)")
        return {"FINISHED"}

    def invoke(self, context, event):
        if not self.filepath:
            import pathlib
            stem = pathlib.Path(bpy.data.filepath).stem if bpy.data.filepath else "scene"
            self.filepath = f"//{stem}_mujoco.xml"
        context.window_manager.fileselect_add(self)
        return {"RUNNING_MODAL"}


_classes = (CONTACTEDIT_OT_sim_build, CONTACTEDIT_OT_sim_hold_test, CONTACTEDIT_OT_sim_bake,
            CONTACTEDIT_OT_sim_export)
register, unregister = bpy.utils.register_classes_factory(_classes)
