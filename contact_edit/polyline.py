# SPDX-License-Identifier: GPL-3.0-or-later
"""Arc-length resampling of 3D polylines (paint strokes, boundary loops)."""
import numpy as np


def length(P, closed=False):
    """Total length of the polyline P (k, 3) (closing segment included if ``closed``)."""
    Q = np.vstack([P, P[:1]]) if closed else np.asarray(P, float)
    return float(np.linalg.norm(np.diff(Q, axis=0), axis=1).sum())


def resample(P, n, closed=False):
    """n points evenly spaced by arc length along P (k, 3), from its first
    point; an open polyline keeps both ends, a closed loop does not repeat
    its start.  A single point is returned as is."""
    P = np.asarray(P, float).reshape(-1, 3)
    if len(P) < 2:
        return P.copy()
    Q = np.vstack([P, P[:1]]) if closed else P
    seg = np.linalg.norm(np.diff(Q, axis=0), axis=1)
    cum = np.concatenate([[0.0], np.cumsum(seg)])
    s = np.linspace(0.0, cum[-1], int(n), endpoint=not closed)
    j = np.clip(np.searchsorted(cum, s, side="right") - 1, 0, len(seg) - 1)
    w = np.where(seg[j] > 0, (s - cum[j]) / np.where(seg[j] > 0, seg[j], 1.0), 0.0)
    return Q[j] + w[:, None] * (Q[j + 1] - Q[j])
