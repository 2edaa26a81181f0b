# SPDX-License-Identifier: GPL-3.0-or-later
"""Contact making and breaking over time for the Boundary model (thesis
4.2.4, Fig. 4.5): :class:`BoundaryTrack`, a time-indexed indicator with
keyframes of any number of loops (the same number in consecutive keys)."""
from . import args
from .boundary import BoundaryPatch
from .errors import ContactEditError


class BoundaryTrack:
    """Contact making and breaking over time (4.2.4): keyframes
    [(time, BoundaryPatch)], a time-indexed indicator (on from ``make`` to
    ``break_``), growth from the root before the first key and shrinking
    toward the root after the last one.  Keys may have any number of loops
    (the same number in consecutive keys)."""

    def __init__(self, keys, make=None, break_=None):
        if not keys:
            raise ContactEditError("A contact track needs at least one keyframe")
        self.keys = sorted(((args.number("key time", t), p) for t, p in keys), key=lambda kv: kv[0])
        if not all(isinstance(p, BoundaryPatch) for _, p in self.keys):
            raise ContactEditError("Every keyframe of a contact track must be a BoundaryPatch")
        for (_, p), (_, q) in zip(self.keys[:-1], self.keys[1:]):
            if p.n_loops != q.n_loops:
                raise ContactEditError(f"Consecutive keyframes need the same number of boundary loops "
                                       f"({p.n_loops} vs {q.n_loops})")
        self.make = self.keys[0][0] if make is None else args.number("make", make)
        self.break_ = self.keys[-1][0] if break_ is None else args.number("break_", break_)
        if not self.make <= self.keys[0][0] <= self.keys[-1][0] <= self.break_:
            raise ContactEditError("make <= first key <= last key <= break is required")

    def active(self, t):
        """The indicator: is the contact present at time t?"""
        return self.make <= float(t) <= self.break_ and not (
            float(t) == self.break_ and self.break_ > self.keys[-1][0])

    def at(self, t):
        """The area at time t (None when the indicator is off)."""
        t = args.number("t", t)
        if not self.active(t):
            return None
        (t0, p0), (t1, p1) = self.keys[0], self.keys[-1]
        if t < t0:
            return p0.grown((t - self.make) / (t0 - self.make))
        if t > t1:
            return p1.grown((self.break_ - t) / (self.break_ - t1))
        for (ta, pa), (tb, pb) in zip(self.keys[:-1], self.keys[1:]):
            if ta <= t <= tb:
                return BoundaryPatch.interpolate(pa, pb, 0.0 if tb == ta else (t - ta) / (tb - ta))
        return p1.copy()
