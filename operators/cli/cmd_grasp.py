# SPDX-License-Identifier: GPL-3.0-or-later
"""Grasp sub-commands: ``solve`` (contact_edit.solve_grasp), ``contacts-from-pose``
(contact_edit.contacts_from_pose) and ``transfer`` (contact_edit.transfer).

Thin: each checks its arguments (objects exist and have the right type,
numbers in the operator's range: a usage error, exit 2, before anything
runs), runs the operator with EXEC properties as a batch script would, and
returns the operator's JSON report plus what changed in the scene (the pose
of the armature's bones, the patches and pairs written).  The solver
settings resolve as: ``solvers/defaults.py`` GRASP (the table the operators
and the panel use; ``--use-panel``: the file's Grasp panel instead) <
``--settings FILE.json`` < flags.  World space, scene units; angles in
radians."""
import json
import pathlib

from ...solvers.defaults import CONTACTS, GRASP
from . import session
from .app import UsageError, command

SOLVER_KEYS = ("method", "max_iter", "weight_distance", "weight_normal", "weight_prior", "length_unit",
               "prior", "insert_keyframe")
BONE_KEYS = ("armature", "hand", "root", "locked_bones", "only_bones", "control_bones")
SETTINGS_KEYS = SOLVER_KEYS + BONE_KEYS
ALIASES = {"key": "insert_keyframe"}
TYPES = {"method": str, "max_iter": int, "weight_distance": float, "weight_normal": float,
         "weight_prior": float, "length_unit": float, "prior": str, "insert_keyframe": bool}


# ------------------------------------------------------------------ helpers
def add_rig(p):
    p.add_argument("--armature", default="", help="the rig's armature (default: the Grasp panel's rig)")
    p.add_argument("--hand", default="", help="its skin carrying the contact pairs (default: the panel's skin)")


def check_rig(armature, hand):
    """Usage errors for names that are not in the file (or the wrong kind)."""
    if armature:
        session.find_object(armature, "ARMATURE", "armature")
    if hand:
        session.find_object(hand, "MESH", "hand skin")


def pose_of(arm):
    """Blender's pose of ``arm``: bone -> {rotation_mode, rotation, location}
    (rotation: Euler XYZ radians, quaternion WXYZ or axis-angle, as the
    bone's mode; location in bone space, scene units)."""
    out = {}
    for pb in arm.pose.bones:
        mode = pb.rotation_mode
        rot = (pb.rotation_quaternion if mode == "QUATERNION" else
               pb.rotation_axis_angle if mode == "AXIS_ANGLE" else pb.rotation_euler)
        out[pb.name] = {"rotation_mode": mode, "rotation": [float(v) for v in rot],
                        "location": [float(v) for v in pb.location]}
    return out


def changed_bones(before, after, tol=1e-7):
    def moved(a, b):
        return a["rotation_mode"] != b["rotation_mode"] or any(
            abs(x - y) > tol for k in ("rotation", "location") for x, y in zip(a[k], b[k]))
    return sorted(n for n in after if n not in before or moved(before[n], after[n]))


def patches_of(obj):
    """The patches stored on ``obj``: name, point count, partner object."""
    return [{"name": it.name, "model": it.model, "points": len(it.points),
             "paired_with": it.paired_object.name if it.paired_object else None}
            for it in obj.contact_edit.patches]


def load_settings(path):
    """The solver settings of a JSON file: ``{"method": "LM", "max_iter": 200, ...}``
    (keys as the flags without ``--``, '-' or '_'; ``key`` = ``insert_keyframe``)."""
    p = pathlib.Path(path)
    if not p.is_file():
        raise UsageError(f"--settings {path}: no such file")
    try:
        data = json.loads(p.read_text())
    except (ValueError, UnicodeDecodeError) as e:
        raise UsageError(f"--settings {path}: not valid JSON ({e})") from None
    if not isinstance(data, dict):
        raise UsageError(f"--settings {path}: must hold a JSON object of settings, not a {type(data).__name__}")
    out = {}
    for k, v in data.items():
        name = ALIASES.get(k.replace("-", "_"), k.replace("-", "_"))
        if name not in SETTINGS_KEYS:
            raise UsageError(f"--settings {path}: unknown setting {k!r} (known: {', '.join(SETTINGS_KEYS)}, key)")
        want = TYPES.get(name, str)
        ok = isinstance(v, bool) if want is bool else (
            isinstance(v, (int, float)) and not isinstance(v, bool) and (want is float or float(v).is_integer())
            if want in (int, float) else isinstance(v, str))
        if not ok:
            raise UsageError(f"--settings {path}: {k} must be {want.__name__ if want is not str else 'text'}, "
                             f"got {json.dumps(v)}")
        out[name] = want(v)
    return out


def resolve_solver(args):
    """The solve's settings: defaults (GRASP, or the file's Grasp panel with
    ``--use-panel``) < ``--settings`` file < flags."""
    import bpy
    if args.use_panel:
        s = bpy.context.scene.contact_edit_grasp
        props = {k: getattr(s, k) for k in SOLVER_KEYS}
    else:
        props = {k: getattr(GRASP, k) for k in SOLVER_KEYS if hasattr(GRASP, k)}
        props["insert_keyframe"] = False
    props.update({k: "" for k in BONE_KEYS})
    if args.settings:
        props.update(load_settings(args.settings))
    for k in SETTINGS_KEYS:
        v = getattr(args, k, None)
        if v is not None and v != "":
            props[k] = v
    return props


# ------------------------------------------------------------------ solve
def _solve_args(p):
    add_rig(p)
    p.add_argument("--root", default=None,
                   help="bone carrying the root location ('' = the first root bone, 'object' = the armature object)")
    p.add_argument("--locked-bones", default=None, metavar="A,B", help="bones kept as they are (staged solves)")
    p.add_argument("--only-bones", default=None, metavar="A,B", help="solve only these bones (e.g. wrist)")
    p.add_argument("--control-bones", default=None, metavar="A,B",
                   help="control bones of a constraint-driven rig (default: Rigify's finger FK controls)")
    p.add_argument("--method", default=None, help=f"LD_SLSQP, LM, LD_LBFGS, LD_MMA, LN_BOBYQA "
                                                   f"(default {GRASP.method})")
    p.add_argument("--max-iter", type=int, default=None, help=f"evaluations / iterations (default {GRASP.max_iter})")
    p.add_argument("--weight-distance", type=float, default=None,
                   help=f"lambda_d (default {GRASP.weight_distance})")
    p.add_argument("--weight-normal", type=float, default=None, help=f"lambda_n (default {GRASP.weight_normal})")
    p.add_argument("--weight-prior", type=float, default=None, help=f"lambda_p (default {GRASP.weight_prior})")
    p.add_argument("--length-unit", type=float, default=None,
                   help=f"scene units per objective length unit (default {GRASP.length_unit}: cm in metres)")
    p.add_argument("--prior", default=None, help=f"AUTO, REST or CURRENT (default {GRASP.prior})")
    p.add_argument("--key", dest="insert_keyframe", action="store_const", const=True, default=None,
                   help="key the solved pose at the current frame")
    p.add_argument("--settings", default=None, metavar="FILE.json",
                   help="solver settings as JSON, keys as the flags (flags given here win)")
    p.add_argument("--use-panel", action="store_true",
                   help="start from the file's Grasp panel settings instead of the defaults")


@command("solve", "pose the rig so its paired patches meet (thesis Eq. 5.1)", arguments=_solve_args, writes=True,
         description="Solve the grasp (contact_edit.solve_grasp) of the rig whose skin carries paired patches.\n"
                     "Result: the solve report (objective per term, contact distance, normal alignment,\n"
                     "penetration, Ferrari-Canny quality, theta), the bones whose pose changed and the pose.")
def solve(args):
    import bpy
    props = resolve_solver(args)
    check_rig(props["armature"], props["hand"])
    session.check_props("solve_grasp", props)
    from ...contact_edit.errors import ContactEditError
    from ..grasp.solve import resolve
    try:
        arm, _ = resolve(bpy.context, props["armature"], props["hand"])
    except ContactEditError as e:
        raise UsageError(f"{e}; or give --armature and --hand") from None
    before = pose_of(arm)
    report = session.run_operator("solve_grasp", **props)
    after = pose_of(arm)
    return {"settings": {k: props[k] for k in SOLVER_KEYS}, "report": report,
            "changed_bones": changed_bones(before, after), "pose": after,
            "keyed": bool(props["insert_keyframe"])}


# ------------------------------------------------------------------ contacts-from-pose
def _contacts_args(p):
    add_rig(p)
    p.add_argument("--target", default="", help="the object to pair with (default: the Grasp panel's object)")
    p.add_argument("--distance", type=float, default=CONTACTS.distance,
                   help=f"hand regions this close are paired (scene units, default {CONTACTS.distance})")
    p.add_argument("--cutoff", type=float, default=CONTACTS.cutoff,
                   help=f"drop pairs farther apart (scene units, default {CONTACTS.cutoff})")
    p.add_argument("--min-points", type=int, default=CONTACTS.min_points,
                   help=f"drop a bone's region with fewer pairs (default {CONTACTS.min_points})")


@command("contacts-from-pose", "pair the hand regions near the object into patches per bone",
         arguments=_contacts_args, writes=True,
         description="Contacts from Pose (contact_edit.contacts_from_pose): the hand's patches paired with\n"
                     "the object are replaced by one paired patch per bone near it.\n"
                     "Result: the operator's report and the patches now stored on the hand and the object.")
def contacts_from_pose(args):
    import bpy
    check_rig(args.armature, args.hand)
    if args.target:
        session.find_object(args.target, "MESH", "object")
    props = {"armature": args.armature, "hand": args.hand, "target": args.target, "distance": args.distance,
             "cutoff": args.cutoff, "min_points": args.min_points}
    session.check_props("contacts_from_pose", props)
    report = session.run_operator("contacts_from_pose", **props)
    hand, obj = bpy.data.objects[report["hand"]], bpy.data.objects[report["object"]]
    return {"report": report, "stored": {hand.name: patches_of(hand), obj.name: patches_of(obj)}}


# ------------------------------------------------------------------ transfer
def _transfer_args(p):
    p.add_argument("--source", required=True, help="object carrying the patches (a hand skin or an object)")
    p.add_argument("--target", required=True, help="object to transfer onto")
    p.add_argument("--patches", default="all",
                   help="'all' (default), indices '0,2' or names 'index tip,thumb tip'; a patch in a group "
                        "brings its whole group")
    p.add_argument("--start", type=float, nargs=3, required=True, metavar=("X", "Y", "Z"),
                   help="world point on (or near) the target where the first axis point goes (first click)")
    p.add_argument("--toward", type=float, nargs=3, required=True, metavar=("X", "Y", "Z"),
                   help="world point giving the direction of the axis (second click)")
    p.add_argument("--no-mirror", dest="mirror", action="store_false",
                   help="do not mirror (hand -> hand); hand <-> object transfers mirror by default")
    p.add_argument("--radial-scale", type=float, default=1.0, help="scale of the distances from the axis")
    p.add_argument("--axis-scale", type=float, default=1.0, help="scale along the axis")


def _patch_spec(obj, spec):
    """The operator's ``patches`` value from 'all', indices or names."""
    items = obj.contact_edit.patches
    if not len(items):
        raise UsageError(f"{obj.name} has no patches to transfer")
    if spec.strip().lower() == "all":
        return "all"
    parts = [s.strip() for s in spec.split(",") if s.strip()]
    if not parts:
        raise UsageError("--patches: give 'all', indices or names")
    names = [it.name for it in items]
    out = []
    for s in parts:
        if s.lstrip("-").isdigit():
            i = int(s)
            if not 0 <= i < len(items):
                raise UsageError(f"--patches {s}: {obj.name} has patches 0 to {len(items) - 1}")
        elif s in names:
            i = names.index(s)
        else:
            raise UsageError(f"--patches: {obj.name} has no patch called {s!r} (there are: {', '.join(names)})")
        out.append(str(i))
    return ",".join(out)


@command("transfer", "transfer patches (or groups) onto another object at given anchors",
         arguments=_transfer_args, writes=True,
         description="Transfer (contact_edit.transfer): the patches are laid onto the target starting at\n"
                     "--start, their axis pointing toward --toward (the two clicks), paired point for point.\n"
                     "Result: the new patches on the target, their points, and the points that fell off.")
def transfer(args):
    import math
    src = session.find_object(args.source, "MESH", "source")
    tgt = session.find_object(args.target, "MESH", "target")
    if src == tgt:
        raise UsageError("--target must be another object than --source")
    for name, v in (("--start", args.start), ("--toward", args.toward)):
        if not all(math.isfinite(x) for x in v):
            raise UsageError(f"{name}: the point must be finite")
    props = {"object": src.name, "target": tgt.name, "patches": _patch_spec(src, args.patches),
             "start": tuple(args.start), "toward": tuple(args.toward), "mirror": args.mirror,
             "radial_scale": args.radial_scale, "axis_scale": args.axis_scale}
    session.check_props("transfer", {k: v for k, v in props.items() if k in ("radial_scale", "axis_scale")})
    before = {it.uid for it in tgt.contact_edit.patches}
    session.run_operator("transfer", **props)
    from ..store import patches
    out = [{"name": it.name, "points": len(it.points), "pairs": int((patches.pair_indices(it) >= 0).sum()),
            "paired_with": it.paired_object.name if it.paired_object else None}
           for it in tgt.contact_edit.patches if it.uid not in before]
    return {"source": src.name, "target": tgt.name, "patches": out,
            "points": sum(p["points"] for p in out), "pairs": sum(p["pairs"] for p in out),
            "unpaired_points": sum(p["points"] - p["pairs"] for p in out)}
