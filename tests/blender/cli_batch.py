# SPDX-License-Identifier: GPL-3.0-or-later
"""Run inside a real Blender (``blender -b --python cli_batch.py -- CONFIG.json``):
every ``contact_edit`` sub-command once through ``operators.cli.main`` of the
*installed* extension (the function ``blender --command contact_edit`` calls),
each writing sub-command once more with a bad argument — one Blender process
for what would otherwise be a dozen Blender starts.

CONFIG holds ``dir`` (where everything is written) and ``files``: ``scene``,
``paired`` and ``solved`` (.blend files written by this Blender and by the
real ``--command`` solve), optionally ``retarget`` (cli_scene.py).  Each run
is recorded as ``{"argv", "code", "stderr": [lines], "envelope", "same":
{file: mtime unchanged}, "seconds"}`` (stderr as the sub-command printed it
from Python; the envelope is the ``--out`` JSON); plus the registered
sub-commands (``app.COMMANDS``: name -> writes the .blend) and the
``--help`` text, the contact map
written for ``import-contacts`` with the area of its thresholded region,
and the stored patches before the export and after the re-import.  Writes
``result.json`` into ``dir`` and prints ``RESULT done``."""
import contextlib
import hashlib
import importlib
import io
import json
import pathlib
import shutil
import sys
import time

import bpy
import numpy as np

ROOT = pathlib.Path(__file__).resolve().parents[2]
sys.path[:0] = [str(ROOT), str(ROOT / "scripts")]
MOD = "bl_ext.user_default.contact_edit"
cli = importlib.import_module(MOD + ".operators.cli")
app = importlib.import_module(MOD + ".operators.cli.app")
patches = importlib.import_module(MOD + ".operators.store.patches")

cfg = json.loads(pathlib.Path(sys.argv[sys.argv.index("--") + 1]).read_text())
D = pathlib.Path(cfg["dir"])
F = {k: pathlib.Path(v) for k, v in cfg["files"].items()}
res = {"blender": bpy.app.version_string, "runs": {},
       "commands": {c.name: c.writes for c in app.COMMANDS.values()}}


def run(key, argv, watch=()):
    """``cli.main(argv + --out)`` with its stderr captured; the mtimes of ``watch``."""
    out = D / f"{key}.json"
    before = {str(p): p.stat().st_mtime_ns for p in map(pathlib.Path, watch)}
    err = io.StringIO()
    t0 = time.perf_counter()
    with contextlib.redirect_stderr(err):
        try:
            code = cli.main([str(a) for a in argv] + ["--out", str(out)])
        except Exception:               # not a clean exit code: recorded, the other runs still go
            import traceback
            traceback.print_exc()
            code = "exception"
    rec = {"argv": [str(a) for a in argv], "code": code, "seconds": round(time.perf_counter() - t0, 2),
           "stderr": err.getvalue().strip().splitlines(),
           "envelope": json.loads(out.read_text()) if out.is_file() else None,
           "same": {p: pathlib.Path(p).stat().st_mtime_ns == m for p, m in before.items()}}
    res["runs"][key] = rec
    return rec


def state(obj):
    """The stored patches of ``obj``: name, a hash of every stored array, the axis, the partner."""
    rows = []
    for it in obj.contact_edit.patches:
        h = hashlib.sha256()
        for name, dtype, width in (("r", np.float32, 1), ("theta", np.float32, 1), ("face", np.int32, 1),
                                   ("bary", np.float32, 3), ("missed", bool, 1)):
            h.update(patches._get(it, name, dtype, width).tobytes())
        h.update(patches.pair_indices(it).tobytes())
        rows.append({"name": it.name, "points": len(it.points), "arrays": h.hexdigest(),
                     "axis": json.loads(it.axis_json), "color": [round(c, 6) for c in it.color],
                     "paired_with": it.paired_object.name if it.paired_object else None})
    return rows


def scene_state():
    return {n: state(bpy.data.objects[n]) for n in ("CE_Hand", "CE_Mug")}


def contact_map(path):
    """A ContactDB-style thermal map on the mug's outer wall (values in [0, 1]:
    a Gaussian 12 mm wide around the wall point at azimuth 90 degrees, 5 cm
    up; zero off the outer wall), as a per-vertex .npy; returns the area
    (world units²) of the faces whose three vertices reach 0.5 — the region
    import-contacts must find."""
    from assets.objects import MUG
    R, H = MUG["radius"], MUG["height"]
    mug = bpy.data.objects["CE_Mug"]
    me = mug.data
    V, N = (np.empty(3 * len(me.vertices)) for _ in range(2))
    me.vertices.foreach_get("co", V)
    me.vertices.foreach_get("normal", N)
    V, N = V.reshape(-1, 3), N.reshape(-1, 3)
    rho = np.hypot(V[:, 0], V[:, 1])
    radial = (N[:, 0] * V[:, 0] + N[:, 1] * V[:, 1]) / np.maximum(rho, 1e-9)
    outer = (radial > 0.7) & (rho > R - 0.004) & (V[:, 2] > 0.012) & (V[:, 2] < H - 0.008)
    d = np.hypot(R * np.angle(np.exp(1j * (np.arctan2(V[:, 1], V[:, 0]) - np.pi / 2))), V[:, 2] - 0.05)
    vals = np.where(outer, np.exp(-(d / 0.012) ** 2), 0.0)
    np.save(path, vals)
    me.calc_loop_triangles()
    tri = np.empty(3 * len(me.loop_triangles), np.int64)
    me.loop_triangles.foreach_get("vertices", tri)
    tri = tri.reshape(-1, 3)
    W = V @ np.array(mug.matrix_world)[:3, :3].T
    a, b, c = (W[tri[:, k]] for k in range(3))
    area = 0.5 * np.linalg.norm(np.cross(b - a, c - a), axis=1)
    return {"vertices": len(V), "inside": int((vals >= 0.5).sum()),
            "area": float(area[(vals[tri] >= 0.5).all(axis=1)].sum())}


# ---------------------------------------------------------------- --help (the real entry's help is the same parser)
buf = io.StringIO()
with contextlib.redirect_stdout(buf):
    res["help"] = {"code": cli.main(["--help"]), "text": buf.getvalue()}

# ---------------------------------------------------------------- contacts-from-pose, on the solved grasp
run("contacts_from_pose", ["contacts-from-pose", F["solved"], "--armature", "CE_HandRig", "--target", "CE_Mug",
                           "--distance", 0.004, "--cutoff", 0.01, "--save-as", D / "cfp.blend"], [F["solved"]])
run("contacts_from_pose_bad", ["contacts-from-pose", F["solved"], "--target", "CE_Nothing", "--save"], [F["solved"]])

# ---------------------------------------------------------------- transfer: the index pad onto the mug again
from extpath import load_extension  # noqa: E402
load_extension()
from assets.contacts import mug_anchor_points  # noqa: E402
from assets.objects import MUG  # noqa: E402
bpy.ops.wm.open_mainfile(filepath=str(F["paired"]))
start, toward = mug_anchor_points("index tip", MUG["radius"], tuple(bpy.data.objects["CE_Mug"].location))
res["index_tip_points"] = next(len(it.points) for it in bpy.data.objects["CE_Hand"].contact_edit.patches
                               if it.name == "index tip")
r = run("transfer", ["transfer", F["paired"], "--source", "CE_Hand", "--target", "CE_Mug", "--patches", "index tip",
                     "--start", *start, "--toward", *toward, "--save-as", D / "moved.blend"], [F["paired"]])
if r["code"] == 0:
    # the new patch on the mug against the one default_mug_pairs transferred at the same two anchors
    # (assets/contacts.py: the same core transfer) when the file was written: object space, float32 storage
    items = bpy.data.objects["CE_Mug"].contact_edit.patches
    new, old = items[len(items) - 1], next(it for it in items if it.name == "index tip")
    P, Q = patches.positions(new), patches.positions(old)
    res["transfer_vs_default"] = {"name": new.name, "points": [len(P), len(Q)],
                                  "max_diff": float(np.abs(P - Q).max()) if P.shape == Q.shape else None}
run("transfer_bad", ["transfer", F["paired"], "--source", "CE_Hand", "--target", "CE_Mug", "--patches", "pinky",
                     "--start", 0, 0, 0, "--toward", 0, 0, 1, "--save"], [F["paired"]])

# ---------------------------------------------------------------- export -> cleared copy -> import-dataset
bpy.ops.wm.open_mainfile(filepath=str(F["solved"]))
res["state_solved"] = scene_state()
run("export", ["export", F["solved"], "--dataset", D / "dataset", "--format", "both"], [F["solved"]])
run("export_bad", ["export", F["solved"], "--dataset", D / "nothing", "--objects", "CE_Nope"], [F["solved"]])
res["export_bad_written"] = sorted(p.name for p in D.glob("nothing*"))
bpy.ops.wm.open_mainfile(filepath=str(F["solved"]))
for ob in (bpy.data.objects["CE_Hand"], bpy.data.objects["CE_Mug"]):
    for i in reversed(range(len(ob.contact_edit.patches))):
        patches.remove(ob, i)
res["state_cleared"] = scene_state()
cleared = D / "cleared.blend"
bpy.ops.wm.save_as_mainfile(filepath=str(cleared))
run("import_dataset", ["import-dataset", cleared, "--dataset", D / "dataset.npz", "--save-as", D / "reimported.blend"],
    [cleared])
res["state_reimported"] = scene_state()
run("import_dataset_bad", ["import-dataset", cleared, "--dataset", D / "missing.npz", "--save"], [cleared])

# ---------------------------------------------------------------- import-contacts from a per-vertex .npy map
bpy.ops.wm.open_mainfile(filepath=str(F["scene"]))
res["contact_map"] = contact_map(D / "map.npy")
run("import_contacts", ["import-contacts", F["scene"], "--object", "CE_Mug", "--source", "file", "--map-file",
                        D / "map.npy", "--name", "Capture", "--save-as", D / "imported.blend"], [F["scene"]])
res["imported_mug_patches"] = [it.name for it in bpy.data.objects["CE_Mug"].contact_edit.patches]
run("import_contacts_bad", ["import-contacts", F["scene"], "--object", "CE_Mug", "--source", "file", "--save"],
    [F["scene"]])

# ---------------------------------------------------------------- check: store the references, then check
chk = D / "check.blend"
shutil.copy(F["paired"], chk)
run("check_update", ["check", chk, "--update", "--save"])
run("check", ["check", chk, "--junit", D / "junit.xml"], [chk])
run("check_bad", ["check", chk, "--update"], [chk])

# ---------------------------------------------------------------- simulate: the MuJoCo hold test of the solve
run("simulate", ["simulate", F["solved"], "--no-disturb", "--require-hold"], [F["solved"]])
run("simulate_bad", ["simulate", F["solved"], "--armature", "Nope", "--save"], [F["solved"]])

# ---------------------------------------------------------------- retarget: a few frames of the small scene
if "retarget" in F:
    run("retarget", ["retarget", F["retarget"], "--frame-start", 8, "--frame-end", 15, "--rounds", 2,
                     "--n-control", 6, "--acc-threshold", 2000, "--measure-every", 8, "--max-pairs", 80,
                     "--workers", 1, "--result", D / "retarget_result.npz", "--save-as", D / "retargeted.blend"],
        [F["retarget"]])
    run("retarget_bad", ["retarget", F["retarget"], "--frame-start", 10, "--frame-end", 5, "--save"],
        [F["retarget"]])

(D / "result.json").write_text(json.dumps(res, indent=1))
print("RESULT done")
