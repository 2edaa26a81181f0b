# SPDX-License-Identifier: GPL-3.0-or-later
"""``contact_edit check FILE.blend|DIR``: the regression runner for studios.

Re-solves every contact set stored in the file(s) (the pairs between one
hand and one object, ``<skin>/<object>``) from the rest pose and compares
the result with the reference stored by ``check --update --save``: pose,
contact distance, penetration and grasp quality, each within a tolerance
(command line, else the file's, else the defaults).  Exit code 1 on any
regression, 0 when everything passes, 2 on a usage error; ``--junit`` writes
JUnit XML for CI (one testsuite per file, one testcase per set)."""
import math
import pathlib
from dataclasses import asdict

import bpy

from . import app, check, junit, session
from .app import UsageError

DESCRIPTION = __doc__.split("\n", 1)[1].strip().replace("``", "'") + """

examples:
  blender -b --command contact_edit check scenes/hand_mug.blend --update --save
  blender -b --command contact_edit check scenes/ --junit report.xml --out check.json
  blender -b --command contact_edit check scenes/hand_mug.blend --set CE_Hand/CE_Mug --tol-pose 0.02"""

TOL_HELP = {"pose": ("RAD", "largest rotation change of a bone (default {})"),
            "location": ("UNITS", "largest change of a bone's location channels, armature units (default {})"),
            "distance": ("M", "growth of the contact distance mean and max, scene units (default {})"),
            "penetration": ("M", "growth of the deepest penetration, scene units (default {})"),
            "quality": ("X", "drop of the Ferrari-Canny grasp quality (default {})")}


def arguments(p):
    for a in p._actions:                           # the common FILE positional takes a directory too
        if a.dest == "file":
            a.metavar = "FILE.blend|DIR"
            a.help = "a .blend, or a directory: every .blend in it (default: the file Blender has open)"
    p.add_argument("--update", action="store_true",
                   help="store the references (solve every set, with the Grasp panel's settings) instead of "
                        "checking; needs --save or --save-as")
    p.add_argument("--set", dest="sets", action="extend", nargs="+", metavar="NAME", default=None,
                   help="only these contact sets (SKIN/OBJECT); put FILE first")
    p.add_argument("--junit", metavar="FILE.xml", default=None, help="write JUnit XML here (for CI)")
    defaults = check.Tolerances()
    for name, (metavar, text) in TOL_HELP.items():
        p.add_argument(f"--tol-{name}", type=float, metavar=metavar, default=None,
                       help=text.format(getattr(defaults, name)) + "; stored in the file with --update")


def _targets(file):
    """[(path or None, label)]: the open file, one .blend, or a directory's .blend files."""
    if file is None:
        return [(None, bpy.data.filepath or "(unsaved scene)")], False
    p = pathlib.Path(file)
    if p.is_dir():
        files = sorted(q for q in p.glob("*.blend") if q.is_file())
        if not files:
            raise UsageError(f"{file}: no .blend files in this directory")
        return [(str(q), q.name) for q in files], True
    if not p.exists():
        raise UsageError(f"{file}: no such file or directory")
    if p.suffix.lower() != ".blend":
        raise UsageError(f"{file}: not a .blend file or a directory")
    return [(str(p), p.name)], False


def _open(path):
    """Open ``path``; a file this Blender cannot read (damaged, or saved by a
    newer Blender) is a usage error with Blender's reason, not a traceback."""
    try:
        session.open_blend(path)
    except RuntimeError as e:
        raise UsageError(f"{path}: Blender cannot open it ({session._blender_message(e)})") from None


def _tolerances(args):
    tol = {k: getattr(args, f"tol_{k}") for k in check.TOLERANCE_FIELDS}
    for k, v in tol.items():
        if v is not None and not (math.isfinite(v) and v >= 0):
            raise UsageError(f"--tol-{k} must be a number >= 0, got {v}")
    return tol


def _check_usage(args, is_dir):
    writes = bool(args.save or args.save_as)
    if args.update and not writes:
        raise UsageError("--update stores the references in the .blend: add --save (or --save-as FILE.blend)")
    if writes and not args.update:
        raise UsageError("check writes the .blend only with --update (storing references)")
    if args.save_as and is_dir:
        raise UsageError("--save-as takes one file; with a directory use --save")
    if args.save and not args.save_as and args.file is None and not bpy.data.filepath:
        raise UsageError("--save: the scene was never saved; give --save-as FILE.blend")
    if args.junit and pathlib.Path(args.junit).is_dir():
        raise UsageError(f"--junit {args.junit}: a directory, give a file name")


def _check_names(select, found, where):
    unknown = sorted(select - found)
    if unknown:
        raise UsageError(f"no contact set {unknown[0]!r} in {where} (there are: {', '.join(sorted(found)) or 'none'})")


def _stored_and_paired():
    from ..store import references
    return set(check.contact_sets()) | set(references.read(bpy.context.scene).sets)


def _case(label, r):
    c = junit.Case(r.name, classname=label, time=r.time)
    lines = [f"{k}: {'ok  ' if m['passed'] else 'FAIL'} change {m['change']:.6g} {m['unit']} "
             f"(tolerance {m['tolerance']:g}; reference {m['reference']}, now {m['now']}) {m['detail']}"
             if "passed" in m else f"{k}: {m['now']}" for k, m in r.metrics.items()]
    if r.status == "regression":
        c.failure, c.details = r.message, "\n".join(lines) or r.message
    else:
        c.error = r.message if r.status == "error" else None
        c.skipped = r.message if r.status == "skipped" else None
        c.output = "\n".join(lines)
    return c


@app.command("check", help="re-solve the stored contact sets and compare with their references (regressions)",
             arguments=arguments, writes=True, description=DESCRIPTION, opens_file=False)
def run(args):
    targets, is_dir = _targets(args.file)
    _check_usage(args, is_dir)
    tol = _tolerances(args)
    select = set(args.sets) if args.sets else None
    if select is not None and is_dir:              # validate names before anything is solved or written
        found = set()
        for path, _ in targets:
            _open(path)
            found |= _stored_and_paired()
        _check_names(select, found, args.file)
    files, suites, saved = [], [], []
    for path, label in targets:
        if path is not None:
            _open(path)
        if select is not None and not is_dir:
            _check_names(select, _stored_and_paired(), label)
        fr = check.run_file(select, tol, update=args.update)
        entry = {"file": path or label, "tolerances": asdict(fr.tolerances), "written": fr.written,
                 "sets": [r.to_json() for r in fr.sets]}
        if args.update and fr.written:
            entry["saved"] = session.save_blend(args.save_as)
            saved.append(entry["saved"])
        files.append(entry)
        suites.append(junit.Suite(label, [_case(label, r) for r in fr.sets],
                                  {"file": path or label, **{f"tol_{k}": v for k, v in entry["tolerances"].items()}}))
    results = [r for f in files for r in f["sets"]]
    count = {s: sum(r["status"] == s for r in results)
             for s in ("pass", "regression", "error", "skipped", "updated")}
    where = args.file or targets[0][1]
    if args.update and not results:
        raise UsageError(f"no contact sets in {where}: pair a hand's patches with an object first")
    if not args.update and not (count["pass"] + count["regression"] + count["error"]):
        raise UsageError(f"nothing to check in {where}: no stored references "
                         f"(store them with 'check --update --save')")
    result = {"mode": "update" if args.update else "check", "files": files, "summary": count,
              "saved": saved if args.update else None, "junit": None}
    if args.junit:
        try:
            result["junit"] = junit.write(suites, args.junit)
        except OSError as e:
            raise UsageError(f"--junit {args.junit}: cannot write ({e.strerror or e})") from None
    if args.update:
        code = app.EXIT["failed"] if count["error"] else app.EXIT["ok"]
    else:
        code = app.EXIT["regression"] if count["regression"] or count["error"] else app.EXIT["ok"]
    return app.Outcome(result, code)
