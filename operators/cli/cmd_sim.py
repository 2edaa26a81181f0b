# SPDX-License-Identifier: GPL-3.0-or-later
"""``simulate``: the MuJoCo hold test of the current grasp
(contact_edit.sim_hold_test): close, settle, lift and shake, a verdict per
phase (held / slipped / dropped).  The model and timings are the file's
MuJoCo Preview settings; ``--no-disturb`` leaves out the shaking for this run
only (the file's setting is put back).  The result is the operator's report
(``solvers.sim.hold`` ``HoldResult.to_dict``: phases with displacement in
metres and rotation in degrees, contacts, penetration, timings); exit code 1
with ``--require-hold`` when the object is not held (a CI gate)."""
from . import session
from .app import EXIT, Outcome, command


def _args(p):
    p.add_argument("--armature", default="", help="the hand's armature (default: the Grasp panel's rig)")
    p.add_argument("--hand", default="", help="its skin with the contact pairs (default: the panel's skin)")
    p.add_argument("--target", default="", help="the object to simulate (default: the paired object)")
    p.add_argument("--no-disturb", action="store_true", help="close, settle and lift only (no shaking)")
    p.add_argument("--require-hold", action="store_true",
                   help="exit code 1 when the object is not held through every phase")


@command("simulate", "the MuJoCo hold test of the current grasp", arguments=_args, writes=True, description=__doc__)
def simulate(args):
    import bpy
    if args.armature:
        session.find_object(args.armature, "ARMATURE", "armature")
    if args.hand:
        session.find_object(args.hand, "MESH", "hand skin")
    if args.target:
        session.find_object(args.target, "MESH", "object")
    s = bpy.context.scene.contact_edit_sim
    disturb = s.disturb
    if args.no_disturb:
        s.disturb = False
    try:
        rep = session.run_operator("sim_hold_test", armature=args.armature, hand=args.hand, target=args.target)
    finally:
        s.disturb = disturb
    held = bool(rep.get("held"))
    code = EXIT["regression"] if args.require_hold and not held else EXIT["ok"]
    return Outcome({"report": rep, "held": held,
                    "verdicts": {p["name"]: p["verdict"] for p in rep.get("phases", [])}}, code=code)
