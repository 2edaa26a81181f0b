# SPDX-License-Identifier: GPL-3.0-or-later
"""Drafting animations with contacts (thesis 5.4.3-5.4.4, Fig. 5.8-5.10) in one
command (bpy module, headless):

    .venv/bin/python scripts/drafting.py --out out/drafting [--case ball|scaled|shelf|all]
        [--frames N] [--no-render] [--warm-iterations 3] [--no-compensate] [--plot PNG]

Each case starts from the default scene (``assets/default_scene.blend``),
pairs the default contact set of the hand (palm and the thumb / index /
middle / ring tips; on the ball also the index / middle / ring middle
phalanges) with the object by transfer at the object's default anchors
(``assets/contacts.default_object_pairs``), keys the contacts and
the object, and runs ``contact_edit.solve_frame_range`` through EXEC over
the range (every frame; warm starts, 3 LM iterations per frame; frame 1
from the rest pose with SLSQP):

- **ball** (Fig. 5.8, a grip transition): the ball's contacts keyed at
  three keys — from the power grip, *two translations and one rotation*
  (index and middle tips slide up over the ball, the thumb's patch turns),
  then *three translations* (index, middle, ring slide sideways);
- **scaled** (Fig. 5.9): the ball's scale keyed over four keys (1, 1.3, 0.8,
  1); the object-side patches live on its mesh, so their world positions
  follow the scale, and their radial / axial scale channels are keyed to
  1/s, so the contact areas keep the hand's size (the thesis transferred
  the same hand contacts to the same start point and direction at each
  scale);
- **shelf** (Fig. 5.10): the box deep on a shelf (a board and a back wall,
  added here); the hand hooks it (thumb and fingertip contacts offset up the
  box, the palm's area offset over the top edge onto the top face) and the
  box's location is keyed along the pull to the shelf's front edge; the
  contacts are then interpolated into the wrap (every offset back to 0)
  while the box stands; then the box is keyed off the shelf (out and down)
  with the wrap held.  (``PALM_ON_TOP = False``: the palm released with
  weight 0 in the hook and keyed 0 -> 1 instead: a contact that appears.)

Writes ``<out>/<case>.blend``, ``<out>/<case>.json`` (the range solve's
report: per frame contact distance, joint jump, solve time, and the keys)
and the frame strip ``docs/images/drafting_<case>.png`` (Workbench; the
object-side contact points drawn as dots); prints a summary and the runtime.
Units: metres, radians, seconds.
"""
import argparse
import json
import pathlib
import sys
import time
from dataclasses import dataclass, field

import numpy as np

ROOT = pathlib.Path(__file__).resolve().parents[1]
for _p in (ROOT, ROOT / "scripts"):
    if str(_p) not in sys.path:
        sys.path.insert(0, str(_p))

NAMES = ("palm", "thumb tip", "index tip", "middle tip", "ring tip")
MIDDLE = ("index middle", "middle middle", "ring middle")     # the middle phalanges (the ball cases)
CASES = ("ball", "scaled", "shelf")
FRAMES = {"ball": 37, "scaled": 37, "shelf": 49}       # default frame counts (frames 1..N)
TILE = (300, 240)
# camera direction per case (from the scene toward the eye, world; +Z up)
VIEW = {"ball": (1.0, 0.0, 0.3), "scaled": (1.0, -0.25, 0.35), "shelf": (-0.9, -1.0, 0.55)}
DOT = (0.95, 0.85, 0.15)
# the shelf (world, m): the box (CE_Box, 6 x 4.5 x 10 cm) stands on its board at the default placement
SHELF_FRONT = 0.045        # m in front (-X) of the box's default centre: the board's front edge
SHELF_BACK = 0.07          # m: the box starts this much deeper (+X) on the shelf
SHELF_WIDTH = 0.30         # m, board width (Y)
SHELF_BOARD = 0.018        # m, board thickness
SHELF_GAP = 0.05           # m between the box's back face and the back wall (the fingers go there)
# box offsets from its default place (m): slid until its front face overhangs the edge, then off
PULL = ((-0.03, 0.0, 0.0), (-0.15, 0.0, -0.05))
BALL_NAMES = NAMES + MIDDLE
PALM_ON_TOP = True         # the hook: the palm's area on the box's top face (False: released, weight 0)
PALM_UP = 0.095            # m: the palm's offset up the front face, over the edge onto the top
HOOK = {"index tip": 0.012, "middle tip": 0.018, "ring tip": 0.022, "thumb tip": 0.012}   # m up: the hook


@dataclass
class Case:
    """One built case: its name, frame range, the key frames, the object
    the hand is paired with (CE_Hand on CE_HandRig) and a text list of what
    was keyed."""
    name: str
    frame_start: int
    frame_end: int
    keys: list
    target: str
    keyed: list = field(default_factory=list)


# ---------------------------------------------------------------- building
def open_default(bpy):
    """Open the default scene (rest pose, no keys)."""
    bpy.ops.wm.open_mainfile(filepath=str(ROOT / "assets" / "default_scene.blend"))
    return bpy.context.scene


def pair_default(bpy, target, names=NAMES):
    """Transfer the default set (``names``) onto ``target`` at its default
    anchors and store the pairs (hand CE_Hand)."""
    from assets.contacts import default_object_pairs
    from contact_edit_ext.operators import bridge
    from contact_edit_ext.operators.store import patches
    hand, obj = bpy.data.objects["CE_Hand"], bpy.data.objects[target]
    pairs = default_object_pairs(bridge.surface_mesh(hand), bridge.surface_mesh(obj), target,
                                 obj.location, names=names)
    patches.store_pairs(hand, obj, pairs)
    return hand, obj


def item_named(obj, name):
    return next(it for it in obj.contact_edit.patches if it.name == name)


def key(target, prop, frames_values, interpolation="LINEAR"):
    """Key ``target.prop`` (a patch item or an object) at each (frame, value)."""
    from contact_edit_ext.operators.animation.remap import object_fcurves
    for f, v in frames_values:
        setattr(target, prop, v)
        target.keyframe_insert(prop, frame=f)
    ob = target.id_data
    path = target.path_from_id(prop) if target is not ob else prop
    for fc in object_fcurves(ob):
        if fc.data_path == path:
            for k in fc.keyframe_points:
                k.interpolation = interpolation


def tangent_offset(obj, item, world_dir, length):
    """The (u, v) offset (object units, the patch's start frame: u along
    a_1's direction, v = n x direction) of ``length`` toward ``world_dir``
    projected into the tangent plane at a_1."""
    from contact_edit_ext.operators.store import patches
    p = patches.read(obj, item)
    ax = p.axis
    n = p.mesh.face_normals[ax.start_face]
    d = ax.start_dir / np.linalg.norm(ax.start_dir)
    M = np.array(obj.matrix_world, float)[:3, :3]
    w = np.linalg.solve(M, np.asarray(world_dir, float))          # into object space
    w = w - (w @ n) * n
    w /= np.linalg.norm(w)
    return (float(length * (w @ d)), float(length * (w @ np.cross(n, d))))


def spread(n, k):
    """k key frames spread evenly over frames 1..n."""
    return [int(round(1 + i * (n - 1) / (k - 1))) for i in range(k)]


BALL_UP = (0.018, 0.014)      # m: index / middle tips up over the ball (key 2)
BALL_SIDE = 0.012             # m: index / middle / ring tips toward +Y (key 3)
BALL_TURN = 0.6               # rad: the thumb tip's patch (key 2)


def build_ball(bpy, n):
    """Fig. 5.8: a grip transition on the ball; object-side contacts keyed."""
    open_default(bpy)
    hand, ball = pair_default(bpy, "CE_Sphere", BALL_NAMES)
    k0, k1, k2 = spread(n, 3)
    up, side = (0.0, 0.0, 1.0), (0.0, 1.0, 0.0)
    idx, mid, ring, thumb = (item_named(ball, s) for s in ("index tip", "middle tip", "ring tip", "thumb tip"))
    o_idx, o_mid = tangent_offset(ball, idx, up, BALL_UP[0]), tangent_offset(ball, mid, up, BALL_UP[1])
    s_idx, s_mid, s_ring = (tangent_offset(ball, it, side, BALL_SIDE) for it in (idx, mid, ring))
    key(idx, "anim_offset", [(k0, (0, 0)), (k1, o_idx), (k2, tuple(np.add(o_idx, s_idx)))])
    key(mid, "anim_offset", [(k0, (0, 0)), (k1, o_mid), (k2, tuple(np.add(o_mid, s_mid)))])
    key(ring, "anim_offset", [(k0, (0, 0)), (k1, (0, 0)), (k2, s_ring)])
    key(thumb, "anim_rotation", [(k0, 0.0), (k1, BALL_TURN), (k2, BALL_TURN)])
    keyed = [f"frame {k1}: index tip {1000 * BALL_UP[0]:.0f} mm and middle tip {1000 * BALL_UP[1]:.0f} mm up "
             f"(two translations), thumb tip turned {BALL_TURN} rad (one rotation)",
             f"frame {k2}: index, middle, ring tips {1000 * BALL_SIDE:.0f} mm toward +Y (three translations)"]
    return Case("ball", 1, n, [k0, k1, k2], "CE_Sphere", keyed)


SCALES = (1.0, 1.3, 0.8, 1.0)


def build_scaled(bpy, n, compensate=True):
    """Fig. 5.9: the ball's scale keyed over four keys; its patches'
    radial / axial scale keyed to 1/s (``compensate``) so the areas keep
    the hand's size."""
    open_default(bpy)
    hand, ball = pair_default(bpy, "CE_Sphere", BALL_NAMES)
    ks = spread(n, len(SCALES))
    key(ball, "scale", [(k, (s, s, s)) for k, s in zip(ks, SCALES)])
    if not compensate:
        return Case("scaled", 1, n, ks, "CE_Sphere", [f"frame {k}: ball scale {s:g}" for k, s in zip(ks, SCALES)])
    for name in BALL_NAMES:
        it = item_named(ball, name)
        key(it, "anim_radial_scale", [(k, 1.0 / s) for k, s in zip(ks, SCALES)])
        key(it, "anim_axial_scale", [(k, 1.0 / s) for k, s in zip(ks, SCALES)])
    keyed = [f"frame {k}: ball scale {s:g}, its patches' radial and axial scale {1 / s:.3g}"
             for k, s in zip(ks, SCALES)]
    return Case("scaled", 1, n, ks, "CE_Sphere", keyed)


def add_shelf(bpy, box, c):
    """A shelf board under ``box`` (its top at the box's base; its front
    edge SHELF_FRONT in front of ``c``, the box's default place) and a back
    wall SHELF_GAP behind the box (+X), as one mesh CE_Shelf (world, m)."""
    import trimesh
    from render_util import add_mesh
    x0, x1 = c[0] - SHELF_FRONT, box.location[0] + 0.03 + SHELF_GAP
    board = trimesh.creation.box(extents=(x1 - x0, SHELF_WIDTH, SHELF_BOARD))
    board.apply_translation((0.5 * (x0 + x1), c[1], c[2] - SHELF_BOARD / 2))
    wall = trimesh.creation.box(extents=(SHELF_BOARD, SHELF_WIDTH, 0.25))
    wall.apply_translation((x1 + SHELF_BOARD / 2, c[1], c[2] + 0.125 - SHELF_BOARD))
    m = trimesh.util.concatenate([board, wall])
    color = (0.55, 0.45, 0.35)
    ob = add_mesh(bpy, "CE_Shelf", np.asarray(m.vertices), np.asarray(m.faces), color, smooth=False)
    ob.data.materials[0].diffuse_color = (*color, 1.0)
    return ob


def build_shelf(bpy, n):
    """Fig. 5.10: the box pulled off a shelf: the fingertips hook the top of
    its back (palm released) and slide it to the shelf's front edge, the
    contacts are interpolated into the wrap (offsets to 0, the palm's weight
    0 -> 1), then the box is lifted off and out."""
    open_default(bpy)
    hand, box = pair_default(bpy, "CE_Box")
    c = np.array(box.location, float)
    box.location = tuple(c + (SHELF_BACK, 0.0, 0.0))      # deeper on the shelf; the pairs move with it
    add_shelf(bpy, box, c)
    k0, k1, k2, k3 = spread(n, 4)
    start = tuple(box.location)
    key(box, "location", [(k0, start), (k1, tuple(c + PULL[0])), (k2, tuple(c + PULL[0])),
                          (k3, tuple(c + PULL[1]))])
    up = (0.0, 0.0, 1.0)
    for name, dz in HOOK.items():
        it = item_named(box, name)
        hook = tangent_offset(box, it, up, dz)
        key(it, "anim_offset", [(k0, hook), (k1, hook), (k2, (0.0, 0.0))])
    if PALM_ON_TOP:
        palm = item_named(box, "palm")
        top = tangent_offset(box, palm, up, PALM_UP)
        key(palm, "anim_offset", [(k0, top), (k1, top), (k2, (0.0, 0.0))])
    else:
        key(item_named(box, "palm"), "anim_weight", [(k0, 0.0), (k1, 0.0), (k2, 1.0)])
    palm = (f"the palm's area {1000 * PALM_UP:.0f} mm up over the front face's top edge, on the top face"
            if PALM_ON_TOP else "the palm released (weight 0)")
    keyed = [f"frames {k0}-{k1}: the hook: thumb and fingertip contacts 12-22 mm higher on the box, {palm}; "
             f"the box slides {100 * (SHELF_BACK - PULL[0][0]):.0f} cm toward -X to the shelf's front edge",
             f"frames {k1}-{k2}: the contacts interpolated into the wrap (their offsets to 0"
             + (")" if PALM_ON_TOP else ", the palm's weight 0 -> 1)") + "; the box stands",
             f"frames {k2}-{k3}: the box off the shelf: {-100 * (PULL[1][0] - PULL[0][0]):.0f} cm out, "
             f"{-100 * PULL[1][2]:.0f} cm down; the wrap held"]
    return Case("shelf", 1, n, [k0, k1, k2, k3], "CE_Box", keyed)


def shelf_depth(bpy, rig, theta):
    """Deepest skin vertex of the posed hand inside the shelf (m, 0 = none)."""
    from contact_edit_ext.operators import bridge
    from contact_edit_ext.solvers import quality
    V, _ = rig.pose(np.asarray(theta, float))
    mesh = bridge.surface_mesh(bpy.data.objects["CE_Shelf"])
    return float(quality.penetration(V, rig.faces, mesh, samples=500)["max_depth"])


BUILDERS = {"ball": build_ball, "scaled": build_scaled, "shelf": build_shelf}


def build(bpy, name, n=None, **kw):
    """Build case ``name`` over frames 1..n (default FRAMES[name]) in the open file."""
    case = BUILDERS[name](bpy, int(n or FRAMES[name]), **kw)
    sc = bpy.context.scene
    sc.frame_start, sc.frame_end = case.frame_start, case.frame_end
    sc.frame_set(case.frame_start)
    return case


# ---------------------------------------------------------------- solving and measuring
def solve(bpy, case, report_path, **kw):
    """``contact_edit.solve_frame_range`` through EXEC over the case's range;
    the JSON report."""
    arm = bpy.data.objects["CE_HandRig"]
    r = bpy.ops.contact_edit.solve_frame_range(armature="CE_HandRig", hand="CE_Hand",
                                               frame_start=case.frame_start, frame_end=case.frame_end,
                                               prior="REST", report_path=str(report_path), **kw)
    if r != {"FINISHED"}:
        raise RuntimeError(f"solve_frame_range: {r}")
    assert arm.animation_data is not None and arm.animation_data.action is not None
    return json.loads(pathlib.Path(report_path).read_text())


def target_points(bpy, target):
    """World-space contact points (n, 3) and normals of every paired
    object-side patch of ``target`` with a weight > 0 at the current frame:
    the evaluated patch's rest-mesh points mapped by the object's world matrix."""
    from contact_edit_ext.operators import bridge
    from contact_edit_ext.operators.animation import channels
    obj = bpy.data.objects[target]
    mesh = bridge.surface_mesh(obj)
    P, N = [], []
    for it in obj.contact_edit.patches:
        ch = channels.channels_of(it)
        if ch.weight <= 0:
            continue
        ev = channels.evaluated(obj, it, ch)
        P.append(mesh.positions(ev.faces, ev.bary))
        N.append(mesh.normals(ev.faces, ev.bary))
    return (np.concatenate(P), np.concatenate(N)) if P else (np.zeros((0, 3)), np.zeros((0, 3)))


def summary(case, rep):
    """The numbers of one case (the docs' table row): per-frame contact
    distance mean / max (mm), the largest per-frame joint jump (rad), solve
    time per frame (ms), wall time per frame (ms)."""
    per = rep["per_frame"]
    solved = [r for r in per if r["contact_distance"] is not None]
    d_mean = np.array([r["contact_distance"]["mean"] for r in solved]) * 1000
    d_max = np.array([r["contact_distance"]["max"] for r in solved]) * 1000
    later = solved[1:] if len(solved) > 1 else solved
    t = np.array([r["time_s"] for r in later]) * 1000
    return {"case": case.name, "frames": len(per), "keys": case.keys, "keyed": case.keyed,
            "pairs": [r["pairs"] for r in per],
            "contact_distance_mean_mm": [round(float(x), 3) for x in d_mean],
            "contact_distance_max_mm": [round(float(x), 3) for x in d_max],
            "joint_jump_rad": [round(float(r["joint_jump"]), 5) for r in per],
            "frame_mean_mm": {"mean": float(d_mean.mean()), "max": float(d_mean.max())},
            "frame_max_mm": {"mean": float(d_max.mean()), "max": float(d_max.max())},
            "max_joint_jump_rad": float(rep["max_joint_jump"]),
            "max_joint_jump_frame": int(per[int(np.argmax([r["joint_jump"] for r in per]))]["frame"]),
            "first_frame_ms": 1000 * solved[0]["time_s"], "solve_ms_median": float(np.median(t)),
            "solve_ms_mean": float(t.mean()), "wall_ms_per_frame": 1000 * rep["total_s"] / len(per)}


# ---------------------------------------------------------------- pictures
def strip_frames(case, count=5):
    return sorted(set(spread(case.frame_end - case.frame_start + 1, count)))


def render_strip(bpy, case, rep, path, tmp, size=TILE):
    """A strip of Workbench pictures at evenly spaced frames (the keyed
    pose, the object at that frame, its contact points as dots), captioned
    with the frame and its contact distance (PIL)."""
    from PIL import Image, ImageDraw
    from contact_edit_ext.operators import bridge
    from design_study import frame_camera, view_direction
    from render_util import dots
    from render_util import add_mesh
    sc = bpy.context.scene
    hand, target = bpy.data.objects["CE_Hand"], bpy.data.objects[case.target]
    shown = {hand, target, bpy.data.objects.get("CE_Shelf")}
    for ob in bpy.data.objects:
        if ob.type == "MESH" and ob not in shown:
            ob.hide_render = True
    sc.render.engine = "BLENDER_WORKBENCH"
    sc.display.shading.light = "STUDIO"
    sc.display.shading.color_type = "MATERIAL"
    sc.render.resolution_x, sc.render.resolution_y = size
    world = bpy.data.worlds.new("DraftWorld")
    world.color = (0.92, 0.92, 0.94)
    sc.world = world
    cam = bpy.data.objects.new("DraftCamera", bpy.data.cameras.new("DraftCamera"))
    sc.collection.objects.link(cam)
    sc.camera = cam
    frames = strip_frames(case)
    rows = {r["frame"]: r for r in rep["per_frame"]}
    pts = []
    for f in frames:                              # one camera for the whole strip: the motion shows
        sc.frame_set(f)
        pts += [bridge.world_arrays(hand, evaluated=True)[0], bridge.world_arrays(target)[0]]
    sc.frame_set(frames[0])
    Vh, Vo = bridge.world_arrays(hand, evaluated=True)[0], bridge.world_arrays(target)[0]
    frame_camera(bpy, cam, np.vstack(pts), VIEW.get(case.name) or view_direction(Vh, Vo), fill=0.9)
    tiles = [[], []]
    tmp = pathlib.Path(tmp)
    for f in frames:
        sc.frame_set(f)
        P, N = target_points(bpy, case.target)
        V, F = dots(P, N, 0.0010)
        d = add_mesh(bpy, "CE_DraftDots", V, F, DOT, smooth=False)
        d.data.materials[0].diffuse_color = (*DOT, 1.0)
        for row, with_hand in enumerate((True, False)):         # the grasp; the object's contacts alone
            hand.hide_render = not with_hand
            bpy.context.view_layer.update()
            sc.render.filepath = str(tmp)
            bpy.ops.render.render(write_still=True)
            img = Image.open(tmp).convert("RGB")
            cd = rows[f]["contact_distance"]
            text = (f"frame {f}" + ("" if cd is None else f"   {1000 * cd['mean']:.1f} mm mean") if with_hand
                    else f"frame {f}: contacts on the object")
            ImageDraw.Draw(img).text((6, 4), text, fill="black")
            tiles[row].append(img)
        hand.hide_render = False
        me = d.data
        bpy.data.objects.remove(d)
        bpy.data.meshes.remove(me)
    tmp.unlink()
    bpy.data.objects.remove(cam)
    strip = Image.new("RGB", (size[0] * len(frames), 2 * size[1]), "white")
    for r, row in enumerate(tiles):
        for i, t in enumerate(row):
            strip.paste(t, (i * size[0], r * size[1]))
    path.parent.mkdir(parents=True, exist_ok=True)
    strip.save(path)
    return frames


def plot(rows, path):
    """Per frame, per case: the mean and max contact distance (mm) and the
    joint jump (rad), with the key frames marked (matplotlib, Agg)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(2, len(rows), figsize=(4.2 * len(rows), 5.2), squeeze=False)
    for j, s in enumerate(rows):
        f = np.arange(1, s["frames"] + 1)
        a, b = axes[0, j], axes[1, j]
        a.plot(f, s["contact_distance_mean_mm"], label="mean")
        a.plot(f, s["contact_distance_max_mm"], label="max", alpha=0.6)
        a.set_title(s["case"])
        a.set_ylabel("contact distance (mm)")
        a.legend(fontsize=8)
        b.plot(f, s["joint_jump_rad"], color="tab:red")
        b.set_ylabel("joint jump (rad)")
        b.set_xlabel("frame")
        for ax in (a, b):
            for k in s["keys"]:
                ax.axvline(k, color="0.7", lw=0.8, ls="--")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=90)
    plt.close(fig)


# ---------------------------------------------------------------- main
def run_case(bpy, name, out, n=None, render=True, strip_dir=ROOT / "docs" / "images", build_kw=None,
             **solve_kw):
    """Build, solve, save, render one case; returns its summary."""
    from contact_edit_ext.operators import bridge
    t0 = time.perf_counter()
    case = build(bpy, name, n, **(build_kw or {}))
    rep_path = out / f"{name}.json"
    rep = solve(bpy, case, rep_path, **solve_kw)
    t_solve = time.perf_counter() - t0
    s = summary(case, rep)
    # the played-back pose equals the solved one at every keyed frame (Blender's F-curves)
    arm, hand = bpy.data.objects["CE_HandRig"], bpy.data.objects["CE_Hand"]
    rig = bridge.rig_from_blender(arm, hand)
    sc = bpy.context.scene
    from contact_edit_ext.solvers import quality
    back, depth = 0.0, []
    for r in rep["per_frame"]:
        sc.frame_set(r["frame"])
        back = max(back, float(np.abs(bridge.get_pose(arm, rig) - np.array(r["theta"])).max()))
        V, _ = rig.pose(np.array(r["theta"]))
        pen = quality.penetration(V, rig.faces, bridge.surface_mesh(bpy.data.objects[case.target]), samples=500)
        depth.append(round(1000 * pen["max_depth"], 2))
    s["playback_max_diff_rad"] = back
    s["object_depth_mm"] = depth
    if name == "shelf":
        s["shelf_depth_mm"] = [round(1000 * shelf_depth(bpy, rig, r["theta"]), 2) for r in rep["per_frame"]]
    sc.frame_set(case.frame_start)
    blend = out / f"{name}.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(blend))
    if render:
        s["strip"] = str(strip_dir / f"drafting_{name}.png")
        s["strip_frames"] = render_strip(bpy, case, rep, strip_dir / f"drafting_{name}.png", out / "_tile.png")
    s["solve_s"], s["total_s"] = t_solve, time.perf_counter() - t0
    rep["drafting"] = s
    rep_path.write_text(json.dumps(rep, indent=1))
    return s


def load():
    from extpath import load_extension
    ext = load_extension()
    import bpy
    ext.register()
    return bpy


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=str(ROOT / "out" / "drafting"))
    ap.add_argument("--case", choices=CASES + ("all",), default="all")
    ap.add_argument("--frames", type=int, default=None, help="frames per case (default: per case)")
    ap.add_argument("--no-render", action="store_true")
    ap.add_argument("--no-compensate", action="store_true",
                    help="scaled: do not key the patches' radial / axial scale to 1/s")
    ap.add_argument("--plot", default=str(ROOT / "docs" / "images" / "drafting_plot.png"),
                    help="per-frame plot of every case run (with --case all)")
    ap.add_argument("--warm-iterations", type=int, default=3,
                    help="LM iterations per warm frame (0: a converged SLSQP solve per frame)")
    args = ap.parse_args(argv)
    t0 = time.perf_counter()
    bpy = load()
    out = pathlib.Path(args.out).resolve()
    out.mkdir(parents=True, exist_ok=True)
    names = CASES if args.case == "all" else (args.case,)
    rows = []
    for name in names:
        kw = {"compensate": False} if (name == "scaled" and args.no_compensate) else {}
        s = run_case(bpy, name, out, args.frames, render=not args.no_render, build_kw=kw,
                     warm_iterations=args.warm_iterations)
        rows.append(s)
        print(f"{name}: {s['frames']} frames; contact distance per frame mean {s['frame_mean_mm']['mean']:.2f} mm "
              f"(worst frame {s['frame_mean_mm']['max']:.2f}), max {s['frame_max_mm']['max']:.2f} mm; "
              f"largest joint jump {s['max_joint_jump_rad']:.4f} rad (frame {s['max_joint_jump_frame']}); "
              f"solve {s['solve_ms_median']:.1f} ms/frame median (frame 1: {s['first_frame_ms']:.0f} ms), "
              f"wall {s['wall_ms_per_frame']:.0f} ms/frame; {s['total_s']:.1f} s", flush=True)
    (out / "summary.json").write_text(json.dumps(rows, indent=1))
    if args.case == "all" and not args.no_render:
        plot(rows, pathlib.Path(args.plot))
    print(f"runtime {time.perf_counter() - t0:.1f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
