# SPDX-License-Identifier: GPL-3.0-or-later
"""CI sample of the fuzz harness (the full run is bench/fuzz.py).

Every fuzz class on three seeds and every entry of the refused-inputs list
on two (~330 cases, ~30 s), each case in a subprocess with a 30 s timeout: 0 crashes, 0 hangs, 0 raw
exceptions, 0 silent garbage, 0 partial writes, 0 bad inputs accepted.
Plus the harness's own checks: a crash, a hang and a raw exception are
attributed to the case that caused them and the run goes on.
"""
from fuzz import cases, refused, runner


def sample():
    out = []
    for i, c in enumerate(cases.CLASSES):
        out += [(c, i % 8), (c, 8 + (3 * i) % 8), (c, 16 + (5 * i) % 8)]
    out += [(r.id, s) for i, r in enumerate(refused.REFUSED) for s in (i % 3, 3 + i % 2)]
    return out


def test_harness_attributes_crashes_hangs_and_raw_exceptions():
    todo = [("selftest.ok", 0), ("selftest.crash", 1), ("selftest.ok", 2), ("selftest.hang", 3),
            ("selftest.raw", 4), ("selftest.ok", 5)]
    got = runner.run(todo, timeout=3.0)
    assert [r["outcome"] for r in got] == ["ok", "crash", "ok", "hang", "raw", "ok"]
    assert "SIGSEGV" in got[1]["detail"] and "KeyError" in got[4]["detail"]
    assert [(r["class"], r["seed"]) for r in got] == todo


def test_refused_list_is_complete():
    cats = {r.category for r in refused.REFUSED}
    assert {"dtype/shape", "range", "wrap", "truncate", "non-finite", "bounds", "option",
            "scale", "work", "mesh"} <= cats
    entries = {r.entry for r in refused.REFUSED}
    for e in ("SurfaceMesh", "AEPatch.from_points", "SPEPatch.from_points", "BoundaryPatch.from_points",
              "AEPatch.from_dict", "SPEPatch.from_dict", "BoundaryPatch.from_dict", "grasp.solve",
              "sample_band", "trace", "convert"):
        assert e in entries, e


def test_fuzz_sample():
    todo = sample()
    results = runner.run(todo, timeout=30.0)
    assert len(results) == len(todo)
    seen = {r["outcome"] for r in results}
    assert "ok" in seen and "refused" in seen
    bad = runner.failures(results)
    assert not bad, (f"{len(bad)} of {len(results)} fuzz cases failed "
                     f"({len(runner.grouped(bad))} distinct):\n{runner.report(bad, 200)}")
