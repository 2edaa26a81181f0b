# SPDX-License-Identifier: GPL-3.0-or-later
"""Make the ContactMPC demonstrations (issue 16) with the bpy module: the
default hand's source motion retargeted onto the Allegro with our pipeline,
stored as ``assets/mpc_demos/<task>.npz`` (``assets/mpc_handoff.MPCDemo``).

    .venv/bin/python scripts/make_mpc_demos.py --task handoff
    .venv/bin/python scripts/make_mpc_demos.py --task pour
    .venv/bin/python scripts/make_mpc_demos.py --task doorknob
    .venv/bin/python scripts/make_mpc_demos.py --task doorknob --geoms collision --out /tmp/d.npz

``--geoms collision`` builds the Allegro's links and wrapper from the
boxes and capsules MuJoCo collides instead of the visual meshes (the
committed files: visual; docs/contact_mpc.md has what it changes).

Doorknob (:func:`make_doorknob`, ``assets/mpc_doorknob.py``): the knob where
the doorknob MPC model has it, the default hand's fingertip grasp on it, the
approach-grasp-twist-pull motion (the scripted demonstration's timing and
door/knob angles), the same annotations and ``retarget_run``; the result
converted onto the doorknob model's wrist + finger actuators (checked to
1 mm), stored as ``assets/mpc_demos/doorknob.npz``.  Run it with
``OPENBLAS_NUM_THREADS=1`` to reproduce the committed file bit for bit
(2-threaded BLAS gives up to 0.02 rad other angles through the retarget).

Pour (:func:`bottle_scene`): the same with the bottle
(``assets/mpc_pour.bottle_mesh``) where the mug stood, the default contact
set on it at the default cylinder's anchors, and the lift-and-pour motion
(``assets/mpc_pour.pour_motion``).

Hand-off (:func:`make_handoff`): opens ``assets/default_scene.blend``, solves
the default mug grasp and pushes it out of the mug
(``assets/retarget_scene.solve_mug_grasp``), puts the table under it
(``motion.table_under``, as a 50 cm deep block: :func:`table_block`), generates the
reach-grasp-lift-carry-place-release
motion (``assets/mpc_handoff.handoff_motion``), bakes it to the
vertex-animated source ``CE_SourceHand`` with contacts by distance (3 mm);
imports the Allegro (``import_robot_hand``, its wrapper at a 4 mm voxel);
annotates both hands from their bones (``annotate_from_bones``: per-finger
axes, tip and knuckle markers; the Allegro's palm axis on its palm bone's -Z
side, :func:`palm_axis`) and pairs them: thumb -> th, index -> ff, middle ->
mf, ring -> rf, palm -> palm, the little finger's chart empty (its contacts
dropped, §6.2.3), the tip and knuckle markers of the same four fingers (Area
mode, weight ``MARKER_WEIGHT`` 0.1: the tips alone, nearly on one line for
the open hand, leave the palm's turn about that line free, see
docs/contact_mpc.md); sets the finger charts to Anchor
Tip, Radius 14 mm (:func:`finger_charts`); places the Allegro's armature over
the source hand at the first frame (:func:`place_over_source`, a rigid fit of
the tip and knuckle markers); runs ``retarget_run`` over the
whole motion (28 control points, 3 refinement rounds, 150 pairs per frame); then
builds the MuJoCo scene (``read_scene``: the Allegro rig, the mug free, the
table fixed; the MuJoCo panel's default settings) at the first frame and
the task (``task_from_retarget``), checks that the stored arrays rebuild
the same task without Blender, and saves the npz.  Prints a JSON summary.
"""
import argparse
import dataclasses
import json
import pathlib
import sys
import time

import numpy as np

ROOT = pathlib.Path(__file__).resolve().parents[1]
OUT = ROOT / "assets" / "mpc_demos"
ALLEGRO = ROOT / "assets" / "hands" / "allegro" / "right_hand.xml"
MARKERS = ("tip", "knuckle")     # the markers annotate_from_bones draws
PALM = True                       # a palm chart on the Allegro (keeps its palm on the mug, not inside it)
USED = MARKERS                    # both: the knuckles fix the palm's turn about the line of the tips (docs/contact_mpc.md)
MARKER_WEIGHT = 0.1
FINGERS = {"thumb": "th", "index": "ff", "middle": "mf", "ring": "rf"}      # little: no Allegro finger
GEOMS = ("visual", "collision")   # the Allegro links the wrapper is built from (import_robot_hand's geoms)
TABLE_HALF = (0.30, 0.25, 0.25)   # m: the table block's half extents (motion.table_under's top face), see table_block()
FINGER_ANCHOR, FINGER_RADIUS = "tip", 0.014   # hand-off/pour finger charts: the Allegro grasps with its fingertips


def _setup():
    for p in (ROOT, ROOT / "scripts"):
        if str(p) not in sys.path:
            sys.path.insert(0, str(p))
    from extpath import load_extension
    load_extension()
    from contact_edit_ext import register
    try:
        register()
    except ValueError:                  # already registered (the tests' fixture)
        pass


def _default_scene():
    """The default scene with only the hand and the mug: (arm, hand, mug, rig,
    hand SurfaceMesh)."""
    import bpy
    from assets import retarget_scene
    from contact_edit_ext.operators import bridge
    bpy.ops.wm.open_mainfile(filepath=str(retarget_scene.SCENE))
    arm, hand_obj, mug_obj = (bpy.data.objects[n] for n in ("CE_HandRig", "CE_Hand", "CE_Mug"))
    for ob in list(bpy.data.objects):
        if ob.type == "MESH" and ob.name.startswith("CE_") and ob.name not in ("CE_Hand", "CE_Mug"):
            bpy.data.objects.remove(ob)
    return arm, hand_obj, mug_obj, bridge.rig_from_blender(arm, hand_obj), bridge.surface_mesh(hand_obj)


def _bake_source(motion, rig, obj, generating):
    """Contacts by distance, the vertex-animated source; returns the names."""
    from assets import retarget_scene
    from assets import motion as gen
    from contact_edit_ext.operators import bridge
    from contact_edit_ext.operators.retarget.importer import build_source_motion
    import bpy
    V, F = bridge.mesh_arrays(obj.data)
    obj_c, hand_c = gen.contacts_by_distance(motion, V, F, retarget_scene.CONTACT_THRESHOLD)
    objs = build_source_motion(bpy.context, motion, rig.faces, obj, object_contacts=obj_c, hand_contacts=hand_c,
                               frame_start=retarget_scene.FRAME_START)
    for ob in generating:                            # the generating hand takes no part in the retarget
        ob.hide_set(True)
    return {"source": objs["hand"].name, "object": obj.name, "table": objs["table"].name}


def table_block(object_vertices, hand_vertices, half=TABLE_HALF):
    """The table under the object (``motion.table_under``: its top face at
    the object's lowest vertex, turned so a hand hanging below the top
    passes its edge) as a block ``2 half[2]`` deep rather than
    ``motion.table_under``'s 4 cm slab.  The retargeting's table term
    pushes a penetrating target vertex out through the box's nearest face:
    a vertex more than half the slab deep (2 cm) is pushed down, out
    through the bottom, so a hand that once passes through a thin slab
    stays trapped straddling it (the pour's Allegro sat with 17 % of its
    vertices in the slab and 5 % under it from the grasp to the end).  A
    block deeper than the hand only ever pushes it up."""
    from assets import motion as gen
    return gen.table_under(object_vertices, hand_vertices, half_extents=half)


def source_scene(n_frames, fps, shift):
    """The default scene with the hand-off source motion baked: returns
    (SourceMotion, names {source, object, table}, the generating (rig, skin))."""
    from assets import mpc_handoff, retarget_scene
    from contact_edit_ext.operators import bridge
    arm, hand_obj, mug_obj, rig, hand = _default_scene()
    mug = bridge.surface_mesh(mug_obj)
    solid = retarget_scene.mug_solid(mug.V, mug.F, mug_obj.location)
    theta_grasp, _, _ = retarget_scene.solve_mug_grasp(rig, hand, mug, mug_obj.location, solid=solid)
    table = table_block(mug.V, rig.skin(theta_grasp)[0])
    motion = mpc_handoff.handoff_motion(rig, theta_grasp, np.array(mug_obj.matrix_world), table, solid, fps=fps,
                                        n_frames=n_frames, shift=shift)
    return motion, _bake_source(motion, rig, mug_obj, (arm, hand_obj)), (arm, hand_obj)


def bottle_scene(n_frames, fps, density=0.3):
    """The default scene with the bottle (``assets/mpc_pour.bottle_mesh``)
    where the mug stood, the default contact set on it at the cylinder's
    anchors, solved (wrist first, then all DOFs, SLSQP) and pushed out of
    it, the lift-and-pour motion baked: as :func:`source_scene`."""
    import bpy
    from assets import contacts, mpc_pour, refine_anchors
    from assets import motion as gen
    from contact_edit_ext.operators import bridge
    arm, hand_obj, mug_obj, rig, hand = _default_scene()
    loc = np.array(mug_obj.location)
    bpy.data.objects.remove(mug_obj)
    V, F = mpc_pour.bottle_mesh()
    me = bpy.data.meshes.new("CE_Bottle")
    me.from_pydata(V.tolist(), [], F.tolist())
    me.update()
    bottle_obj = bpy.data.objects.new("CE_Bottle", me)
    bpy.context.scene.collection.objects.link(bottle_obj)
    bottle_obj.location = loc.tolist()
    bpy.context.view_layer.update()
    bottle = bridge.surface_mesh(bottle_obj)
    s2 = refine_anchors.solve(rig, contacts.default_object_pairs(hand, bottle, "CE_Cylinder", loc, density=density),
                              bottle)                  # the demo's staged solve
    solid = gen.Solid(bottle.V, bottle.F)
    theta_grasp = gen.push_out(rig, s2.theta, solid).theta
    table = table_block(bottle.V, rig.skin(theta_grasp)[0])
    motion = mpc_pour.pour_motion(rig, theta_grasp, np.array(bottle_obj.matrix_world), table, solid, fps=fps,
                                  n_frames=n_frames)
    return motion, _bake_source(motion, rig, bottle_obj, (arm, hand_obj)), (arm, hand_obj)


def knob_scene(fps=None):
    """The default scene with the knob (``assets/mpc_doorknob``) at the door:
    the fingertip grasp (``mpc_doorknob.knob_grasp``) on the upright knob,
    the approach-grasp-twist-pull motion baked: as :func:`source_scene`,
    plus the grasp's measurements (dict)."""
    import bpy
    from mathutils import Matrix
    from assets import mpc_doorknob as kd
    from assets import mpc_tasks as mt
    from contact_edit_ext.operators import bridge
    arm, hand_obj, mug_obj, rig, hand = _default_scene()
    bpy.data.objects.remove(mug_obj)
    V, F = kd.knob_mesh()
    knob_obj = bpy.data.objects.new("CE_Knob", bridge.mesh_from_arrays(bpy, "CE_Knob", V, F, smooth=False))
    bpy.context.scene.collection.objects.link(knob_obj)
    knob_obj.matrix_world = Matrix(kd.solve_matrix().tolist())
    bpy.context.view_layer.update()
    grasp, pre, info = kd.knob_grasp(rig, hand, bridge.surface_mesh(knob_obj))
    motion = kd.knob_motion(rig, grasp, pre, fps=fps or mt.FPS)
    knob_obj.matrix_world = Matrix(motion.object_matrices[0].tolist())
    bpy.context.view_layer.update()
    return motion, _bake_source(motion, rig, knob_obj, (arm, hand_obj)), (arm, hand_obj), info


def palm_axis(wrapper, arm, side="-Z"):
    """The Allegro's palm axis patch: ``annotate_from_bones`` draws finger
    axes on the palm side (+Z of the Allegro's bones) but finds no skin on
    +Z of its palm bone, whose palm side is -Z; the same construction on
    that side.  Returns the patch name."""
    from contact_edit_ext.contact_edit.ae import AEPatch
    from contact_edit_ext.operators.retarget import annotations as ann
    from contact_edit_ext.solvers.retarget.annotate import finger_axis
    rest = ann.surface(wrapper)
    r, _ = ann.finger_chains(arm)
    fb = ann._finger(arm, "palm", [r], side, np.linalg.inv(np.array(wrapper.matrix_world)))
    st = finger_axis(rest, fb).walk()
    return ann.store.add_patch(wrapper, AEPatch.from_points(rest, st.faces, st.bary, axis=finger_axis(rest, fb),
                                                            name="palm axis")).name


def annotate(names, generating, tmp, markers=USED, marker_weight=MARKER_WEIGHT, geoms="visual"):
    """Import the Allegro (its links and wrapper from the ``geoms`` geoms,
    'visual' or 'collision': the boxes and capsules MuJoCo collides),
    annotate both hands, fill the Retarget panel; returns (settings,
    armature, wrapper, import report)."""
    import bpy
    from contact_edit_ext.operators.retarget import annotations as ann
    if geoms not in GEOMS:
        raise ValueError(f"geoms must be one of {GEOMS}, got {geoms!r}")
    rep_path = pathlib.Path(tmp) / "allegro_import.json"
    bpy.ops.contact_edit.import_robot_hand(filepath=str(ALLEGRO), wrapper_voxel=0.004, geoms=geoms,
                                           report_path=str(rep_path))
    rep = json.loads(rep_path.read_text())
    ob = bpy.data.objects
    arm, wrapper = ob[rep["armature"]], ob[rep["wrapper"]]
    g_arm, g_hand = generating
    src = ob[names["source"]]
    fingers = ann.annotate_from_bones(g_hand, g_arm)
    ann.copy_by_topology(g_hand, src, groups=[f"{k} {f}" for f in fingers for k in ("tip", "knuckle")])
    ann.annotate_from_bones(wrapper, arm, palm_axis="Z")
    palm = palm_axis(wrapper, arm) if PALM else ""
    s = bpy.context.scene.contact_edit_retarget
    s.source, s.object, s.table = src, ob[names["object"]], ob[names["table"]]
    s.target_rig, s.target_hand = arm, wrapper
    s.charts.clear()
    s.markers.clear()
    for f in fingers:                                      # the little finger: an empty target chart
        c = s.charts.add()
        c.source_patch, c.target_patch = f"{f} axis", (f"{FINGERS[f]} axis" if f in FINGERS else
                                                       palm if f == "palm" else "")
    for f, t in FINGERS.items():
        for k in markers:
            m = s.markers.add()
            m.source_patch, m.target_patch, m.mode, m.weight = f"{k} {f}", f"{k} {t}", "AREA", marker_weight
    return s, arm, wrapper, rep


def _group_points(obj, names):
    """(n, 3) world positions (m) of the single-vertex marker groups
    ``names`` of the mesh ``obj``, evaluated (posed / vertex-animated) at
    the scene's current frame."""
    import bpy
    from contact_edit_ext.operators.bridge.mesh import world_arrays
    V, _ = world_arrays(obj, evaluated=True, depsgraph=bpy.context.evaluated_depsgraph_get())
    out = []
    for n in names:
        g = obj.vertex_groups[n]
        out.append(V[[v.index for v in obj.data.vertices if any(x.group == g.index for x in v.groups)]].mean(axis=0))
    return np.array(out)


def rigid_fit(P, Q):
    """(4, 4) the rotation + translation (no scale) taking the points ``P``
    (n, 3) closest to ``Q`` (n, 3) in least squares (Kabsch)."""
    cp, cq = P.mean(axis=0), Q.mean(axis=0)
    U, _, Vt = np.linalg.svd((P - cp).T @ (Q - cq))
    d = np.sign(np.linalg.det(Vt.T @ U.T))
    R = Vt.T @ np.diag([1.0, 1.0, d]) @ U.T
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, cq - R @ cp
    return T


def place_over_source(s, arm, wrapper, kinds=MARKERS):
    """Put the target armature over the source hand, as an artist places a
    robot hand before retargeting (the doorknob's ``allegro_placement``,
    here from the annotations instead of a task frame): the rigid
    transform that best fits the Allegro's rest marker vertices (``kinds``
    of the four paired fingers: fingertips and knuckles) onto the source's
    at the first retargeted frame (both hands open there), applied to the
    armature's world matrix.  The retargeted root angles are then small
    (about this frame) instead of about the world origin, where they sat
    near the Euler XYZ gimbal lock (Y ~ -90 deg).  Returns the fit's RMS
    residual (m) and the applied (4, 4)."""
    import bpy
    from mathutils import Matrix
    sc = bpy.context.scene
    frame = s.frame_start if s.frame_start >= 0 else sc.frame_start
    current = sc.frame_current
    sc.frame_set(frame)
    src = _group_points(s.source, [f"{k} {f}" for f in FINGERS for k in kinds])
    sc.frame_set(current)
    tgt = _group_points(wrapper, [f"{k} {t}" for t in FINGERS.values() for k in kinds])
    T = rigid_fit(tgt, src)
    arm.matrix_world = Matrix((T @ np.array(arm.matrix_world)).tolist())
    bpy.context.view_layer.update()
    moved = tgt @ T[:3, :3].T + T[:3, 3]
    return float(np.sqrt(((moved - src) ** 2).sum(axis=1).mean())), T


def finger_charts(s, anchor="base", radius=0.0):
    """Set the finger charts' (not the palm's) Anchor ('base' or 'tip')
    and Radius (m, 0 = the Chart Radius) in the Retarget panel ``s``.
    The hand-off and pour use Tip and 14 mm (docs/retargeting.md,
    "annotating it for its fingertips"): the Allegro's fingers are longer
    than the source's, so Base stretches the contact pattern along them,
    Tip keeps each contact's distance from the fingertip; 14 mm (a quarter
    of the source fingers' girth) drops the thenar and between-finger
    contacts the Allegro has no skin for."""
    for c in s.charts:
        if c.target_patch and c.source_patch != "palm axis":
            c.anchor, c.radius = anchor.upper(), float(radius)


def make_demo(out, n_frames=96, fps=24.0, shift=0.15, n_control=28, rounds=3, max_pairs=150, workers=1,
                 frame_range=None, tmp=None, markers=USED, marker_weight=MARKER_WEIGHT, task="handoff",
                 geoms="visual", place=True, anchor=FINGER_ANCHOR, radius=FINGER_RADIUS):
    """Build, retarget, export and check the demonstration of ``task``
    ('handoff' or 'pour'); returns
    (MPCDemo, summary dict).  ``n_control`` control points of the retargeted
    curves, ``rounds`` refinement rounds, ``max_pairs`` contact pairs per
    frame, ``frame_range`` (first, last) scene frames to retarget (default
    the whole motion: scene frames 1..n_frames), ``geoms`` the Allegro
    links the wrapper (and the simulated hand's hulls) are built from;
    ``place`` puts the Allegro over the source hand first
    (:func:`place_over_source`); ``anchor`` / ``radius`` (m) the finger
    charts' Anchor and Radius (:func:`finger_charts`)."""
    import tempfile
    import bpy
    from assets import mpc_handoff
    from contact_edit_ext.operators.retarget import state
    from contact_edit_ext.operators.sim import scene as sc
    from contact_edit_ext.operators.sim.settings import settings, sim_settings
    from contact_edit_ext.operators.sim.track import object_matrices
    from contact_edit_ext.solvers.sim.mpc.from_retarget import task_from_retarget
    _setup()
    tmp = pathlib.Path(tmp or tempfile.mkdtemp(prefix="mpc_demo_"))
    t = {}
    t0 = time.perf_counter()
    motion, names, generating = (source_scene(n_frames, fps, shift) if task == "handoff" else
                                 bottle_scene(n_frames, fps))
    t["source_s"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    s, arm, wrapper, imp = annotate(names, generating, tmp, markers, marker_weight, geoms)
    t["import_annotate_s"] = time.perf_counter() - t0
    if frame_range is not None:
        s.frame_start, s.frame_end = (int(f) for f in frame_range)
    placed = place_over_source(s, arm, wrapper)[0] if place else None
    finger_charts(s, anchor, radius)
    t0 = time.perf_counter()
    rr = tmp / "retarget.json"
    assert bpy.ops.contact_edit.retarget_run(n_control=int(n_control), rounds=int(rounds), max_pairs=int(max_pairs),
                                             workers=int(workers), measure_every=max(1, n_frames // 4),
                                             report_path=str(rr)) == {"FINISHED"}
    t["retarget_s"] = time.perf_counter() - t0
    res = state.session(bpy.context).result
    frames = np.asarray(res.frames, np.int64)
    mug = s.object
    t0 = time.perf_counter()
    M = object_matrices(bpy.context, mug, frames)             # leaves the scene at the first frame
    # the committed demonstrations were recorded with the object as one convex hull (before the
    # decomposition existed): keep it so a regeneration reproduces them
    model = dataclasses.replace(sim_settings(settings(bpy.context)), decompose="OFF")
    read = sc.read_scene(bpy.context, arm.name, wrapper.name, mug.name, model, s.table)
    mpc_task, tmap = task_from_retarget(res, read.sim, read.rig, mug.name, M, name=task)
    col = [res.dof_names.index(d.name) for d in read.rig.dofs]
    theta = res.spline.evaluate(np.arange(len(frames)))[:, col]
    table = s.table
    meta = {"task": task, "fps": float(res.fps), "frames": [int(frames[0]), int(frames[-1])],
            "n_frames": int(n_frames), "n_control": int(n_control), "shift_m": float(shift),
            "attached": list(motion.attached), "phases": motion.phases, "dof_names": [d.name for d in read.rig.dofs],
            "pairs": int(tmap.pairs), "contacts": int(tmap.contacts), "rounds": int(rounds),
            "max_pairs": int(max_pairs), "markers": list(markers), "marker_weight": float(marker_weight),
            "allegro_dofs": int(imp["dofs"]), "geoms": geoms, "wrapper_faces": int(imp["wrapper_faces"]),
            "table": table.name, "placed_over_source_rms_m": placed, "finger_charts": [anchor, float(radius)],
            "place_m": float(np.linalg.norm(M[-1, :3, 3] - M[0, :3, 3]))}
    demo = mpc_handoff.demo_from_task(mpc_task, read.sim, mug.name, theta, M, meta)
    t["task_s"] = time.perf_counter() - t0
    check = check_rebuild(mpc_task, mpc_handoff.task_from_demo(demo))
    demo.meta["timings_s"] = {k: round(v, 2) for k, v in t.items()}
    demo.meta["rebuild_check"] = check
    rep = json.loads(rr.read_text())
    demo.meta["retarget"] = {"refine": rep["refine"], "fit": rep["fit"], "kept": rep["transfer"]["kept"],
                             "intersection_percent": {k: rep["metrics"][k]["mean_percent"]
                                                      for k in ("object", "self", "table")}}
    path = mpc_handoff.save_demo(out, demo)
    return demo, {"file": str(path), "bytes": path.stat().st_size, **{k: demo.meta[k] for k in
                  ("pairs", "contacts", "frames", "fps", "place_m", "placed_over_source_rms_m", "finger_charts",
                   "timings_s", "rebuild_check")},
                  "retarget": {k: rep[k] for k in ("timings", "refine", "fit", "metrics") if k in rep}}


def make_doorknob(out, n_control=28, rounds=3, max_pairs=150, workers=1, frame_range=None, tmp=None, markers=USED,
                  marker_weight=MARKER_WEIGHT, check_frames=7, weight_object=0.0, geoms="visual", anchor="base",
                  radius=0.0):
    """The doorknob demonstration (``assets/mpc_doorknob``): source
    (:func:`knob_scene`), the hand-off's annotations, ``retarget_run``, the
    result converted onto the doorknob model and checked (the model's
    palm/finger bodies within ``CHECK_TOL`` of the retargeted ones at
    ``check_frames`` frames); ``geoms`` the Allegro links the wrapper is
    built from (the MuJoCo model collides the MJCF's own geoms either way);
    returns (arrays, summary)."""
    import tempfile
    import bpy
    from assets import mpc_doorknob as kd
    from contact_edit_ext.operators.grasp import solve as gs
    from contact_edit_ext.operators.retarget import state
    from contact_edit_ext.operators.robots.importer import robot_info
    _setup()
    tmp = pathlib.Path(tmp or tempfile.mkdtemp(prefix="mpc_demo_"))
    t, t0 = {}, time.perf_counter()
    motion, names, generating, grasp = knob_scene()
    t["source_s"], t0 = time.perf_counter() - t0, time.perf_counter()
    s, arm, wrapper, imp = annotate(names, generating, tmp, markers, marker_weight, geoms)
    t["import_annotate_s"], t0 = time.perf_counter() - t0, time.perf_counter()
    if frame_range is not None:
        s.frame_start, s.frame_end = (int(f) for f in frame_range)
    from mathutils import Matrix                 # the Allegro placed at the door: its root's bounds are +-2 hand sizes
    arm.matrix_world = Matrix(kd.allegro_placement().tolist())
    bpy.context.view_layer.update()
    finger_charts(s, anchor, radius)
    rr = tmp / "retarget.json"
    assert bpy.ops.contact_edit.retarget_run(n_control=int(n_control), rounds=int(rounds), max_pairs=int(max_pairs),
                                             workers=int(workers), measure_every=max(1, motion.n_frames // 4),
                                             weight_object=float(weight_object), report_path=str(rr)) == {"FINISHED"}
    t["retarget_s"], t0 = time.perf_counter() - t0, time.perf_counter()
    res = state.session(bpy.context).result
    frames = np.asarray(res.frames, np.int64)
    rig = gs.rig_of(arm, wrapper)
    arrays, err, rest_err = kd.demo_arrays(res, rig, robot_info(arm), check_frames)
    t["convert_s"] = time.perf_counter() - t0
    rep = json.loads(rr.read_text())
    meta = {"task": "doorknob", "fps": float(res.fps), "frames": [int(frames[0]), int(frames[-1])],
            "n_frames": int(motion.n_frames), "n_control": int(n_control), "rounds": int(rounds),
            "max_pairs": int(max_pairs), "markers": list(markers), "marker_weight": float(marker_weight),
            "weight_object": float(weight_object), "geoms": geoms, "wrapper_faces": int(imp["wrapper_faces"]),
            "dof_names": [d.name for d in rig.dofs], "pairs": int(len(arrays["pair_body"])),
            "contacts": arrays.pop("contacts"), "allegro_dofs": int(imp["dofs"]), "source_grasp": grasp,
            "check_m": err, "rest_check_m": rest_err, "timings_s": {k: round(v, 2) for k, v in t.items()},
            "retarget": {"refine": rep["refine"], "fit": rep["fit"], "kept": rep["transfer"]["kept"],
                         "contact_m": {k: rep["metrics"]["contact"][k] for k in ("mean", "max")},
                         "intersection_percent": {k: rep["metrics"][k]["mean_percent"]
                                                  for k in ("object", "self", "table")}}}
    path = kd.save_demo(out, arrays, meta)
    from contact_edit_ext.assets import mpc_tasks as emt       # the package's copy (relative imports)
    meta["demo_stats"] = emt.demo_stats(emt.doorknob_task(path=path))
    path = kd.save_demo(out, arrays, meta)
    return arrays, {"file": str(path), "bytes": path.stat().st_size, **{k: meta[k] for k in (
        "pairs", "contacts", "frames", "check_m", "source_grasp", "demo_stats", "timings_s")},
        "retarget": {k: rep[k] for k in ("timings", "refine", "fit", "metrics") if k in rep}}


def make_handoff(out, **kw):
    return make_demo(out, task="handoff", **kw)


def make_pour(out, **kw):
    return make_demo(out, task="pour", **kw)


def check_rebuild(task, again):
    """The task rebuilt from the stored arrays must be the task built in
    Blender: the same model sizes, geoms, and site positions at qpos0."""
    import mujoco
    a, b = task.model, again.model
    assert (a.nq, a.nu, a.ngeom, a.nsite, a.nsensordata) == (b.nq, b.nu, b.ngeom, b.nsite, b.nsensordata)
    assert np.array_equal(task.hand_geoms, again.hand_geoms) and np.array_equal(task.object_geoms, again.object_geoms)
    assert np.array_equal(task.expected, again.expected) and np.array_equal(task.root, again.root)
    da, db = mujoco.MjData(a), mujoco.MjData(b)
    da.qpos[:], db.qpos[:] = task.qpos0, again.qpos0
    mujoco.mj_forward(a, da)
    mujoco.mj_forward(b, db)
    site = float(np.abs(da.site_xpos - db.site_xpos).max())
    sens = float(np.abs(da.sensordata - db.sensordata).max())
    assert site < 1e-6 and sens < 1e-6, (site, sens)          # the MJCF round trip prints ~8 digits
    return {"site_m": site, "sensor_m": sens}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--task", choices=("handoff", "pour", "doorknob"), default="handoff")
    ap.add_argument("--out", default=None, help="the .npz (default assets/mpc_demos/<task>.npz)")
    ap.add_argument("--frames", type=int, default=96)
    ap.add_argument("--fps", type=float, default=24.0)
    ap.add_argument("--control", type=int, default=28, help="control points of the retargeted curves")
    ap.add_argument("--range", type=int, nargs=2, default=None, metavar=("FIRST", "LAST"),
                    help="scene frames to retarget (default: all)")
    ap.add_argument("--rounds", type=int, default=3, help="refinement rounds")
    ap.add_argument("--max-pairs", type=int, default=150, help="contact pairs per frame")
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--markers", nargs="+", default=list(USED), choices=MARKERS)
    ap.add_argument("--marker-weight", type=float, default=MARKER_WEIGHT)
    ap.add_argument("--weight-object", type=float, default=0.0,
                    help="doorknob: the retargeting's object term (0 = off, the panel's default)")
    ap.add_argument("--geoms", choices=GEOMS, default="visual",
                    help="the Allegro links the wrapper is built from (collision: the boxes/capsules MuJoCo "
                         "collides; the committed demonstrations: visual)")
    a = ap.parse_args(argv)
    _setup()
    out = a.out or OUT / f"{a.task}.npz"
    if a.task == "doorknob":
        _, summary = make_doorknob(out, n_control=a.control, rounds=a.rounds, max_pairs=a.max_pairs,
                                   workers=a.workers, frame_range=a.range, markers=tuple(a.markers),
                                   marker_weight=a.marker_weight, weight_object=a.weight_object, geoms=a.geoms)
        print(json.dumps(summary, indent=1, default=float))
        return 0
    _, summary = make_demo(out, n_frames=a.frames, fps=a.fps, n_control=a.control, rounds=a.rounds,
                              max_pairs=a.max_pairs, workers=a.workers, frame_range=a.range,
                              markers=tuple(a.markers), marker_weight=a.marker_weight, task=a.task,
                              geoms=a.geoms)
    print(json.dumps(summary, indent=1, default=float))
    return 0


if __name__ == "__main__":
    sys.exit(main())
