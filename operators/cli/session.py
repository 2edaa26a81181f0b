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
    bpy.ops.wm.open_mainfile(filepath=str(p.resolve()), load_ui=False)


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
        raise UsageError(f"{name!r} is a {ob.type.lower()}, not a {kind.lower()} ({what})")
    return ob


def run_operator(idname, **props):
    """Run ``bpy.ops.contact_edit.<idname>`` with ``props`` (EXEC) and a
    temporary ``report_path``; returns its JSON report.  An operator error
    becomes a :class:`ContactEditError` carrying Blender's message."""
    op = getattr(bpy.ops.contact_edit, idname)
    fd, tmp = tempfile.mkstemp(prefix=f"ce_{idname}_", suffix=".json")
    os.close(fd)
    os.unlink(tmp)
    try:
        try:
            res = op("EXEC_DEFAULT", report_path=tmp, **props)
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
