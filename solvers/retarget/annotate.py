# SPDX-License-Identifier: GPL-3.0-or-later
"""Starting annotations from a skeleton (thesis 6.2.3): one axial curve per
finger and one on the palm, virtual markers at the fingertips, knuckles and
wrist.

An artist draws these with the artist tools; this module draws a first set
from bone segments so a rigged hand (or a source whose rest skeleton is
known) gets charts and markers in one click, to be edited afterwards.  A
point "on the palm side of a bone" is where a ray from the bone's segment
along its palm direction (the bone's local Z for the default hand and
Rigify; any unit vector) first leaves the skin.

Input: the skin as a :class:`SurfaceMesh` (rest pose or any pose: the
results are surface points), and per finger the chain of bone segments as
world positions (heads (k,3), tails (k,3)) and palm directions (k,3), in
the mesh's frame and units (metres).
"""
from dataclasses import dataclass

import numpy as np

from ...contact_edit.embedding import axis_through
from ...contact_edit.errors import ContactEditError
from ...contact_edit.pairing import ray_hits


@dataclass
class FingerBones:
    """One finger (or the palm): ``heads``/``tails`` (k,3) of its bones,
    base first; ``palm`` (k,3) unit palm-side directions; ``name``."""
    name: str
    heads: np.ndarray
    tails: np.ndarray
    palm: np.ndarray


JITTER = 0.03          # radians: a missed ray is retried tilted by this much (8 directions, then twice as far)


def _hit(mesh, origins, dirs, what):
    """First skin hits of rays; a ray that misses (it can slip through a
    vertex or an edge exactly on its line, e.g. a fingertip's pole) is
    retried tilted by ``JITTER`` and 2 ``JITTER`` radians in 8 directions."""
    O = np.asarray(origins, float).reshape(-1, 3)
    D = _unit(np.asarray(dirs, float).reshape(-1, 3))
    f, b, t = ray_hits(mesh, O, D)
    for i in np.flatnonzero(f < 0):
        d = D[i]
        a = np.cross(d, (1.0, 0.0, 0.0) if abs(d[0]) < 0.9 else (0.0, 1.0, 0.0))
        a /= np.linalg.norm(a)
        c = np.cross(d, a)
        phi = np.arange(8) * np.pi / 4
        tilt = np.concatenate([np.full(8, JITTER), np.full(8, 2 * JITTER)])
        side = np.cos(np.tile(phi, 2))[:, None] * a + np.sin(np.tile(phi, 2))[:, None] * c
        cand = np.cos(tilt)[:, None] * d + np.sin(tilt)[:, None] * side
        fi, bi, ti = ray_hits(mesh, np.repeat(O[i:i + 1], len(cand), 0), cand)
        ok = np.flatnonzero(fi >= 0)
        if len(ok):
            f[i], b[i] = fi[ok[0]], bi[ok[0]]
    if (f < 0).any():
        raise ContactEditError(f"No skin around {what}: is the skin around the bones?")
    return f, b


def _unit(v):
    v = np.asarray(v, float)
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def finger_axis(mesh, finger, samples=(0.35, 0.5, 0.5)):
    """The axial curve of a finger on ``mesh``: through the palm-side skin
    points at fraction ``samples[0]`` of the first bone, ``samples[1]`` of
    each middle bone and ``samples[2]`` of the last, base to tip (an
    ``contact_edit.axis.Axis``)."""
    H, T, Z = (np.asarray(a, float).reshape(-1, 3) for a in (finger.heads, finger.tails, finger.palm))
    k = len(H)
    s = np.array([samples[0]] + [samples[1]] * max(0, k - 2) + ([samples[2]] if k > 1 else []))[:k]
    origins = H + s[:, None] * (T - H)
    f, b = _hit(mesh, origins, _unit(Z), f"the {finger.name} bones")
    pts = [(int(f[i]), b[i]) for i in range(k)]
    if k == 1:                        # one bone: its base and tip sides
        o2 = H + 0.85 * (T - H)
        f2, b2 = _hit(mesh, o2, _unit(Z), f"the {finger.name} bone")
        pts.append((int(f2[0]), b2[0]))
    return axis_through(mesh, pts)


def finger_markers(mesh, finger):
    """Virtual marker points of a finger: its tip (along the last bone past
    the tail) and the back of its base knuckle (against the palm direction);
    returns (faces (2,), bary (2,3))."""
    H, T, Z = (np.asarray(a, float).reshape(-1, 3) for a in (finger.heads, finger.tails, finger.palm))
    tip_dir = _unit(T[-1] - H[-1])
    o = np.vstack([T[-1] - 0.3 * (T[-1] - H[-1]), H[0] + 0.2 * (T[0] - H[0])])
    d = np.vstack([tip_dir, -_unit(Z[0])])
    return _hit(mesh, o, d, f"the {finger.name} tip and knuckle")


def hand_annotations(mesh, fingers, palm=None):
    """{name: Axis} per finger (+ 'palm' when ``palm`` is given) and the
    marker points (faces (m,), bary (m,3), names (m,)) of the whole hand."""
    axes, mf, mb, names = {}, [], [], []
    for fb in list(fingers) + ([palm] if palm is not None else []):
        axes[fb.name] = finger_axis(mesh, fb)
        if fb is palm:
            continue
        f, b = finger_markers(mesh, fb)
        mf.append(f)
        mb.append(b)
        names += [f"{fb.name} tip", f"{fb.name} knuckle"]
    if not mf:
        raise ContactEditError("No fingers to annotate")
    return axes, (np.concatenate(mf), np.vstack(mb), names)
