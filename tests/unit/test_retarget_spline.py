# SPDX-License-Identifier: GPL-3.0-or-later
"""Retargeting refinement (finite acceleration) and the bounded cubic
B-spline fit with its exact Bézier keys (thesis §6.2.4), no bpy."""
import json
import math

import numpy as np
import pytest
from scipy.interpolate import BSpline

from contact_edit_ext.contact_edit import ContactEditError
from contact_edit_ext.solvers.retarget import refine, spline

FPS = 120.0


def random_spline(F=700, n=80, D=4, seed=0, quantum=spline.KNOT_QUANTUM):
    rng = np.random.default_rng(seed)
    knots = spline.uniform_knots(F, n, quantum)
    return spline.CubicSpline(knots, np.cumsum(rng.normal(0, 0.05, (n, D)), axis=0))


# ---------------------------------------------------------------- knots and evaluation
@pytest.mark.parametrize("F,n", [(700, 80), (241, 40), (12, 12), (2, 4)])
def test_uniform_knots_clamped_and_float32_exact(F, n):
    k = spline.uniform_knots(F, n)
    assert len(k) == n + 4
    assert (k[:4] == 0).all() and (k[-4:] == k[-1]).all() and (np.diff(k) >= 0).all()
    h = np.diff(np.unique(k))
    assert np.allclose(h, h[0], rtol=0, atol=0)                  # uniform
    assert F - 1 <= k[-1] < F - 1 + (n - 3) * spline.KNOT_QUANTUM + 1e-12
    # keys and 1/3, 2/3 handles are exact in float32, even after an integer frame offset
    b = spline.CubicSpline(k, np.zeros((n, 1))).bezier(0)
    for x in (b.frames, b.left_frames, b.right_frames):
        x = x + 1000.0
        assert (x.astype(np.float32).astype(float) == x).all()
    exact = spline.uniform_knots(F, n, quantum=0)
    assert exact[-1] == F - 1


def test_fractional_knots_are_not_float32_exact():
    """Why the quantum: the exact spacing 699/77 puts keys between float32 values."""
    b = spline.CubicSpline(spline.uniform_knots(700, 80, quantum=0), np.zeros((80, 1))).bezier(0)
    err = np.abs(b.frames.astype(np.float32) - b.frames)
    assert err.max() > 1e-5


def test_evaluate_and_derivatives_match_scipy():
    s = random_spline()
    ref = BSpline(s.knots, s.control, 3)
    x = np.linspace(0, s.domain[1], 2001)
    assert np.abs(s.evaluate(x) - ref(x)).max() < 1e-12
    for order in (1, 2, 3):
        assert np.abs(s.derivative(x, order) - ref.derivative(order)(x)).max() < 1e-9
    # constant extrapolation outside the domain, as Blender's
    assert np.allclose(s.evaluate([-5.0, s.domain[1] + 3]), s.evaluate([0.0, s.domain[1]]))
    assert (s.derivative([-1.0, s.domain[1] + 1]) == 0).all()


def test_c2_at_interior_knots():
    """Each piece is a cubic, so its Taylor expansion from inside the piece
    gives the exact one-sided limits at a knot."""
    s = random_spline(D=2)
    t, e = s.breakpoints[1:-1], 0.5

    def limit(side, order):                  # d^order/dt^order from the left (-1) or right (+1)
        x = t + side * e
        d = [s.evaluate(x)] + [s.derivative(x, k) for k in (1, 2, 3)]
        return sum(d[order + j] * (-side * e) ** j / math.factorial(j) for j in range(4 - order))

    for order in (0, 1, 2):
        assert np.abs(limit(-1, order) - limit(1, order)).max() < 1e-10
    assert np.abs(limit(-1, 3) - limit(1, 3)).max() > 1e-4       # only C2: the third derivative jumps


# ---------------------------------------------------------------- fit
@pytest.mark.parametrize("quantum", [spline.KNOT_QUANTUM, 0.0])
def test_fit_reproduces_a_curve_on_the_same_knots(quantum):
    s = random_spline(quantum=quantum)
    th = s.evaluate(np.arange(700))
    g = spline.fit(th, 80, quantum=quantum)
    assert np.array_equal(g.knots, s.knots)
    assert np.abs(g.control - s.control).max() < 1e-9
    x = np.linspace(0, s.domain[1], 5001)
    assert np.abs(g.evaluate(x) - s.evaluate(x)).max() < 1e-9
    assert g.info["max_error"].max() < 1e-9 and g.frames == 700


def test_fit_masked_and_missing_samples_still_exact():
    s = random_spline(D=3, seed=2)
    th = s.evaluate(np.arange(700))
    rng = np.random.default_rng(3)
    mask = rng.random(th.shape) > 0.3
    th[~mask] += 5.0                         # masked samples are garbage
    th[10, 1] = np.nan                       # missing
    g = spline.fit(th, 80, mask=mask)
    assert np.abs(g.control - s.control).max() < 1e-9
    assert list(g.info["samples"]) == list((mask & np.isfinite(th)).sum(axis=0))


def test_bounded_fit_stays_inside_the_joint_bounds():
    t = np.arange(300)
    th = np.column_stack([1.2 * np.sin(t / 20.0), 0.5 * np.cos(t / 13.0) + 0.1 * np.sign(np.sin(t / 7.0))])
    lo, hi = np.array([-1.0, -0.3]), np.array([1.0, 0.4])
    g = spline.fit(th, 40, lo, hi)
    x = np.linspace(0, g.domain[1], 20001)
    v = g.evaluate(x)
    assert (v >= lo - 1e-12).all() and (v <= hi + 1e-12).all()
    assert (g.control >= lo).all() and (g.control <= hi).all()
    assert v[:, 0].max() > 0.99 and v[:, 0].min() < -0.99      # it does reach the bounds
    assert g.info["at_bounds"][0] > 0
    # optimal among bounded controls: better than clipping the unbounded fit
    free = spline.fit(th, 40)
    B = spline.basis_matrix(g.knots, t)
    for d in range(2):
        clipped = np.clip(free.control[:, d], lo[d], hi[d])
        assert np.sum((B @ g.control[:, d] - th[:, d]) ** 2) < np.sum((B @ clipped - th[:, d]) ** 2) - 1e-6


def test_fixed_dof_and_long_gap():
    t = np.arange(200, dtype=float)
    th = np.column_stack([np.sin(t / 30), np.full(200, 0.2)])
    mask = np.ones_like(th, bool)
    mask[80:130, 0] = False                  # a 50-frame gap: control points without samples
    g = spline.fit(th, 60, [-2.0, 0.2], [2.0, 0.2], mask=mask)
    assert g.info["regularized"] == [0]
    assert np.abs(g.control[:, 1] - 0.2).max() == 0
    v = g.evaluate(np.arange(80, 130))[:, 0]
    assert np.isfinite(v).all()
    a, b = g.evaluate([79.0, 130.0])[:, 0]
    assert v.min() > min(a, b) - 0.1 and v.max() < max(a, b) + 0.1     # bridged, no wild swing


def test_fit_bad_input():
    th = np.zeros((10, 2))
    with pytest.raises(ContactEditError, match="at most 10 control points"):
        spline.fit(th, 12)
    with pytest.raises(ContactEditError, match="inverted"):
        spline.fit(th, 6, [0.0, 1.0], [1.0, 0.0])
    with pytest.raises(ContactEditError, match="mask"):
        spline.fit(th, 6, mask=np.ones((10, 3), bool))
    with pytest.raises(ContactEditError, match="no valid frame"):
        spline.fit(th, 6, mask=np.zeros((10, 2), bool), dof_names=["a", "b.rot.X"])
    with pytest.raises(ContactEditError, match="knots"):
        spline.CubicSpline(np.arange(10.0), np.zeros((6, 1)))


# ---------------------------------------------------------------- Bézier keys, persistence
def test_bezier_segments_equal_the_cubic():
    s = random_spline(F=300, n=30, D=3, seed=5)
    u = np.linspace(0, 1, 41)[:, None]
    w = np.hstack([(1 - u) ** 3, 3 * u * (1 - u) ** 2, 3 * u ** 2 * (1 - u), u ** 3])     # Bernstein
    for d in range(3):
        b = s.bezier(d)
        X = np.stack([b.frames[:-1], b.right_frames[:-1], b.left_frames[1:], b.frames[1:]], 1)
        Y = np.stack([b.values[:-1], b.right_values[:-1], b.left_values[1:], b.values[1:]], 1)
        x, y = X @ w.T, Y @ w.T                                          # (segments, 41)
        lin = b.frames[:-1, None] + u.T * np.diff(b.frames)[:, None]
        assert np.abs(x - lin).max() < 1e-12                            # x(u) is linear in u
        assert np.abs(y - s.evaluate(x.ravel())[:, d].reshape(x.shape)).max() < 1e-12
    allk = s.bezier()
    assert allk.values.shape == (len(s.breakpoints), 3)
    assert np.allclose(allk.right_values[:, 2], s.bezier(2).right_values)


def test_to_dict_roundtrip_json():
    s = spline.fit(random_spline(F=200, n=20, D=2).evaluate(np.arange(200)), 20, dof_names=["a.rot.X", "a.loc.Y"])
    d = json.loads(json.dumps(s.to_dict()))
    assert d["schema"] == spline.SCHEMA and d["degree"] == 3 and len(d["knots"]) == 24
    r = spline.CubicSpline.from_dict(d)
    assert np.array_equal(r.knots, s.knots) and np.array_equal(r.control, s.control)
    assert r.frames == 200 and r.dof_names == ["a.rot.X", "a.loc.Y"]
    assert r.info["rms"] == pytest.approx(list(s.info["rms"]))
    with pytest.raises(ContactEditError, match="schema"):
        spline.CubicSpline.from_dict({"schema": "other"})
    d["control"] = d["control"][:-1]
    with pytest.raises(ContactEditError, match="knots"):
        spline.CubicSpline.from_dict(d)


# ---------------------------------------------------------------- acceleration and refinement
def test_acceleration_units():
    F = 10
    t = np.arange(F, dtype=float)
    th = np.column_stack([0.5 * 0.01 * t ** 2, 0.5 * 0.002 * t ** 2])     # second differences 0.01 rad, 2 mm
    acc = refine.acceleration(th, FPS, ["rot", "loc"])
    assert (acc[0] == 0).all() and (acc[-1] == 0).all()
    assert np.allclose(acc[1:-1, 0], np.degrees(0.01) * FPS)               # deg/s
    assert np.allclose(acc[1:-1, 1], 0.2 * FPS)                            # cm/s
    with pytest.raises(ContactEditError, match="kinds"):
        refine.acceleration(th, FPS, ["rot"])


def truth_and_spikes(F=240):
    t = np.arange(F, dtype=float)
    truth = np.column_stack([0.6 * np.sin(t / 25), 0.3 * np.cos(t / 17), 0.05 * np.sin(t / 40)])
    kinds = ["rot", "rot", "loc"]
    th = truth.copy()
    th[50, 0] += 0.4                          # a single jump
    th[120:123, 1] -= 0.3                     # a 3-frame burst
    th[200, 2] += 0.03                        # 3 cm on a location DOF
    return truth, th, kinds


def test_refine_spikes_end_clean():
    truth, th, kinds = truth_and_spikes()
    assert refine.acceleration(truth, FPS, kinds).max() < 100          # the truth is smooth
    calls = []

    def resolve(frames, seeds):              # a solver that converges when seeded near the truth
        calls.append(frames.copy())
        near = np.abs(seeds - truth[frames]) < np.array([0.05, 0.05, 0.005])
        return np.where(near, truth[frames], seeds)

    r = refine.refine(th, FPS, kinds, resolve)
    assert r.clean and r.rounds == 1 and len(calls) == 1
    assert set(calls[0]) >= {50, 120, 121, 122, 200}
    assert np.abs(r.thetas - truth).max() < 1e-12
    assert r.history[0] > 0 and r.history[-1] == 0 and r.details[0]["frames"] == len(calls[0])
    assert refine.acceleration(r.thetas, FPS, kinds).max() < 500
    # without bridging, the burst's middle frame (no acceleration of its own) anchors the seeds
    calls.clear()
    r0 = refine.refine(th, FPS, kinds, resolve, bridge=0)
    assert r0.rounds > 1 and 121 not in calls[0]


def test_refine_takes_several_rounds_with_a_slow_solver():
    truth, th, kinds = truth_and_spikes()

    count = np.zeros(len(th))

    def resolve(frames, seeds):              # each re-solve halves that frame's original error
        count[frames] += 1
        return truth[frames] + (th[frames] - truth[frames]) * 0.5 ** count[frames, None]

    r = refine.refine(th, FPS, kinds, resolve)
    assert r.clean and 2 <= r.rounds < 20
    counts = r.history
    assert counts[0] > counts[1] > 0 and counts[-1] == 0


def test_refine_flags_samples_that_never_resolve():
    truth, th, kinds = truth_and_spikes()

    def resolve(frames, seeds):              # frame 50 always falls back into its wrong minimum
        out = truth[frames].copy()
        out[frames == 50] = th[50]
        return out

    r = refine.refine(th, FPS, kinds, resolve, rounds=20)
    assert not r.clean and r.rounds == 20 and len(r.history) == 21
    flagged = set(zip(*np.nonzero(r.invalid)))
    assert flagged == {(49, 0), (50, 0), (51, 0)}
    assert np.abs(np.delete(r.thetas, 50, axis=0) - np.delete(truth, 50, axis=0)).max() < 1e-12
    # the fit excludes the flagged samples and follows the truth through the jump
    g = spline.fit(r.thetas, 60, mask=~r.invalid)
    bad = spline.fit(r.thetas, 60)
    err = np.abs(g.evaluate([50.0])[0, 0] - truth[50, 0])
    assert err < 5e-3 < np.abs(bad.evaluate([50.0])[0, 0] - truth[50, 0])


def test_refine_valid_mask_threshold_and_no_rounds():
    truth, th, kinds = truth_and_spikes()
    th2 = truth.copy()
    th2[90, 1] += 0.02                       # a failed solve, below the threshold
    valid = np.ones_like(th2, bool)
    valid[90, 1] = False
    seen = []

    def resolve(frames, seeds):
        seen.append(frames.copy())
        return truth[frames]

    r = refine.refine(th2, FPS, kinds, resolve, valid=valid)
    assert r.clean and list(seen[0]) == [90] and r.thetas[90, 1] == truth[90, 1]
    r0 = refine.refine(th, FPS, kinds, resolve, rounds=0)
    assert r0.rounds == 0 and r0.invalid[50, 0] and r0.invalid[121, 1] and np.array_equal(r0.thetas, th)
    # a per-DOF threshold above the spikes of DOF 0 leaves them alone
    r1 = refine.refine(th, FPS, kinds, resolve, threshold=[1e5, 500, 500], rounds=0)
    assert not r1.invalid[:, 0].any() and r1.invalid[:, 1].any()
    json.dumps(r.report())
    with pytest.raises(ContactEditError, match="threshold"):
        refine.refine(th, FPS, kinds, resolve, threshold=-1)
    with pytest.raises(ContactEditError, match="resolve returned"):
        refine.refine(th, FPS, kinds, lambda f, s: s[:1])


def test_a_masked_gap_is_bridged_not_swung_through():
    """Refinement leaves a run of frames out: with as many control points as
    a third of the frames, the fit must bridge the gap smoothly instead of
    letting the control points there swing (they are barely determined)."""
    import numpy as np
    from contact_edit_ext.solvers.retarget import spline
    F = 36
    t = np.arange(F, dtype=float)
    truth = 0.5 * np.sin(t / 6.0)[:, None]
    mask = np.ones((F, 1), bool)
    mask[14:20] = False
    noisy = truth.copy()
    noisy[14:20] = 5.0                               # garbage where the mask says "left out"
    fit = spline.fit(noisy, 18, mask=mask)
    assert 0 in fit.info["regularized"]
    assert np.abs(fit.evaluate(t) - truth).max() < 0.05
