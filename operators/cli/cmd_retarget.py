# SPDX-License-Identifier: GPL-3.0-or-later
"""``retarget``: the whole retargeting pipeline (contact_edit.retarget_run,
thesis ch. 6: contacts, transfer, per-frame solve, refinement, B-spline fit,
bake, metrics) on the file's Retarget panel: its objects, charts, markers and
options, each option overridable by a flag for this run.  ``--frame-start``
/ ``--frame-end`` and ``--result`` apply to this run only (the panel's values
are put back; the baked action and the objects chosen stay).  The result is
the operator's report (timings in seconds, contact and transfer counts,
refinement, fit residuals in radians / scene units, metrics) plus the baked
action and the saved result file."""
import pathlib

from . import session
from .app import UsageError, command

OBJECT_FLAGS = (("source", "MESH", "source hand"), ("object", "MESH", "object"), ("table", "MESH", "table"),
                ("target_rig", "ARMATURE", "target rig"), ("target_hand", "MESH", "target skin"))
OPTION_FLAGS = {"contact_mode": str, "contact_threshold": float, "pair_cutoff": float, "max_pairs": int,
                "workers": int, "acc_threshold": float, "rounds": int, "n_control": int, "measure_every": int}


def _args(p):
    for name, _, what in OBJECT_FLAGS:
        p.add_argument(session.flag(name), default="", help=f"the {what} (default: the Retarget panel's)")
    p.add_argument("--frame-start", type=int, default=None, help="first frame (default: the panel's, or the scene's)")
    p.add_argument("--frame-end", type=int, default=None, help="last frame")
    p.add_argument("--contact-mode", default=None, help="GIVEN (stored on the object) or DISTANCE")
    p.add_argument("--contact-threshold", type=float, default=None, help="DISTANCE mode: in contact below (m)")
    p.add_argument("--pair-cutoff", type=float, default=None, help="pairs farther apart are dropped (m)")
    p.add_argument("--max-pairs", type=int, default=None, help="contact pairs kept per frame (0: all)")
    p.add_argument("--workers", type=int, default=None, help="processes solving frames in parallel")
    p.add_argument("--acc-threshold", type=float, default=None,
                   help="refinement threshold (deg/s rotations, cm/s locations: fps x second difference)")
    p.add_argument("--rounds", type=int, default=None, help="refinement rounds at most")
    p.add_argument("--n-control", type=int, default=None, help="B-spline control points per DOF")
    p.add_argument("--measure-every", type=int, default=None, help="measure intersections on every n-th frame")
    p.add_argument("--result", default=None, metavar="FILE.npz", help="save the RetargetResult here")


def options(args, s):
    """Every pipeline option of the operator: the panel's, then the flags."""
    from ..retarget.ops import OPTION_NAMES
    props = {k: getattr(s, k) for k in OPTION_NAMES}
    for k in OPTION_FLAGS:
        v = getattr(args, k)
        if v is not None:
            props[k] = v.upper() if k == "contact_mode" else v
    return props


@command("retarget", "retarget the file's hand-object motion onto the target rig (thesis ch. 6)",
         arguments=_args, writes=True, description=__doc__)
def retarget(args):
    import bpy
    s = bpy.context.scene.contact_edit_retarget
    names = {}
    for name, kind, what in OBJECT_FLAGS:
        v = getattr(args, name)
        if v:
            session.find_object(v, kind, what)
        names[name] = v
    props = options(args, s)
    session.check_props("retarget_run", props)
    sc = bpy.context.scene
    start = args.frame_start if args.frame_start is not None else (sc.frame_start if s.frame_start < 0 else
                                                                     s.frame_start)
    end = args.frame_end if args.frame_end is not None else (sc.frame_end if s.frame_end < 0 else s.frame_end)
    if start < 0 or end < start:
        raise UsageError(f"--frame-start {start} --frame-end {end}: not a frame range")
    result = None
    if args.result:
        result = pathlib.Path(args.result).resolve()
        if result.suffix.lower() != ".npz":
            raise UsageError(f"--result {args.result}: the name must end in .npz")
    kept = (s.frame_start, s.frame_end, s.result_path)
    s.frame_start, s.frame_end = start, end
    s.result_path = str(result) if result else ""
    try:
        if result is not None:
            result.parent.mkdir(parents=True, exist_ok=True)
        rep = session.run_operator("retarget_run", **names, **props)
    finally:
        s.frame_start, s.frame_end, s.result_path = kept
    rig = bpy.data.objects.get(rep.get("bake", {}).get("armature", "")) or s.target_rig
    ad = rig.animation_data if rig is not None else None
    return {"report": rep, "frames": [int(start), int(end)], "options": props,
            "target_rig": rig.name if rig is not None else None,
            "action": ad.action.name if ad is not None and ad.action is not None else None,
            "result": str(result) if result else None}
