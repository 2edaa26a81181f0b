# SPDX-License-Identifier: GPL-3.0-or-later
"""What the patch operators share: finding the object, picking a surface
point from a world point (on the posed surface), the object/patch
properties mixin."""
import bpy
from bpy.props import IntProperty, StringProperty

from ...contact_edit.errors import ContactEditError

MAX_ANGLE = 8.0 * 3.141592653589793      # rotate / bend angles (radians): four full turns either way


def get_object(context, name, what="mesh"):
    obj = bpy.data.objects.get(name) if name else context.active_object
    if name and obj is None:
        raise ContactEditError(f"No object named {name!r}")
    if obj is None or obj.type != "MESH":
        raise ContactEditError(f"Choose a {what} object")
    return obj


def edit_object(op, context, name, what="mesh"):
    """:func:`get_object`, with the object's stale patches (its mesh changed
    since they were stored) re-projected first; the re-projection is
    reported on ``op`` (a WARNING: the points moved)."""
    from ..store import patches
    obj = get_object(context, name, what)
    message = patches.refresh(obj)
    if message:
        op.report({"WARNING"}, message)
    return obj


def world_point(name, value):
    """A finite world-space point (3,) from a vector property."""
    from ...contact_edit import args
    return args.array(name, tuple(value), (3,))


def surface_point(obj, co_world, posed=None):
    """(face, bary) on ``obj``'s rest mesh under a world point on the surface
    the artist sees (the posed mesh of a skinned hand)."""
    from ..bridge.surfaces import PosedSurface
    f, b = (posed or PosedSurface(obj)).closest([co_world])
    return int(f[0]), b[0]


def world_ratio(src, tgt):
    """Scale factor that keeps a patch's world size when it moves from the
    object space of ``src`` to that of ``tgt`` (patches are intrinsic, in
    object-space lengths)."""
    from ..bridge.mesh import mean_scale
    return mean_scale(src.matrix_world) / mean_scale(tgt.matrix_world)


class OnePatch:
    """Mixin: the object and patch an operator works on."""
    object: StringProperty(name="Object", description="Mesh object (empty: the active object)")
    index: IntProperty(name="Patch", default=-1, min=-1, description="Patch index (-1: the active patch)")
