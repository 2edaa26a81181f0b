# SPDX-License-Identifier: GPL-3.0-or-later
"""The hand-design study (thesis 8.1, Fig. 8.2) in one command (bpy module, headless).

    .venv/bin/python scripts/design_study.py --out out/design

1. builds the scene: the reference (default) hand, the candidate variants
   (``assets/design_hands.py``) in the collection 'Design Candidates', the
   task objects (bowl, box, lemon, wine glass; ``assets/design_objects.py``)
   with their contact maps stored as paired patches;
2. runs ``bpy.ops.contact_edit.design_study`` (transfer through the atlas,
   staged SLSQP solve, scores, MuJoCo hold test per candidate x object);
3. writes ``design_study.json`` (the operator's report), ``design_table.md``
   and ``design_study.blend`` into ``--out``, renders every solved grasp with
   Workbench and assembles the image grid (``--grid``, default
   ``docs/images/hand_design_grid.png``); prints the table and the runtime.
"""
import argparse
import json
import pathlib
import sys
import time

import numpy as np

ROOT = pathlib.Path(__file__).resolve().parents[1]
LABELS = {"CE_HandRig": "default"}
VIEW_UP = 0.45                       # camera elevation: this much world +Z in its direction
CELL = (320, 260)                    # pixels per grid image


def label(name):
    return LABELS.get(name, name)


def view_direction(hand_V, obj_V):
    """Where the camera looks from: across the palm-to-object direction
    (so the palm and the fingertips on the far side both show), on the -Y
    side of the scene, raised by VIEW_UP."""
    d = obj_V.mean(axis=0) - hand_V.mean(axis=0)
    side = np.cross(d, (0.0, 0.0, 1.0))
    if np.linalg.norm(side) < 1e-9:
        side = np.array([0.0, -1.0, 0.0])
    side /= np.linalg.norm(side)
    if side[1] > 0:
        side = -side
    v = side + VIEW_UP * np.array([0.0, 0.0, 1.0])
    return v / np.linalg.norm(v)


def frame_camera(bpy, cam, P, direction, fill=0.8):
    """Point ``cam`` at the points P (n,3) from ``direction``, far enough
    that their bounding sphere fills ``fill`` of the view."""
    import mathutils
    c = 0.5 * (P.min(axis=0) + P.max(axis=0))
    r = float(np.linalg.norm(P - c, axis=1).max())
    fov = cam.data.angle
    dist = r / np.sin(0.5 * fov) / fill
    d = np.asarray(direction, float)
    d /= np.linalg.norm(d)
    cam.location = tuple(c + dist * d)
    cam.rotation_euler = (mathutils.Vector(tuple(c)) - cam.location).to_track_quat("-Z", "Y").to_euler()
    cam.data.clip_start, cam.data.clip_end = 0.01 * dist, 10.0 * dist


def render_cells(bpy, rep, out_dir, size=CELL):
    """One Workbench image per cell: {(candidate, task): path}."""
    from contact_edit_ext.operators import bridge
    from contact_edit_ext.operators.design.reading import skin_of
    sc = bpy.context.scene
    sc.render.engine = "BLENDER_WORKBENCH"
    sc.display.shading.light = "STUDIO"
    sc.display.shading.color_type = "MATERIAL"
    sc.display.shading.show_shadows = False
    sc.render.resolution_x, sc.render.resolution_y = size
    sc.render.film_transparent = False
    world = bpy.data.worlds.new("DesignWorld")
    world.color = (0.92, 0.92, 0.94)
    sc.world = world
    cam = bpy.data.objects.new("DesignCamera", bpy.data.cameras.new("DesignCamera"))
    sc.collection.objects.link(cam)
    sc.camera = cam
    arms = {c: bpy.data.objects[c] for c in rep["candidates"]}
    skins = {c: skin_of(a) for c, a in arms.items()}
    rigs = {c: bridge.rig_from_blender(arms[c], skins[c]) for c in arms}
    tasks = {t: bpy.data.objects[t] for t in rep["tasks"]}
    shown = set(skins.values()) | set(tasks.values())
    for ob in bpy.data.objects:
        if ob.type == "MESH" and ob not in shown:
            ob.hide_render = True
    paths = {}
    for cell in rep["cells"]:
        c, t = cell["candidate"], cell["task"]
        for ob in shown:
            ob.hide_render = ob not in (skins[c], tasks[t])
        theta = np.array(cell["theta"])
        bridge.set_pose(arms[c], rigs[c], theta)
        bpy.context.view_layer.update()
        V, _ = rigs[c].pose(theta)
        Vo, _ = bridge.world_arrays(tasks[t])
        frame_camera(bpy, cam, np.vstack([V, Vo]), view_direction(V, Vo))
        p = (out_dir / f"cell_{label(c)}_{t}.png").resolve()
        sc.render.filepath = str(p)
        bpy.ops.render.render(write_still=True)
        paths[(c, t)] = p
        bridge.set_pose(arms[c], rigs[c], rigs[c].rest_theta)
    bpy.context.view_layer.update()
    return paths


def caption(cell):
    if cell["held"] is None:
        hold = ""
    else:
        hold = "held" if cell["held"] else f"failed {cell['phases_held']}/{cell['phases']}"
    return (f"{1000 * cell['pair_mean_m']:.1f} mm  cover {100 * cell['coverage']:.0f}%  "
            f"FC {cell['ferrari_canny']:.2f}  {hold}")


def grid(rep, paths, path, size=CELL):
    """The candidates x tasks image grid with row / column labels and a
    caption under each image (pair distance, coverage, Ferrari-Canny, hold)."""
    from PIL import Image, ImageDraw
    left, top, cap = 110, 26, 18
    W, H = size
    nc, nt = len(rep["candidates"]), len(rep["tasks"])
    img = Image.new("RGB", (left + nt * W, top + nc * (H + cap)), "white")
    draw = ImageDraw.Draw(img)
    for j, t in enumerate(rep["tasks"]):
        draw.text((left + j * W + W // 2 - 30, 6), t.replace("CE_", ""), fill="black")
    cells = {(c["candidate"], c["task"]): c for c in rep["cells"]}
    for i, c in enumerate(rep["candidates"]):
        y = top + i * (H + cap)
        draw.text((6, y + H // 2), label(c), fill="black")
        for j, t in enumerate(rep["tasks"]):
            img.paste(Image.open(paths[(c, t)]).convert("RGB"), (left + j * W, y))
            cell = cells[(c, t)]
            color = "black" if cell["held"] in (None, True) else (170, 30, 30)
            draw.text((left + j * W + 6, y + H + 3), caption(cell), fill=color)
    path.parent.mkdir(parents=True, exist_ok=True)
    img.save(path)
    return img.size


def table(rep):
    """The markdown table of the report (candidate labels)."""
    from contact_edit_ext.solvers.design import CellResult, DesignStudy
    cells = []
    for c in rep["cells"]:
        c = dict(c)
        c["candidate"] = label(c["candidate"])
        cells.append(CellResult(**c))
    return DesignStudy([label(c) for c in rep["candidates"]], rep["tasks"], cells, rep["seconds"],
                       rep["settings"]).markdown()


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="out/design")
    ap.add_argument("--grid", default=str(ROOT / "docs" / "images" / "hand_design_grid.png"))
    ap.add_argument("--candidates", nargs="*", default=None, help="candidate names (default: all)")
    ap.add_argument("--objects", nargs="*", default=None, help="task objects (default: all)")
    ap.add_argument("--no-hold", action="store_true", help="skip the MuJoCo hold test")
    ap.add_argument("--no-render", action="store_true")
    args = ap.parse_args(argv)
    t_start = time.perf_counter()
    out = pathlib.Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    sys.path.insert(0, str(ROOT))
    sys.path.insert(0, str(ROOT / "scripts"))
    from extpath import load_extension
    load_extension()
    import bpy
    from contact_edit_ext import register
    from assets import design_objects
    bpy.ops.wm.read_factory_settings(use_empty=True)
    register()
    t = {}
    t0 = time.perf_counter()
    errors = []
    pairs = design_objects.build_study(bpy, args.candidates, args.objects, errors=errors)
    t["build_s"] = time.perf_counter() - t0
    report = (out / "design_study.json").resolve()
    t0 = time.perf_counter()
    bpy.ops.contact_edit.design_study(reference_rig="CE_HandRig", reference_hand="CE_Hand",
                                      candidates=design_objects.CANDIDATE_COLLECTION,
                                      hold_test=not args.no_hold, report_path=str(report))
    t["study_s"] = time.perf_counter() - t0
    rep = json.loads(report.read_text())
    md = table(rep)
    (out / "design_table.md").write_text(md + "\n")
    bpy.ops.wm.save_as_mainfile(filepath=str((out / "design_study.blend").resolve()))
    if not args.no_render:
        t0 = time.perf_counter()
        paths = render_cells(bpy, rep, out)
        grid(rep, paths, pathlib.Path(args.grid))
        t["render_s"] = time.perf_counter() - t0
    t["total_s"] = time.perf_counter() - t_start
    print(md)
    print(json.dumps({"pairs": pairs, "transfer_warnings": errors, "timings_s": {k: round(v, 1) for k, v in t.items()},
                      "study": {k: round(v, 2) for k, v in rep["timings"].items()}}, indent=1))
    print(f"design study: {len(rep['candidates'])} candidates x {len(rep['tasks'])} objects in {t['total_s']:.0f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
