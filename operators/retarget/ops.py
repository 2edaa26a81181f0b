# SPDX-License-Identifier: GPL-3.0-or-later
"""The retargeting operators (thesis 6.2): one per pipeline step and Run.

Each is thin: it reads Blender data (``sequence``, ``annotations``), hands
plain arrays to ``solvers.retarget`` and writes the result back (the baked
action).  Every one has EXEC properties for batch jobs (names of the
objects, '' = the Retarget panel's choice; the options, or the panel's with
``use_panel_settings``) and a ``report_path`` for its JSON report; the long
ones show progress and stop on Esc in a window (``job.JobOperator``).
Steps hand their results to the next through ``state.Session``.
"""
import time

import bpy
import numpy as np
from bpy.props import BoolProperty, StringProperty

from ...contact_edit.errors import ContactEditError
from ..grasp.ops import REPORT_PATH
from ..grasp.solve import write_report
from . import state
from .job import JobOperator, in_thread
from .settings import pipeline_props, settings

OPTION_NAMES = tuple(pipeline_props())


def _objects_props():
    return {
        "source": StringProperty(name="Source Hand", description="Mesh of the source motion ('' = panel)"),
        "object": StringProperty(name="Object", description="The manipulated object ('' = panel)"),
        "table": StringProperty(name="Table", description="Box the hand keeps out of ('' = panel)"),
        "target_rig": StringProperty(name="Target Rig", description="Armature to animate ('' = panel)"),
        "target_hand": StringProperty(name="Target Skin", description="Its skin or wrapper ('' = panel)"),
        "use_panel_settings": BoolProperty(name="Use Panel Settings", default=False, options={"SKIP_SAVE"},
                                           description="Take the options from the Retarget panel"),
        "report_path": REPORT_PATH,
    }


def _obj(name, fallback, what, required=True):
    if name:
        ob = bpy.data.objects.get(name)
        if ob is None:
            raise ContactEditError(f"No object named {name!r} ({what})")
        return ob
    if fallback is None and required:
        raise ContactEditError(f"Choose the {what} in the Retarget panel")
    return fallback


class _Step(JobOperator):
    """Shared reading of the objects and options; ``self.rep`` the report."""
    bl_options = {"REGISTER", "UNDO"}

    def option_source(self, context):
        """Where the options are read: the panel's settings with *Use Panel
        Settings*, else the operator's own properties."""
        return settings(context) if self.use_panel_settings else self

    def pipeline_options(self, context):
        """The pipeline options (operator's, or the panel's)."""
        from ...solvers.retarget.pipeline import RetargetOptions
        src = self.option_source(context)
        w = {k: getattr(src, f"weight_{k}") for k in ("marker", "distance", "normal", "table", "object", "prior")}
        self.measure_step = src.measure_every
        return RetargetOptions(contact_mode=src.contact_mode.lower(), contact_threshold=src.contact_threshold,
                               pair_cutoff=src.pair_cutoff, max_pairs=src.max_pairs, workers=src.workers,
                               acc_threshold=src.acc_threshold,
                               rounds=src.rounds, n_control=src.n_control, weights=w,
                               contact_loss=src.contact_loss.lower(), correct=src.correct_iterations).check()

    def objects(self, context):
        """Write the operator's object choices into the panel settings (so
        the annotations and later steps see the same objects)."""
        s = settings(context)
        chosen = {"source": _obj(self.source, s.source, "source hand"),
                  "object": _obj(self.object, s.object, "object"),
                  "table": _obj(self.table, s.table, "table", required=False),
                  "target_rig": _obj(self.target_rig, s.target_rig, "target rig"),
                  "target_hand": _obj(self.target_hand, s.target_hand, "target skin")}
        for key, kind, what in (("source", "MESH", "source hand"), ("object", "MESH", "object"),
                                ("target_rig", "ARMATURE", "target rig"), ("target_hand", "MESH", "target skin"),
                                ("table", "MESH", "table")):
            ob = chosen[key]
            if ob is not None and ob.type != kind:
                raise ContactEditError(f"The {what} {ob.name} must be a {kind.lower()}")
        for key, ob in chosen.items():          # only once every choice is valid
            if getattr(s, key) != ob:
                setattr(s, key, ob)
        return s

    def start_report(self, context):
        self.rep = {"operator": type(self).bl_idname, "timings": {}}
        self._t0 = time.perf_counter()

    def end_report(self, context, summary):
        self.rep["timings"]["total_s"] = time.perf_counter() - self._t0
        write_report(self.report_path, self.rep)
        settings(context).last_report = summary
        self.report({"INFO"}, summary)

    # ------------------------------------------------------------ the stages
    def stage_contacts(self, context, opt):
        from ...solvers.retarget.contacts import extract_contacts
        from .sequence import frame_range, iter_sequence
        s = self.objects(context)
        sess = state.session(context)
        t = time.perf_counter()
        gen = iter_sequence(context, s.source, s.object, s.table, frame_range(context, s))
        while True:
            try:
                done, total = next(gen)
            except StopIteration as e:
                seq = e.value
                break
            yield "reading frames", done, total
        self.rep["timings"]["read_s"] = time.perf_counter() - t
        box = {}
        t = time.perf_counter()
        sc = yield from in_thread(lambda: extract_contacts(
            seq, opt.contact_mode, opt.contact_threshold, opt.pair_cutoff, max_pairs=opt.max_pairs,
            progress=lambda d, n: box.update(done=d, total=n), stop=self.stop), box, "pairing contacts")
        self.rep["timings"]["contacts_s"] = time.perf_counter() - t
        sess.seq, sess.seq_source, sess.source_contacts = seq, seq, sc
        sess.finish("contacts")
        self.rep["contacts"] = sc.stats
        self.rep["frames"] = [int(seq.frames[0]), int(seq.frames[-1])]

    def stage_transfer(self, context, opt):
        from ...solvers.retarget.pipeline import transfer_contacts
        from .annotations import atlas_from_settings, markers_from_settings
        s = self.objects(context)
        sess = state.session(context)
        sess.require("contacts")
        t = time.perf_counter()
        src = self.option_source(context)
        atlas = atlas_from_settings(context, s, radius=src.chart_radius, scales=src.chart_scales)
        markers = markers_from_settings(s)
        contacts = sess.source_contacts
        sess.seq = sess.seq_source
        if s.substitute is not None:
            sess.seq, contacts, self.rep["substitution"] = _substituted(sess.seq_source, contacts, s.substitute,
                                                                       opt.pair_cutoff)
        box = {}
        tr = yield from in_thread(lambda: transfer_contacts(atlas, contacts), box, "transferring")
        sess.atlas, sess.markers, sess.transferred = atlas, markers, tr
        sess.finish("transfer")
        self.rep["timings"]["transfer_s"] = time.perf_counter() - t
        self.rep["transfer"] = tr.counts
        self.rep["markers"] = int(len(markers.source_faces))

    def stage_solve(self, context, opt):
        from ...solvers.retarget import passes
        from ...solvers.retarget.pipeline import RetargetResult, build_problem
        from ..grasp.solve import is_measured, rig_of
        s = self.objects(context)
        sess = state.session(context)
        sess.require("transfer")
        rig = rig_of(s.target_rig, s.target_hand)
        if is_measured(rig):
            raise ContactEditError(f"{s.target_rig.name} is driven by constraints or drivers: retarget onto its "
                                   "deform rig (a plain armature + skin) for now")
        prob = build_problem(sess.seq, rig, sess.transferred, sess.markers, opt.weights,
                             length_unit=opt.length_unit, contact_loss=opt.contact_loss)
        res = RetargetResult([d.name for d in rig.dofs], [d.kind for d in rig.dofs], sess.seq.frames, sess.seq.fps,
                             contacts=sess.transferred)
        box = {}
        prog = lambda d, n: box.update(done=d, total=n)  # noqa: E731
        t = time.perf_counter()
        res.theta_root = yield from in_thread(lambda: passes.pass1_root(prob, progress=prog, stop=self.stop),
                                              box, "pass 1 (root)")
        res.timings["pass1_s"] = time.perf_counter() - t
        t = time.perf_counter()
        box.clear()
        res.theta_pass2 = yield from in_thread(lambda: passes.pass2(prob, res.theta_root, workers=opt.workers,
                                                                    progress=prog, stop=self.stop),
                                               box, "pass 2 (all DOFs)")
        res.timings["pass2_s"] = time.perf_counter() - t
        res.timings["pass2_per_frame_ms"] = 1e3 * res.timings["pass2_s"] / max(1, prob.n_frames)
        res.theta = res.theta_pass2.copy()
        sess.rig, sess.problem, sess.result, sess.target = rig, prob, res, s.target_rig.name
        sess.finish("solve")
        self.rep["solve"] = dict(res.timings, frames=int(prob.n_frames), dofs=int(rig.n_dofs),
                                 workers=int(opt.workers), weights={k: float(v) for k, v in prob.weights.items()})

    def stage_refine(self, context, opt):
        from ...solvers.retarget import passes, refine
        sess = state.session(context)
        sess.require("solve")
        res, prob = sess.result, sess.problem
        kinds = res.kinds
        box = {}
        t = time.perf_counter()
        ref = yield from in_thread(lambda: refine.refine(
            res.theta_pass2, prob.fps, kinds,
            lambda fr, seeds: passes.resolve(prob, fr, seeds, workers=opt.workers, stop=self.stop),
            threshold=opt.acc_threshold, rounds=opt.rounds), box, "refining")
        res.theta, res.invalid = ref.thetas, ref.invalid
        res.timings["refine_s"] = time.perf_counter() - t
        sess.finish("refine")
        self.rep["refine"] = {k: v for k, v in ref.report().items() if k != "details"}
        self.rep["refine"]["threshold"] = float(opt.acc_threshold)

    def stage_fit(self, context, opt):
        from ...solvers.retarget import spline
        sess = state.session(context)
        sess.require("refine")
        res, rig = sess.result, sess.rig
        t = time.perf_counter()
        n = min(opt.n_control, max(4, len(res.frames)))
        box = {}
        from ...solvers.retarget.pipeline import fit_bounds
        bounds = fit_bounds(rig, sess.problem.root_dofs)
        res.spline = yield from in_thread(lambda: spline.fit(res.theta, n, *bounds, mask=~res.invalid,
                                                             dof_names=res.dof_names),
                                          box, "fitting")
        res.timings["fit_s"] = time.perf_counter() - t
        fitted = res.spline.evaluate(np.arange(len(res.frames)))
        ok = ~res.invalid
        err = np.abs(fitted - res.theta)[ok]
        self.rep["fit"] = {"n_control": int(n), "max_abs_residual": float(err.max()) if err.size else 0.0,
                           "rms_residual": float(np.sqrt((err ** 2).mean())) if err.size else 0.0}
        if opt.correct:
            # the fitted curve itself brought onto every frame's contacts (refine.correct)
            from ...solvers.retarget import refine
            t = time.perf_counter()
            box.clear()
            res.spline = yield from in_thread(
                lambda: refine.correct(sess.problem, res.spline, *bounds, threshold=opt.acc_threshold,
                                       iterations=opt.correct), box, "correcting the curve")
            res.timings["correct_s"] = time.perf_counter() - t
            c = res.spline.info["correction"]
            self.rep["fit"]["correction"] = {"iterations": int(c["iterations"]), "loss": c["loss"],
                                             "objective": [float(v) for v in c["objective"]]}
        sess.finish("fit")
        path = settings(context).result_path
        if path:
            full = bpy.path.abspath(path)
            res.stats = dict(self.rep)
            res.save(full)
            self.rep["result_path"] = full

    def stage_bake(self, context, opt):
        from .fcurves import bake_spline
        sess = state.session(context)
        sess.require("fit")
        s = self.objects(context)
        if s.target_rig.name != sess.target:
            raise ContactEditError(f"The solve was for {sess.target}, not {s.target_rig.name}: solve again")
        res = sess.result
        rep = bake_spline(s.target_rig, sess.rig, res.spline, frame_offset=int(res.frames[0]),
                          action_name=f"{s.target_rig.name}_retarget")
        self.rep["bake"] = rep
        yield "baked", 1, 1

    def stage_metrics(self, context, opt):
        from ...solvers.retarget import refine
        from ...solvers.retarget.metrics import retarget_metrics
        sess = state.session(context)
        sess.require("fit")
        res, prob, rig, seq = sess.result, sess.problem, sess.rig, sess.seq
        theta = res.spline.evaluate(np.arange(len(res.frames)))
        viol = (refine.acceleration(theta, prob.fps, res.kinds) > opt.acc_threshold).sum(axis=1)
        box = {}
        t = time.perf_counter()
        m = yield from in_thread(lambda: retarget_metrics(rig, theta, prob, seq, violations=viol,
                                                          every=self.measure_step), box, "measuring")
        self.rep["timings"]["metrics_s"] = time.perf_counter() - t
        sess.metrics = m
        self.rep["metrics"] = m.summary

    def restore(self, context):
        pass


def _substituted(seq, contacts, obj, cutoff):
    """(sequence with the new object, contacts traced onto it, report): the
    new object is taken where it is now, in the original object's frame at
    the first frame (it then follows the original's motion)."""
    import dataclasses
    from ...contact_edit.mesh import SurfaceMesh
    from ...solvers.retarget.substitute import substitute
    from ..bridge.mesh import world_arrays
    V, F = world_arrays(obj)
    M0 = seq.object_matrices[0]
    local = (V - M0[:3, 3]) @ M0[:3, :3]
    try:
        mesh = SurfaceMesh(local, F)
    except ContactEditError as e:
        raise ContactEditError(f"The substitute {obj.name}: {e}") from None
    new_contacts, rep = substitute(contacts, mesh, "trace", cutoff=2 * cutoff)
    if rep["kept"] == 0:
        raise ContactEditError(f"No contact reaches {obj.name}: place it where the original object is at the "
                               "first frame")
    seq = dataclasses.replace(seq, object_vertices=mesh.V.copy(), object_faces=mesh.F.copy(), object_name=obj.name)
    return seq, new_contacts, dict(rep, object=obj.name)


def _props(extra=None):
    return {**_objects_props(), **pipeline_props(), **(extra or {})}


def _make(name, label, doc, stages, summary):
    """An operator class running ``stages`` (names of _Step.stage_* methods)."""
    def steps(self, context):
        self.start_report(context)
        opt = self.pipeline_options(context)
        for st in stages:
            yield from getattr(self, f"stage_{st}")(context, opt)
        self.end_report(context, summary(self.rep))

    return type(f"CONTACTEDIT_OT_{name}", (_Step, bpy.types.Operator), {
        "__doc__": doc, "bl_idname": f"contact_edit.{name}", "bl_label": label,
        "__annotations__": _props(), "steps": steps})


def _s_contacts(r):
    c = r["contacts"]
    return f"{c['pairs']} contact pairs on {c['contact_frames']} of {c['frames']} frames"


def _s_transfer(r):
    t = r["transfer"]
    return f"{t['kept']} of {t['source']} contacts transferred"


def _s_solve(r):
    s = r["solve"]
    return f"Solved {s['frames']} frames ({s['pass2_per_frame_ms']:.1f} ms per frame)"


def _s_refine(r):
    f = r["refine"]
    return f"Refined in {f['rounds']} rounds, {f['invalid_samples']} samples left out"


def _s_fit(r):
    return f"Fitted {r['fit']['n_control']} control points (max residual {r['fit']['max_abs_residual']:.4f})"


def _s_bake(r):
    return f"Baked {r['bake'].get('keys', '?')} keys"


def _s_metrics(r):
    m = r["metrics"]
    return "Metrics: " + ", ".join(f"{k} {v:.3g}" for k, v in list(m.items())[:4] if isinstance(v, (int, float)))


def _s_run(r):
    return f"Retargeted: {_s_transfer(r)}; {_s_solve(r)}; {_s_bake(r)}"


CLASSES = (
    _make("retarget_extract_contacts", "Extract Contacts", "Pair the source hand and the object per frame "
          "(given contacts by rays, or by distance)", ["contacts"], _s_contacts),
    _make("retarget_transfer", "Transfer Contacts", "Transfer every frame's source contacts onto the target "
          "hand through the charts (axial curves)", ["transfer"], _s_transfer),
    _make("retarget_solve", "Solve Frames", "Pose the target per frame: root pass, then all DOFs (Eq. 6.3)",
          ["solve"], _s_solve),
    _make("retarget_refine", "Refine", "Replace frames whose acceleration is too high and re-solve them",
          ["refine"], _s_refine),
    _make("retarget_fit", "Fit Curves", "Fit one bounded cubic B-spline per DOF", ["fit"], _s_fit),
    _make("retarget_bake", "Bake Action", "Write the fitted curves to the target rig's action as Bezier keys",
          ["bake"], _s_bake),
    _make("retarget_metrics", "Measure", "Intersection volumes, contact and marker errors of the fitted motion",
          ["metrics"], _s_metrics),
    _make("retarget_run", "Retarget", "Run every step: contacts, transfer, solve, refine, fit, bake, metrics",
          ["contacts", "transfer", "solve", "refine", "fit", "bake", "metrics"], _s_run),
)


classes = CLASSES


register, unregister = bpy.utils.register_classes_factory(classes)
