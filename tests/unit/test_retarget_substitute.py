# SPDX-License-Identifier: GPL-3.0-or-later
"""Object substitution (thesis 6.3.1): contacts traced from a sphere onto a
larger sphere and onto a smaller box land on the new surface along the old
normals; points with nothing within the cutoff are dropped and counted."""
import numpy as np
import pytest
import trimesh

from contact_edit_ext.contact_edit.errors import ContactEditError
from contact_edit_ext.contact_edit.mesh import SurfaceMesh
from contact_edit_ext.solvers.retarget.contacts import SourceContacts
from contact_edit_ext.solvers.retarget.substitute import substitute


def _contacts(P, N):
    n = len(P)
    half = n // 2
    return SourceContacts([np.arange(half), np.arange(n - half)], [np.full((half, 3), 1 / 3), np.full((n - half, 3), 1 / 3)],
                          [P[:half], P[half:]], [N[:half], N[half:]], [np.zeros(half), np.zeros(n - half)])


def _sphere(r):
    s = trimesh.creation.icosphere(4, radius=r)
    return SurfaceMesh(np.asarray(s.vertices), np.asarray(s.faces))


def test_trace_moves_points_along_their_normals_onto_the_new_object():
    rng = np.random.default_rng(0)
    N = rng.normal(size=(40, 3))
    N /= np.linalg.norm(N, axis=1, keepdims=True)
    P = 0.03 * N
    for new, radius in ((_sphere(0.036), 0.036), (_sphere(0.025), 0.025)):
        out, rep = substitute(_contacts(P, N), new, cutoff=0.02)
        Q = np.concatenate(out.object_local)
        assert rep["kept"] == 40 and [len(a) for a in out.hand_faces] == [20, 20]
        r = np.linalg.norm(Q, axis=1)
        assert np.abs(r - radius).max() < 2e-4                         # on the new sphere (faceted)
        dirs = Q / r[:, None]
        assert np.abs(dirs - N).max() < 1e-9                           # along the old normals
        n = np.concatenate(out.object_normals_local)
        assert (np.einsum("ij,ij->i", n, N) > 0.99).all()              # the new outward normals


def test_far_points_are_dropped_and_bad_input_refused():
    box = trimesh.creation.box((0.02, 0.02, 0.02))
    mesh = SurfaceMesh(np.asarray(box.vertices), np.asarray(box.faces))
    P = np.array([[0.0, 0.0, 0.015], [0.0, 0.0, 0.2]])
    N = np.array([[0.0, 0.0, 1.0], [0.0, 0.0, 1.0]])
    out, rep = substitute(_contacts(P, N), mesh, cutoff=0.02)
    assert rep == {"mode": "trace", "source": 2, "kept": 1, "dropped": 1}
    assert np.allclose(np.concatenate(out.object_local), [[0.0, 0.0, 0.01]], atol=1e-9)
    with pytest.raises(ContactEditError, match="needs the original object"):
        substitute(_contacts(P, N), mesh, mode="atlas")
    with pytest.raises(ContactEditError, match="mode"):
        substitute(_contacts(P, N), mesh, mode="psychic")


def test_atlas_substitution_through_identity_charts_keeps_the_points():
    from contact_edit_ext.contact_edit.embedding import axis_through
    from contact_edit_ext.solvers.retarget.atlas import Atlas, Chart
    old = _sphere(0.03)
    a = old.closest_points([[0.0, 0.0, 0.03], [0.0, 0.03, 0.0]])
    ax = axis_through(old, [(int(a[0][0]), a[1][0]), (int(a[0][1]), a[1][1])])
    atlas = Atlas(old, old, [Chart(ax, ax, name="pole")], radius=0.05)
    rng = np.random.default_rng(1)
    f = rng.integers(0, old.n_faces, 30)
    P = old.positions(f, np.full((30, 3), 1 / 3))
    P = P[np.linalg.norm(P - [0, 0.02, 0.02], axis=1) < 0.025][:10]
    N = P / np.linalg.norm(P, axis=1, keepdims=True)
    out, rep = substitute(_contacts(P, N), old, mode="atlas", old_mesh=old, atlas=atlas)
    assert rep["kept"] == len(P)
    assert np.abs(np.concatenate(out.object_local) - P).max() < 1e-6
