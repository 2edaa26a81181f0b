# SPDX-License-Identifier: GPL-3.0-or-later
"""Time to failure (thesis §7.3, after Qi et al. 2022).

A run fails when the hand keeps no contact with the object for ``gap``
(300 ms) while more than ``min_expected`` (six) down-sampled expected
contacts exist at each of those steps: the hand has lost the object.  The
failure time is the *start* of that gap (when contact was lost).  TTF is
the failure time as a percentage of the span between the first and the
last step with any expected contact (100 % when the run never fails,
0 % when it fails before the first expected contact).
"""
from dataclasses import dataclass

import numpy as np

from ....contact_edit.errors import ContactEditError

GAP = 0.3
MIN_EXPECTED = 6


@dataclass(frozen=True)
class TTF:
    """``percent`` (0..100), ``failed``, ``fail_time`` (s, NaN if none),
    ``first`` / ``last`` (s) the expected-contact span."""
    percent: float
    failed: bool
    fail_time: float
    first: float
    last: float


def time_to_failure(times, in_contact, expected_count, dt, gap=GAP, min_expected=MIN_EXPECTED):
    """TTF of a simulated run: ``times`` (N,) s of each step (uniform,
    step ``dt`` s), ``in_contact`` (N,) bool any hand-object contact after
    the step, ``expected_count`` (N,) the expected contacts at that step."""
    t = np.asarray(times, float).reshape(-1)
    c = np.asarray(in_contact, bool).reshape(-1)
    n = np.asarray(expected_count).reshape(-1)
    if not (len(t) == len(c) == len(n)):
        raise ContactEditError(f"times, in_contact and expected_count differ in length: {len(t)}, {len(c)}, {len(n)}")
    if not dt > 0:
        raise ContactEditError(f"The time step must be positive, got {dt}")
    has = np.flatnonzero(n > 0)
    if not len(has):
        return TTF(100.0, False, float("nan"), float("nan"), float("nan"))
    first, last = t[has[0]], t[has[-1]]
    lost = ~c & (n > min_expected)
    need = int(np.ceil(gap / dt - 1e-9))               # steps of dt that make the gap
    # run lengths of consecutive lost steps, ending at each step
    edges = np.diff(np.concatenate([[0], lost.astype(np.int8), [0]]))
    starts, ends = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)
    long = np.flatnonzero(ends - starts >= need)
    if not len(long):
        return TTF(100.0, False, float("nan"), float(first), float(last))
    fail = t[starts[long[0]]]
    span = max(last - first, dt)
    pct = float(np.clip((fail - first) / span, 0.0, 1.0) * 100.0)
    return TTF(pct, True, float(fail), float(first), float(last))
