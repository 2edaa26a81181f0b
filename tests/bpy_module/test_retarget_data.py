# SPDX-License-Identifier: GPL-3.0-or-later
"""Tier (b): the retargeting test data (thesis ch. 6) — the generated source
motion baked to a vertex-animated mesh, the GRAB importer reading our
generator's files in both rotation conventions, and the target hands."""
import json
import pathlib
import sys

import numpy as np
import pytest

bpy = pytest.importorskip("bpy")

ROOT = pathlib.Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))

from contact_edit_ext.contact_edit.errors import ContactEditError  # noqa: E402
from contact_edit_ext.operators import bridge  # noqa: E402
from contact_edit_ext.operators.retarget import importer  # noqa: E402
from contact_edit_ext.operators.retarget import sequence  # noqa: E402
from contact_edit_ext.solvers import grasp  # noqa: E402
from contact_edit_ext.solvers.retarget import refine, spline  # noqa: E402

N_FRAMES, N_CONTROL = 96, 24


@pytest.fixture(scope="module")
def data(registered, tmp_path_factory):
    """The retargeting scene built once (assets/retarget_scene.py), with the
    import operator registered for this module if the add-on does not yet."""
    from assets import retarget_scene
    own = not importer.CONTACTEDIT_OT_retarget_import_grab.is_registered
    if own:
        bpy.utils.register_class(importer.CONTACTEDIT_OT_retarget_import_grab)
    sc = retarget_scene.build(tmp_path_factory.mktemp("retarget"), n_frames=N_FRAMES, n_control=N_CONTROL)
    yield sc
    if own:
        bpy.utils.unregister_class(importer.CONTACTEDIT_OT_retarget_import_grab)


def probe_frames(motion):
    a, b = motion.attached
    return sorted({0, int(np.ceil(a)), int((a + b) / 2), int(b), motion.n_frames - 1, 9})


def rigid_error(ob, M):
    return float(np.abs(np.array(ob.matrix_world) - M).max())


def test_generated_motion_is_a_vertex_animated_mesh_on_the_spline(data):
    m = data.motion
    assert m.n_frames == N_FRAMES and m.theta.shape[1] == 26
    # theta is the spline on the retargeting fit's own knots: the fit represents it exactly
    assert np.array_equal(m.spline.knots, spline.uniform_knots(N_FRAMES, N_CONTROL))
    fit = spline.fit(m.theta, N_CONTROL)
    assert np.abs(fit.evaluate(np.arange(N_FRAMES)) - m.theta).max() < 1e-8
    # and it is clean for the refinement (no finite-acceleration violation, the authors' 500 deg/s | cm/s)
    kinds = ["loc" if ".loc." in n else "rot" for n in m.dof_names]
    assert refine.acceleration(m.theta, m.fps, kinds).max() < 500.0
    # reach, grasp, lift 10 cm, lower, release: the mug rides with the wrist only while grasped
    g = m.grasp_frames
    assert 30 < len(g) < 70 and g[0] > 10 and g[-1] < N_FRAMES - 10
    M0 = m.object_matrices[0]
    assert np.abs(m.object_matrices[:g[0]] - M0).max() == 0.0 and np.abs(m.object_matrices[-1] - M0).max() == 0.0
    lo, hi = m.phases["lift"]
    top = int(np.ceil(lo))
    c = data.mug_vertices.mean(axis=0)
    rise = m.object_matrices[top, :3, :3] @ c + m.object_matrices[top, :3, 3] - (M0[:3, :3] @ c + M0[:3, 3])
    assert np.abs(rise - [0.0, 0.0, 0.10]).max() < 1e-9
    turn = m.object_matrices[top, :3, :3] @ M0[:3, :3].T
    assert np.degrees(np.arccos((np.trace(turn) - 1) / 2)) == pytest.approx(30.0, abs=1e-6)
    assert np.abs(m.theta[g][:, 6:] - data.theta_grasp[6:]).max() < 1e-12      # fingers closed
    assert np.abs(m.theta[0, 6:] - 0.0).max() < 1e-12                          # open hand at the start
    # contacts on the grasp frames, none while the hand is away; the hand stays above the table
    counts = np.array([len(c) for c in data.object_contacts])
    assert (counts[g] > 200).all() and counts[0] == counts[-1] == 0
    assert min(float(m.table.sdf(V).min()) for V in m.vertices) > 0.0
    # the baked source: no skeleton, absolute shape keys, the motion's vertices per frame
    src, mug, table = (bpy.data.objects[data.objects[k]] for k in ("source", "object", "table"))
    assert src.parent is None and not src.modifiers and src.data.shape_keys.use_relative is False
    assert len(src.data.shape_keys.key_blocks) == N_FRAMES
    frames = probe_frames(m)
    V = importer.evaluated_vertices(bpy.context, src, [f + 1 for f in frames])
    assert np.abs(V - m.vertices[frames]).max() < 1e-6
    for f in frames:
        bpy.context.scene.frame_set(f + 1)
        assert rigid_error(mug, m.object_matrices[f]) < 1e-6
    box = sequence.table_box(table, bpy.context.evaluated_depsgraph_get())
    assert np.abs(box.matrix - m.table.matrix).max() < 1e-6
    assert np.abs(box.half_extents - m.table.half_extents).max() < 1e-6
    assert bpy.context.scene.render.fps == 120 and bpy.context.scene.frame_end == N_FRAMES


def test_generated_source_touches_the_mug_without_penetrating_it(data):
    """The source grasp is pushed out of the mug (the solve alone sinks the palm
    ~5.6 mm through its wall) and the hand reaches and releases in a pre-shape:
    no frame penetrates, the held frames touch."""
    from assets import retarget_scene
    from contact_edit_ext.solvers.retarget import metrics
    m = data.motion
    solid = retarget_scene.mug_solid(data.mug_vertices, data.mug_faces, (0.0, 0.0, 0.0))   # the mug's own frame
    assert data.push.depth <= 0.0 and data.push.iterations > 0          # it was in, it is out
    M = m.object_matrices
    H = np.einsum("fvi,fij->fvj", m.vertices - M[:, None, :3, 3], M[:, :3, :3])   # the hand in the mug's frame
    deepest = np.array([solid.depth(h, band=0.001)[0].max() for h in H])   # only vertices within 1 mm of its box
    assert deepest.max() <= 0.3e-3                                       # the bound: 0.3 mm
    assert not metrics.inside_mesh(data.mug_vertices, data.mug_faces, H[::3].reshape(-1, 3)).any()   # winding no.
    g = m.grasp_frames
    assert deepest[g].min() > -0.3e-3                                   # touching while held
    assert solid.depth(H[0], band=0.1)[0].max() < -0.05 and solid.depth(H[-1], band=0.1)[0].max() < -0.05   # away


def import_file(data, conv, tmp_path, **kw):
    bpy.ops.wm.read_factory_settings(use_empty=True)
    rep_path = tmp_path / f"import_{conv}.json"
    f = data.files
    assert bpy.ops.contact_edit.retarget_import_grab(
        filepath=str(f[f"npz_{conv}"]), object_mesh_path=str(f["mug_obj"]),
        hand_faces_path=str(f["hand_faces_ply"]), report_path=str(rep_path), **kw) == {"FINISHED"}
    return json.loads(rep_path.read_text())


@pytest.mark.parametrize("conv, sign", [("row", "-"), ("column", "+")])
def test_importer_reads_both_conventions(data, conv, sign, tmp_path):
    m = data.motion
    rep = import_file(data, conv, tmp_path)
    assert rep["sign"] == sign and rep["frames"] == N_FRAMES and rep["fps"] == 120.0
    other = "+" if sign == "-" else "-"
    assert rep["gap_m"][sign] < 0.003 < rep["gap_m"][other]
    sc = bpy.context.scene
    assert (sc.render.fps, sc.frame_start, sc.frame_end) == (120, 1, N_FRAMES)
    hand, mug, table = (bpy.data.objects[rep[k]] for k in ("hand", "object", "table_object"))
    frames = probe_frames(m)
    V = importer.evaluated_vertices(bpy.context, hand, [f + 1 for f in frames])
    assert np.abs(V - m.vertices[frames]).max() < 1e-6
    for f in frames:
        sc.frame_set(f + 1)
        assert rigid_error(mug, m.object_matrices[f]) < 1e-6
        assert rigid_error(table, m.table.matrix) < 1e-6
    # the contacts as the retargeting steps read them (sequence.given_contacts), and the hand's
    given = sequence.given_contacts(mug, len(mug.data.vertices), np.arange(1, N_FRAMES + 1))
    assert all(np.array_equal(a, b) for a, b in zip(given, data.object_contacts))
    hc = importer.read_contacts(hand, N_FRAMES, 1)
    assert all(np.array_equal(a, b) for a, b in zip(hc, data.hand_contacts))
    if conv == "row":
        # the source as the pipeline reads it, and the animation across save / reload
        seq = sequence.read_sequence(bpy.context, hand, mug, table, frames=[f + 1 for f in frames])
        assert np.abs(seq.hand_vertices - m.vertices[frames]).max() < 1e-6
        assert np.abs(seq.table.half_extents - m.table.half_extents).max() < 1e-6
        path = tmp_path / "imported.blend"
        bpy.ops.wm.save_as_mainfile(filepath=str(path))
        bpy.ops.wm.open_mainfile(filepath=str(path))
        hand, mug = bpy.data.objects[rep["hand"]], bpy.data.objects[rep["object"]]
        V = importer.evaluated_vertices(bpy.context, hand, [f + 1 for f in frames])
        assert np.abs(V - m.vertices[frames]).max() < 1e-6
        bpy.context.scene.frame_set(frames[2] + 1)
        assert rigid_error(mug, m.object_matrices[frames[2]]) < 1e-6
        assert hand[importer.SOURCE]["sign"] == "-"


def test_importer_overrides_and_bad_input(data, tmp_path):
    rep = import_file(data, "column", tmp_path, sign="MINUS")      # the wrong sign, as asked
    assert rep["sign"] == "-" and list(rep["gap_m"]) == ["-"] and rep["gap_m"]["-"] > 0.003
    f = data.files
    tetra = tmp_path / "tetra.obj"
    tetra.write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nf 1 3 2\nf 1 2 4\nf 1 4 3\nf 2 3 4\n")
    n_objects = len(bpy.data.objects)
    with pytest.raises(RuntimeError, match="object mesh has 4 vertices"):
        bpy.ops.contact_edit.retarget_import_grab(filepath=str(f["npz_row"]), object_mesh_path=str(tetra),
                                                  hand_faces_path=str(f["hand_faces_ply"]))
    with pytest.raises(RuntimeError, match="hand faces use vertex"):
        bpy.ops.contact_edit.retarget_import_grab(filepath=str(f["npz_row"]), object_mesh_path=str(f["mug_obj"]),
                                                  hand_faces_path=str(f["mug_obj"]))
    assert len(bpy.data.objects) == n_objects                        # nothing built on failure
    with pytest.raises(RuntimeError, match="does not exist"):
        bpy.ops.contact_edit.retarget_import_grab(filepath=str(f["npz_row"]), object_mesh_path=str(tmp_path / "no.obj"),
                                                  hand_faces_path=str(f["hand_faces_ply"]))
    with pytest.raises(ContactEditError, match="OBJ or PLY"):
        importer.read_mesh_file(str(f["npz_row"]), "object mesh")
    # drop_rest_frame on a sequence whose frame 0 is not a rest frame: kept, and said why
    rep = import_file(data, "row", tmp_path, drop_rest_frame=True)
    assert rep["dropped_frames"] == [] and any("frame 0 kept" in n for n in rep["notes"])


def random_pose(rig, rng, spread=0.4):
    th = rig.rest_theta.copy()
    k = np.arange(6, rig.n_dofs)
    th[k] = np.clip(rig.rest_theta[k] + rng.uniform(0.0, spread, len(k)), rig.lower[k], rig.upper[k])
    th[:3] += (0.01, -0.02, 0.015)
    th[3:6] += (0.2, -0.15, 0.1)
    return th


def test_target_hands_give_rigs_the_solver_accepts(data):
    bpy.ops.wm.open_mainfile(filepath=str(data.files["blend"]))
    names = json.loads(bpy.context.scene["contact_edit_retarget_test"])
    rng = np.random.default_rng(3)
    # (a) the proportion variant: 3 fingers + thumb, an LBS rig with Blender's FK
    arm, skin = bpy.data.objects[names["variant_rig"]], bpy.data.objects[names["variant_hand"]]
    rig = bridge.rig_from_blender(arm, skin)
    assert rig.n_dofs == 22 and not any(n.startswith("little") for n in rig.names)
    default = bridge.rig_from_blender(bpy.data.objects["CE_HandRig"], bpy.data.objects["CE_Hand"])
    bone_len = {r: {n: np.linalg.norm(r.rest[i][:3, 3] - r.rest[r.parent[i]][:3, 3]) for i, n in enumerate(r.names)
                    if r.parent[i] >= 0} for r in (rig, default)}
    assert bone_len[rig]["middle.03"] / bone_len[default]["middle.03"] == pytest.approx(1.2, rel=1e-6)
    th = random_pose(rig, rng)
    bridge.set_pose(arm, rig, th)
    bpy.context.view_layer.update()
    Vb, _ = bridge.world_arrays(skin, evaluated=True)
    assert np.abs(Vb - rig.pose(th)[0]).max() < 1e-5                           # FK + LBS parity
    # (b) the robot: 16 revolute joints with the stored bounds + 6 root DOFs, rigid parts under a wrapper
    rarm, wrapper = bpy.data.objects[names["robot_rig"]], bpy.data.objects[names["robot_hand"]]
    robot = bridge.rig_from_rigid_parts(rarm, wrapper)
    assert robot.n_dofs == 16 + 6 and len(bridge.rigid_parts(rarm)) == 17
    rot = [k for k, d in enumerate(robot.dofs) if robot.parent[d.bone] >= 0]
    assert len(rot) == 16 and all(robot.dofs[k].kind == "rot" for k in rot)
    uppers = sorted(set(np.round(robot.upper[rot], 3)))
    assert np.allclose(uppers, [0.47, 1.163, 1.396, 1.61, 1.618, 1.644, 1.709, 1.719])
    assert robot.bind_distance.max() < 0.004
    wm = bridge.surface_mesh(wrapper)
    assert len(np.unique(wm.components)) == 1 and (wm.opp >= 0).all()
    for r, mesh in ((rig, bridge.surface_mesh(skin)), (robot, wm)):
        # the grasp solver recovers a pose from its own surface points
        f = rng.integers(0, mesh.n_faces, 300)
        b = rng.dirichlet([1, 1, 1], 300)
        goal = random_pose(r, rng)
        q, n = r.points(goal, f, b)
        res = grasp.solve(r, f, b, q, -n, theta0=r.rest_theta, weights={"prior": 0.0})
        assert np.abs(res.theta - goal).max() < 2e-3, r.names[0]
