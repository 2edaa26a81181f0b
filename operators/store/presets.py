# SPDX-License-Identifier: GPL-3.0-or-later
"""The preset library: named sets of patches saved as JSON files in the
extension's user directory, and applied all-or-nothing (every patch is
built before the first one is stored)."""
import json
import os

from ...contact_edit.errors import ContactEditError
from . import patches


def preset_dir():
    """Folder of the preset library (the extension's user directory)."""
    import bpy
    pkg = __package__.split(".operators")[0]
    try:
        return bpy.utils.extension_path_user(pkg, path="presets", create=True)
    except (ValueError, AttributeError, RuntimeError):
        return bpy.utils.user_resource("CONFIG", path=os.path.join("contact_edit", "presets"), create=True)


def preset_path(name):
    safe = "".join(c if c.isalnum() or c in "-_ " else "_" for c in name).strip()
    if not safe:
        raise ContactEditError("Give the preset a name")
    return os.path.join(preset_dir(), safe + ".json")


def write(name, data):
    """Write ``data`` as JSON preset ``name`` (atomically); the file path."""
    path = preset_path(name)
    try:
        with open(path + ".tmp", "w") as f:
            json.dump(data, f)
        os.replace(path + ".tmp", path)
    except OSError as e:
        raise ContactEditError(f"Cannot write the preset {path}: {e.strerror or e}") from None
    return path


def save(obj, items, name):
    """Write the items' patches as preset ``name``; returns the file path."""
    return write(name, {"name": name, "object": obj.name, "patches": [
        dict(patches.read(obj, it).to_dict(), color=list(it.color)) for it in items]})


def read(name, what="preset"):
    """The JSON of preset ``name`` (a ContactEditError naming it as ``what``
    when it is absent or unreadable)."""
    path = preset_path(name)
    if not os.path.exists(path):
        raise ContactEditError(f"No {what} named {name!r} in {preset_dir()}")
    try:
        with open(path) as f:
            return json.load(f)
    except (OSError, ValueError, UnicodeDecodeError) as e:
        raise ContactEditError(f"Preset {name!r} cannot be read ({type(e).__name__}: {e}): "
                               "save it again") from None


def load(name):
    data = read(name)
    check(data, name)
    return dict(data, name=name)          # messages name the preset as the library does


def check(data, name):
    """The preset's structure: a dict with a non-empty list of patch dicts,
    each with a string name (if any) and an RGB colour in [0, 1] (if any)."""
    def bad(what):
        return ContactEditError(f"Preset {name!r} is damaged ({what}): save it again")
    if not isinstance(data, dict):
        raise bad(f"it holds a {type(data).__name__}, not a dict")
    dicts = data.get("patches")
    if not isinstance(dicts, list) or not dicts:
        raise bad("no list of patches")
    if not isinstance(data.get("object", ""), str):
        raise bad("'object' is not a name")
    for i, d in enumerate(dicts):
        if not isinstance(d, dict):
            raise bad(f"patch {i} is a {type(d).__name__}, not a dict")
        if not isinstance(d.get("name", "Patch"), str):
            raise bad(f"patch {i}: the name is not a string")
        c = d.get("color")
        if c is not None and not (isinstance(c, list) and len(c) == 3 and all(
                isinstance(x, (int, float)) and not isinstance(x, bool) and 0.0 <= x <= 1.0 for x in c)):
            raise bad(f"patch {i} ({d.get('name', 'Patch')!r}): the color must be 3 numbers in [0, 1]")


def build(data, mesh, source_mesh=None, start=None, toward=None, mirror=False, scale=1.0):
    """The preset's AEPatches on ``mesh``: as saved (same mesh), or placed by
    transfer from ``source_mesh`` at ``start``/``toward`` surface points,
    lengths times ``scale`` (the objects' world-scale ratio)."""
    from ...contact_edit.ae import AEPatch
    from ...contact_edit.group import transfer_all
    name = data.get("name", "?") if isinstance(data, dict) else "?"
    check(data, name)
    dicts = data["patches"]
    if source_mesh is None and any(d.get("mesh") != mesh.fingerprint for d in dicts):
        raise ContactEditError(f"Preset '{name}' was saved on another mesh: place it "
                               "with two transfer clicks (Transfer)")
    core = []
    for i, d in enumerate(dicts):                  # every patch is built before anything is stored
        try:
            core.append(AEPatch.from_dict(d, mesh if source_mesh is None else source_mesh))
        except ContactEditError as e:
            raise ContactEditError(f"Preset '{name}', patch {i} ({d.get('name', 'Patch')!r}): {e}") from None
        except (KeyError, TypeError, ValueError, AttributeError, IndexError) as e:
            raise ContactEditError(f"Preset '{name}', patch {i} ({d.get('name', 'Patch')!r}) is damaged "
                                   f"({type(e).__name__}: {e})") from None
    if source_mesh is None:
        return core
    return transfer_all(core, mesh, start, toward, mirror=mirror, radial_scale=scale, axis_scale=scale)


def apply(obj, data, core):
    """Store the built patches on ``obj`` (after everything was built and
    reconstructed; the operator's snapshot undoes a failure in between)."""
    if len(core) != len(data["patches"]):
        raise ContactEditError(f"Preset '{data.get('name', '?')}': {len(core)} patches built for "
                               f"{len(data['patches'])} saved")
    points = [p.reconstruct() for p in core]
    uids = []                   # items are looked up again at the end: the collection grows meanwhile
    for d, p, pts in zip(data["patches"], core, points):
        color = d.get("color")
        uids.append(patches.add_patch(obj, p, d.get("name", "Patch"), points=pts,
                                      color=color if isinstance(color, list) and len(color) == 3 else None).uid)
    return [patches.find(obj, u)[1] for u in uids]
