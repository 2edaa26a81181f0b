# SPDX-License-Identifier: GPL-3.0-or-later
"""Seeded mutations: corrupted patch dicts (as a damaged .blend or preset
file would hold) and fuzzed meshes (random damage to a valid mesh)."""
import copy

import numpy as np

from corpus import defects

BAD_VALUES = ("nan", "inf", "huge", "negative", "string", "none", "list", "float_index",
              "minus_one", "past_end", "empty", "nested")


def _leaves(d, path=()):
    """Every (path, value) of a nested dict/list structure, containers included."""
    out = [(path, d)] if path else []
    if isinstance(d, dict):
        for k, v in d.items():
            out += _leaves(v, path + (k,))
    elif isinstance(d, list) and d and not isinstance(d[0], (int, float)):
        for i, v in enumerate(d[:3]):
            out += _leaves(v, path + (i,))
    return out


def _set(d, path, value):
    for k in path[:-1]:
        d = d[k]
    if value is _DROP:
        del d[path[-1]]
    else:
        d[path[-1]] = value


_DROP = object()


def _bad(value, kind, rng, n):
    """A corrupted version of ``value`` (scalar or list) of the given kind."""
    if isinstance(value, list) and value and kind not in ("string", "none", "list", "empty", "nested"):
        out = copy.deepcopy(value)
        i = int(rng.integers(len(out)))
        out[i] = _bad(out[i], kind, rng, n)
        return out
    return {"nan": float("nan"), "inf": float("inf"), "huge": 1e12, "negative": -3.5,
            "string": "abc", "none": None, "list": [1, 2], "float_index": 0.7, "minus_one": -1,
            "past_end": n + 5, "empty": [], "nested": [[["x"]]]}[kind]


def corrupt_dict(d, rng, mesh):
    """One seeded corruption of a patch dict: drop a key, or replace one
    value (or one element of a list) by NaN, inf, 1e12, a string, None,
    -1, 0.7, an index past the end...  Returns (dict, description)."""
    d = copy.deepcopy(d)
    leaves = [(p, v) for p, v in _leaves(d) if p[0] not in ("schema", "model", "mesh", "surface")]
    path, value = leaves[int(rng.integers(len(leaves)))]
    if rng.random() < 0.2:
        _set(d, path, _DROP)
        return d, f"dropping {'/'.join(map(str, path))}"
    kind = BAD_VALUES[int(rng.integers(len(BAD_VALUES)))]
    _set(d, path, _bad(value, kind, rng, mesh.n_faces))
    return d, f"{kind} in {'/'.join(map(str, path))}"


FUZZ = ("noise", "holes", "swap", "merge", "collapse", "shuffle", "scale_tiny", "scale_huge",
        "flatten")


def fuzz_mesh(seed):
    """A valid small blob damaged at random (seeded): vertex noise up to
    several h, deleted faces (holes), swapped face indices, merged
    vertices, collapsed edges, shuffled faces, extreme unit scales, a
    flattened (sheet-like) region.  Returns (V, F, description)."""
    rng = np.random.default_rng(seed)
    V, F = defects.base(seed % 5, n_vertices=int(rng.integers(30, 300)))
    h = np.linalg.norm(V[F[:, 1]] - V[F[:, 0]], axis=1).mean()
    kind = FUZZ[seed % len(FUZZ)]
    k = int(rng.integers(1, 6))
    if kind == "noise":
        V = V + rng.normal(scale=rng.choice([0.01, 0.3, 2.0]) * h, size=V.shape)
    elif kind == "holes":
        F = np.delete(F, rng.choice(len(F), min(len(F) - 1, k * 3), replace=False), axis=0)
    elif kind == "swap":
        i = rng.choice(len(F), k, replace=False)
        F[i] = rng.integers(0, len(V), (k, 3))
    elif kind == "merge":
        a, b = rng.choice(len(V), 2, replace=False)
        F[F == b] = a
    elif kind == "collapse":
        i = rng.choice(len(F), k, replace=False)
        V[F[i, 1]] = V[F[i, 0]] + rng.choice([0.0, 1e-12, 1e-7]) * h
    elif kind == "shuffle":
        F = F[rng.permutation(len(F))]
        F = np.roll(F, int(rng.integers(3)), axis=1)
    elif kind == "scale_tiny":
        V = V * 1e-9
    elif kind == "scale_huge":
        V = V * 1e9
    elif kind == "flatten":
        c = V[int(rng.integers(len(V)))]
        near = np.linalg.norm(V - c, axis=1) < 4 * h
        V[near, 2] = c[2]
    return V, F, f"{kind} (k={k})"
