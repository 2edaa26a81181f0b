# SPDX-License-Identifier: GPL-3.0-or-later
"""Animated contacts (thesis 5.4.4): a patch's keyable channels applied to a
stored base state by the AE model's own operations.

An animated patch is a base :class:`~.ae.AEPatch` (the state the artist
drew) plus :class:`PatchChannels`, plain floats an animation system can key
and interpolate (Blender's F-curves): at each frame the evaluated channel
values are applied to the base by :func:`evaluate` — translate (a geodesic
offset of a_1, its direction parallel-transported), rotate about a_1, bend
at each intermediate axis point, scale radially (lambda_s) and along the axis
(lambda_a).  Never a blend of point positions: the result is always a valid
AE state on the surface, so a keyed rotation from 0 to a is exactly
``rotate(a t)`` at every frame.  Two keys that hold *different* states (a new
contact set between keys) are interpolated by :meth:`AEPatch.interpolate`
instead (:func:`between`).

Frames and units: the offset is in the base's start frame — ``u`` along
a_1's direction, ``v`` along n x direction (n the outward surface normal at
a_1) — in mesh units (metres in a default scene), traced as one straightest
geodesic of length |(u, v)|; angles in radians, CCW about the normal;
scales are factors (1 = as drawn); ``weight`` in [0, 1] is the patch's
activity (0 = released: the solver ignores its pairs)."""
from dataclasses import dataclass, field, replace

import numpy as np

from . import args, tangent
from .ae import AEPatch
from .errors import ContactEditError
from .geodesics import trace


@dataclass(frozen=True)
class PatchChannels:
    """The keyable channels of one animated patch (the identity by default)."""
    offset: tuple = (0.0, 0.0)            # (u, v), mesh units, base start frame
    rotation: float = 0.0                 # radians about a_1, CCW about the normal
    bend: tuple = ()                      # radians added at axis points 1..m-2 (missing = 0)
    radial_scale: float = 1.0             # lambda_s: every contact point's r
    axial_scale: float = 1.0              # lambda_a: every axis segment
    weight: float = 1.0                   # activity in [0, 1]

    def checked(self, n_axis):
        """Validated copy; ``bend`` padded to the axis' m - 2 intermediate points."""
        off = args.array("offset", self.offset, (2,))
        if not np.isfinite(off).all():
            raise ContactEditError("The patch offset must be two finite numbers")
        bend = np.zeros(max(n_axis - 2, 0))
        b = np.asarray(self.bend, float).reshape(-1)
        if len(b) > len(bend):
            if np.any(b[len(bend):] != 0.0):
                raise ContactEditError(f"The patch has {len(bend)} bend points but {len(b)} bend angles are keyed")
            b = b[:len(bend)]
        bend[:len(b)] = b
        if not np.isfinite(bend).all():
            raise ContactEditError("Bend angles must be finite numbers")
        return replace(self, offset=(float(off[0]), float(off[1])),
                       rotation=float(args.number("rotation", self.rotation)),
                       bend=tuple(float(x) for x in bend),
                       radial_scale=float(args.scale("radial_scale", self.radial_scale)),
                       axial_scale=float(args.scale("axial_scale", self.axial_scale)),
                       weight=float(args.number("weight", self.weight, lo=0.0, hi=1.0)))

    @property
    def is_identity(self):
        return (self.offset == (0.0, 0.0) and self.rotation == 0.0 and not any(self.bend)
                and self.radial_scale == 1.0 and self.axial_scale == 1.0)


def offset_point(patch, offset):
    """The surface point (face, bary) and the transported direction reached
    from a_1 by the tangent offset (u, v) (mesh units, a_1's frame)."""
    u, v = (float(x) for x in offset)
    ax = patch.axis
    f0, b0, d0 = np.array([ax.start_face]), ax.start_bary[None], ax.start_dir[None]
    dist = float(np.hypot(u, v))
    if dist == 0.0:
        return int(f0[0]), b0[0].copy()
    f, b, d = tangent.rotate(patch.mesh, f0, b0, d0, np.array([np.arctan2(v, u)]))
    res = trace(patch.mesh, f, b, d, np.array([dist]))
    if bool(np.asarray(res.hit_boundary).reshape(-1)[0]):
        raise ContactEditError(f"Patch {patch.name!r}: the keyed offset ({u:.4g}, {v:.4g}) runs off the mesh")
    return int(res.faces[0]), np.asarray(res.bary[0], float)


def evaluate(base, channels):
    """The patch at one frame: ``channels`` applied to a copy of ``base``
    (which is not changed), in the order translate, rotate, bend, scale."""
    if not isinstance(base, AEPatch):
        raise ContactEditError("Animated contacts need an AE patch (convert the patch to AE first)")
    if not isinstance(channels, PatchChannels):
        raise ContactEditError("channels must be PatchChannels")
    ch = channels.checked(base.axis.count)
    p = base.copy()
    if ch.offset != (0.0, 0.0):
        f, b = offset_point(base, ch.offset)
        p.translate(f, b)
    if ch.rotation != 0.0:
        p.rotate(ch.rotation)
    for k, a in enumerate(ch.bend, start=1):
        if a != 0.0:
            p.bend(k, a)
    if ch.axial_scale != 1.0:
        p.axis = p.axis.copy(lengths=p.axis.lengths * ch.axial_scale)
    if ch.radial_scale != 1.0:
        p.point_r = p.point_r * ch.radial_scale
    return p


def between(a, b, t):
    """Two keys holding different states of one patch (same axis and point
    counts), at fraction ``t`` in [0, 1]: the AE model's interpolation."""
    return AEPatch.interpolate(a, b, t)


@dataclass
class Track:
    """One patch's animation as plain keys (for scripts and tests; in
    Blender the channels are F-curves): ``keys`` frame -> PatchChannels,
    interpolated linearly per channel between keys and held outside them."""
    base: AEPatch
    keys: dict = field(default_factory=dict)

    def channels_at(self, frame):
        if not self.keys:
            return PatchChannels()
        frames = sorted(self.keys)
        frame = float(frame)
        if frame <= frames[0]:
            return self.keys[frames[0]]
        if frame >= frames[-1]:
            return self.keys[frames[-1]]
        i = int(np.searchsorted(frames, frame, side="right"))
        f0, f1 = frames[i - 1], frames[i]
        t = (frame - f0) / (f1 - f0)
        return lerp(self.keys[f0], self.keys[f1], t)

    def at(self, frame):
        return evaluate(self.base, self.channels_at(frame))


def lerp(a, b, t):
    """Channel-wise linear blend of two PatchChannels (what linear F-curves give)."""
    n = max(len(a.bend), len(b.bend))
    ba = np.pad(np.asarray(a.bend, float), (0, n - len(a.bend)))
    bb = np.pad(np.asarray(b.bend, float), (0, n - len(b.bend)))
    mix = lambda x, y: (1.0 - t) * x + t * y  # noqa: E731
    return PatchChannels(offset=tuple(mix(np.asarray(a.offset, float), np.asarray(b.offset, float))),
                         rotation=mix(a.rotation, b.rotation), bend=tuple(mix(ba, bb)),
                         radial_scale=mix(a.radial_scale, b.radial_scale),
                         axial_scale=mix(a.axial_scale, b.axial_scale), weight=mix(a.weight, b.weight))
