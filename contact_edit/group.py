# SPDX-License-Identifier: GPL-3.0-or-later
"""Hierarchical composition of AE patches (thesis 4.1.6, 4.4.4).

The members' axes are chained: member i's last point and member i+1's first
point become intermediate points of one combined axis, joined by the shortest
geodesic between them, with turning angles computed once.  Nothing of the
members is re-parameterized; :meth:`PatchGroup.ungroup` hands each member back
with its own lengths, turning angles and contact parameters untouched and only
its a_1 (point and direction) read off the combined walk.
"""
import numpy as np

from . import tangent
from .ae import AEPatch
from .axis import Axis, AxisState
from .errors import ContactEditError
from .paths import by_legs, shortest_path


def _link(mesh, a, b):
    """Geodesic legs from a to b: one shortest geodesic, or - when one shot
    cannot hit b (long paths over saddles, e.g. finger to finger) - short
    legs through waypoints of the edge-flip geodesic."""
    try:
        return shortest_path(mesh, a, b).parts
    except ContactEditError as e:
        first = e
    return by_legs(mesh, a, b, lambda pts: [leg for x, y in zip(pts[:-1], pts[1:])
                                            for leg in shortest_path(mesh, x, y, tol=0.25).parts], first)


class PatchGroup:
    """A temporary group of AE patches on one mesh that edits as one patch."""

    def __init__(self, patches):
        patches = list(patches)
        if len(patches) < 2:
            raise ContactEditError("A group needs at least two patches")
        mesh = patches[0].mesh
        if any(p.mesh is not mesh and p.mesh.fingerprint != mesh.fingerprint for p in patches):
            raise ContactEditError("Grouped patches must all lie on the same mesh")
        self.mesh = mesh
        self.members = [p.copy() for p in patches]
        self._edited = False
        lengths, turning, self.offsets = [], [], []
        n = 0
        for i, p in enumerate(self.members):
            st = p.axis_state()
            self.offsets.append(n)
            lengths.extend(p.axis.lengths.tolist())
            turning.extend(p.axis.turning.tolist())
            n += p.axis.count
            if i + 1 < len(self.members):
                q = self.members[i + 1]
                legs = _link(mesh, (st.faces[-1], st.bary[-1]), (q.axis.start_face, q.axis.start_bary))
                f0, b0, d0 = legs[0].start_dir
                # at p's last point: incoming direction -> connecting geodesic
                turning.append(float(tangent.signed_angle(
                    mesh, st.faces[-1:], st.bary[-1:], st.dirs[-1:], np.array([f0]), d0[None])[0]))
                for j, leg in enumerate(legs):
                    lengths.append(leg.length)
                    ef = np.array([leg.end_face])
                    eb = np.clip(mesh.barycentric(ef, leg.points[-1:]), 0, None)
                    eb /= eb.sum()
                    if j + 1 < len(legs):       # a waypoint: this leg's end -> the next leg
                        nf, _, nd = legs[j + 1].start_dir
                        turning.append(float(tangent.signed_angle(
                            mesh, ef, eb, leg.end_dir[None], np.array([nf]), nd[None])[0]))
                # at q's first point: connecting geodesic's end -> q's own direction
                turning.append(float(tangent.signed_angle(
                    mesh, ef, eb, legs[-1].end_dir[None], np.array([q.axis.start_face]),
                    q.axis.start_dir[None])[0]))
                n += len(legs) - 1              # the waypoints are axis points of the group
        first = self.members[0].axis
        self.axis = Axis(mesh, first.start_face, first.start_bary, first.start_dir, lengths, turning)

    @property
    def count(self):
        return sum(p.count for p in self.members)

    @property
    def pack_error(self):
        """Members' per-point pack errors (h), concatenated in member order."""
        return np.concatenate([p.pack_error for p in self.members])

    @property
    def missed(self):
        """Members' per-point miss flags, concatenated in member order."""
        return np.concatenate([p.missed for p in self.members])

    # ------------------------------------------------------------ operations (same names as AEPatch)
    def _proxy(self):
        p = AEPatch(self.mesh, self.axis, np.zeros(0, np.int64), np.zeros(0), np.zeros(0))
        return p

    def translate(self, face, bary):
        self.axis = self._proxy().translate(face, bary).axis
        self._edited = True
        return self

    def place(self, face, bary, direction):
        """Move the group's a_1 to (face, bary), its direction set from the 3D
        vector ``direction`` (see :meth:`AEPatch.place`)."""
        self.axis = self._proxy().place(face, bary, direction).axis
        self._edited = True
        return self

    def start_direction(self):
        return self._proxy().start_direction()

    def rotate(self, angle):
        self.axis = self._proxy().rotate(angle).axis
        self._edited = True
        return self

    def bend(self, k, angle):
        """Bend at combined-axis point k (member joints included)."""
        self.axis = self._proxy().bend(k, angle).axis
        self._edited = True
        return self

    def axis_points(self):
        st = self.axis.walk()
        return st.faces, st.bary

    def reconstruct(self):
        """(faces, bary) of all members' points, concatenated in member order."""
        st = self.axis.walk()
        fs, bs = [], []
        for p, off in zip(self.members, self.offsets):
            sub = self._sub_state(st, off, p.axis.count)
            f, b = p._trace_points(self.mesh, sub, p.point_r, p.point_theta)
            fs.append(f)
            bs.append(b)
        return np.concatenate(fs), np.vstack(bs)

    def transfer(self, target, start, toward, mirror=True, radial_scale=1.0, axis_scale=1.0):
        """Transfer the whole group as one patch; returns a PatchGroup on target."""
        proxy = AEPatch(self.mesh, self.axis, np.zeros(0, np.int64), np.zeros(0), np.zeros(0))
        moved = proxy.transfer(target, start, toward, mirror, radial_scale, axis_scale)
        g = PatchGroup.__new__(PatchGroup)
        g.mesh = target
        g.offsets = list(self.offsets)
        g.axis = moved.axis
        g._edited = True
        g.members = []
        for p in self.members:
            q = AEPatch(target, p.axis.copy(mesh=target, lengths=p.axis.lengths * axis_scale,
                                            turning=-p.axis.turning if mirror else p.axis.turning),
                        p.point_axis, p.point_r * radial_scale, -p.point_theta if mirror else p.point_theta,
                        p.name, p.pack_error, p.missed)
            g.members.append(q)
        return g

    def _sub_state(self, st, off, count):
        """A member's slice of the combined walk.  Its last point carries the
        combined *outgoing* direction (toward the next member); the member's
        reference there is the incoming one, so undo the joint's turning."""
        sl = slice(off, off + count)
        faces, bary, dirs = st.faces[sl].copy(), st.bary[sl].copy(), st.dirs[sl].copy()
        last = off + count - 1
        if last < self.axis.count - 1:
            f, b, d = tangent.rotate(self.mesh, faces[-1:], bary[-1:], dirs[-1:],
                                     np.array([-self.axis.turning[last - 1]]))
            faces[-1], bary[-1], dirs[-1] = f[0], b[0], d[0]
        return AxisState(faces, bary, dirs, st.hit_boundary)

    def ungroup(self):
        """The members as independent patches (their own parameters exactly;
        a_1 of each from the combined walk if the group was edited)."""
        if not self._edited:
            return [p.copy() for p in self.members]
        st = self.axis.walk()
        out = []
        for p, off in zip(self.members, self.offsets):
            q = p.copy()
            q.mesh = self.mesh
            q.axis = p.axis.copy(mesh=self.mesh, start_face=int(st.faces[off]), start_bary=st.bary[off].copy(),
                                 start_dir=st.dirs[off].copy())
            out.append(q)
        return out


def transfer_all(patches, target, start, toward, **kwargs):
    """Transfer one AE patch, or several as one group (their layout kept);
    every result carries ``pairing`` (source, target) point indices."""
    if len(patches) == 1:
        return [patches[0].transfer(target, start, toward, **kwargs)]
    moved = PatchGroup(patches).transfer(target, start, toward, **kwargs).ungroup()
    for m in moved:
        m.reconstruct()
        ok = np.flatnonzero(~m.hit_boundary)
        m.pairing = (ok, ok.copy())
    return moved
