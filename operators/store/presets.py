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


def save(obj, items, name):
    """Write the items' patches as preset ``name``; returns the file path."""
    data = {"name": name, "object": obj.name, "patches": [
        dict(patches.read(obj, it).to_dict(), color=list(it.color)) for it in items]}
    path = preset_path(name)
    with open(path + ".tmp", "w") as f:
        json.dump(data, f)
    os.replace(path + ".tmp", path)
    return path


def load(name):
    path = preset_path(name)
    if not os.path.exists(path):
        raise ContactEditError(f"No preset named {name!r} in {preset_dir()}")
    try:
        with open(path) as f:
            data = json.load(f)
        dicts = data["patches"]
        if not isinstance(dicts, list) or not dicts:
            raise ValueError("no patches")
    except (OSError, ValueError, KeyError, TypeError) as e:
        raise ContactEditError(f"Preset {name!r} cannot be read ({e}): save it again") from None
    return data


def build(data, mesh, source_mesh=None, start=None, toward=None, mirror=False, scale=1.0):
    """The preset's AEPatches on ``mesh``: as saved (same mesh), or placed by
    transfer from ``source_mesh`` at ``start``/``toward`` surface points,
    lengths times ``scale`` (the objects' world-scale ratio)."""
    from ...contact_edit.ae import AEPatch
    from ...contact_edit.group import transfer_all
    dicts = data["patches"]
    try:
        if source_mesh is None:
            if any(d.get("mesh") != mesh.fingerprint for d in dicts):
                raise ContactEditError(f"Preset '{data.get('name')}' was saved on another mesh: place it "
                                       "with two transfer clicks (Transfer)")
            return [AEPatch.from_dict(d, mesh) for d in dicts]
        core = [AEPatch.from_dict(d, source_mesh) for d in dicts]
    except ContactEditError:
        raise
    except (KeyError, TypeError, ValueError) as e:
        raise ContactEditError(f"Preset '{data.get('name')}' is damaged ({type(e).__name__}: {e})") from None
    return transfer_all(core, mesh, start, toward, mirror=mirror, radial_scale=scale, axis_scale=scale)


def apply(obj, data, core):
    """Store the built patches on ``obj`` (after everything was built)."""
    points = [p.reconstruct() for p in core]
    items = []
    for d, p, pts in zip(data["patches"], core, points):
        color = d.get("color")
        items.append(patches.add_patch(obj, p, d.get("name", "Patch"), points=pts,
                                       color=color if isinstance(color, list) and len(color) == 3 else None))
    return items
