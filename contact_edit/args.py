# SPDX-License-Identifier: GPL-3.0-or-later
"""Argument checks for every public entry of the core and the solvers, and the
limits that bound their work.

Each check returns the cleaned value or raises :class:`ContactEditError` with
a message that names the argument and the allowed range, e.g.
``"radial_scale must be a number in (0, 1000], got -1"``.  Nothing here wraps,
truncates or clamps silently: ``-1`` is not a valid index, ``0.7`` is not an
integer, ``True`` is not a number.

Limits (bounded work, relative to the mesh so they hold at any unit scale):

* ``MAX_TRACE_FACTOR``: a geodesic trace is never longer than this many times
  the mesh's total edge length (:func:`max_trace_length`);
* ``MAX_POINTS_PER_H2``: a patch never has more points than this per h² of
  its area (h = mean edge length), and never more than ``MAX_POINTS``;
* ``MAX_SCALE``: scale factors (radial, axis, object) are at most this.
"""
import numbers

import numpy as np

from .errors import ContactEditError

MAX_TRACE_FACTOR = 4.0
MAX_POINTS_PER_H2 = 64.0
MAX_POINTS = 200_000
MAX_SCALE = 1000.0


def _fmt(value):
    r = repr(value)
    return r if len(r) <= 60 else r[:57] + "..."


def _range_text(lo, hi, lo_open, hi_open, integer):
    kind = "an integer" if integer else "a number"
    if lo is None and hi is None:
        return kind
    a = "-inf" if lo is None else f"{lo:g}"
    b = "inf" if hi is None else f"{hi:g}"
    return f"{kind} in {'(' if lo_open or lo is None else '['}{a}, {b}{')' if hi_open or hi is None else ']'}"


def number(name, value, lo=None, hi=None, lo_open=False, hi_open=False, integer=False):
    """A finite real (or integer) scalar within [lo, hi] (open ends on request).

    bools, strings, arrays of size != 1 and non-integral values for
    ``integer=True`` are refused.  Returns float (or int).
    """
    want = _range_text(lo, hi, lo_open, hi_open, integer)
    if isinstance(value, (bool, np.bool_)) or isinstance(value, (str, bytes)):
        raise ContactEditError(f"{name} must be {want}, got {_fmt(value)}")
    if isinstance(value, np.ndarray):
        if value.size != 1:
            raise ContactEditError(f"{name} must be {want}, got an array of shape {value.shape}")
        value = value.reshape(()).item()
    if not isinstance(value, numbers.Real):
        raise ContactEditError(f"{name} must be {want}, got {_fmt(value)}")
    x = float(value)
    if not np.isfinite(x):
        raise ContactEditError(f"{name} must be {want}, got {_fmt(value)}")
    if integer and x != int(x):
        raise ContactEditError(f"{name} must be {want}, got {_fmt(value)}")
    if lo is not None and (x < lo or (lo_open and x == lo)):
        raise ContactEditError(f"{name} must be {want}, got {_fmt(value)}")
    if hi is not None and (x > hi or (hi_open and x == hi)):
        raise ContactEditError(f"{name} must be {want}, got {_fmt(value)}")
    return int(x) if integer else x


def positive(name, value, hi=None):
    """A finite number > 0 (and <= hi)."""
    return number(name, value, lo=0.0, hi=hi, lo_open=True)


def scale(name, value):
    """A scale factor in (0, MAX_SCALE]."""
    return number(name, value, lo=0.0, hi=MAX_SCALE, lo_open=True)


def choice(name, value, options):
    """One of ``options`` (compared with ==); the message lists them."""
    if isinstance(value, str) or not isinstance(value, (list, dict, set, np.ndarray)):
        for o in options:
            if value == o and type(value) is type(o):
                return value
    allowed = ", ".join(repr(o) for o in options)
    raise ContactEditError(f"{name} must be one of {allowed}, got {_fmt(value)}")


def flag(name, value):
    """A bool (numpy bools accepted); 0/1 and strings are refused."""
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    raise ContactEditError(f"{name} must be True or False, got {_fmt(value)}")


def indices(name, value, n, what="items"):
    """An int64 array (any shape) of indices in 0..n-1.

    Floats are accepted only when integral; bools, negative indices (no
    wrapping) and indices >= n are refused, naming the first bad one.
    """
    try:
        a = np.asarray(value)
    except (TypeError, ValueError):
        raise ContactEditError(f"{name} must be indices of {what}, got {_fmt(value)}") from None
    if a.dtype == bool or a.dtype == object or not (
            np.issubdtype(a.dtype, np.integer) or np.issubdtype(a.dtype, np.floating)):
        raise ContactEditError(f"{name} must be integer indices of {what}, got {_fmt(value)}")
    if np.issubdtype(a.dtype, np.floating):
        if not np.isfinite(a).all() or (a.size and (np.mod(a, 1) != 0).any()):
            raise ContactEditError(f"{name} must be integer indices of {what}, got {_fmt(value)}")
    a = a.astype(np.int64)
    bad = np.flatnonzero(((a < 0) | (a >= n)).reshape(-1))
    if len(bad):
        raise ContactEditError(
            f"{name} must be indices of {what} in 0..{n - 1}, got {int(a.reshape(-1)[bad[0]])}")
    return a


def array(name, value, shape, finite=True):
    """A float64 array of the given shape (``None`` in ``shape`` = any size)."""
    try:
        a = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise ContactEditError(f"{name} must be a numeric array of shape {_shape_text(shape)}, "
                               f"got {_fmt(value)}") from None
    ok = a.ndim == len(shape) and all(s is None or s == t for s, t in zip(shape, a.shape))
    if not ok:
        raise ContactEditError(f"{name} must have shape {_shape_text(shape)}, got {a.shape}")
    if finite and not np.isfinite(a).all():
        raise ContactEditError(f"{name} contains NaN or infinite values")
    return a


def _shape_text(shape):
    return "(" + ", ".join("n" if s is None else str(s) for s in shape) + ")"


def bounds(name, lo, hi):
    """Lower/upper bound arrays of equal shape with lo <= hi (inf allowed)."""
    lo = np.asarray(lo, dtype=np.float64)
    hi = np.asarray(hi, dtype=np.float64)
    if lo.shape != hi.shape:
        raise ContactEditError(f"{name}: lower and upper bounds differ in shape ({lo.shape} vs {hi.shape})")
    if np.isnan(lo).any() or np.isnan(hi).any():
        raise ContactEditError(f"{name} contain NaN")
    bad = np.flatnonzero((lo > hi).reshape(-1))
    if len(bad):
        i = int(bad[0])
        raise ContactEditError(f"{name} are inverted at {i}: lower {lo.reshape(-1)[i]:g} > "
                               f"upper {hi.reshape(-1)[i]:g}")
    return lo, hi


# ---------------------------------------------------------------- limits
def max_trace_length(mesh):
    """Longest geodesic trace the core runs on ``mesh`` (mesh units)."""
    return MAX_TRACE_FACTOR * mesh.total_edge_length


def check_trace_lengths(mesh, lengths, what="The patch"):
    """Refuse traces longer than :func:`max_trace_length` before running them."""
    L = np.asarray(lengths, float)
    cap = max_trace_length(mesh)
    if L.size and float(np.max(np.abs(L))) > cap:
        h = mesh.mean_edge_length
        raise ContactEditError(
            f"{what} needs a geodesic {float(np.max(np.abs(L))) / h:.3g} edge lengths long, more than "
            f"{MAX_TRACE_FACTOR:g}x this mesh's total edge length ({cap / h:.3g} edge lengths): "
            f"it is far too large for this mesh (check the scale)")


def max_points(area, h):
    """Most points a patch of surface area ``area`` may have (mesh units)."""
    return int(min(MAX_POINTS, max(64.0, MAX_POINTS_PER_H2 * area / (h * h))))
