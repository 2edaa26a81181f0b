# SPDX-License-Identifier: GPL-3.0-or-later
"""Design and refine the default contact anchors (``assets/contacts.py``).

Run with the bpy module: ``python assets/refine_anchors.py [--write]
[--objects CE_Box CE_Sphere] [--rounds N] [--continue]`` (by default from
the design, ``ROUNDS`` rounds per object: reproduces the committed table).

An anchor places one default patch on an object: (azimuth deg, height m) of
the patch's first axis point about the object's vertical axis through its
origin and the (azimuth, height) step toward which its bone points, or two
xyz offsets from the origin (start, toward).  The designs (:func:`design`):
for the box, sphere and cylinder the mug's wrap (MUG_ANCHORS) with its
azimuths about the palm scaled by mug radius / object radius and its
heights mapped onto the object (``WRAPS``); a grasp from above for the low
rock (``TOP``: palm on top, fingers down its sides); a three-fingertip pinch
across the scissors' ring (``PINCH``).  Each round then transfers the
patches at the anchors, solves the grasp as ``make demo`` does (SLSQP,
wrist first, then every DOF, from the rest pose) and moves every anchor to
where the solved hand put the patch's axis, so the anchors become a pose
the hand can take.  ``--write`` rewrites the OBJECT_ANCHORS table of
``assets/contacts.py``; without it the table is printed.  The hold test
(``solvers/sim/hold.py``) checked the result: every default grasp holds
through the lift and the six disturbances (bench/sim.py).
"""
import argparse
import pathlib
import re
import sys

import numpy as np

ROOT = pathlib.Path(__file__).resolve().parents[1]

# object -> (radius m used for the azimuth scale, height map (h_mug -> h) as (centre, scale, offset))
WRAPS = {
    "CE_Box": (0.030, (0.0525, 1.0, 0.050)),
    "CE_Cylinder": (0.030, (0.0525, 1.0, 0.062)),
    "CE_Sphere": (0.040, (0.0525, 0.55, 0.040)),
}
MUG_RADIUS, PALM_AZIMUTH = 0.041, 184.0
# refinement rounds per object: more rounds lower the contact distance, but
# on the rock and the scissors they drift toward poses deeper in the object
# (the objective does not penalize penetration) that hold worse
ROUNDS = {"CE_Box": 4, "CE_Cylinder": 4, "CE_Sphere": 4, "CE_Rock": 1, "CE_Scissors": 0}
# the scissors (8 mm thick rings on the X axis, 0.006 <= z <= 0.014 about
# their origin, 3.2 cm across Y): a pinch across the +X ring, the thumb tip
# on its -Y side and the index and middle tips on its +Y side, fingers
# pointing down; (start xyz, toward xyz) offsets (m), snapped to the surface
PINCH = {
    "thumb tip": ((0.022, -0.02, 0.01), (0.022, -0.02, 0.0)),
    "index tip": ((0.014, 0.02, 0.01), (0.014, 0.02, 0.0)),
    "middle tip": ((0.032, 0.02, 0.01), (0.032, 0.02, 0.0)),
}
# the rock (about 9 x 7 x 6 cm): palm on top, the fingers down its +Y side,
# the thumb on its -Y side (azimuth, height, steps as for the wraps)
TOP = {
    "palm": ((0.0, -0.012, 0.07), (0.0, 0.012, 0.07)),
    "thumb tip": (240.0, 0.024, 20.0, -0.003),
    "index tip": (118.0, 0.022, 0.0, -0.005),
    "middle tip": (98.0, 0.020, 0.0, -0.005),
    "ring tip": (80.0, 0.021, 0.0, -0.005),
    "little tip": (63.0, 0.023, 0.0, -0.005),
    "index middle": (116.0, 0.044, 0.0, -0.005),
    "middle middle": (97.0, 0.044, 0.0, -0.005),
    "ring middle": (81.0, 0.044, 0.0, -0.005),
    "little middle": (66.0, 0.042, 0.0, -0.005),
}


def design(obj_name):
    """The designed (unrefined) anchors of one default object."""
    from assets.contacts import MUG_ANCHORS
    if obj_name == "CE_Scissors":
        return dict(PINCH)
    if obj_name == "CE_Rock":
        return dict(TOP)
    radius, (c, k, off) = WRAPS[obj_name]
    scale = MUG_RADIUS / radius
    out = {}
    for name, (az, h, daz, dh) in MUG_ANCHORS.items():
        out[name] = (PALM_AZIMUTH + (az - PALM_AZIMUTH) * scale, off + k * (h - c), daz * scale, k * dh)
    return out


def solve(rig, pairs, obj):
    """The demo's staged solve: wrist first (fingers locked), then all DOFs."""
    from contact_edit_ext.contact_edit.pairing import gather
    from contact_edit_ext.solvers import grasp
    hf, hb, q, m, w = gather(pairs, obj)
    root = rig.dof_index(["wrist"])
    fingers = np.setdiff1d(np.arange(rig.n_dofs), root)
    common = dict(weights={"distance": w, "prior": grasp.default_prior_weights(rig)}, method="LD_SLSQP")
    s1 = grasp.solve(rig, hf, hb, q, m, theta0=rig.rest_theta.copy(), locked=fingers, **common)
    return grasp.solve(rig, hf, hb, q, m, theta0=s1.theta, **common)


def default_grasp(rig, hand, obj, obj_name, location):
    """The default grasp of a default object: its committed anchors (the
    mug's MUG_ANCHORS, the others' OBJECT_ANCHORS) transferred and solved as
    ``make demo`` does.  Returns the solver result (``.theta`` the pose)."""
    from assets.contacts import default_mug_pairs, default_object_pairs
    if obj_name == "CE_Mug":
        pairs = default_mug_pairs(hand, obj, location)
    else:
        pairs = default_object_pairs(hand, obj, obj_name, location)
    return solve(rig, pairs, obj)


def measured_anchors(rig, hand, theta, location, anchors):
    """``anchors`` moved to where the hand posed at theta holds each patch's
    axis (each entry keeps its kind: cylindrical or two xyz points)."""
    from assets.contacts import default_patches
    c = np.asarray(location, float)
    out = {}
    for name, (_, _, axis) in default_patches(hand).items():
        if name not in anchors:
            continue
        P, _ = rig.points(theta, np.array([a[0] for a in axis]), np.array([a[1] for a in axis]))
        d = P - c
        if len(anchors[name]) == 2:
            out[name] = (tuple(map(float, d[0])), tuple(map(float, d[1])))
            continue
        az = np.degrees(np.arctan2(d[:, 1], d[:, 0]))
        daz = (az[1] - az[0] + 180.0) % 360.0 - 180.0
        out[name] = (float(az[0] % 360.0), float(d[0, 2]), float(daz), float(d[1, 2] - d[0, 2]))
    return out


def refine(rig, hand, obj, obj_name, location, anchors, rounds, log=print):
    """``rounds`` rounds of transfer -> solve -> anchors moved to the solved
    patch axes.  Returns (anchors, last solve result)."""
    from assets.contacts import default_object_pairs
    result = None
    for r in range(rounds + 1):
        errors = []
        pairs = default_object_pairs(hand, obj, obj_name, location, anchors=anchors, errors=errors)
        result = solve(rig, pairs, obj)
        d = result.contact_distance
        log(f"{obj_name} round {r}: {result.status}, contact distance mean {d['mean'] * 1000:.2f} mm, "
            f"max {d['max'] * 1000:.2f} mm, normal alignment {result.normal_alignment:.3f}"
            + (f"; {errors}" if errors else ""))
        if r == rounds:
            break
        anchors = measured_anchors(rig, hand, result.theta, location, anchors)
    return anchors, result


def table(all_anchors):
    """Python source of the OBJECT_ANCHORS dict."""
    lines = ["OBJECT_ANCHORS = {"]
    for obj, anchors in all_anchors.items():
        lines.append(f'    "{obj}": {{')
        for name, a in anchors.items():
            if len(a) == 2:
                p, q = (", ".join(f"{v:.4f}" for v in x) for x in a)
                lines.append(f'        "{name}": (({p}), ({q})),')
            else:
                lines.append(f'        "{name}": ({a[0]:.1f}, {a[1]:.4f}, {a[2]:.1f}, {a[3]:.4f}),')
        lines.append("    },")
    lines.append("}")
    return "\n".join(lines)


def write(all_anchors, path=ROOT / "assets" / "contacts.py"):
    src = path.read_text()
    pattern = re.compile(r"(# BEGIN OBJECT_ANCHORS[^\n]*\n).*?(\n# END OBJECT_ANCHORS)", re.S)
    if not pattern.search(src):
        raise SystemExit(f"{path} has no OBJECT_ANCHORS block")
    path.write_text(pattern.sub(lambda m: m.group(1) + table(all_anchors) + m.group(2), src))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=None, help="rounds for every object (default: ROUNDS)")
    ap.add_argument("--objects", nargs="*", default=["CE_Box", "CE_Sphere", "CE_Cylinder", "CE_Rock", "CE_Scissors"])
    ap.add_argument("--continue", dest="cont", action="store_true",
                    help="start from the committed table instead of the design")
    ap.add_argument("--write", action="store_true", help="rewrite OBJECT_ANCHORS in assets/contacts.py")
    args = ap.parse_args(argv)
    sys.path.insert(0, str(ROOT))
    sys.path.insert(0, str(ROOT / "scripts"))
    from extpath import load_extension
    load_extension()
    import bpy
    from contact_edit_ext.operators import bridge
    from assets.contacts import OBJECT_ANCHORS
    bpy.ops.wm.open_mainfile(filepath=str(ROOT / "assets" / "default_scene.blend"))
    rig = bridge.rig_from_blender(bpy.data.objects["CE_HandRig"], bpy.data.objects["CE_Hand"])
    hand = bridge.surface_mesh(bpy.data.objects["CE_Hand"])
    out = {k: OBJECT_ANCHORS[k] for k in OBJECT_ANCHORS}
    for name in args.objects:
        ob = bpy.data.objects[name]
        start = OBJECT_ANCHORS[name] if args.cont and name in OBJECT_ANCHORS else design(name)
        rounds = ROUNDS[name] if args.rounds is None else args.rounds
        out[name], _ = refine(rig, hand, bridge.surface_mesh(ob), name, tuple(ob.location), start, rounds)
    if args.write:
        write(out)
    print(table(out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
