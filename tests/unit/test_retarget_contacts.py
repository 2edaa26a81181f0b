# SPDX-License-Identifier: GPL-3.0-or-later
"""Tier (a): the per-frame contact extraction's fast paths (thesis 6.2.2)
give what the reference computations give: the ray pairing on the hand cut
to the faces near the contacts (inside decided by the rays) against
``contact_edit.pairing.pair_by_rays`` (fast winding number over the whole
hand), the sparse vertex normals against np.add.at, and the farthest-point
spread against a plain implementation."""
import numpy as np
import trimesh

from contact_edit_ext.contact_edit.mesh import SurfaceMesh
from contact_edit_ext.contact_edit.pairing import pair_by_rays
from contact_edit_ext.solvers.retarget import contacts


def _blob():
    """A closed, bumpy 'hand' (a 4 cm sphere, displaced) and probe points on
    a shell around it, inside and outside, with normals towards / away."""
    m = trimesh.creation.icosphere(subdivisions=4, radius=0.02)
    V = np.asarray(m.vertices, float)
    u = V / np.linalg.norm(V, axis=1, keepdims=True)
    V = V * (1.0 + 0.15 * np.sin(5 * u[:, [0]]) * np.cos(4 * u[:, [1]]))
    rng = np.random.default_rng(3)
    d = rng.normal(size=(600, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    r = rng.uniform(0.012, 0.034, 600)                     # some inside the blob, most outside
    P = d * r[:, None]
    n = -d * np.where(rng.uniform(size=600) < 0.8, 1.0, -1.0)[:, None]   # mostly facing the blob
    return V, np.asarray(m.faces, np.int64), P, n


def test_pair_near_matches_the_winding_number_pairing():
    V, F, P, n = _blob()
    cutoff = 0.008
    ref_idx, ref_f, ref_b, ref_d = pair_by_rays(P, n, SurfaceMesh(V, F), cutoff)
    e = np.linalg.norm(V[F] - V[F[:, [1, 2, 0]]], axis=2)
    idx, f, b, d = contacts.pair_near(P, n, V, F, cutoff, float(e.mean()), 2 * float(e.max()))
    assert len(ref_idx) > 200 and len(ref_idx) < len(P)    # pairs kept and dropped, both
    assert np.array_equal(idx, ref_idx) and np.array_equal(f, ref_f)
    assert np.abs(b - ref_b).max() < 1e-9 and np.abs(d - ref_d).max() < 1e-12
    # the inside points (flipped rays) are among them
    inside = np.linalg.norm(P, axis=1) < 0.015
    assert inside[idx].sum() > 20


def test_vertex_normals_and_spread_match_the_plain_versions():
    V, F, P, _ = _blob()
    n = np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]])
    N = np.zeros_like(V)
    for i in range(3):
        np.add.at(N, F[:, i], n)
    N /= np.linalg.norm(N, axis=1, keepdims=True)
    assert np.abs(contacts.vertex_normals(V, F) - N).max() < 1e-12
    inc = contacts._incidence(F, len(V))
    assert np.abs(contacts.vertex_normals(V, F, inc) - N).max() < 1e-12
    k = 50
    chosen = [0]
    dist = np.linalg.norm(P - P[0], axis=1)
    for _ in range(k - 1):
        j = int(np.argmax(dist))
        chosen.append(j)
        dist = np.minimum(dist, np.linalg.norm(P - P[j], axis=1))
    assert np.array_equal(contacts._spread(P, k), np.sort(chosen))
    assert np.array_equal(contacts._spread(P[:10], k), np.arange(10))
