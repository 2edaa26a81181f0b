# SPDX-License-Identifier: GPL-3.0-or-later
"""Full-body staged posing (thesis Fig. 5.11, 5.4.4): a Rigify human sits
down in a chair (bpy module, headless).

1. build the full-body scene (``assets/body.py``: Rigify rig, skinned body,
   chair, floor);
2. author the contacts on the standing body (:data:`CONTACTS`): both soles
   (feet) and both palms (hands) as AE patches on the rest skin, each
   transferred (mirrored, two clicks) onto the floor and the armrests; the
   buttocks and upper thighs (pelvis) designated with a rough seated pose
   (:data:`ROUGH_SEAT`) and paired point by point with the seat under them;
   all stored as paired patches;
3. the staged solve through the FK controls (:func:`default_stages`): the root's
   location only, against the pelvis contacts; then the root and the legs
   unlocked, with the feet added; then the arms unlocked too, with the
   hands added.  Each stage is a Levenberg-Marquardt solve of Eq. 5.1 whose prior
   is the previous stage's solution (5.3.4); the other controls are locked;
4. renders the stages as the strip ``docs/images/sit_strip.png``
   (Workbench); keys the standing pose and the legs and arms stages on the
   controls (:data:`KEYS`: frames 1, 25, 37; the root stage at 13 with
   ``--key-root``; Blender interpolates the joints between them), plays the
   animation back, saves ``out/sit/sit.blend`` (reloaded and checked) and
   writes ``out/sit/sit.json``: per stage the contact distance per region
   (pelvis, feet, hands), penetration of the chair and the floor, solve
   time and iterations; per played frame the contact distance per region
   and the penetration depths; the largest joint jumps.

``python scripts/sit_demo.py [--out out/sit] [--strip docs/images/sit_strip.png] [--no-render]
[--key-root] [--max-iter 40]``
"""
import argparse
import json
import pathlib
import sys
import time
from dataclasses import dataclass

import numpy as np

ROOT = pathlib.Path(__file__).resolve().parents[1]
REGIONS = ("pelvis", "feet", "hands")
# keyed frames of the animation: the standing pose and the stages' solutions (the root stage's
# pose, the straight legs through the seat, is a step of the solve, keyed only with --key-root)
KEYS = {"standing": 1, "root": 13, "legs": 25, "arms": 37}
STRIP_FRAMES = (7, 13, 19, 31)          # the strip's second row: in-betweens of the played animation


@dataclass(frozen=True)
class ContactSpec:
    """One authored contact: a patch on the rest skin and where it goes.

    ``region`` (pelvis / feet / hands); ``side`` +1 = left (+X), -1 = right;
    on the skin: the faces selected by ``kind`` around the bone, the axis
    through the rest-skin points ``axis`` (two xyz, world, m; the first one
    is a_1); on ``target`` (chair / floor): ``start`` and ``toward``, the two
    clicks of the transfer (world xyz, m; x mirrored for the right side)."""
    name: str
    region: str
    side: float
    kind: str
    axis: tuple
    target: str
    start: tuple
    toward: tuple
    points: int = 240


def _specs():
    out = []
    for s, sx in (("L", 1.0), ("R", -1.0)):
        out += [
            # the skin that the rough seated pose (ROUGH_SEAT) puts on the seat: buttock and upper thigh
            ContactSpec(f"pelvis.{s}", "pelvis", sx, "seat", (), "chair", (), (), 300),
            # the sole, heel to toe
            ContactSpec(f"foot.{s}", "feet", sx, "sole", ((0.098, 0.03, 0.03), (0.098, -0.12, 0.03)),
                        "floor", (0.11, -0.02, 0.0), (0.11, -0.12, 0.0), 200),
            # the palm, wrist to fingers (on the armrest, fingers forward)
            ContactSpec(f"hand.{s}", "hands", sx, "palm", (0.03, 0.13),
                        "chair", (0.315, 0.24, 0.66), (0.315, 0.14, 0.66), 160),
        ]
    return tuple(out)


CONTACTS = _specs()

# the artist's rough seated pose, only to designate the seat contacts (Fig. 5.1 (e)):
# the root moved onto the seat, hips flexed and knees bent 90 degrees (DOF name -> value; m, rad)
ROUGH_SEAT = {"torso.loc.X": 0.0, "torso.loc.Y": 0.438, "torso.loc.Z": -0.535,
              **{f"{b}.{s}.rot.X": v for s in "LR" for b, v in (("thigh_fk", -np.pi / 2), ("shin_fk", np.pi / 2))}}
SEAT_BAND = 0.025          # m: skin within this of the seat top in the rough pose is a seat contact


@dataclass(frozen=True)
class Stage:
    """One stage of the staged solve: ``bones`` = the control bones solved
    (a bone name, or ``bone.loc`` / ``bone.rot`` for only its location /
    rotation DOFs; everything else is locked), ``regions`` = the contacts
    in the objective."""
    name: str
    bones: tuple
    regions: tuple


def default_stages():
    """Fig. 5.11's stages: the root's position (pelvis contacts), then the
    legs (+ feet), then the arms (+ hands); the torso's rotation stays locked."""
    from assets.body import ARMS, LEGS, ROOT as BODY_ROOT
    root = tuple(f"{b}.loc" for b in BODY_ROOT)
    return (Stage("root", root, ("pelvis",)),
            Stage("legs", root + LEGS, ("pelvis", "feet")),
            Stage("arms", root + LEGS + ARMS, REGIONS))


@dataclass
class Contact:
    """An authored contact: its spec, the core ContactPair (skin patch,
    transferred object patch) and the object's SurfaceMesh (world)."""
    spec: ContactSpec
    pair: object
    mesh: object


@dataclass
class StageResult:
    """A solved stage: theta (the rig's DOFs), the prior and start it was
    solved from, the LM result, the contact distance per region {region:
    {mean, max}} (m) over every contact, the penetration of the chair and
    floor, wall time (s)."""
    stage: Stage
    theta: np.ndarray
    prior: np.ndarray
    result: object
    regions: dict
    penetration: dict
    time: float


# ---------------------------------------------------------------- authoring
def _mirror(p, sx):
    p = np.array(p, float)
    p[0] *= sx
    return p


def _skin_faces(mesh, spec, bones):
    """Rest-skin faces of one contact region (world)."""
    C = mesh.positions(np.arange(mesh.n_faces), np.full((mesh.n_faces, 3), 1 / 3))
    N = mesh.face_normals
    sx = spec.side
    if spec.kind == "sole":
        sel = (C[:, 0] * sx > 0.06) & (C[:, 0] * sx < 0.14) & (C[:, 2] < 0.008) & (N[:, 2] < -0.9)
    elif spec.kind == "palm":
        h, t, x = bones[f"DEF-hand.{'L' if sx > 0 else 'R'}"]
        y = (t - h) / np.linalg.norm(t - h)
        c = h + 0.09 * y
        sel = (np.linalg.norm(C - c, axis=1) < 0.055) & (N @ x > 0.8)
    else:
        raise ValueError(spec.kind)
    return np.flatnonzero(sel)


def _axis(mesh, spec, bones):
    """The patch's two axis points on the rest skin: rays from inside the
    body toward the region (sole: -Z from ``spec.axis``' xyz points; palm:
    toward the palm side from the points ``spec.axis`` (m) along the hand bone)."""
    from contact_edit_ext.contact_edit.pairing import ray_hits
    if spec.kind == "palm":
        h, t, x = bones[f"DEF-hand.{'L' if spec.side > 0 else 'R'}"]
        y = (t - h) / np.linalg.norm(t - h)
        origins = np.array([h + a * y for a in spec.axis])
        dirs = np.tile(x, (2, 1))
    else:
        origins = np.array([_mirror(p, spec.side) for p in spec.axis])
        dirs = np.tile((0.0, 0.0, -1.0), (2, 1))
    f, b, _ = ray_hits(mesh, origins, dirs)
    if (f < 0).any():
        raise RuntimeError(f"{spec.name}: no skin on the axis rays")
    return [(int(f[0]), b[0]), (int(f[1]), b[1])]


def rough_theta(rig, values=None):
    """The rig's theta at the rough seated pose (:data:`ROUGH_SEAT`)."""
    values = ROUGH_SEAT if values is None else values
    th = rig.rest_theta.copy()
    names = [d.name for d in rig.dofs]
    for k, v in values.items():
        th[names.index(k)] = v
    return th


def _seat_contact(spec, skin, chair, rig, rough, rng, area, seat_height, seat_front):
    """A seat contact designated from the rough pose: rest-skin faces of the
    spec's side whose posed centroids lie within SEAT_BAND of the seat top
    (facing down, behind its front edge ``seat_front``),
    area-uniform points on them packed as an AE patch on the rest skin; the
    seat points straight under their posed positions packed as the paired AE
    patch on the chair (point i pairs with point i)."""
    from contact_edit_ext.contact_edit import AEPatch
    from contact_edit_ext.contact_edit.pairing import ContactPair
    n = skin.n_faces
    P, N = rig.points(rough, np.arange(n), np.full((n, 3), 1 / 3))
    sel = np.flatnonzero((np.abs(P[:, 2] - seat_height) < SEAT_BAND) & (N[:, 2] < -0.5)
                         & (P[:, 0] * spec.side > 0.01) & (P[:, 1] > seat_front))
    if len(sel) < 10:
        raise RuntimeError(f"{spec.name}: the rough pose puts no skin on the seat")
    faces = rng.choice(sel, spec.points, p=area[sel] / area[sel].sum())
    bary = rng.dirichlet([1, 1, 1], spec.points)
    Q, _ = rig.points(rough, faces, bary)
    Q[:, 2] = seat_height + 0.01                   # straight down onto the seat top
    of, ob = chair.closest_points(Q)
    hand = AEPatch.from_points(skin, faces, bary, name=spec.name)
    obj = AEPatch.from_points(chair, of, ob, name=spec.name)
    idx = np.arange(spec.points)
    return ContactPair(spec.name, hand, obj, (idx, idx))


def author_contacts(skin, meshes, bones, rig, seed=0, chair=None):
    """The contact set of :data:`CONTACTS`.  Feet and hands: area-uniform
    random points on each rest-skin region packed as an AE patch,
    transferred (mirrored) onto its target at the two clicks.  Pelvis: the
    skin the rough seated pose puts on the seat (:func:`_seat_contact`;
    ``rig`` = the body's solver rig).  ``skin``: rest SurfaceMesh (world);
    ``meshes``: {'chair': SurfaceMesh, 'floor': SurfaceMesh}; ``bones``:
    assets.body.rest_bones; ``chair``: the ChairSpec the chair was built
    from.  Returns [Contact]."""
    from contact_edit_ext.contact_edit import AEPatch
    from contact_edit_ext.contact_edit.pairing import ContactPair
    from contact_edit_ext.operators.grasp.solve import measuring
    from assets.body import ChairSpec
    chair = chair or ChairSpec()
    rng = np.random.default_rng(seed)
    area = 0.5 * np.linalg.norm(np.cross(skin.V[skin.F[:, 1]] - skin.V[skin.F[:, 0]],
                                         skin.V[skin.F[:, 2]] - skin.V[skin.F[:, 0]]), axis=1)
    out = []
    rough = rough_theta(rig)
    for spec in CONTACTS:
        if spec.kind == "seat":
            with measuring(rig):
                pair = _seat_contact(spec, skin, meshes[spec.target], rig, rough, rng, area, chair.seat_height,
                                     chair.front)
            out.append(Contact(spec, pair, meshes[spec.target]))
            continue
        sel = _skin_faces(skin, spec, bones)
        faces = rng.choice(sel, spec.points, p=area[sel] / area[sel].sum())
        bary = rng.dirichlet([1, 1, 1], spec.points)
        patch = AEPatch.from_points(skin, faces, bary, axis=_axis(skin, spec, bones), name=spec.name)
        target = meshes[spec.target]
        clicks = [target.closest_points([_mirror(p, spec.side)]) for p in (spec.start, spec.toward)]
        moved = patch.transfer(target, *[(f[0], b[0]) for f, b in clicks], mirror=True)
        out.append(Contact(spec, ContactPair.from_transfer(patch, moved), target))
    return out


def store_contacts(scene, contacts):
    """Store the contacts as paired patches on the body and the chair / floor."""
    from contact_edit_ext.operators.store import patches
    objects = {"chair": scene.chair, "floor": scene.floor}
    for key, ob in objects.items():
        patches.store_pairs(scene.body, ob, [c.pair for c in contacts if c.spec.target == key])


# ---------------------------------------------------------------- the staged solve
def stage_locked(rig, stage):
    """Bool mask (n_dofs,) of the DOFs a stage keeps locked.  A stage that
    names no bones, or names a bone the rig does not solve, is refused."""
    from contact_edit_ext.contact_edit.errors import ContactEditError
    names = [b.strip() for b in stage.bones if b and b.strip()]
    if not names:
        raise ContactEditError(f"Stage {stage.name!r} names no bones to solve: list the control bones "
                               "it unlocks (e.g. torso, thigh_fk.L)")
    free = np.zeros(rig.n_dofs, bool)
    for n in names:
        base, kind = (n[:-4], n[-3:]) if n.endswith((".loc", ".rot")) else (n, None)
        hit = [k for k, d in enumerate(rig.dofs) if rig.names[d.bone] == base and kind in (None, d.kind)]
        if not hit:
            raise ContactEditError(f"Stage {stage.name!r}: the rig solves no {kind or 'DOF'} of bone {base!r} "
                                   f"(its controls: {', '.join(rig.names)})")
        free[hit] = True
    return ~free


def _gather(contacts, regions):
    from contact_edit_ext.contact_edit.pairing import gather
    parts = [gather([c.pair], c.mesh) for c in contacts if c.spec.region in regions]
    if not parts:
        from contact_edit_ext.contact_edit.errors import ContactEditError
        raise ContactEditError(f"No contacts in the regions {', '.join(regions)}")
    return tuple(np.concatenate(a) for a in zip(*parts))


def region_points(contacts):
    """{region: (skin faces, skin bary, object xyz)} of every contact pair."""
    return {r: _gather(contacts, (r,))[:3] for r in REGIONS}


def region_errors(rig, theta, contacts, points=None):
    """{region: {mean, max}} contact distance (m) of the posed skin points to
    their paired object points, over every contact of the region
    (``points``: :func:`region_points`, computed here unless given)."""
    out = {}
    for region, (hf, hb, q) in (points or region_points(contacts)).items():
        P, _ = rig.points(theta, hf, hb)
        d = np.linalg.norm(P - q, axis=1)
        out[region] = {"mean": float(d.mean()), "max": float(d.max())}
    return out


def solve_stages(rig, contacts, stages, theta0, max_iter=30, penetration_of=None, callback=None):
    """Solve ``stages`` in order from ``theta0`` (LM on Eq. 5.1, default
    weights; each stage's prior and start = the previous stage's solution;
    the DOFs a stage does not name stay locked; ``max_iter``: LM iterations,
    one number or one per stage).  ``penetration_of``:
    {name: SurfaceMesh} measured after each stage; ``callback(i, StageResult)``
    after each.  Runs inside the rig's measuring session.  Returns
    [StageResult]."""
    from contact_edit_ext.operators.grasp.solve import measuring
    from contact_edit_ext.solvers import grasp, quality
    masks = [stage_locked(rig, s) for s in stages]            # every stage checked before solving
    iters = list(max_iter) if np.ndim(max_iter) else [int(max_iter)] * len(stages)
    out, theta = [], np.asarray(theta0, float).copy()
    with measuring(rig):
        for i, (stage, locked) in enumerate(zip(stages, masks)):
            t0 = time.perf_counter()
            hf, hb, q, m, w = _gather(contacts, stage.regions)
            res = grasp.solve(rig, hf, hb, q, m, theta0=theta, prior=theta, locked=locked, method="LM",
                              max_iter=iters[i], weights={"distance": w, "normal": w,
                                                          "prior": grasp.default_prior_weights(rig)})
            pen = {}
            if penetration_of:
                V, _ = rig.pose(res.theta)
                pen = {k: quality.penetration(V, rig.faces, mesh, samples=4000)
                       for k, mesh in penetration_of.items()}
            sr = StageResult(stage, res.theta.copy(), theta, res, region_errors(rig, res.theta, contacts), pen,
                             time.perf_counter() - t0)
            theta = sr.theta.copy()
            out.append(sr)
            if callback:
                callback(i, sr)
    return out


def plant_feet(rig, contacts, thetas, max_iter=8):
    """The thesis' in-between solve (5.4.4): at each interpolated pose of
    ``thetas`` (frames x DOFs) solve only the legs for the foot contacts,
    the root and the arms following the interpolation (the prior is the
    interpolated pose; each frame starts from the previous frame's legs).
    Returns the solved thetas (frames x DOFs)."""
    from assets.body import LEGS
    from contact_edit_ext.operators.grasp.solve import measuring
    from contact_edit_ext.solvers import grasp
    locked = stage_locked(rig, Stage("plant feet", LEGS, ("feet",)))
    hf, hb, q, m, w = _gather(contacts, ("feet",))
    out, legs = [], None
    with measuring(rig):
        for th in np.asarray(thetas, float):
            start = th.copy()
            if legs is not None:
                start[~locked] = legs
            res = grasp.solve(rig, hf, hb, q, m, theta0=start, prior=th, locked=locked, method="LM",
                              max_iter=max_iter, weights={"distance": w, "normal": w,
                                                          "prior": grasp.default_prior_weights(rig)})
            legs = res.theta[~locked]
            out.append(res.theta)
    return np.array(out)


def body_rig(scene):
    """The solver's rig of the body: the FK controls of the torso, legs and
    arms (the torso carries the root location)."""
    from assets.body import ARMS, LEGS, ROOT as BODY_ROOT
    from contact_edit_ext.operators import bridge
    return bridge.control_rig_from_blender(scene.rig, scene.body, controls=list(BODY_ROOT + LEGS + ARMS),
                                           root=BODY_ROOT[0])


# ---------------------------------------------------------------- pictures
def render_tiles(bpy, scene, rig, poses, tmp, size=(300, 420)):
    """Workbench pictures (rows x cols x RGBA float arrays) of the body at
    each pose: a theta, or a keyed frame number (the action poses the
    controls; once keys exist, set_pose is overridden at render time)."""
    import mathutils
    from contact_edit_ext.operators import bridge
    sc = bpy.context.scene
    cam = bpy.data.objects.new("CE_StripCamera", bpy.data.cameras.new("CE_StripCamera"))
    sc.collection.objects.link(cam)
    target = mathutils.Vector((0.0, 0.2, 0.88))
    cam.location = target + mathutils.Vector((-2.9, -2.7, 0.6))
    cam.rotation_euler = (target - cam.location).to_track_quat("-Z", "Y").to_euler()
    cam.data.lens = 52
    sc.camera = cam
    sc.render.engine = "BLENDER_WORKBENCH"
    sc.display.shading.light = "STUDIO"
    sc.display.shading.color_type = "MATERIAL"
    sc.render.resolution_x, sc.render.resolution_y = size
    for ob in bpy.data.objects:
        if ob.name.startswith("WGT"):
            ob.hide_render = True
    tiles = []
    tmp = pathlib.Path(tmp)
    for pose in poses:
        if isinstance(pose, (int, np.integer)):
            sc.frame_set(int(pose))
        else:
            bridge.set_pose(scene.rig, rig, pose)
        bpy.context.view_layer.update()
        sc.render.filepath = str(tmp)
        bpy.ops.render.render(write_still=True)
        img = bpy.data.images.load(str(tmp))
        px = np.empty(size[0] * size[1] * 4, np.float32)
        img.pixels.foreach_get(px)
        tiles.append(px.reshape(size[1], size[0], 4))
        bpy.data.images.remove(img)
    tmp.unlink()
    bpy.data.objects.remove(cam)
    return tiles


def save_png(bpy, rows, path):
    """Rows of equally sized tiles (Blender's bottom-up pixel order) into one PNG."""
    grid = np.concatenate([np.concatenate(r, axis=1) for r in reversed(rows)], axis=0)
    out = bpy.data.images.new("CE_Strip", grid.shape[1], grid.shape[0], alpha=True)
    out.pixels.foreach_set(grid.ravel())
    out.filepath_raw = str(path)
    out.file_format = "PNG"
    out.save()
    bpy.data.images.remove(out)


def per_frame_metrics(rig, played, contacts, meshes):
    """Per played frame: the contact distance per region (mean, m) and the
    deepest skin vertex inside the chair and the floor (m)."""
    from contact_edit_ext.solvers import quality
    out = {f"{r}_mean_m": [] for r in REGIONS}
    out.update({f"{k}_depth_m": [] for k in meshes})
    points = region_points(contacts)
    with rig.model.session():
        for th in played:
            for r, d in region_errors(rig, th, contacts, points).items():
                out[f"{r}_mean_m"].append(round(d["mean"], 5))
            V, _ = rig.pose(th)
            for k, mesh in meshes.items():
                out[f"{k}_depth_m"].append(round(quality.penetration(V, rig.faces, mesh, samples=500)["max_depth"], 5))
    return out


def played_back(bpy, scene, rig):
    """Theta at every frame of the scene's range, as Blender plays the keys
    back (frames x DOFs)."""
    from contact_edit_ext.operators import bridge
    sc = bpy.context.scene
    out = []
    for f in range(sc.frame_start, sc.frame_end + 1):
        sc.frame_set(f)
        out.append(bridge.get_pose(scene.rig, rig))
    return np.array(out)


# ---------------------------------------------------------------- main
def _brief(sr):
    r = sr.result
    return {"stage": sr.stage.name, "bones": list(sr.stage.bones), "regions": list(sr.stage.regions),
            "contact_distance_m": sr.regions, "penetration": sr.penetration,
            "iterations": r.iterations, "status": r.status, "time_s": round(sr.time, 3),
            "objective": {k: float(f"{v:.6g}") for k, v in r.objective.items()}}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=str(ROOT / "out" / "sit"))
    ap.add_argument("--strip", default=str(ROOT / "docs" / "images" / "sit_strip.png"))
    ap.add_argument("--no-render", action="store_true")
    ap.add_argument("--max-iter", type=int, default=40, help="LM iterations per stage")
    ap.add_argument("--key-root", action="store_true", help="key the root stage's pose too (frame 13)")
    ap.add_argument("--plant-feet", type=int, default=3, metavar="STEP",
                    help="solve the legs for the foot contacts at every STEP-th in-between frame from "
                         "standing to the legs key (0: plain joint interpolation)")
    args = ap.parse_args(argv)
    out = pathlib.Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    for p in (ROOT, ROOT / "scripts"):
        if str(p) not in sys.path:
            sys.path.insert(0, str(p))
    from extpath import load_extension
    load_extension()
    import bpy
    from contact_edit_ext import register
    from contact_edit_ext.operators import bridge
    from assets import body as body_asset
    register()
    t = {}
    t0 = time.perf_counter()
    bpy.ops.wm.read_homefile(use_empty=True)
    scene = body_asset.build(bpy)
    t["build_s"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    skin = bridge.surface_mesh(scene.body)
    meshes = {"chair": bridge.surface_mesh(scene.chair), "floor": bridge.surface_mesh(scene.floor)}
    bones = body_asset.rest_bones(scene.rig, body_asset.body_bones())
    rig = body_rig(scene)
    t["rig_s"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    contacts = author_contacts(skin, meshes, bones, rig)
    store_contacts(scene, contacts)
    t["contacts_s"] = time.perf_counter() - t0
    standing = rig.rest_theta.copy()
    stages = solve_stages(rig, contacts, default_stages(), standing, max_iter=args.max_iter, penetration_of=meshes,
                          callback=lambda i, sr: print(f"stage {sr.stage.name}: {sr.time:.1f} s, "
                                                       f"{json.dumps(sr.regions)}", flush=True))
    t["solve_s"] = sum(s.time for s in stages)
    poses = {"standing": standing, **{s.stage.name: s.theta for s in stages}}
    strip = pathlib.Path(args.strip).resolve()
    if not args.no_render:                  # the stages, before any key overrides set_pose
        t0 = time.perf_counter()
        stage_tiles = render_tiles(bpy, scene, rig, list(poses.values()), strip.with_suffix(".tile.png"))
        t["render_s"] = time.perf_counter() - t0
    keys = {k: f for k, f in KEYS.items() if args.key_root or k != "root"}
    for name, frame in keys.items():
        bridge.set_pose(scene.rig, rig, poses[name])
        bridge.key_pose(scene.rig, rig, frame)
    sc = bpy.context.scene
    sc.frame_start, sc.frame_end = min(keys.values()), max(keys.values())
    drift = None
    if args.plant_feet:
        t0 = time.perf_counter()
        played = played_back(bpy, scene, rig)
        drift = per_frame_metrics(rig, played, contacts, {})["feet_mean_m"]
        inner = np.array([f for f in range(keys["standing"] + args.plant_feet, keys["legs"], args.plant_feet)
                          if f not in keys.values()], np.int64)
        planted = plant_feet(rig, contacts, played[inner - sc.frame_start])
        for f, th in zip(inner, planted):
            bridge.set_pose(scene.rig, rig, th)
            bridge.key_pose(scene.rig, rig, int(f))
        t["plant_feet_s"] = time.perf_counter() - t0
        keys.update({f"planted {int(f)}": int(f) for f in inner})
        poses.update({f"planted {int(f)}": th for f, th in zip(inner, planted)})
    t0 = time.perf_counter()
    played = played_back(bpy, scene, rig)
    frames = per_frame_metrics(rig, played, contacts, meshes)
    t["playback_s"] = time.perf_counter() - t0
    if not args.no_render:                  # second row: the animation's in-betweens as played
        t0 = time.perf_counter()
        save_png(bpy, [stage_tiles, render_tiles(bpy, scene, rig, list(STRIP_FRAMES),
                                                 strip.with_suffix(".tile.png"))], strip)
        t["render_s"] += time.perf_counter() - t0
    sc.frame_set(sc.frame_end)
    blend = (out / "sit.blend").resolve()
    bpy.ops.wm.save_as_mainfile(filepath=str(blend))
    thetas = [poses[k] for k in sorted(keys, key=keys.get)]
    jumps = np.abs(np.diff(np.array(thetas), axis=0)).max(axis=1)
    per_frame = np.abs(np.diff(played, axis=0)).max(axis=1)
    keyed = float(max(np.abs(played[f - sc.frame_start] - poses[k]).max() for k, f in keys.items()))
    report = {
        "scene": scene.report,
        "contacts": {c.spec.name: {"region": c.spec.region, "points": int(len(c.pair.pairing[0])),
                                   "target": c.spec.target} for c in contacts},
        "rig": {"controls": rig.names, "dofs": rig.n_dofs, "deform_units": len(rig.model.units),
                "ms_per_update": round(1000 * rig.model.cost(), 2), "updates": rig.model.updates},
        "standing": region_errors(rig, standing, contacts),
        "stages": [_brief(s) for s in stages],
        "seated": stages[-1].regions,
        "keys": keys,
        "largest_joint_jump_between_keys_rad": [float(j) for j in jumps],
        "largest_joint_jump_per_frame_rad": float(per_frame.max()),
        "keys_played_back_max_error": keyed,
        "per_frame": frames,
        "feet_mean_m_before_planting": drift,
        "timings_s": {k: round(v, 3) for k, v in t.items()},
        "outputs": [str(blend)] + ([] if args.no_render else [str(strip)]),
    }
    # reload: the keys and the paired patches are in the file
    bpy.ops.wm.open_mainfile(filepath=str(blend))
    arm, skin_obj = bpy.data.objects[body_asset.RIG], bpy.data.objects[body_asset.BODY]
    bpy.context.scene.frame_set(KEYS["arms"])
    report["reload"] = {"pose_max_error": float(np.abs(bridge.get_pose(arm, rig) - thetas[-1]).max()),
                        "paired_patches": sum(it.paired_object is not None for it in skin_obj.contact_edit.patches)}
    (out / "sit.json").write_text(json.dumps(report, indent=1))
    print(json.dumps({"seated": report["seated"], "timings_s": report["timings_s"]}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
