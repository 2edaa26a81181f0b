# SPDX-License-Identifier: GPL-3.0-or-later
"""Argument checks of the grasp solver (``solvers.grasp``): the solver
options, the locked DOFs, the DOF bounds and the (n, 3) contact arrays.

Every check raises a ContactEditError naming the argument and the allowed
range; nothing here wraps (``locked=[-1]``) or truncates (``locked=[0.7]``,
``max_iter=2.5``) a value.
"""
import numpy as np

from ..contact_edit import args
from ..contact_edit.errors import ContactEditError

METHODS = ("LD_SLSQP", "LD_LBFGS", "LD_MMA", "LN_BOBYQA", "LM")
GRADIENTS = ("analytic", "forward")
MAX_ITER = 10_000_000          # evaluations / iterations a solve may be asked for


def check_bounds(rig, lower, upper, free=None):
    """Refuse inverted or NaN DOF bounds, naming the DOF."""
    names = rig.dof_names()
    idx = np.arange(len(lower)) if free is None else np.asarray(free)
    try:
        args.bounds("DOF bounds", lower, upper)
    except ContactEditError:
        lo, hi = np.asarray(lower, float), np.asarray(upper, float)
        bad = np.flatnonzero(np.isnan(lo) | np.isnan(hi) | (lo > hi))
        k = int(idx[bad[0]]) if len(bad) else 0
        raise ContactEditError(
            f"The bounds of DOF {names[k]!r} are invalid (lower {lo[bad[0]]:g} > upper {hi[bad[0]]:g} or "
            f"NaN): each DOF needs lower <= upper; fix the rig's limits") from None


def check_options(method, max_iter, gradient="analytic"):
    """The solver options: a known method and gradient, 1 <= max_iter <= MAX_ITER (an integer)."""
    if not isinstance(method, str) or method not in METHODS:
        raise ContactEditError(f"Unknown solver {method!r}; choose one of {', '.join(METHODS)}")
    args.choice("gradient", gradient, GRADIENTS)
    args.number("max_iter", max_iter, lo=1, hi=MAX_ITER, integer=True)


def locked_mask(locked, n):
    """Bool mask (n,) of locked DOFs from None, a bool mask (n,) or DOF
    indices; indices are never wrapped (-1) or truncated (0.7)."""
    lock = np.zeros(n, bool)
    if locked is None:
        return lock
    try:
        a = np.asarray(locked)
    except (TypeError, ValueError):
        raise ContactEditError(f"locked must be DOF indices or a bool mask, got {locked!r}") from None
    if a.dtype == bool:
        if a.shape != (n,):
            raise ContactEditError(f"The locked mask needs one entry per DOF ({n}), got shape {a.shape}")
        return a.copy()
    if a.size == 0:
        return lock
    lock[args.indices("locked", a.reshape(-1), n, "DOFs")] = True
    return lock


def _rows3(name, a):
    """``a`` as a float (n, 3) array (an empty input gives (0, 3))."""
    try:
        x = np.asarray(a, float)
    except (TypeError, ValueError):
        raise ContactEditError(f"{name} must be a numeric (n, 3) array") from None
    if x.size == 0:
        return x.reshape(0, 3)
    if x.ndim != 2 or x.shape[1] != 3:
        raise ContactEditError(f"{name} must have shape (n, 3), got {x.shape}")
    return x
