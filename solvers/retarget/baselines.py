# SPDX-License-Identifier: GPL-3.0-or-later
"""The contact-free baselines of thesis 6.3.2, as :class:`RetargetProblem`
variants solved by the same passes (``passes.pass2`` from the same root
seeds), so they share our root, per-frame independence and smoothing.

* :func:`fingertip_problem` — fingertip keypoint IK [Qin et al. 2022]:
  markers at the target fingertips track the source fingertips, no contact
  term (lambda_C = 0); the table and the prior stay.
* :func:`dexpilot_problem` — DexPilot's task-space key vectors [Handa et al.
  2019], following the dex-retargeting project's description (MIT; read,
  not copied): vectors from each non-thumb fingertip to the thumb tip (S1),
  between non-thumb fingertip pairs (S2) and from the palm to every
  fingertip.  An S1 vector whose source length is below ``project_dist``
  (3 cm) is *projected* — its target shrinks to ``eta1`` (1e-4 m) along its
  direction, weight 200 — until it grows beyond ``escape_dist`` (5 cm)
  (hysteresis over the frames in order); an S2 vector is projected when
  both its fingers are projected with the thumb and it is shorter than
  ``project_dist``: target length ``eta2`` (3 cm), weight 400.  Other
  finger vectors weigh 1, palm vectors 10 (dex-retargeting's choice);
  unprojected targets are the source vectors times ``scaling``.  We keep
  DexPilot's squared distances (dex-retargeting uses a Huber loss) and our
  prior instead of its pull to the zero pose.

Both lock the root DOFs (``lock_root``): the thesis gives the baselines the
root ("ground truth root joint estimation"); pass the root trajectory as
``pass2``'s seeds.  Fingertip inputs: ``source_tips`` (F, k, 3) world
positions of the source fingertips per frame (thumb first for DexPilot),
``tip_faces``/``tip_bary`` (k,) the corresponding target rest-skin points.
"""
import numpy as np

from ...contact_edit import args
from ...contact_edit.errors import ContactEditError
from .problem import FrameContacts, KeyVectors

PROJECT_DIST = 0.03
ESCAPE_DIST = 0.05
ETA1 = 1e-4
ETA2 = 0.03
WEIGHT_S1, WEIGHT_S2, WEIGHT_PALM = 200.0, 400.0, 10.0


def _tips(problem, source_tips, tip_faces, tip_bary):
    F = problem.n_frames
    tip_faces = np.reshape(tip_faces, -1)
    k = len(tip_faces)
    if k < 2:
        raise ContactEditError("The baselines need at least two fingertips")
    src = args.array("source_tips", source_tips, (F, k, 3))
    return src, tip_faces, args.array("tip_bary", tip_bary, (k, 3))


def _locked(problem, lock_root):
    return problem.root_dofs if args.flag("lock_root", lock_root) else None


def fingertip_problem(problem, source_tips, tip_faces, tip_bary, lock_root=True):
    """Fingertip keypoint IK: the problem's markers replaced by the tips, no
    contacts."""
    src, tf, tb = _tips(problem, source_tips, tip_faces, tip_bary)
    F = problem.n_frames
    return problem.variant(marker_faces=tf, marker_bary=tb, marker_xyz=src, marker_weights=np.ones(len(tf)),
                           contacts=[FrameContacts.empty() for _ in range(F)], key_vectors=None,
                           locked=_locked(problem, lock_root))


def key_vector_pairs(k):
    """(origin, task) point indices of DexPilot's key vectors for k
    fingertips (1..k, thumb = 1) and the palm (0): S1 (finger -> thumb), S2
    (finger pairs), palm -> tips; and the sizes of S1 and S2."""
    s1 = [(i, 1) for i in range(2, k + 1)]
    s2 = [(j, i) for i in range(2, k + 1) for j in range(i + 1, k + 1)]
    palm = [(0, i) for i in range(1, k + 1)]
    pairs = np.array(s1 + s2 + palm, np.int64)
    return pairs[:, 0], pairs[:, 1], len(s1), len(s2)


def hand_scale(source_tips, source_palm, target_tips, target_palm):
    """A DexPilot ``scaling``: the target's rest palm-to-tip length over the
    source's longest (most extended) one, both as means over the fingers."""
    s = np.linalg.norm(np.asarray(source_tips) - np.asarray(source_palm)[:, None, :], axis=2).mean(axis=1).max()
    t = np.linalg.norm(np.asarray(target_tips) - np.asarray(target_palm)[None, :], axis=1).mean()
    return float(t / s)


def dexpilot_targets(vectors, n1, n2, scaling=1.0, project_dist=PROJECT_DIST, escape_dist=ESCAPE_DIST,
                     eta1=ETA1, eta2=ETA2):
    """Target vectors (F, K, 3) and weights (F, K) from the source key
    vectors (F, K, 3) (S1, S2, palm blocks of sizes n1, n2, rest), with the
    projection hysteresis run over the frames in order."""
    V = np.asarray(vectors, float)
    F, K, _ = V.shape
    d = np.linalg.norm(V, axis=2)
    proj1 = np.zeros((F, n1), bool)
    state = np.zeros(n1, bool)
    for f in range(F):
        state = (d[f, :n1] < project_dist) | (state & (d[f, :n1] <= escape_dist))
        proj1[f] = state
    # S2 pair (j, i) is projected when both i and j are projected with the thumb
    k = n1 + 1
    s2 = [(j, i) for i in range(2, k + 1) for j in range(i + 1, k + 1)]
    proj2 = np.zeros((F, n2), bool)
    for n, (j, i) in enumerate(s2):
        proj2[:, n] = proj1[:, i - 2] & proj1[:, j - 2] & (d[:, n1 + n] <= project_dist)
    T = V * scaling
    W = np.ones((F, K))
    unit = V / (d[:, :, None] + 1e-9)
    T[:, :n1] = np.where(proj1[:, :, None], unit[:, :n1] * eta1, T[:, :n1])
    T[:, n1:n1 + n2] = np.where(proj2[:, :, None], unit[:, n1:n1 + n2] * eta2, T[:, n1:n1 + n2])
    W[:, :n1] = np.where(proj1, WEIGHT_S1, 1.0)
    W[:, n1:n1 + n2] = np.where(proj2, WEIGHT_S2, 1.0)
    W[:, n1 + n2:] = WEIGHT_PALM
    return T, W


def dexpilot_problem(problem, source_tips, source_palm, tip_faces, tip_bary, palm_face, palm_bary,
                     scaling=1.0, lock_root=True, **projection):
    """DexPilot key vectors: no markers, no contacts; ``source_palm`` (F, 3)
    the source palm point per frame, ``palm_face``/``palm_bary`` its target
    rest-skin point; ``projection``: project_dist, escape_dist, eta1, eta2."""
    src, tf, tb = _tips(problem, source_tips, tip_faces, tip_bary)
    F, k = src.shape[:2]
    palm = args.array("source_palm", source_palm, (F, 3))
    scaling = args.scale("scaling", scaling)
    pts = np.concatenate([palm[:, None, :], src], axis=1)              # (F, k+1, 3): palm, tips
    faces = np.concatenate([np.reshape(palm_face, -1), tf]).astype(np.int64)
    bary = np.vstack([np.reshape(palm_bary, (1, 3)), tb])
    origin, task, n1, n2 = key_vector_pairs(k)
    T, W = dexpilot_targets(pts[:, task] - pts[:, origin], n1, n2, scaling, **projection)
    kv = KeyVectors(faces[origin], bary[origin], faces[task], bary[task], T, W)
    return problem.variant(marker_faces=np.zeros(0, np.int64), marker_bary=np.zeros((0, 3)),
                           marker_xyz=np.zeros((F, 0, 3)), marker_weights=np.zeros(0),
                           contacts=[FrameContacts.empty() for _ in range(F)], key_vectors=kv,
                           locked=_locked(problem, lock_root))


# ----------------------------------------------- baselines from our own markers
def marker_rows(problem, rows):
    """Source positions (F, k, 3) and target rest-skin points (faces (k,),
    bary (k, 3)) of the problem's marker rows ``rows`` (k,)."""
    rows = args.indices("marker rows", np.reshape(rows, -1), len(problem.marker_faces), "markers")
    return problem.marker_xyz[:, rows], problem.marker_faces[rows], problem.marker_bary[rows]


def fingertip_from_markers(problem, tip_rows, lock_root=True):
    """:func:`fingertip_problem` on the problem's own tip markers (rows
    ``tip_rows``): the same source and target points our solve sees."""
    src, tf, tb = marker_rows(problem, tip_rows)
    return fingertip_problem(problem, src, tf, tb, lock_root=lock_root)


def dexpilot_from_markers(problem, tip_rows, palm_row, lock_root=True, **projection):
    """:func:`dexpilot_problem` on the problem's markers: fingertips
    ``tip_rows`` (thumb first), the palm point ``palm_row`` (a marker on the
    palm or the back of the hand); ``scaling`` by :func:`hand_scale` from
    the target's rest skin."""
    if len(np.reshape(tip_rows, -1)) < 2:
        raise ContactEditError("DexPilot needs at least two fingertips (the thumb first)")
    src, tf, tb = marker_rows(problem, tip_rows)
    palm, pf, pb = marker_rows(problem, [palm_row])
    rig = problem.rig
    rest = rig.binding(np.concatenate([pf, tf]), np.vstack([pb, tb])).X
    scaling = hand_scale(src, palm[:, 0], rest[1:], rest[0])
    return dexpilot_problem(problem, src, palm[:, 0], tf, tb, pf[0], pb[0], scaling=scaling,
                            lock_root=lock_root, **projection)


def smoothed(problem, root_thetas, n_control, lower=None, upper=None, threshold=500.0, rounds=20, workers=1):
    """A baseline's motion with our smoothing (thesis 6.3.2: the same root,
    the same refinement and spline fit): pass 2 from ``root_thetas`` (F, D),
    the finite-acceleration refinement, the bounded B-spline; returns
    (fitted (F, D), pass-2 thetas (F, D), the ``refine.Refinement``)."""
    from . import passes, refine, spline
    p2 = passes.pass2(problem, root_thetas, workers=workers)
    kinds = [d.kind for d in problem.rig.dofs]
    ref = refine.refine(p2, problem.fps, kinds, lambda fr, seeds: passes.resolve(problem, fr, seeds),
                        threshold=threshold, rounds=rounds)
    n = min(int(n_control), max(4, problem.n_frames))
    sp = spline.fit(ref.thetas, n, lower, upper, mask=~ref.invalid)
    return sp.evaluate(np.arange(problem.n_frames)), p2, ref
