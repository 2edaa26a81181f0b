# SPDX-License-Identifier: GPL-3.0-or-later
"""Tier (b): contact_edit.import_robot_hand in the bpy module: the Allegro
MJCF as an armature (bones at the joint anchors, bone X = joint axis,
stored bounds and joint map), bone-parented links and a wrapper; the rig
read back from Blender matches MuJoCo's kinematics; fingertip patches
transferred onto a box solve with SLSQP; LEAP and the Robotiq 2F-85 (its
couplings) from ../shared when present; bad input leaves the scene as it
was."""
import json
import pathlib

import numpy as np
import pytest

bpy = pytest.importorskip("bpy")

from contact_edit_ext.contact_edit import AEPatch, ContactEditError   # noqa: E402
from contact_edit_ext.contact_edit.pairing import ContactPair, gather, ray_hits   # noqa: E402
from contact_edit_ext.operators import bridge   # noqa: E402
from contact_edit_ext.operators.grasp.solve import rig_of   # noqa: E402
from contact_edit_ext.solvers import grasp   # noqa: E402
from contact_edit_ext.solvers import robot as rb   # noqa: E402

HERE = pathlib.Path(__file__).resolve().parents[1]
ALLEGRO = HERE / "data" / "hands" / "allegro_right_mjcf" / "right_hand.xml"
TOY = HERE / "data" / "hands" / "toy_mimic_slide" / "gripper.urdf"
SHARED = HERE.parents[1] / "shared" / "data" / "hands"
LEAP = SHARED / "leap_right_mjcf" / "right_hand.xml"
ROBOTIQ = SHARED / "robotiq_2f85_mjcf" / "2f85.xml"
VOXEL = 0.004


def _import(path, tmp_path, **kw):
    rep_path = tmp_path / "import.json"
    assert bpy.ops.contact_edit.import_robot_hand(filepath=str(path), wrapper_voxel=VOXEL,
                                                  report_path=str(rep_path), **kw) == {"FINISHED"}
    return json.loads(rep_path.read_text())


@pytest.fixture(scope="module")
def allegro(registered, tmp_path_factory):
    bpy.ops.wm.read_factory_settings(use_empty=True)
    rep = _import(ALLEGRO, tmp_path_factory.mktemp("allegro"))
    arm, wrapper = bpy.data.objects[rep["armature"]], bpy.data.objects[rep["wrapper"]]
    return rep, arm, wrapper, rig_of(arm, wrapper)


def test_allegro_armature_parts_and_wrapper(allegro):
    rep, arm, wrapper, rig = allegro
    model = rb.load_robot(ALLEGRO)
    moving = ["palm"] + [model.bodies[j.body].name for j in model.joints]
    assert sorted(b.name for b in arm.data.bones) == sorted(moving) and rep["bones"] == 17
    assert rep["joints"] == 16 and rep["couplings"] == [] and rep["approximated"] == []
    assert rep["wrapper_pieces"] == 1 and rep["unsolved_joints"] == [] and rep["decimated"] == {}
    for jt in model.joints:                              # head at the anchor, bone X = joint axis
        bone = arm.data.bones[model.bodies[jt.body].name]
        M = np.array(bone.matrix_local)
        assert np.abs(M[:3, 3] - jt.anchor).max() < 1e-6 and np.abs(M[:3, 0] - jt.axis).max() < 1e-5
        pb = arm.pose.bones[bone.name]
        assert tuple(pb.lock_rotation) == (False, True, True) and all(pb.lock_location)
        assert list(pb["contact_edit_limits"])[:2] == pytest.approx(jt.range)
    root = arm.pose.bones["palm"]
    assert not any(root.lock_location) and not any(root.lock_rotation)
    stored = json.loads(arm["contact_edit_robot"])
    assert stored["source"] == str(ALLEGRO) and stored["joints"]["thj2"]["bone"] == "th_medial"
    assert stored["joints"]["thj2"]["channel"] == "rotation_euler"
    parts = bridge.rigid_parts(arm)
    assert len(parts) == 17 and {b for _, b in parts} == set(moving)
    assert wrapper.get("contact_edit_wrapper") and wrapper.parent is arm
    wm = bridge.surface_mesh(wrapper)
    assert len(np.unique(wm.components)) == 1                 # one manifold surface to paint on
    assert rig.n_dofs == 16 + 6 and rig.bind_distance.max() < 1.25 * VOXEL


def test_collision_geoms_build_the_links_and_the_wrapper_mujoco_collides(allegro, tmp_path):
    """``geoms='collision'``: the links from the geoms MuJoCo collides (the
    Allegro's boxes and capsules; before, a link with any mesh took its
    visual mesh, so 'collision' was 'visual'), one manifold wrapper around
    them, fuller than the visual one (measured 710 vs 457 cm^3); Annotate
    from Bones draws every axis on it although the thumb's proximal box
    leaves its bone bare (that ray takes the nearest skin point)."""
    from contact_edit_ext.operators.retarget import annotations as ann
    from contact_edit_ext.solvers.retarget.metrics import mesh_volume
    rep_v, _, wrapper_v, _ = allegro
    rep = _import(ALLEGRO, tmp_path, geoms="collision")
    ob = bpy.data.objects
    arm, wrapper = ob[rep["armature"]], ob[rep["wrapper"]]
    try:
        assert (rep["geoms"], rep_v["geoms"]) == ("collision", "visual")
        assert rep["part_faces"] < 0.1 * rep_v["part_faces"]                   # measured 1228 / 27258
        assert rep["wrapper_pieces"] == 1
        wm, wv = bridge.surface_mesh(wrapper), bridge.surface_mesh(wrapper_v)
        assert mesh_volume(wm.V, wm.F) > 1.3 * mesh_volume(wv.V, wv.F)
        fingers = ann.annotate_from_bones(wrapper, arm, palm_axis="Z")
        names = {it.name for it in wrapper.contact_edit.patches}
        assert {f"{f} axis" for f in fingers} <= names and {"th axis", "ff axis", "mf axis", "rf axis"} <= names
    finally:
        for n in [rep["wrapper"], *rep["parts"], rep["armature"]]:
            if n in ob:
                ob.remove(ob[n])


def test_annotate_from_bones_puts_every_finger_axis_on_the_pads(allegro):
    """The Allegro's ff/mf/rf base (abduction) bones face -Z where the
    flexion bones face +Z (their frames follow the joint axes): each bone's
    palm side is oriented with the distal bone's (``consistent_palm``), so
    every finger axis starts on the pad side of its base link and the
    knuckle marker sits on the back."""
    from contact_edit_ext.operators.retarget import annotations as ann
    from contact_edit_ext.operators.store.reading import read
    from contact_edit_ext.solvers.retarget.annotate import consistent_palm
    _, arm, wrapper, _ = allegro
    Z = np.array([[0, 0, -1.0], [0, 0, 1.0], [0, 1.0, 0], [0, 0, 1.0]])
    np.testing.assert_array_equal(consistent_palm(Z), [[0, 0, 1.0], [0, 0, 1.0], [0, 1.0, 0], [0, 0, 1.0]])
    ann.annotate_from_bones(wrapper, arm, palm_axis="Z", prefix="check ")
    try:
        mesh = ann.surface(wrapper)
        to_local = np.linalg.inv(np.array(wrapper.matrix_world))
        _, chains = ann.finger_chains(arm)
        for name, chain in chains:
            if name == "th":
                continue
            fb = ann._finger(arm, name, chain, "Z", to_local)
            assert fb.palm[0] @ fb.palm[-1] > 0.99, name
            item = [it for it in wrapper.contact_edit.patches if it.name == f"check {name} axis"][0]
            ax = read(wrapper, item).axis
            start = mesh.positions(np.array([ax.start_face]), np.reshape(ax.start_bary, (1, 3)))[0]
            mid = 0.5 * (fb.heads[0] + fb.tails[0])
            assert (start - mid) @ fb.palm[0] > 0.0, name                      # on the pad side of the base link
            knuckle = mesh.V[[v.index for v in wrapper.data.vertices
                              if wrapper.vertex_groups[f"check knuckle {name}"].index in [g.group for g in v.groups]]]
            assert ((knuckle - fb.heads[0]) @ fb.palm[0] < 0).all(), name      # on the back
    finally:
        for it in [i for i, it in enumerate(wrapper.contact_edit.patches) if it.name.startswith("check ")][::-1]:
            wrapper.contact_edit.patches.remove(it)
        for g in [g for g in wrapper.vertex_groups if g.name.startswith("check ")]:
            wrapper.vertex_groups.remove(g)


def test_the_blender_rig_matches_mujoco_kinematics(allegro):
    """FK of the rig read back from the armature (float32 bone matrices)
    = mj_kinematics of the original model, through the stored joint map."""
    import mujoco
    _, arm, _, rig = allegro
    model = rb.load_robot(ALLEGRO)
    jmap = json.loads(arm["contact_edit_robot"])["joints"]
    names = rig.dof_names()
    m, d = model.mjmodel, mujoco.MjData(model.mjmodel)
    rng = np.random.default_rng(1)
    err = 0.0
    for _ in range(5):
        th = rng.uniform(rig.lower, rig.upper)
        th[:3] = rng.uniform(-0.05, 0.05, 3)
        q = np.array(m.qpos0)
        for jt in model.joints:
            e = jmap[jt.name]
            q[jt.qposadr] = e["offset"] + e["sign"] * th[names.index(f"{e['bone']}.rot.X")]
        d.qpos[:] = q
        mujoco.mj_kinematics(m, d)
        K, _ = rig.skin_matrices(th)
        root = K[rig.names.index("palm")]
        for i, body in enumerate(model.bodies):
            bone = body.name if body.name in rig.names else body.name.replace("_tip", "_distal")
            got = K[rig.names.index(bone)] @ body.frame
            want = root @ rb._frame(d.xpos[i + 1], d.xmat[i + 1])
            err = max(err, float(np.abs(got - want).max()))
    print(f"\nBlender rig vs mj_kinematics: {err:.2e}")
    assert err < 1e-6, err                                       # Blender stores bones as float32


def _pad(wm, rig, bone, joint_axis, anchor, radius=0.007):
    """Fingertip pad on the wrapper: the outermost wrapper surface on the
    flexion side of the tip (the direction the tip moves when the last joint
    flexes), faces within ``radius``, an axis along the finger."""
    V = np.vstack([p.V for p in rig.parts if rig.names[p.bone] == bone])
    c = V.mean(axis=0)
    far = V[np.argmax(np.linalg.norm(V - anchor, axis=1))]
    along = (far - anchor) / np.linalg.norm(far - anchor)
    n = np.cross(joint_axis, c - anchor)
    n /= np.linalg.norm(n)
    origins = np.array([c + 0.3 * (far - c), c]) + 0.05 * n      # toward the tip, else the middle
    f, b, _ = ray_hits(wm, origins, -np.array([n, n]))
    assert (f >= 0).any(), bone
    k = int(np.argmax(f >= 0))
    f, b = f[k:k + 1], b[k:k + 1]
    p = wm.positions(f, b)[0]
    C = wm.positions(np.arange(wm.n_faces), np.full((wm.n_faces, 3), 1 / 3))
    sel = np.flatnonzero((np.linalg.norm(C - p, axis=1) < radius) & (wm.face_normals @ n > 0.3))
    af, ab = wm.closest_points([p - 0.4 * radius * along, p + 0.4 * radius * along])
    return sel, np.full((len(sel), 3), 1 / 3), [(af[0], ab[0]), (af[1], ab[1])]


def _box(name, center, R, size):
    import trimesh
    box = trimesh.creation.box(extents=size)
    V, F = trimesh.remesh.subdivide_to_size(box.vertices, box.faces, max_edge=0.004)
    V = V @ R.T + center
    ob = bpy.data.objects.new(name, bridge.mesh_from_arrays(bpy, name, V, F, smooth=False))
    bpy.context.scene.collection.objects.link(ob)
    return ob


def box_pinch(model, rig, wrapper, tips, grip):
    """Fingertip pads (``tips``: distal bone -> its last joint) painted on
    the wrapper, a box placed where the pads are in the ``grip`` pose
    (joint -> angle; the last tip is the thumb), the pads transferred
    (mirrored) onto it, and the staged SLSQP solve from the rest pose
    (wrist, then all DOFs).  Returns (result, number of pairs)."""
    wm = bridge.surface_mesh(wrapper)
    joints = {j.name: j for j in model.joints}
    names = rig.dof_names()
    th = rig.rest_theta.copy()
    for nm, v in grip.items():
        th[names.index(f"{model.bodies[joints[nm].body].name}.rot.X")] = v
    pads = {bone: _pad(wm, rig, bone, joints[jn].axis, joints[jn].anchor) for bone, jn in tips.items()}
    P = {bone: rig.points(th, f, b)[0].mean(axis=0) for bone, (f, b, _) in pads.items()}
    *fingers, thumb = list(tips)
    u = np.mean([P[f] for f in fingers], axis=0) - P[thumb]
    gap = float(np.linalg.norm(u))
    u /= gap
    v = P[fingers[-1]] - P[fingers[0]]
    v -= u * (u @ v)
    v /= np.linalg.norm(v)
    R = np.column_stack([u, v, np.cross(u, v)])
    bm = bridge.surface_mesh(_box("Box", P[thumb] + 0.5 * gap * u, R, (gap, 0.08, 0.04)))
    pairs = []
    for bone, (f, b, axis) in pads.items():
        patch = AEPatch.from_points(wm, f, b, axis=axis, name=bone)
        ends = rig.points(th, np.array([axis[0][0], axis[1][0]]), np.array([axis[0][1], axis[1][1]]))[0]
        (sf, tf), (sb, tb) = bm.closest_points(ends)
        pairs.append(ContactPair.from_transfer(patch, patch.transfer(bm, (sf, sb), (tf, tb), mirror=True)))
    hf, hb, q, m, w = gather(pairs, bm)
    common = dict(weights={"distance": w, "prior": grasp.default_prior_weights(rig)}, method="LD_SLSQP")
    stage1 = grasp.solve(rig, hf, hb, q, m, theta0=rig.rest_theta, locked=np.arange(6, rig.n_dofs), **common)
    r = grasp.solve(rig, hf, hb, q, m, theta0=stage1.theta, **common)
    ph, _ = rig.points(r.theta, hf, hb)
    dist = np.linalg.norm(ph - q, axis=1)
    off = np.cumsum([0] + [len(pp.points()[0]) for pp in pairs])
    print({p.name: round(1000 * float(dist[a:b].mean()), 2) for p, a, b in zip(pairs, off[:-1], off[1:])})
    assert np.linalg.norm(ph - q, axis=1).mean() == pytest.approx(r.contact_distance["mean"], rel=1e-6)
    assert np.all(r.theta >= rig.lower - 1e-9) and np.all(r.theta <= rig.upper + 1e-9)
    return r, len(hf)


def test_fingertip_patches_transferred_onto_a_box_solve(allegro):
    """Pads painted on the wrapper's fingertips, transferred (mirrored) onto
    a box the hand can pinch: SLSQP poses the hand so the pads meet it."""
    _, arm, wrapper, rig = allegro
    model = rb.load_robot(ALLEGRO)
    r, n = box_pinch(model, rig, wrapper, {"ff_distal": "ffj3", "mf_distal": "mfj3", "th_distal": "thj3"},
                     {"ffj1": 0.5, "ffj2": 0.6, "ffj3": 0.5, "mfj1": 0.5, "mfj2": 0.6, "mfj3": 0.5,
                      "thj0": 1.3, "thj1": 0.4, "thj2": 0.3, "thj3": 0.5})
    d = r.contact_distance
    print(f"\nAllegro box pinch: {n} pairs, mean contact distance {1000 * d['mean']:.2f} mm, "
          f"max {1000 * d['max']:.2f} mm, {r.evaluations} evaluations, {r.time:.2f} s")
    assert d["mean"] < 0.003
    bridge.set_pose(arm, rig, r.theta)                      # the links follow the solved pose
    bpy.context.view_layer.update()
    bridge.set_pose(arm, rig, rig.rest_theta)


def test_bad_files_and_failures_leave_the_scene_as_it_was(registered, tmp_path):
    bpy.ops.wm.read_factory_settings(use_empty=True)
    before = (len(bpy.data.objects), len(bpy.data.meshes), len(bpy.data.armatures))
    with pytest.raises(RuntimeError, match="No robot file"):
        bpy.ops.contact_edit.import_robot_hand(filepath=str(tmp_path / "nope.urdf"))
    bad = tmp_path / "hand.xml"
    bad.write_text("<mujoco><worldbody><body name='palm'><joint/></body></worldbody></mujoco>")
    with pytest.raises(RuntimeError, match="MuJoCo cannot load hand.xml: .*mass and inertia"):
        bpy.ops.contact_edit.import_robot_hand(filepath=str(bad))
    # a failure after the armature and links were made (the report cannot be written)
    with pytest.raises(RuntimeError, match="report"):
        bpy.ops.contact_edit.import_robot_hand(filepath=str(ALLEGRO), wrapper=False,
                                               report_path=str(tmp_path))   # a folder
    assert (len(bpy.data.objects), len(bpy.data.meshes), len(bpy.data.armatures)) == before
    with pytest.raises(ContactEditError, match="Wrapper|voxel"):
        from contact_edit_ext.operators.robots.importer import import_robot_hand
        import_robot_hand(bpy.context, str(ALLEGRO), wrapper_voxel=0.0)
    assert (len(bpy.data.objects), len(bpy.data.meshes), len(bpy.data.armatures)) == before


def test_urdf_mimic_drives_its_bone_and_prismatic_is_a_location_channel(registered, tmp_path):
    bpy.ops.wm.read_factory_settings(use_empty=True)
    rep = _import(TOY, tmp_path)
    arm = bpy.data.objects[rep["armature"]]
    (c,) = rep["couplings"]
    assert (c["driven"], c["driver"], c["in_blender"]) == ("jb", "ja", "driver") and rep["dofs"] == 6 + 2
    assert rep["slides"] == ["jc"] and len(rep["parts"]) == 4          # box / cylinder links meshed
    pa, pb, pc = (arm.pose.bones[n] for n in ("a", "b", "c"))
    pa.rotation_euler[0] = 0.5
    bpy.context.view_layer.update()
    assert pb.rotation_euler[0] == pytest.approx(0.1 - 0.5, abs=1e-6)   # jb = 0.1 - ja (URDF mimic)
    assert tuple(pb.lock_rotation) == (True, True, True)              # driven: not a DOF
    assert tuple(pc.lock_location) == (False, True, True) and all(pc.lock_rotation)
    assert list(pc["contact_edit_slide_limits"]) == pytest.approx([0.0, 0.02])
    rig = rig_of(arm, bpy.data.objects[rep["wrapper"]])
    names = rig.dof_names()
    assert "a.rot.X" in names and "b.rot.X" not in names
    # the rig bridge reads location DOFs on the root bone only: the import says so
    assert ("c.loc.X" in names) == (rep["unsolved_joints"] == [])


@pytest.mark.skipif(not ROBOTIQ.exists(), reason="../shared/data/hands is absent")
def test_robotiq_couplings_drivers_and_report(registered, tmp_path):
    """The 2F-85: right driver = left driver (exact driver), the two
    four-bar loops fitted: moving the one free joint (left_driver) in
    Blender keeps both loops closed (MuJoCo's connect anchors meet)."""
    bpy.ops.wm.read_factory_settings(use_empty=True)
    rep = _import(ROBOTIQ, tmp_path)
    kinds = sorted((c["kind"], c["in_blender"]) for c in rep["couplings"])
    assert kinds == [("connect", "fitted"), ("connect", "fitted"), ("joint", "driver")]
    assert len(rep["approximated"]) == 2 and all("max error" in a for a in rep["approximated"])
    fits = [f for c in rep["couplings"] for f in c.get("fits", [])]
    assert len(fits) == 6 and max(f["max_error"] for f in fits) < 1e-3
    assert rep["dofs"] == 6 + 1                               # only the left driver is free
    arm = bpy.data.objects[rep["armature"]]
    model = rb.load_robot(ROBOTIQ)
    gaps = {}
    for angle in (0.0, 0.35, 0.7):
        arm.pose.bones["left_driver"].rotation_euler[0] = angle
        bpy.context.view_layer.update()
        assert arm.pose.bones["right_driver"].rotation_euler[0] == pytest.approx(angle, abs=1e-6)
        rig = rig_of(arm, bpy.data.objects[rep["wrapper"]])
        assert rig.dof_names()[6:] == ["left_driver.rot.X"]
        th = rig.rest_theta.copy()
        th[6] = angle
        K, _ = rig.skin_matrices(th)
        m = model.mjmodel
        for e in range(m.neq):
            if m.eq_type[e] != 0:                              # connect: anchor in body1 = in body2
                continue
            b1, b2 = model.bodies[m.eq_obj1id[e] - 1], model.bodies[m.eq_obj2id[e] - 1]
            p1 = K[rig.names.index(b1.name)] @ b1.frame @ np.r_[m.eq_data[e, 0:3], 1.0]
            p2 = K[rig.names.index(b2.name)] @ b2.frame @ np.r_[m.eq_data[e, 3:6], 1.0]
            gaps[(angle, b1.name)] = float(np.linalg.norm(p1 - p2))
    print(f"\nRobotiq loop closure gaps in Blender (m): {max(gaps.values()):.2e}")
    assert max(gaps.values()) < 2e-4


@pytest.mark.skipif(not LEAP.exists(), reason="../shared/data/hands is absent")
def test_leap_imports_with_a_wrapper(registered, tmp_path):
    bpy.ops.wm.read_factory_settings(use_empty=True)
    rep = _import(LEAP, tmp_path)
    assert rep["joints"] == 16 and rep["dofs"] == 22 and len(rep["parts"]) == 17
    assert rep["wrapper_pieces"] == len(np.unique(bridge.surface_mesh(bpy.data.objects[rep["wrapper"]]).components))
    arm, wrapper = bpy.data.objects[rep["armature"]], bpy.data.objects[rep["wrapper"]]
    rig = rig_of(arm, wrapper)
    assert rig.n_dofs == 22 and rep["decimated"]                   # LEAP's links are 448k triangles
    r, n = box_pinch(rb.load_robot(LEAP), rig, wrapper, {"if_ds": "if_dip", "mf_ds": "mf_dip", "th_ds": "th_ipl"},
                     {"if_mcp": 0.6, "if_pip": 0.6, "if_dip": 0.4, "mf_mcp": 0.6, "mf_pip": 0.6, "mf_dip": 0.4,
                      "th_cmc": 1.2, "th_axl": 0.6, "th_mcp": 0.3, "th_ipl": 0.4})
    d = r.contact_distance
    print(f"\nLEAP import: {rep['timings']}; box pinch: {n} pairs, mean contact distance "
          f"{1000 * d['mean']:.2f} mm, max {1000 * d['max']:.2f} mm")
    assert d["mean"] < 0.0035                   # measured 2.77 mm (thin, 4 mm-voxel fingertips)
