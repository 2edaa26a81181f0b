# SPDX-License-Identifier: GPL-3.0-or-later
"""``contact_edit.design_study``: hand-design prototyping (thesis 8.1).

Every task object's contact map (patches of the reference hand paired with
the object) is transferred to each hand candidate (the armatures of a
collection, with their skins, and the reference hand itself), solved and
scored (``solvers/design.py``).  The result table goes to ``report_path``
(JSON) and to the scene (``scene['contact_edit_design_study']``, JSON);
poses are left as they were.  A window run shows progress and stops on Esc
(``retarget.job.JobOperator``); the solves and the hold tests run in a
worker thread.
"""
import json
import time

import bpy
from bpy.props import BoolProperty, FloatProperty, IntProperty, StringProperty

from ...contact_edit.errors import ContactEditError
from ...solvers import jsonable
from ..grasp.ops import REPORT_PATH
from ..grasp.solve import write_report
from ..retarget.job import JobOperator, in_thread
from . import reading

RESULT_KEY = "contact_edit_design_study"


def _object(name, kind, what):
    ob = bpy.data.objects.get(name) if name else None
    if ob is None:
        raise ContactEditError(f"No {what} named {name!r}")
    if ob.type != kind:
        raise ContactEditError(f"The {what} {ob.name} must be a {kind.lower()}, not a {ob.type.lower()}")
    return ob


class CONTACT_EDIT_OT_design_study(JobOperator, bpy.types.Operator):
    """Transfer each object's contact map to every hand candidate, solve the grasps and score them"""
    bl_idname = "contact_edit.design_study"
    bl_label = "Design Study"
    bl_options = {"REGISTER", "UNDO"}

    reference_rig: StringProperty(name="Reference Rig", default="CE_HandRig",
                                  description="Armature of the hand the task contacts were authored on")
    reference_hand: StringProperty(name="Reference Skin", default="CE_Hand",
                                   description="Its skin: the contact maps' hand side lives on it")
    candidates: StringProperty(name="Candidates", default="",
                               description="Collection of candidate armatures with their skins ('' = none)")
    include_reference: BoolProperty(name="Include Reference", default=True,
                                    description="Score the reference hand too")
    objects: StringProperty(name="Objects", default="",
                            description="Task objects, comma-separated ('' = every object paired with the "
                                        "reference hand)")
    method: StringProperty(name="Method", default="LD_SLSQP", description="Grasp solver (LD_SLSQP, LM, ...)")
    max_iter: IntProperty(name="Max Iterations", default=500, min=1, max=100000)
    hold_test: BoolProperty(name="Hold Test", default=True, description="Run the MuJoCo hold test per grasp")
    radius: FloatProperty(name="Chart Radius", default=0.03, min=1e-6, max=10.0, unit="LENGTH",
                          description="Contacts farther than this from every axis are dropped")
    cover: FloatProperty(name="Cover Distance", default=0.005, min=1e-6, max=1.0, unit="LENGTH",
                         description="An object contact point is covered when the posed skin is this close")
    report_path: REPORT_PATH

    def _inputs(self):
        from ...solvers.design import StudySettings
        arm = _object(self.reference_rig, "ARMATURE", "reference rig")
        hand = _object(self.reference_hand, "MESH", "reference skin")
        if self.objects.strip():
            objs = [_object(n.strip(), "MESH", "task object") for n in self.objects.split(",") if n.strip()]
        else:
            objs = reading.paired_objects(hand)
        if not objs:
            raise ContactEditError(f"No task objects: transfer patches of {hand.name} onto the objects first")
        pairs = reading.collection_candidates(self.candidates) if self.candidates else []   # cheap checks first
        tasks = [reading.task_of(hand, ob) for ob in objs]
        reference = reading.candidate_of(arm, hand)
        cands = ([reference] if self.include_reference else []) + [
            reading.candidate_of(a, s) for a, s in pairs if a != arm]
        if not cands:
            raise ContactEditError("No hand candidates: name a collection of armatures or include the reference")
        st = StudySettings(method=self.method, max_iter=self.max_iter, hold=self.hold_test,
                           radius=self.radius, cover_m=self.cover)
        return reference, cands, tasks, st

    def steps(self, context):
        from ...solvers.design import iter_study
        t0 = time.perf_counter()
        yield "reading", 0, 1
        reference, cands, tasks, st = self._inputs()
        read_s = time.perf_counter() - t0
        gen = iter_study(reference, cands, tasks, st, stop=self.stop)
        box = {"done": 0, "total": len(cands) * (len(tasks) + 1)}

        def step():
            try:
                return False, next(gen)
            except StopIteration as e:
                return True, e.value

        label = "starting"
        while True:
            finished, value = yield from in_thread(step, box, label)
            if finished:
                study = value
                break
            label, box["done"], box["total"] = value
            yield value
        rep = study.to_dict()
        rep.update(operator=self.bl_idname, reference=reference.name,
                   timings={"read_s": read_s, "study_s": study.seconds, "total_s": time.perf_counter() - t0})
        write_report(self.report_path, rep)
        context.scene[RESULT_KEY] = json.dumps(rep, default=jsonable.default)
        held = sum(bool(c.held) for c in study.cells)
        self.report({"INFO"}, f"Design study: {len(cands)} candidates x {len(tasks)} objects in "
                              f"{study.seconds:.1f} s" + (f", {held} grasps held" if st.hold else ""))


classes = (CONTACT_EDIT_OT_design_study,)


def register():
    for c in classes:
        bpy.utils.register_class(c)


def unregister():
    for c in reversed(classes):
        bpy.utils.unregister_class(c)
