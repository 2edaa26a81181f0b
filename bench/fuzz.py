# SPDX-License-Identifier: GPL-3.0-or-later
"""The full fuzz harness (tests/fuzz): every fuzz class over ``--seeds``
seeds and every entry of the refused-inputs list over ``--refused-seeds``
seeds (~1000 cases by default), each case in a subprocess with a per-case
timeout.  Prints a Markdown table per class and outcome, then every failure
(crash, hang, raw exception, silent garbage, partial write, bad input
accepted) with its class and seed, which reproduce it:

    .venv/bin/python bench/fuzz.py --only ae.pack --seeds 40
    .venv/bin/python -c "import sys; sys.path[:0]=['scripts','tests']; \\
        from extpath import load_extension; load_extension(); \\
        from fuzz import cases; print(cases.CLASSES['ae.pack'](17))"

Exit status 1 if any failure.  ``--write FILE`` puts the table into a docs
page (between bench/fuzz.py markers).
"""
import argparse
import json
import pathlib
import sys
import time

ROOT = pathlib.Path(__file__).resolve().parents[1]
sys.path[:0] = [str(ROOT / "scripts"), str(ROOT / "tests"), str(ROOT / "bench")]
from extpath import load_extension  # noqa: E402

load_extension()
from fuzz import cases, refused, runner  # noqa: E402

# classes that are cheap or have many sub-kinds get more seeds
WEIGHT = {"mesh.defect": 3, "mesh.from_soup": 2, "mesh.repaired": 3, "mesh.fuzzed": 4,
          "dict.corrupt": 4}


def plan(seeds, refused_seeds, only=None):
    out = []
    for c in cases.CLASSES:
        if only is None or only in c:
            out += [(c, s) for s in range(seeds * WEIGHT.get(c, 1))]
    for r in refused.REFUSED:
        if only is None or only in r.id:
            out += [(r.id, s) for s in range(refused_seeds)]
    return out


def findings(bad, n):
    """The failures as a Markdown page, grouped, with repro commands."""
    head = [f"# Fuzz findings ({time.strftime('%Y-%m-%d %H:%M:%S UTC', time.gmtime())})", "",
            f"{len(bad)} failures in {n} cases, {len(runner.grouped(bad))} distinct.  Repro one case with "
            "`cd /work/main && .venv/bin/python tests/fuzz/runner.py --one CLASS SEED`.", ""]
    return "\n".join(head) + runner.report(bad) + "\n"


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=16, help="seeds per fuzz class")
    ap.add_argument("--refused-seeds", type=int, default=3, help="seeds per refused-list entry")
    ap.add_argument("--only", help="only classes whose name contains this")
    ap.add_argument("--timeout", type=float, default=30.0, help="per-case timeout (s)")
    ap.add_argument("--json", help="write every result to this JSON file")
    ap.add_argument("--write", help="write the Markdown table to this file")
    ap.add_argument("--findings", help="write the failures, grouped, with repro commands (Markdown)")
    ap.add_argument("--verbose", action="store_true", help="print every result as it comes")
    args = ap.parse_args(argv)
    todo = plan(args.seeds, args.refused_seeds, args.only)
    print(f"{len(todo)} cases", flush=True)
    t0 = time.perf_counter()

    def log(r):
        if args.verbose or r["outcome"] in runner.FAILURES:
            print(f"  {r['outcome']:8s} {r['class']} seed {r['seed']}: {r['detail'][:200]}", flush=True)
    results = runner.run(todo, timeout=args.timeout, log=log)
    elapsed = time.perf_counter() - t0
    table = runner.table(results)
    bad = runner.failures(results)
    text = (f"{len(results)} cases in {elapsed:.0f} s (each in a subprocess, timeout "
            f"{args.timeout:g} s); {len(bad)} failures.\n\n{table}")
    print(text)
    if args.json:
        pathlib.Path(args.json).write_text(json.dumps(results, indent=1))
    if args.findings:
        pathlib.Path(args.findings).write_text(findings(bad, len(results)))
    if args.write:
        from _report import write_block
        write_block(args.write, "bench/fuzz.py", f"## Fuzz harness (bench/fuzz.py)\n\n{text}")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
