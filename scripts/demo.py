# SPDX-License-Identifier: GPL-3.0-or-later
"""The main job on the embedded default assets (bpy module, headless).

Builds the default finger and ball, paints a fingertip patch, packs it as an
AE patch, transfers it onto the ball (mirrored, two "clicks"), saves
``out/demo.blend`` (objects + patch JSON on each object), renders a small
Cycles CPU image ``out/demo.png`` and prints a JSON summary.
"""
import argparse
import json
import pathlib
import sys
import time

import numpy as np

ROOT = pathlib.Path(__file__).resolve().parents[1]


def load_core():
    from extpath import load_extension      # scripts/ is on sys.path when run as a script
    load_extension()
    from contact_edit_ext import contact_edit
    return contact_edit


def fingertip_points(mesh, n=600, seed=0):
    """Random surface points on the finger pad near the tip (the painted patch)."""
    rng = np.random.default_rng(seed)
    center = np.array([0.0, 0.027, -0.0075])
    C = mesh.positions(np.arange(mesh.n_faces), np.full((mesh.n_faces, 3), 1 / 3))
    near = np.flatnonzero((np.linalg.norm(C - center, axis=1) < 0.0075) & (mesh.face_normals[:, 2] < -0.3))
    f = rng.choice(near, n)
    b = rng.dirichlet([1, 1, 1], n)
    return f, b


def dots(P, N, radius):
    """One mesh of small octahedra at points P (for rendering patch points)."""
    base = np.array([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1.0]]) * radius
    tri = np.array([[0, 2, 4], [2, 1, 4], [1, 3, 4], [3, 0, 4], [2, 0, 5], [1, 2, 5], [3, 1, 5], [0, 3, 5]])
    V = (P[:, None, :] + 0.5 * radius * N[:, None, :] + base[None]).reshape(-1, 3)
    F = (tri[None] + 6 * np.arange(len(P))[:, None, None]).reshape(-1, 3)
    return V, F


def add_mesh(bpy, name, V, F, color, collection):
    me = bpy.data.meshes.new(name)
    me.from_pydata(V.tolist(), [], F.tolist())
    me.update()
    for poly in me.polygons:
        poly.use_smooth = True
    ob = bpy.data.objects.new(name, me)
    collection.objects.link(ob)
    mat = bpy.data.materials.new(name + "_mat")
    mat.use_nodes = True
    bsdf = mat.node_tree.nodes.get("Principled BSDF")
    bsdf.inputs["Base Color"].default_value = (*color, 1.0)
    bsdf.inputs["Roughness"].default_value = 0.5
    me.materials.append(mat)
    return ob


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="out")
    ap.add_argument("--no-render", action="store_true")
    ap.add_argument("--samples", type=int, default=16)
    args = ap.parse_args(argv)
    out = pathlib.Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    core = load_core()
    sys.path.insert(0, str(ROOT))
    from assets.shapes import ball, finger

    report = {"errors": []}
    t = {}
    t0 = time.perf_counter()
    hand = core.SurfaceMesh(*finger())
    obj = core.SurfaceMesh(*ball())
    t["meshes_s"] = time.perf_counter() - t0
    f, b = fingertip_points(hand)
    t0 = time.perf_counter()
    patch = core.AEPatch.from_points(hand, f, b, name="Index tip")
    t["pack_s"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    rf, rb = patch.reconstruct()
    t["reconstruct_s"] = time.perf_counter() - t0
    h = hand.mean_edge_length
    err = np.linalg.norm(hand.positions(rf, rb) - hand.positions(f, b), axis=1) / h

    # transfer: first click at the top of the ball, second click along +Y
    top = obj.closest_points([[0.0, 0.0, 0.035]])
    ahead = obj.closest_points([[0.0, 0.01, 0.0335]])
    t0 = time.perf_counter()
    moved = patch.transfer(obj, (top[0][0], top[1][0]), (ahead[0][0], ahead[1][0]), mirror=True)
    of, ob_ = moved.reconstruct()
    t["transfer_s"] = time.perf_counter() - t0
    if moved.hit_boundary.any():
        report["errors"].append(f"{int(moved.hit_boundary.sum())} transferred points hit a boundary")

    # place the finger so its patch rests on the transferred patch
    Ph = hand.positions(f, b)
    Po = obj.positions(of, ob_)
    shift = Po.mean(axis=0) - Ph.mean(axis=0)
    pair_gap = np.linalg.norm(Ph[moved.pairing[0]] + shift - Po[moved.pairing[1]], axis=1)

    import bpy
    bpy.ops.wm.read_factory_settings(use_empty=True)
    scene = bpy.context.scene
    col = scene.collection
    fo = add_mesh(bpy, "CE_Finger", hand.V + shift, hand.F, (0.85, 0.62, 0.5), col)
    bo = add_mesh(bpy, "CE_Ball", obj.V, obj.F, (0.3, 0.45, 0.7), col)
    fo["contact_edit_patches"] = json.dumps([patch.to_dict()])
    bo["contact_edit_patches"] = json.dumps([moved.to_dict()])
    add_mesh(bpy, "CE_Patch_Finger", *dots(Ph + shift, hand.normals(f, b), 0.0006),
             (1.0, 0.15, 0.1), col)
    add_mesh(bpy, "CE_Patch_Ball", *dots(Po, obj.normals(of, ob_), 0.0006), (0.1, 1.0, 0.3), col)
    cam_data = bpy.data.cameras.new("Camera")
    cam = bpy.data.objects.new("Camera", cam_data)
    col.objects.link(cam)
    cam.location = (0.075, -0.06, 0.07)
    target = np.array([0.0, 0.0, 0.03])
    d = target - np.array(cam.location)
    import mathutils
    cam.rotation_euler = mathutils.Vector(d.tolist()).to_track_quat("-Z", "Y").to_euler()
    cam_data.lens = 50
    cam_data.clip_start = 0.001          # the scene is a few centimetres across
    scene.camera = cam
    light = bpy.data.objects.new("Sun", bpy.data.lights.new("Sun", "SUN"))
    light.data.energy = 4.0
    light.rotation_euler = (0.6, 0.3, 0.8)
    col.objects.link(light)
    world = bpy.data.worlds.new("World")
    world.use_nodes = True
    world.node_tree.nodes["Background"].inputs["Color"].default_value = (0.8, 0.8, 0.82, 1)
    world.node_tree.nodes["Background"].inputs["Strength"].default_value = 0.6
    scene.world = world
    blend = (out / "demo.blend").resolve()
    bpy.ops.wm.save_as_mainfile(filepath=str(blend))
    if not args.no_render:
        scene.render.engine = "CYCLES"
        scene.cycles.device = "CPU"
        scene.cycles.samples = args.samples
        scene.render.resolution_x, scene.render.resolution_y = 480, 360
        scene.render.filepath = str((out / "demo.png").resolve())
        t0 = time.perf_counter()
        bpy.ops.render.render(write_still=True)
        t["render_s"] = time.perf_counter() - t0
    # reload the .blend and check the stored patch survives
    bpy.ops.wm.open_mainfile(filepath=str(blend))
    stored = json.loads(bpy.data.objects["CE_Ball"]["contact_edit_patches"])[0]
    again = core.AEPatch.from_dict(stored, obj)
    rf2, rb2 = again.reconstruct()
    reload_err = float(np.linalg.norm(obj.positions(rf2, rb2) - Po, axis=1).max())

    report.update({
        "hand_faces": hand.n_faces, "object_faces": obj.n_faces,
        "patch_points": patch.count, "axis_points": patch.axis.count,
        "paired_points": int(len(moved.pairing[0])),
        "roundtrip_error_h": {"median": float(np.median(err)), "max": float(err.max())},
        "pair_gap_m": {"mean": float(pair_gap.mean()), "max": float(pair_gap.max())},
        "reload_max_error_m": reload_err,
        "timings_s": {k: round(v, 4) for k, v in t.items()},
        "outputs": [str(blend)] + ([] if args.no_render else [str((out / "demo.png").resolve())]),
    })
    print(json.dumps(report, indent=2))
    return 0 if not report["errors"] else 1


if __name__ == "__main__":
    sys.exit(main())
