# SPDX-License-Identifier: GPL-3.0-or-later
"""Example inputs for the batch driver: the default scene with the default
contact set transferred onto each default object, one .blend per object,
and a manifest that solves and reports them (used by the tests and by
bench/batch.py).

``python -m batch.scenes OUT_DIR [--density D]`` writes ``OUT_DIR/<object>.blend``
(e.g. ``mug.blend``: the pairs between CE_Hand and CE_Mug stored on both)
and prints their paths as JSON.  It imports the bpy module: run it in its
own process (the batch driver's own process never imports bpy)."""
import argparse
import json
import pathlib
import sys

from . import ROOT, extension

OBJECTS = ("CE_Mug", "CE_Box", "CE_Sphere", "CE_Cylinder", "CE_Rock", "CE_Scissors")
SCENE = ROOT / "assets" / "default_scene.blend"


def stem(obj_name):
    return obj_name.removeprefix("CE_").lower()


def build(out_dir, objects=OBJECTS, density=1.0):
    """Write one paired .blend per object; returns {object: path}."""
    ext = extension()
    import bpy
    ext.register()
    sys.path.insert(0, str(ROOT))
    from assets.contacts import default_mug_pairs, default_object_pairs
    from contact_edit_ext.operators import bridge
    from contact_edit_ext.operators.store import patches
    out = pathlib.Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    written = {}
    for name in objects:
        bpy.ops.wm.open_mainfile(filepath=str(SCENE), load_ui=False)
        hand_obj, obj = bpy.data.objects["CE_Hand"], bpy.data.objects[name]
        hand, mesh = bridge.surface_mesh(hand_obj), bridge.surface_mesh(obj)
        if name == "CE_Mug":
            pairs = default_mug_pairs(hand, mesh, obj.location, density=density)
        else:
            pairs = default_object_pairs(hand, mesh, name, obj.location, density=density)
        patches.store_pairs(hand_obj, obj, pairs)
        path = out / f"{stem(name)}.blend"
        bpy.ops.wm.save_as_mainfile(filepath=str(path.resolve()))
        written[name] = str(path.resolve())
    return written


def manifest(paths, methods=("LM", "LD_SLSQP"), reports=((),), max_iter=None, failing=True):
    """A manifest dict over the paired files ``paths`` ({object: path}):
    per file a ``solve`` per method (``max_iter``: its --max-iter) and a
    ``report`` per argument list in ``reports``; a ``report`` of the
    unpaired default scene; with ``failing`` one more job naming a hand
    that is not in the file (the CLI answers exit code 2)."""
    jobs = []
    extra = ["--max-iter", str(max_iter)] if max_iter else []
    for name, path in paths.items():
        s = stem(name)
        for m in methods:
            jobs.append({"id": f"{s}:solve:{m}", "file": path, "command": "solve",
                         "args": ["--armature", "CE_HandRig", "--hand", "CE_Hand", "--method", m] + extra})
        for r in reports:
            jobs.append({"id": ":".join([s, "report"] + [a.lstrip("-") for a in r]), "file": path,
                         "command": "report", "args": list(r)})
    jobs.append({"id": "default:report", "file": str(SCENE), "command": "report"})   # no pairs at all
    if failing:
        first = next(iter(paths.values()))
        jobs.append({"id": "missing-hand", "file": first, "command": "solve",
                     "args": ["--armature", "CE_HandRig", "--hand", "CE_NoSuchHand"]})
    return {"schema": 1, "jobs": jobs}


def main(argv=None):
    ap = argparse.ArgumentParser(prog="python -m batch.scenes", description=__doc__.splitlines()[0])
    ap.add_argument("out_dir")
    ap.add_argument("--density", type=float, default=1.0, help="patch point density (1 = the default set)")
    ap.add_argument("--objects", default=",".join(OBJECTS), help="comma-separated default objects")
    args = ap.parse_args(argv)
    paths = build(args.out_dir, [o for o in args.objects.split(",") if o], args.density)
    print(json.dumps(paths))
    return 0


if __name__ == "__main__":
    sys.exit(main())
