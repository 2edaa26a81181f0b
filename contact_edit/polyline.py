# SPDX-License-Identifier: GPL-3.0-or-later
"""Arc-length resampling and subdivision of 3D polylines (paint strokes, boundary loops)."""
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


def densify(P, step):
    """Points on the open polyline P (k, 3) at most ``step`` apart, P's own
    vertices included (the polyline is unchanged, only subdivided), and the
    segment of P each point lies on: (points (n, 3), segment (n,) int64).
    A single point is returned as is, on segment 0."""
    P = np.asarray(P, float).reshape(-1, 3)
    if len(P) < 2:
        return P.copy(), np.zeros(len(P), np.int64)
    seg = np.linalg.norm(np.diff(P, axis=0), axis=1)
    pieces = np.maximum(1, np.ceil(seg / float(step)).astype(np.int64))
    j = np.repeat(np.arange(len(seg)), pieces)
    t = (np.arange(len(j)) - np.repeat(np.cumsum(pieces) - pieces, pieces)) / pieces[j]
    Q = P[j] + t[:, None] * (P[j + 1] - P[j])
    return np.vstack([Q, P[-1:]]), np.append(j, len(seg) - 1)
