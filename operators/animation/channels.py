# SPDX-License-Identifier: GPL-3.0-or-later
"""Animated contacts in Blender (thesis 5.4.4): a stored patch's keyable
channels (``anim_*`` on ContactEditPatch, operators/store/props.py) read at
the current frame as :class:`~contact_edit.keyframes.PatchChannels`, and
the evaluated patch: ``keyframes.evaluate(read(obj, item), channels)`` —
the AE model's own translate / rotate / bend / scale applied to the stored
base state, which never changes.

Evaluated patches live in memory only, in a small cache keyed by the
object, the patch uid, a digest of its stored base and the channel values
(so playback, the frame-range solve and the overlay share the work).  A
persistent ``frame_change_post`` handler keeps :data:`DRAWN` (what the
overlay should draw for animated patches at the current frame) up to date.

Frames and units: the offset (u, v) is in the base's start frame — u
along a_1's direction, v to its left (n x direction) — in the object's
local units; angles in radians; scales are factors; weight in [0, 1].
"""
import hashlib
from collections import OrderedDict
from dataclasses import dataclass

import bpy
import numpy as np
from bpy.app.handlers import persistent

from ...contact_edit import keyframes
from ...contact_edit.errors import ContactEditError
from ..store import patches

CHANNELS = ("anim_offset", "anim_rotation", "anim_bend", "anim_radial_scale", "anim_axial_scale", "anim_weight")
PREFIX = "contact_edit.patches["
CACHE_SIZE = 64
_cache = OrderedDict()
DRAWN = {}
"""(object name, patch uid) -> (faces, bary, axis faces, axis bary) of the
animated patches whose channels are not the identity at the current frame
(rest-mesh surface points, object space)."""
STATS = {"evaluations": 0, "hits": 0, "frame_updates": 0}


@dataclass(frozen=True)
class Evaluated:
    """One patch at one frame: the evaluated AEPatch, its reconstructed
    surface points (faces (n,) int64, bary (n, 3) float64 on the object's
    rest mesh, in stored point order, so pair indices hold) and the
    channels that made it."""
    patch: object
    faces: np.ndarray
    bary: np.ndarray
    channels: keyframes.PatchChannels


def channels_of(item):
    """The item's channel values as Blender evaluated them at the current
    frame (after ``scene.frame_set``), as PatchChannels."""
    return keyframes.PatchChannels(
        offset=(float(item.anim_offset[0]), float(item.anim_offset[1])), rotation=float(item.anim_rotation),
        bend=tuple(float(x) for x in item.anim_bend), radial_scale=float(item.anim_radial_scale),
        axial_scale=float(item.anim_axial_scale), weight=float(item.anim_weight))


def _digest(item):
    """A digest of the stored base state (axis, points, topology)."""
    h = hashlib.blake2b(digest_size=16)
    h.update(item.axis_json.encode())
    h.update(item.fingerprint.encode())
    for name, dt in (("axis_index", np.int32), ("r", np.float32), ("theta", np.float32)):
        a = np.empty(len(item.points), dt)
        item.points.foreach_get(name, a)
        h.update(a.tobytes())
    return h.hexdigest()


def _key(obj, item, ch):
    return (obj.name_full, int(item.uid), _digest(item), ch.offset, ch.rotation, ch.bend, ch.radial_scale,
            ch.axial_scale)


def evaluated(obj, item, channels=None):
    """The :class:`Evaluated` patch of ``item`` on ``obj`` with ``channels``
    (default: the values at the current frame).  A channel set the patch
    cannot take (a bend at an axis point it does not have, an offset that
    runs off the mesh) is a ContactEditError naming the patch."""
    ch = channels_of(item) if channels is None else channels
    key = _key(obj, item, ch)
    hit = _cache.get(key)
    if hit is not None:
        _cache.move_to_end(key)
        STATS["hits"] += 1
        return Evaluated(hit.patch, hit.faces, hit.bary, ch)        # the weight is not part of the key
    base = patches.read(obj, item)
    try:
        p = keyframes.evaluate(base, ch)
        f, b = p.reconstruct()
    except ContactEditError as e:
        msg = str(e)
        raise ContactEditError(msg if item.name in msg else f"Patch '{item.name}' on {obj.name}: {msg}") from None
    out = Evaluated(p, np.asarray(f, np.int64), np.asarray(b, float), ch)
    _cache[key] = out
    STATS["evaluations"] += 1
    while len(_cache) > CACHE_SIZE:
        _cache.popitem(last=False)
    return out


@persistent
def clear_cache(*_args):
    _cache.clear()
    DRAWN.clear()


# ---------------------------------------------------------------- which patches are animated
def patch_index(data_path):
    """(patch index, property) of a ``contact_edit.patches[i].prop`` path, or None."""
    if not data_path.startswith(PREFIX):
        return None
    rest = data_path[len(PREFIX):]
    i, sep, tail = rest.partition("].")
    if not sep or not i.isdigit():
        return None
    return int(i), tail


def animated_indices(obj):
    """Indices of ``obj``'s patches with an F-curve on one of their channels."""
    from .remap import object_fcurves
    out = set()
    for fc in object_fcurves(obj):
        hit = patch_index(fc.data_path)
        if hit is not None and hit[1] in CHANNELS:
            out.add(hit[0])
    return out


def key_frames(obj, indices=None):
    """Frames (sorted floats) holding a key on a patch channel of ``obj``
    (only the patches in ``indices`` when given)."""
    from .remap import object_fcurves
    frames = set()
    for fc in object_fcurves(obj):
        hit = patch_index(fc.data_path)
        if hit is None or hit[1] not in CHANNELS or (indices is not None and hit[0] not in indices):
            continue
        co = np.empty(2 * len(fc.keyframe_points), np.float32)
        fc.keyframe_points.foreach_get("co", co)
        frames.update(float(x) for x in co[0::2])
    return sorted(frames)


# ---------------------------------------------------------------- the overlay's view of the frame
def drawn(obj, item):
    """(faces, bary, axis faces, axis bary) the overlay should draw for
    ``item`` at the current frame, or None (draw the stored points)."""
    return DRAWN.get((obj.name_full, int(item.uid)))


def refresh_drawn(scene):
    """Recompute :data:`DRAWN` for every animated patch in ``scene`` (never
    raises: a patch that cannot be evaluated draws its stored state)."""
    DRAWN.clear()
    for obj in scene.objects:
        if obj.type != "MESH" or not len(obj.contact_edit.patches) or obj.animation_data is None:
            continue
        for i in sorted(animated_indices(obj)):
            if i >= len(obj.contact_edit.patches):
                continue
            item = obj.contact_edit.patches[i]
            ch = channels_of(item)
            if ch.is_identity:
                continue
            try:
                ev = evaluated(obj, item, ch)
                af, ab = ev.patch.axis_points()
            except Exception:                  # never raise in a frame handler
                continue
            DRAWN[(obj.name_full, int(item.uid))] = (ev.faces, ev.bary, np.asarray(af), np.asarray(ab))
    STATS["frame_updates"] += 1


@persistent
def _frame_changed(scene, *_args):
    if bpy.app.background:                     # no overlay to feed (a frame-range solve evaluates its own)
        return
    try:
        refresh_drawn(scene)
    except Exception:                          # pragma: no cover - never break playback
        return
    wm = bpy.context.window_manager
    for win in (wm.windows if wm is not None else ()):
        for area in win.screen.areas:
            if area.type == "VIEW_3D":
                area.tag_redraw()


def register():
    bpy.app.handlers.frame_change_post.append(_frame_changed)
    for h in (bpy.app.handlers.load_post, bpy.app.handlers.undo_post, bpy.app.handlers.redo_post):
        h.append(clear_cache)


def unregister():
    for h in (bpy.app.handlers.frame_change_post, bpy.app.handlers.load_post, bpy.app.handlers.undo_post,
              bpy.app.handlers.redo_post):
        for fn in (_frame_changed, clear_cache):
            if fn in h:
                h.remove(fn)
    clear_cache()
