# SPDX-License-Identifier: GPL-3.0-or-later
"""The GRAB-derived .npz format: written in both rotation conventions by our
generator, read back with the sign chosen by the contact gap."""
import numpy as np
import pytest

from contact_edit_ext.contact_edit.errors import ContactEditError
from contact_edit_ext.solvers.retarget import grab


def synthetic(F=30, V=300, N=400, seed=0, rest_frame=False):
    """An object (N local vertices), its rigid motion, and a hand whose
    first vertices touch the object's contact vertices on contact frames."""
    rng = np.random.default_rng(seed)
    obj = rng.normal(size=(N, 3)) * [0.04, 0.03, 0.05]
    rv = rng.normal(size=(F, 3)) * 0.8
    M = np.tile(np.eye(4), (F, 1, 1))
    M[:, :3, :3] = grab.rotation_matrices(rv)
    M[:, :3, 3] = rng.normal(size=(F, 3)) * 0.2 + [0.3, -0.1, 0.9]
    hand = rng.normal(size=(F, V, 3)) * 0.05 + M[:, None, :3, 3] + [0.15, 0.0, 0.0]
    contacts, hand_c = [], []
    for f in range(F):
        if f % 3 == 0:
            contacts.append(np.zeros(0, np.int64))
            hand_c.append(np.zeros(0, np.int64))
            continue
        c = rng.choice(N, 40, replace=False)
        P = obj[c] @ M[f, :3, :3].T + M[f, :3, 3]
        hand[f, :40] = P + rng.normal(size=(40, 3)) * 0.0005
        contacts.append(c)
        hand_c.append(np.arange(40))
    if rest_frame:
        hand[0] = rng.normal(size=(V, 3)) * 0.05 + [2.0, 2.0, 2.0]
    return obj, M, hand, contacts, hand_c


@pytest.mark.parametrize("convention, right", [("row", "-"), ("column", "+")])
def test_both_conventions_read_back_with_the_right_sign(tmp_path, convention, right):
    obj, M, hand, contacts, hand_c = synthetic()
    T = np.tile(np.eye(4), (len(M), 1, 1))
    T[:, :3, :3] = grab.rotation_matrices([0.0, 0.0, 0.3])
    T[:, :3, 3] = [0.1, 0.2, 0.7]
    values = [np.linspace(0, 1, len(c)) for c in contacts]
    path = tmp_path / f"seq_{convention}.npz"
    grab.write_grab(path, hand, M, contacts, table_matrices=T, table_half_extents=[0.5, 0.3, 0.02],
                    object_contact_values=values, hand_contacts=hand_c, convention=convention)
    with np.load(path) as z:                      # the real format: every array flat, numFrames 0-d
        assert z["numFrames"].shape == () and z["numFrames"].dtype == np.int64
        assert all(z[k].ndim == 1 for k in z.files if k != "numFrames")
        assert z["handVertices"].dtype == np.float32
        assert z["contactFrames"].dtype == np.uint16 and z["objectContactLocations"].dtype == np.uint32
    seq = grab.read_grab(path, obj, sign="auto")
    assert seq.sign == right
    wrong = "+" if right == "-" else "-"
    assert seq.gap[right] < 1e-3 < seq.gap[wrong]
    assert np.abs(seq.object_matrices - M).max() < 1e-6
    assert np.abs(seq.table_matrices - T).max() < 1e-6
    assert np.allclose(seq.table_half_extents, [0.5, 0.3, 0.02])
    assert np.abs(seq.hand_vertices - hand).max() < 1e-6
    assert seq.fps == 120.0 and seq.n_frames == len(M)
    for f in range(len(M)):
        assert np.array_equal(seq.object_contacts[f], contacts[f])
        assert np.array_equal(seq.hand_contacts[f], hand_c[f])
        assert np.allclose(seq.object_contact_values[f], values[f], atol=1e-6)
    assert np.array_equal(seq.contact_frames, [f for f in range(len(M)) if f % 3])
    # the override applies the other sign (and says how far apart the contacts are then)
    forced = grab.read_grab(path, obj, sign=wrong)
    assert forced.sign == wrong and list(forced.gap) == [wrong]
    assert abs(forced.gap[wrong] - seq.gap[wrong]) < 1e-12
    R = M[:, :3, :3]
    assert np.abs(forced.object_matrices[:, :3, :3] - R.transpose(0, 2, 1)).max() < 1e-6


def test_sign_undecidable_without_object_rotation(tmp_path):
    obj, M, hand, contacts, _ = synthetic()
    M[:, :3, :3] = np.eye(3)                       # the object never turns: both signs fit
    for f, c in enumerate(contacts):
        hand[f, :len(c)] = obj[c] + M[f, :3, 3]
    grab.write_grab(tmp_path / "still.npz", hand, M, contacts, convention="column")
    seq = grab.read_grab(tmp_path / "still.npz", obj)
    assert seq.sign == "-" and seq.gap["+"] == seq.gap["-"]
    assert any("same contact gap" in n for n in seq.notes)
    assert np.abs(seq.object_matrices - M).max() < 1e-6


def test_rest_frame_dropped_only_when_it_is_one(tmp_path):
    obj, M, hand, contacts, _ = synthetic(rest_frame=True)
    path = tmp_path / "rest.npz"
    grab.write_grab(path, hand, M, contacts)
    kept = grab.read_grab(path, obj)
    assert kept.n_frames == len(M) and kept.dropped == []
    seq = grab.read_grab(path, obj, drop_rest_frame=True)
    assert seq.dropped == [0] and seq.n_frames == len(M) - 1
    assert np.abs(seq.object_matrices - M[1:]).max() < 1e-6
    assert np.array_equal(seq.contact_frames, [f - 1 for f in range(1, len(M)) if f % 3])
    assert any("dropped" in n for n in seq.notes)
    # frame 0 near the object (no contacts): kept, and the note says why
    _, _, hand2, _, _ = synthetic()
    grab.write_grab(path, hand2, M, contacts)
    near = grab.read_grab(path, obj, drop_rest_frame=True)
    assert near.dropped == [] and any("frame 0 kept" in n and "cm from the object" in n for n in near.notes)
    # frame 0 with contacts: kept
    c0 = [contacts[1]] + contacts[1:]
    grab.write_grab(path, hand2, M, c0)
    touching = grab.read_grab(path, obj, drop_rest_frame=True)
    assert touching.dropped == [] and any("contacts" in n for n in touching.notes)


def test_bad_files_say_what_is_wrong(tmp_path):
    obj, M, hand, contacts, _ = synthetic(F=6)
    path = tmp_path / "ok.npz"
    grab.write_grab(path, hand, M, contacts)
    with np.load(path) as z:
        good = {k: z[k] for k in z.files}

    def broken(**change):
        d = dict(good)
        for k, v in change.items():
            if v is None:
                d.pop(k)
            else:
                d[k] = v
        p = tmp_path / "bad.npz"
        np.savez(p, **d)
        return p

    with pytest.raises(ContactEditError, match="missing objectRotations"):
        grab.read_grab(broken(objectRotations=None), obj)
    with pytest.raises(ContactEditError, match="numFrames"):
        grab.read_grab(broken(numFrames=np.array(7, np.int64)), obj)
    with pytest.raises(ContactEditError, match="numFrames"):
        grab.read_grab(broken(numFrames=np.array(3, np.int64)), obj)     # divides the hand array, not the poses
    with pytest.raises(ContactEditError, match="numFrames"):
        grab.read_grab(broken(numFrames=np.array([6])), obj)
    with pytest.raises(ContactEditError, match="contactFrames refer to frame"):
        grab.read_grab(broken(contactFrames=good["contactFrames"] + 6), obj)
    with pytest.raises(ContactEditError, match="add up to"):
        grab.read_grab(broken(objectContactLocations=good["objectContactLocations"][:-1]), obj)
    with pytest.raises(ContactEditError, match="object mesh has 10 vertices"):
        grab.read_grab(path, obj[:10])
    with pytest.raises(ContactEditError, match="hand faces use vertex"):
        grab.read_grab(path, obj, hand_faces=np.array([[0, 1, hand.shape[1]]]))
    with pytest.raises(ContactEditError, match="No such file"):
        grab.read_grab(tmp_path / "none.npz", obj)
    with pytest.raises(ContactEditError, match="sign"):
        grab.read_grab(path, obj, sign="x")
    with pytest.raises(ContactEditError, match="convention"):
        grab.write_grab(path, hand, M, contacts, convention="left")
    scaled = M.copy()
    scaled[:, :3, :3] *= 2.0
    with pytest.raises(ContactEditError, match="rigid"):
        grab.write_grab(path, hand, scaled, contacts)
