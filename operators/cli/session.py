# SPDX-License-Identifier: GPL-3.0-or-later
"""What the sub-commands share: opening and saving the .blend, finding
objects by name, and running an operator with EXEC properties and a
``report_path`` to get its JSON report back (the sub-commands stay thin: the
operators do the work, as in the panel)."""
import json
import os
import pathlib
import tempfile

import bpy

from ...contact_edit.errors import ContactEditError
from .app import UsageError


def open_blend(path):
    p = pathlib.Path(path)
    if p.suffix.lower() != ".blend":
        raise UsageError(f"{path}: not a .blend file")
    if not p.is_file():
        raise UsageError(f"{path}: no such file")
    try:
        bpy.ops.wm.open_mainfile(filepath=str(p.resolve()), load_ui=False)
    except RuntimeError as e:             # e.g. a file from a newer Blender
        raise UsageError(f"{path}: cannot be opened: {_blender_message(e)}") from None


def current_file():
    return bpy.data.filepath or None


def save_blend(path=None):
    """Save in place (``path`` None) or a copy at ``path``; returns the path written."""
    if path is None:
        if not bpy.data.filepath:
            raise UsageError("--save: the scene was never saved; give --save-as FILE.blend")
        bpy.ops.wm.save_mainfile(filepath=bpy.data.filepath)
        return bpy.data.filepath
    p = pathlib.Path(path).resolve()
    if p.suffix.lower() != ".blend":
        raise UsageError(f"--save-as {path}: the name must end in .blend")
    p.parent.mkdir(parents=True, exist_ok=True)
    bpy.ops.wm.save_as_mainfile(filepath=str(p), copy=True)
    return str(p)


def find_object(name, kind=None, what="object"):
    """The object called ``name`` (``kind``: 'MESH', 'ARMATURE' or None)."""
    ob = bpy.data.objects.get(name)
    if ob is None:
        names = ", ".join(sorted(o.name for o in bpy.data.objects if kind is None or o.type == kind)[:12])
        raise UsageError(f"no {what} called {name!r} in the file (there are: {names or 'none'})")
    if kind is not None and ob.type != kind:
        a = lambda w: ("an " if w[0] in "aeiou" else "a ") + w      # noqa: E731
        raise UsageError(f"{name!r} is {a(ob.type.lower())}, not {a(kind.lower())} ({what})")
    return ob


def flag(name):
    """The command-line flag of an operator property: ``max_iter`` -> ``--max-iter``."""
    return "--" + name.replace("_", "-")


def check_props(idname, props):
    """Check ``props`` against the RNA properties of
    ``bpy.ops.contact_edit.<idname>`` before it runs: known names, numbers
    inside the property's hard range, enum values among its items.  Blender
    would clamp an out-of-range number silently; here it is a
    :class:`UsageError` naming the flag (``--max-iter 0: the minimum is 1``)."""
    rna = getattr(bpy.ops.contact_edit, idname).get_rna_type().properties
    for name, value in props.items():
        p = rna.get(name)
        if p is None:
            raise UsageError(f"{flag(name)}: {idname} has no such setting")
        if p.type in ("INT", "FLOAT") and getattr(p, "array_length", 0) == 0:
            lo, hi = p.hard_min, p.hard_max
            rel = 1e-6 if p.type == "FLOAT" else 0.0        # float32 storage of the bounds
            if not (value == value) or value < lo - rel * abs(lo) or value > hi + rel * abs(hi):
                raise UsageError(f"{flag(name)} {value}: must be between {lo:g} and {hi:g}")
        elif p.type == "ENUM":
            items = [i.identifier for i in p.enum_items]
            if value not in items:
                raise UsageError(f"{flag(name)} {value}: must be one of {', '.join(items)}")


def run_operator(idname, **props):
    """Run ``bpy.ops.contact_edit.<idname>`` with ``props`` (EXEC) and, when
    the operator has one, a temporary ``report_path``; returns its JSON report
    (``{}`` for operators without a report).  An operator error becomes a
    :class:`ContactEditError` carrying Blender's message."""
    op = getattr(bpy.ops.contact_edit, idname)
    has_report = "report_path" in op.get_rna_type().properties.keys()
    fd, tmp = tempfile.mkstemp(prefix=f"ce_{idname}_", suffix=".json")
    os.close(fd)
    os.unlink(tmp)
    try:
        try:
            res = op("EXEC_DEFAULT", **(dict(report_path=tmp) if has_report else {}), **props)
        except RuntimeError as e:
            raise ContactEditError(_blender_message(e)) from None
        except TypeError as e:               # an unknown or badly typed property
            raise UsageError(str(e)) from None
        if "FINISHED" not in res:
            raise ContactEditError(f"{idname} did not finish ({', '.join(sorted(res))})")
        p = pathlib.Path(tmp)
        return json.loads(p.read_text()) if p.exists() else {}
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


def _blender_message(e):
    """'Error: <message>' lines of a bpy.ops RuntimeError, without the prefix."""
    lines = [ln.strip() for ln in str(e).splitlines() if ln.strip()]
    msg = [ln.split(":", 1)[1].strip() if ln.lower().startswith(("error:", "warning:")) else ln for ln in lines]
    return " ".join(msg) or "the operator failed"
