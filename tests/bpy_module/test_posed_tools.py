# SPDX-License-Identifier: GPL-3.0-or-later
"""Tier (b): the artist's last-mile loop on a *posed* hand (after a solve),
through EXEC and the modal state machines: paint, pick, drag, groups and the
overlay all work on the surface the artist sees; reports are written where
a pipeline asks.  Each test here failed before the posed-surface mapping
(operators/bridge/surfaces.py): points were taken from the closest *rest*
point to a posed world position."""
import json
import pathlib
import sys

import numpy as np
import pytest

bpy = pytest.importorskip("bpy")

ROOT = pathlib.Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))

from contact_edit_ext.operators import bridge                          # noqa: E402
from contact_edit_ext.operators.bridge.surfaces import PosedSurface    # noqa: E402
from contact_edit_ext.operators.modal import DragState                 # noqa: E402
from contact_edit_ext.operators.store import patches                   # noqa: E402

SCENE = ROOT / "assets" / "default_scene.blend"
RADIUS, SPACING = 0.003, 0.0006


pytestmark = pytest.mark.usefixtures("registered")


def _segment_distance(P, S):
    """Distance of points P to the polyline S (one point: to that point)."""
    P, S = np.atleast_2d(P), np.atleast_2d(S)
    if len(S) == 1:
        return np.linalg.norm(P - S[0], axis=1)
    A, B = S[:-1], S[1:]
    AB = B - A
    t = np.clip(((P[:, None] - A[None]) * AB[None]).sum(-1) / np.maximum((AB * AB).sum(-1), 1e-30), 0, 1)
    return np.linalg.norm(P[:, None] - (A[None] + t[..., None] * AB[None]), axis=-1).min(axis=1)


@pytest.fixture(scope="module")
def posed_file(tmp_path_factory):
    """The default scene after the artist's first solve (default pairs on
    the mug, SLSQP from rest), then with those pairs deleted: a curled hand
    with no patches, saved once for the tests below."""
    from assets.contacts import default_mug_pairs
    bpy.ops.wm.open_mainfile(filepath=str(SCENE))
    hand, mug = bpy.data.objects["CE_Hand"], bpy.data.objects["CE_Mug"]
    pairs = default_mug_pairs(bridge.surface_mesh(hand), bridge.surface_mesh(mug), mug.location)
    patches.store_pairs(hand, mug, pairs)
    assert bpy.ops.contact_edit.solve_grasp(armature="CE_HandRig", hand="CE_Hand") == {"FINISHED"}
    for ob in (hand, mug):
        while len(ob.contact_edit.patches):
            patches.remove(ob, 0)
    path = tmp_path_factory.mktemp("posed") / "posed.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(path))
    return path


@pytest.fixture
def posed(posed_file):
    bpy.ops.wm.open_mainfile(filepath=str(posed_file))
    return bpy.data.objects["CE_Hand"], bpy.data.objects["CE_Mug"]


def pad(bone, t=np.linspace(0.2, 0.8, 6)):
    """Rest surface points along the palm-side pad of a finger bone."""
    from assets.hand import skeleton
    b = [x for x in skeleton() if x["name"] == bone][0]
    P = b["head"] + np.asarray(t)[:, None] * (b["tail"] - b["head"]) + 0.02 * b["z"]
    return patches.surface(bpy.data.objects["CE_Hand"]).closest_points(P)


def posed_stroke(bone, t=np.linspace(0.2, 0.8, 6)):
    """World points of that pad on the posed hand (where the artist sees it)."""
    hand = bpy.data.objects["CE_Hand"]
    return PosedSurface(hand).world(*pad(bone, t))


def paint(obj, stroke, **kw):
    kw.setdefault("radius", RADIUS)
    kw.setdefault("spacing", SPACING)
    return bpy.ops.contact_edit.paint(object=obj.name, stroke=[{"name": "", "co": tuple(p)} for p in stroke], **kw)


def posed_points(obj, item):
    return PosedSurface(obj).world(*patches.surface_points(obj, item))


def rest_points(obj, item):
    return bridge.transform(obj.matrix_world, patches.positions(item))


def test_the_hand_is_curled_after_the_solve(posed):
    hand, _ = posed
    f, b = pad("index.03")
    moved = np.linalg.norm(PosedSurface(hand).world(f, b) - bridge.transform(
        hand.matrix_world, patches.surface(hand).positions(f, b)), axis=1)
    assert moved.min() > 0.02                       # the fingertip pad moved by centimetres


def test_batch_paint_on_a_posed_finger_paints_there(posed):
    """World stroke points on the posed fingertip (EXEC): the stored points
    are on the posed pad around the stroke, not at the rest pose (before:
    'The stroke does not touch the mesh')."""
    hand, _ = posed
    S = posed_stroke("index.03")
    assert paint(hand, S) == {"FINISHED"}
    item = hand.contact_edit.patches[0]
    P = posed_points(hand, item)
    assert len(P) > 100
    assert _segment_distance(P, S).max() <= RADIUS + 1e-5               # inside the band
    assert _segment_distance(S, P).max() <= SPACING + 5e-4              # and covering the stroke
    assert _segment_distance(rest_points(hand, item), S).min() > 0.01    # the rest skin is elsewhere


def test_picking_maps_through_face_and_barycentric(posed):
    hand, _ = posed
    ps = PosedSurface(hand)
    f, b = pad("middle.02", np.linspace(0.1, 0.9, 25))
    W = ps.world(f, b)
    f2, b2 = ps.closest(W)
    assert np.linalg.norm(ps.world(f2, b2) - W, axis=1).max() < 1e-6     # the 0.5 mm budget, with room
    local = ps.to_local(W)
    for i in range(0, 25, 6):                      # a ray hit: evaluated polygon + location
        fh, bh = ps.from_hit(int(f[i]), local[i])
        assert np.linalg.norm(ps.world([fh], bh[None])[0] - W[i]) < 1e-7


def test_overlay_draws_on_the_posed_skin(posed):
    from contact_edit_ext.operators.ui import overlay
    hand, mug = posed
    paint(hand, posed_stroke("index.03"))
    loc = np.array(mug.location)
    assert bpy.ops.contact_edit.transfer(object=hand.name, target=mug.name, start=tuple(loc + [-0.042, 0, 0.05]),
                                         toward=tuple(loc + [-0.042, 0.01, 0.05])) == {"FINISHED"}
    bpy.context.view_layer.objects.active = hand
    geo = overlay.overlay_geometry(bpy.context)
    item = hand.contact_edit.patches[0]
    P = posed_points(hand, item)
    drawn = [g[1] for g in geo if g[0] == "points" and len(g[1]) == len(P)]
    assert any(np.abs(d - P).max() < 1e-9 for d in drawn)
    strip = [g[1] for g in geo if g[0] == "strip"]
    ps = PosedSurface(hand)
    axis_on_posed = [np.linalg.norm(ps.world(*ps.closest(A)) - A, axis=1).max() for A in strip]
    assert min(axis_on_posed) < 1e-6                     # the hand's axis line lies on the posed skin
    lines = [g[1] for g in geo if g[0] == "lines"][0]
    ends = lines[0::2] if np.abs(lines[0::2] - P[:, None]).sum(-1).min(0).max() < 1e-9 else lines[1::2]
    assert _segment_distance(ends, P).max() < 1e-9       # pair lines start at the posed points


def test_drag_on_the_posed_hand_lands_under_the_cursor(posed):
    hand, _ = posed
    paint(hand, posed_stroke("index.03"))
    dst = posed_stroke("index.03", [0.3])[0]
    assert bpy.ops.contact_edit.drag(object=hand.name, location=tuple(dst)) == {"FINISHED"}
    item = hand.contact_edit.patches[0]
    p = patches.read(hand, item)
    a1 = PosedSurface(hand).world([p.axis.start_face], p.axis.start_bary[None])[0]
    assert np.linalg.norm(a1 - dst) < 5e-4


def _bone_angle(hand, core, bone):
    """Angle (rad) between a_1's direction as seen on the posed hand and the
    posed direction of ``bone`` projected into the tangent plane."""
    arm = bpy.data.objects["CE_HandRig"]
    pb = arm.pose.bones[bone]
    M = np.array(arm.matrix_world) @ np.array(pb.matrix)
    axis = M[:3, 1] / np.linalg.norm(M[:3, 1])          # the bone's Y axis (head -> tail), world
    ps = PosedSurface(hand)
    f = core.axis.start_face
    d = np.array(hand.matrix_world)[:3, :3] @ ps.pose_direction(f, core.axis.start_dir)
    n = np.array(hand.matrix_world)[:3, :3] @ ps.face_normals([f])[0]
    n /= np.linalg.norm(n)
    t = axis - n * (axis @ n)
    c = d @ t / (np.linalg.norm(d) * np.linalg.norm(t))
    return float(np.arccos(np.clip(c, -1, 1)))


@pytest.mark.parametrize("pose", ["rest", "posed"])
def test_drag_across_the_gap_between_fingers_keeps_the_orientation(posed, pose):
    """Dragged from the index fingertip onto the middle fingertip in one
    jump, the patch keeps its angle to the finger (within 10 degrees); the
    old drag parallel-transported it along the geodesic through the finger
    web and turned it by about 90 degrees."""
    hand, _ = posed
    if pose == "rest":
        arm = bpy.data.objects["CE_HandRig"]
        for pb in arm.pose.bones:
            pb.rotation_euler = (0, 0, 0)
            pb.location = (0, 0, 0)
        bpy.context.view_layer.update()
    paint(hand, posed_stroke("index.03"))
    item = hand.contact_edit.patches[0]
    before = _bone_angle(hand, patches.read(hand, item), "index.03")
    fm, bm = pad("middle.03", [0.5])
    state = DragState(patches.read(hand, item), PosedSurface(hand))
    state.move(fm[0], bm[0])
    kept = _bone_angle(hand, state.current, "middle.03")
    assert abs(kept - before) < np.radians(10)
    moved = patches.read(hand, item).translate(fm[0], bm[0])      # what the drag did before
    assert abs(_bone_angle(hand, moved, "middle.03") - before) > np.radians(30)


def test_a_group_drags_as_one_and_lands_where_its_preview_was(posed):
    hand, _ = posed
    paint(hand, posed_stroke("index.03"))
    paint(hand, posed_stroke("index.02"))
    assert bpy.ops.contact_edit.group(object=hand.name, patches="0,1") == {"FINISHED"}
    hand.contact_edit.active_index = 0
    members, core = patches.read_group(hand, hand.contact_edit.patches[0])
    n = sum(len(it.points) for it in members)
    ps = PosedSurface(hand)
    dst = posed_stroke("index.03", [0.45])[0]
    dst32 = np.array(dst, np.float32).astype(float)       # what the operator's location property holds
    f, b = ps.closest([dst32])
    preview = ps.world(*DragState(core, ps).move(f[0], b[0]))
    assert len(preview) == n                              # every member in the preview, not only the lead
    # this point lies on an edge: the float64 point is found in the other face of the edge; the patch
    # must not turn (a direction with a normal component once made it jump by 2.1 mm here)
    f64, b64 = ps.closest([dst])
    assert f64[0] != f[0]
    other = ps.world(*DragState(patches.read_group(hand, hand.contact_edit.patches[0])[1], ps).move(f64[0], b64[0]))
    assert np.linalg.norm(other - preview, axis=1).max() < 5e-5
    assert bpy.ops.contact_edit.drag(object=hand.name, location=tuple(dst)) == {"FINISHED"}
    stored = np.vstack([posed_points(hand, it) for it in hand.contact_edit.patches])
    assert np.linalg.norm(stored - preview, axis=1).max() < 1e-5     # no jump after the preview


def test_a_plain_click_paints_a_dab(posed):
    hand, _ = posed
    c = posed_stroke("middle.03", [0.5])
    assert paint(hand, c) == {"FINISHED"}
    P = posed_points(hand, hand.contact_edit.patches[0])
    expected = np.pi * RADIUS ** 2 / SPACING ** 2
    assert 0.7 * expected < len(P) < 1.3 * expected
    assert np.linalg.norm(P - c[0], axis=1).max() <= RADIUS + 1e-5


def test_erasing_paired_points_keeps_both_sides_consistent(posed):
    hand, mug = posed
    paint(hand, posed_stroke("index.03"))
    loc = np.array(mug.location)
    bpy.ops.contact_edit.transfer(object=hand.name, target=mug.name, start=tuple(loc + [-0.042, 0, 0.05]),
                                  toward=tuple(loc + [-0.042, 0.01, 0.05]))
    hand.contact_edit.active_index = 0
    n0 = len(hand.contact_edit.patches[0].points)
    assert paint(hand, posed_stroke("index.03", [0.25, 0.4]), mode="ERASE", radius=0.002) == {"FINISHED"}
    h, m = hand.contact_edit.patches[0], mug.contact_edit.patches[0]
    hp, mp = patches.pair_indices(h), patches.pair_indices(m)
    assert 2 < len(hp) < n0
    assert hp.max() < len(mp) and mp.max() < len(hp)
    ok = np.flatnonzero(hp >= 0)
    assert len(ok) and np.array_equal(mp[hp[ok]], ok)                  # pairs point at each other
    assert (mp >= 0).sum() == len(ok)                                  # erased points lost their partners


def test_pipeline_operators_write_their_reports(posed, tmp_path):
    from assets.contacts import default_mug_pairs
    hand, mug = posed
    pairs = default_mug_pairs(bridge.surface_mesh(hand), bridge.surface_mesh(mug), mug.location,
                              names=("palm", "thumb tip", "index tip", "middle tip"))
    patches.store_pairs(hand, mug, pairs)
    path = tmp_path / "reports" / "solve.json"
    assert bpy.ops.contact_edit.solve_grasp(armature="CE_HandRig", hand="CE_Hand",
                                            report_path=str(path)) == {"FINISHED"}
    rep = json.loads(path.read_text())
    assert rep["status"] in ("converged", "max_iter") and rep["object"] == "CE_Mug"
    assert rep["contact_distance"]["mean"] < 0.005 and rep["iterations"] > 0
    assert json.loads(bpy.data.objects["CE_HandRig"]["contact_edit_report"]) == rep
    cpath = tmp_path / "contacts.json"
    assert bpy.ops.contact_edit.contacts_from_pose(armature="CE_HandRig", hand="CE_Hand", target="CE_Mug",
                                                   report_path=str(cpath)) == {"FINISHED"}
    crep = json.loads(cpath.read_text())
    assert crep["pairs"] > 100 and len(crep["patches"]) >= 3
    assert sum(p["pairs"] for p in crep["patches"]) == crep["pairs"]
    arm = bpy.data.objects["CE_HandRig"]
    pose = [tuple(pb.rotation_euler) for pb in arm.pose.bones]
    last, n_hand = list(arm["contact_edit_last_solution"]), len(hand.contact_edit.patches)
    arm.pose.bones["index.02"].rotation_euler[0] += 0.2           # so that a solve would change the pose
    pose = [tuple(pb.rotation_euler) for pb in arm.pose.bones]
    with pytest.raises(RuntimeError, match="Cannot write the report"):
        bpy.ops.contact_edit.solve_grasp(armature="CE_HandRig", hand="CE_Hand", insert_keyframe=True,
                                         report_path="/proc/contact_edit/x.json")
    with pytest.raises(RuntimeError, match="Cannot write the report"):
        bpy.ops.contact_edit.contacts_from_pose(armature="CE_HandRig", hand="CE_Hand", target="CE_Mug",
                                                report_path="/proc/contact_edit/x.json")
    # a report that cannot be written changes nothing
    assert [tuple(pb.rotation_euler) for pb in arm.pose.bones] == pose
    assert list(arm["contact_edit_last_solution"]) == last and arm.animation_data is None
    assert len(hand.contact_edit.patches) == n_hand


def test_the_rest_surface_survives_posing_but_not_mesh_edits(posed):
    """A pose change re-evaluates the skin, not its mesh data: the rest
    SurfaceMesh (and its solvers) stays cached; editing the data drops it."""
    hand, _ = posed
    m0 = patches.surface(hand)
    arm = bpy.data.objects["CE_HandRig"]
    arm.pose.bones["index.02"].rotation_euler[0] += 0.3
    bpy.context.view_layer.update()
    assert patches.surface(hand) is m0
    co = np.empty(3 * len(hand.data.vertices))
    hand.data.vertices.foreach_get("co", co)
    hand.data.vertices.foreach_set("co", co * 1.001)
    hand.data.update()
    bpy.context.view_layer.update()
    m1 = patches.surface(hand)
    assert m1 is not m0 and abs(m1.V.max() / m0.V.max() - 1.001) < 1e-6


def test_the_disks_rings_do_not_cross(posed):
    """Disks sized to the patch on a long (two-pad) patch: a rotate disk and
    bend disks whose rings keep clear of each other, so a press grabs one."""
    from contact_edit_ext.operators.ui import gizmos
    hand, _ = posed
    paint(hand, np.vstack([posed_stroke("index.03"), posed_stroke("index.02")[::-1]]))
    p = patches.read(hand, hand.contact_edit.patches[0])
    st = p.axis_state()
    ps = PosedSurface(hand)
    C = ps.world(st.faces, st.bary)
    r = gizmos.disk_radius(p, 1.0, ps.scale)
    assert 0.5 * RADIUS < r < 3 * RADIUS                  # sized to the patch, not to the mesh
    disks = gizmos.disk_layout(C, r)
    assert disks[0] == (0, r) and len(disks) >= 2
    for i, (ki, ri) in enumerate(disks):
        for kj, rj in disks[i + 1:]:
            d = np.linalg.norm(C[ki] - C[kj])
            gap = d - ri - rj if d >= ri + rj else abs(ri - rj) - d
            assert gap >= 0.25 * gizmos.BEND_RATIO * r - 1e-12


def test_patches_saved_before_surface_points_were_stored_still_draw(posed):
    """Files written before the per-point triangle + barycentric existed
    (face = -1) locate their points from the stored rest positions."""
    hand, _ = posed
    paint(hand, posed_stroke("index.03"))
    item = hand.contact_edit.patches[0]
    f0, b0 = patches.surface_points(hand, item)
    item.points.foreach_set("face", np.full(len(item.points), -1, np.int32))
    f1, b1 = patches.surface_points(hand, item)
    ps = PosedSurface(hand)
    assert np.linalg.norm(ps.world(f1, b1) - ps.world(f0, b0), axis=1).max() < 1e-6


def test_modifiers_the_posed_surface_cannot_follow_are_named(posed):
    """A Subdivision Surface on the skinned hand changes its vertices: the
    tools say so instead of silently working on the rest pose; on a static
    object (the mug) the rest surface stands in and painting works."""
    hand, mug = posed
    S = posed_stroke("index.03")
    hand.modifiers.new("Subdivision", "SUBSURF")
    with pytest.raises(RuntimeError, match="Subdivision.*Armature"):
        paint(hand, S)
    assert len(hand.contact_edit.patches) == 0
    mug.modifiers.new("Subdivision", "SUBSURF")
    ms = patches.surface(mug)
    P = bridge.transform(mug.matrix_world, ms.positions(*ms.closest_points(
        np.linalg.inv(np.array(mug.matrix_world))[:3, :3] @ np.array([-0.042, 0, 0.05]))))
    assert paint(mug, P) == {"FINISHED"}
    assert len(mug.contact_edit.patches[0].points) > 20


def _quad_ball(scale=(1, 1, 1)):
    bpy.ops.mesh.primitive_uv_sphere_add(radius=0.05, segments=48, ring_count=24, location=(1, 0, 0))
    ball = bpy.context.active_object
    ball.scale = scale
    bpy.context.view_layer.update()
    return ball


def test_a_triangulate_modifier_keeps_picking_exact(posed):
    """Quads triangulated by a modifier: evaluated polygon indices no longer
    match the rest triangulation, so a hit maps by the closest posed point."""
    ball = _quad_ball()
    ball.modifiers.new("Triangulate", "TRIANGULATE")
    bpy.context.view_layer.update()
    ps = PosedSurface(ball)
    assert not ps.exact
    ev = ball.evaluated_get(bpy.context.evaluated_depsgraph_get())
    rng = np.random.default_rng(0)
    for d in rng.normal(size=(20, 3)):
        d /= np.linalg.norm(d)
        hit, loc, _n, poly = ev.ray_cast(tuple(0.2 * d), tuple(-d))
        assert hit
        f, b = ps.from_hit(poly, np.array(loc))
        assert np.linalg.norm(ps.positions([f], b[None])[0] - np.array(loc)) < 1e-6


def test_painting_and_transfer_keep_world_sizes_on_scaled_objects(posed):
    """The brush radius is a world length on a non-uniformly scaled object;
    a patch transferred onto an object scaled x2 keeps its world size."""
    hand, mug = posed
    ball = _quad_ball(scale=(1, 1, 4))
    top = np.array(ball.matrix_world) @ np.array([0.05, 0, 0, 1.0])
    assert paint(ball, [top[:3]], radius=0.004, spacing=0.0005) == {"FINISHED"}
    P = posed_points(ball, ball.contact_edit.patches[0])
    assert np.linalg.norm(P - top[:3], axis=1).max() <= 0.004 + 1e-5
    paint(hand, posed_stroke("index.03"))
    big = _quad_ball(scale=(2, 2, 2))
    c = np.array(big.matrix_world) @ np.array([0, -0.05, 0, 1.0])
    t = np.array(big.matrix_world) @ np.array([0.01, -0.0495, 0, 1.0])
    assert bpy.ops.contact_edit.transfer(object=hand.name, patches="0", target=big.name, start=tuple(c[:3]),
                                         toward=tuple(t[:3])) == {"FINISHED"}

    def spread(ob, item):
        Q = posed_points(ob, item)
        return np.linalg.norm(Q - Q.mean(axis=0), axis=1).max()
    a, b = spread(hand, hand.contact_edit.patches[0]), spread(big, big.contact_edit.patches[0])
    assert abs(b / a - 1) < 0.15
