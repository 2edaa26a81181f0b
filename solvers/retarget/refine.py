# SPDX-License-Identifier: GPL-3.0-or-later
"""Trajectory refinement by finite acceleration (thesis §6.2.4).

Per-frame solves occasionally jump (a contact flips to another local
minimum).  A jump shows as a large second difference.  Each round finds the
violating samples (per DOF), replaces each by linear interpolation between
its nearest valid neighbours on that DOF, re-solves the affected frames from
those seeds (frames independent: one ``resolve`` call per round), and
repeats until no sample violates or the round limit is reached.  Samples that
still violate are flagged ``invalid`` so the spline fit excludes them.

Acceleration, in the thesis authors' units (as their code measures it):
``|theta[t+1] - 2 theta[t] + theta[t-1]| * fps``, in deg/s for rotation DOFs
and in ``length_unit``/s for location DOFs (cm/s with the default 0.01 m in
a metre scene).  Note it is fps times the second difference, not fps²:
a "velocity change per frame" per second, so the authors' threshold 500
means ~4.2°/frame at 120 fps.  The first and last frames have no
second difference and never violate.

A burst of frames in a wrong minimum (a plateau) shows acceleration only at
its two edges, so a run of at most ``bridge`` frames between two violating
samples of the same DOF is treated as violating too.
"""
from dataclasses import dataclass, field

import numpy as np

from ...contact_edit import args
from ...contact_edit.errors import ContactEditError

THRESHOLD = 500.0       # deg/s (rot) or cm/s (loc), the authors' value
ROUNDS = 20             # the authors' round limit
BRIDGE = 4              # frames: good runs this short between two violations count as violating


def _kinds(kinds, D):
    k = [getattr(x, "kind", x) for x in kinds]
    if len(k) != D:
        raise ContactEditError(f"kinds has {len(k)} entries for {D} DOFs")
    bad = [x for x in k if x not in ("rot", "loc")]
    if bad:
        raise ContactEditError(f"DOF kinds must be 'rot' or 'loc', got {bad[0]!r}")
    return np.array([x == "rot" for x in k])


def _thetas(thetas):
    return args.array("thetas", thetas, (None, None), finite=False)


def acceleration(thetas, fps, kinds, length_unit=0.01):
    """(F, D) finite acceleration ``|second difference| * fps`` per sample:
    deg/s for 'rot' DOFs (thetas in radians), ``length_unit``/s for 'loc'
    DOFs (thetas in scene units; 0.01 = cm/s in metres).  Rows 0 and F-1
    are 0 (no second difference); NaN samples give NaN on their neighbours."""
    th = _thetas(thetas)
    fps = args.positive("fps", fps)
    length_unit = args.positive("length_unit", length_unit)
    F, D = th.shape
    rot = _kinds(kinds, D)
    acc = np.zeros((F, D))
    if F >= 3:
        acc[1:-1] = np.abs(th[2:] - 2.0 * th[1:-1] + th[:-2]) * fps
    scale = np.where(rot, 180.0 / np.pi, 1.0 / length_unit)
    return acc * scale


@dataclass
class Refinement:
    """The refined per-frame poses ``thetas`` (F, D); ``invalid`` (F, D)
    samples still violating after the last round (to exclude from the fit);
    ``rounds`` resolve calls made; ``history`` the violating samples per
    round (round 0 = the input); ``details`` per round: violations, frames
    re-solved and the worst acceleration."""
    thetas: np.ndarray
    invalid: np.ndarray
    rounds: int
    history: list = field(default_factory=list)
    details: list = field(default_factory=list)
    threshold: object = THRESHOLD
    length_unit: float = 0.01

    @property
    def clean(self):
        return not self.invalid.any()

    def report(self):
        """JSON-safe summary."""
        return {"clean": self.clean, "rounds": self.rounds, "invalid_samples": int(self.invalid.sum()),
                "invalid_frames": int(self.invalid.any(axis=1).sum()), "history": list(self.history),
                "details": self.details,
                "threshold": np.asarray(self.threshold, float).tolist(),
                "units": f"deg/s (rot), {self.length_unit:g} scene units/s (loc); |second difference| x fps"}


def interpolate_gaps(thetas, bad):
    """``thetas`` with each ``bad`` sample (F, D) replaced by the linear
    interpolation between the nearest good samples before and after it on
    the same DOF (the nearest one where only one side exists; kept where a
    DOF has no good sample)."""
    th = np.array(thetas, float)
    F, D = th.shape
    t = np.arange(F)
    for d in np.flatnonzero(bad.any(axis=0)):
        good = ~bad[:, d] & np.isfinite(th[:, d])
        if good.any():
            # np.interp holds the end values outside the good range
            th[bad[:, d], d] = np.interp(t[bad[:, d]], t[good], th[good, d])
    return th


def bridge_runs(bad, bridge=BRIDGE):
    """``bad`` (F, D) with every run of at most ``bridge`` good samples
    between two bad samples of the same DOF set bad too."""
    out = bad.copy()
    if bridge <= 0:
        return out
    dof, frame = np.nonzero(bad.T)                # DOF-major: sorted by DOF, then frame
    same = dof[1:] == dof[:-1]
    gap = frame[1:] - frame[:-1] - 1
    for i in np.flatnonzero(same & (gap > 0) & (gap <= bridge)):
        out[frame[i] + 1:frame[i + 1], dof[i]] = True
    return out


def violations(thetas, fps, rot, threshold, length_unit, bridge=BRIDGE):
    """((F, D) bool violating samples: acceleration above threshold or NaN,
    short runs between them bridged; (F, D) acceleration)."""
    acc = acceleration(thetas, fps, np.where(rot, "rot", "loc"), length_unit)
    return bridge_runs(~(acc <= threshold), bridge), acc


def refine(thetas, fps, kinds, resolve, threshold=THRESHOLD, rounds=ROUNDS, valid=None, length_unit=0.01,
           bridge=BRIDGE):
    """Refine per-frame poses (see the module docstring).

    ``thetas`` (F, D) rig units; ``kinds`` (D,) 'rot'/'loc' (or the rig's
    Dofs); ``resolve(frames (k,) int, seeds (k, D)) -> (k, D)`` re-solves
    those frames from the seeds; ``threshold`` scalar or (D,) (deg/s, cm/s);
    ``rounds`` the resolve-call limit; ``valid`` (F, D) bool, False for
    samples known bad beforehand (failed solves: they are interpolated and
    re-solved in the first round); ``bridge`` frames (see the module
    docstring).  Returns a :class:`Refinement`.
    """
    th = _thetas(thetas).copy()
    fps = args.positive("fps", fps)
    rounds = args.number("rounds", rounds, lo=0, hi=10_000, integer=True)
    bridge = args.number("bridge", bridge, lo=0, hi=10_000, integer=True)
    F, D = th.shape
    rot = _kinds(kinds, D)
    thr = np.broadcast_to(np.asarray(threshold, float), (D,)).copy()
    if not (np.isfinite(thr).all() and (thr > 0).all()):
        raise ContactEditError(f"threshold must be positive (deg/s, cm/s), got {threshold!r}")
    pre = np.zeros((F, D), bool)
    if valid is not None:
        v = np.asarray(valid)
        if v.shape != (F, D) or v.dtype != bool:
            raise ContactEditError(f"valid must be a (F, D) = ({F}, {D}) bool array, got {v.dtype} {v.shape}")
        pre = ~v
    details, done = [], 0
    while True:
        bad, acc = violations(th, fps, rot, thr, length_unit, bridge)
        if done == 0:
            bad |= pre | ~np.isfinite(th)
        worst = float(np.nanmax(acc)) if np.isfinite(acc).any() else float("nan")
        frames = np.flatnonzero(bad.any(axis=1))
        details.append({"round": done, "violations": int(bad.sum()), "frames": int(len(frames)),
                        "max_acceleration": worst})
        if not len(frames) or done >= rounds:
            break
        seeds = interpolate_gaps(th, bad)[frames]
        new = np.asarray(resolve(frames, seeds), float)
        if new.shape != seeds.shape:
            raise ContactEditError(f"resolve returned shape {new.shape} for {seeds.shape} seeds")
        th[frames] = new
        done += 1
    return Refinement(th, bad, done, [d["violations"] for d in details], details, threshold, length_unit)
