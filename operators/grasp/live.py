# SPDX-License-Identifier: GPL-3.0-or-later
"""Live solve: while a paired patch (on the object or on the hand) is
dragged, rotated or bent, the hand re-solves at every event from the
previous pose and the viewport shows it; Esc puts the pose back.

:class:`LiveSession` reads the rig and every contact pair of the hand once,
from the stored points, when the edit starts; each :meth:`~LiveSession.update`
replaces the edited patch's points (its preview) in the pairs they belong
to and runs :class:`solvers.live.LiveSolver` (a few warm-started LM
iterations on a representative pair subset), then writes the pose."""
import numpy as np

from ...contact_edit.errors import ContactEditError
from .. import bridge
from ..store import patches
from .settings import settings


class LiveSession:
    """One live edit of the patch ``uid`` on ``obj`` (see the module doc)."""

    def __init__(self, context, obj, uids):
        from ...solvers.live import LiveSolver
        from . import solve
        s = settings(context)
        self.arm, self.hand = solve.resolve(context, "", "")
        self.rig = solve.rig_of(self.arm, self.hand)
        target = None
        rows = []
        for g, item in enumerate(self.hand.contact_edit.patches):
            other = item.paired_object
            if other is None:
                continue
            _, oit = patches.find(other, item.paired_uid)
            if oit is None:
                continue
            if target is None:
                target = other
            elif other is not target:
                raise ContactEditError("Live solve: the hand's patches are paired with more than one object")
            pi = patches.pair_indices(item)
            h = np.flatnonzero(pi >= 0)
            rows.append({"hand": (self.hand.name, item.uid), "obj": (other.name, oit.uid), "h": h, "o": pi[h],
                         "hand_pts": patches.surface_points(self.hand, item),
                         "obj_pts": patches.surface_points(other, oit), "group": g})
        if not rows:
            raise ContactEditError(f"Live solve: {self.hand.name} has no paired patches")
        self.target = target
        self.world = bridge.surface_mesh(target)
        keys = {(obj.name, u) for u in uids}
        self.rows = rows                         # every pair takes part in the solve
        if not any(r["hand"] in keys or r["obj"] in keys for r in rows):
            raise ContactEditError("Live solve: the edited patch is not paired with the hand's patches")
        self.original = bridge.get_pose(self.arm, self.rig)
        w_prior = s.weight_prior
        from ...solvers import grasp
        self.solver = LiveSolver(self.rig, self.original, length_unit=s.length_unit,
                                 weights={"distance": s.weight_distance, "normal": s.weight_normal,
                                          "prior": grasp.default_prior_weights(self.rig, w_prior)})
        self.obj_name = obj.name

    def _arrays(self, edited):
        """Pair arrays (hand faces, hand bary, object xyz, object normals,
        groups) with ``edited`` = {(object name, uid): (faces, bary)} applied."""
        hf, hb, of, ob, gr = [], [], [], [], []
        for r in self.rows:
            hp = edited.get(r["hand"], (r["hand_pts"].faces, r["hand_pts"].bary))
            op = edited.get(r["obj"], (r["obj_pts"].faces, r["obj_pts"].bary))
            if len(r["h"]) and (r["h"].max() >= len(hp[0]) or r["o"].max() >= len(op[0])):
                raise ContactEditError("Live solve: the edited patch has fewer points than its pairing")
            hf.append(hp[0][r["h"]])
            hb.append(hp[1][r["h"]])
            of.append(op[0][r["o"]])
            ob.append(op[1][r["o"]])
            gr.append(np.full(len(r["h"]), r["group"]))
        of, ob = np.concatenate(of), np.concatenate(ob)
        return (np.concatenate(hf), np.concatenate(hb), self.world.positions(of, ob),
                self.world.normals(of, ob), np.concatenate(gr))

    def update(self, members, faces, bary):
        """The edited patch (or group: ``members`` = [(uid, point count)]) now
        has points (faces, bary) on the rest mesh of the edited object:
        re-solve and write the pose.  Returns theta."""
        edited, start = {}, 0
        for uid, n in members:
            edited[(self.obj_name, uid)] = (np.asarray(faces[start:start + n], np.int64),
                                            np.asarray(bary[start:start + n], float))
            start += n
        hf, hb, q, m, groups = self._arrays(edited)
        theta = self.solver.step(hf, hb, q, m, groups=groups)
        bridge.set_pose(self.arm, self.rig, theta)
        return theta

    def cancel(self):
        """Esc: the pose at the start of the edit."""
        bridge.set_pose(self.arm, self.rig, self.solver.cancel())

    def stats(self):
        return dict(self.solver.last)


def start(context, obj, members):
    """A LiveSession when the panel's Live Solve is on and the patch is
    paired (``members`` = [(uid, count)] of the edited patch or group), else
    None; a reason it cannot run goes to the status bar, never an error."""
    if not getattr(settings(context), "live_solve", False):
        return None
    try:
        return LiveSession(context, obj, [u for u, _ in members])
    except ContactEditError as e:
        if context.workspace is not None:
            context.workspace.status_text_set(str(e))
        return None


_dials = {}


def after_dial_step(context, obj):
    """A rotate/bend disk step was stored on the active patch of ``obj``:
    follow with the hand (the session lives until :func:`end_dial`)."""
    if not getattr(settings(context), "live_solve", False):
        return
    item = patches.item_at(obj, -1)
    members, _ = patches.read_group(obj, item)
    key = (obj.name, item.uid)
    sess = _dials.get(key)
    if sess is None:
        sess = start(context, obj, [(m.uid, len(m.points)) for m in members])
        if sess is None:
            return
        _dials.clear()
        _dials[key] = sess
    pts = [patches.surface_points(obj, m) for m in members]
    try:
        sess.update([(m.uid, len(m.points)) for m in members], np.concatenate([p.faces for p in pts]),
                    np.vstack([p.bary for p in pts]))
    except ContactEditError as e:
        if context.workspace is not None:
            context.workspace.status_text_set(f"Live solve: {e}")


def end_dial():
    _dials.clear()
