# SPDX-License-Identifier: GPL-3.0-or-later
"""Batch driver throughput: the same manifest on the local process pool and
on a local Ray instance (batch/, docs/batch.md).

The manifest is the tests' one: the default contact set transferred onto
each of the six default objects (one .blend each, written by
``python -m batch.scenes`` in a subprocess), per file a ``solve`` (LM), a
``report`` and a ``report --no-metrics``, a report of the unpaired default
scene and one job that fails on purpose (a missing hand: exit code 2) =
20 jobs.  Each engine starts its workers inside the timing (Ray: the local
instance too), as a user running ``python -m batch`` sees it.

Prints a Markdown table; ``--write FILE`` puts it into docs/benchmarks.md."""
import argparse
import json
import os
import pathlib
import subprocess
import sys
import tempfile

ROOT = pathlib.Path(__file__).resolve().parents[1]
# this file's folder must not shadow the batch/ package with this very script
sys.path[:] = [p for p in sys.path if pathlib.Path(p or ".").resolve() != ROOT / "bench"]
sys.path.insert(0, str(ROOT))
sys.path.append(str(ROOT / "bench"))          # _report, core


def scenes_dir(out):
    p = subprocess.run([sys.executable, "-m", "batch.scenes", str(out)], cwd=ROOT, capture_output=True,
                       text=True, check=True)
    return json.loads(p.stdout.strip().splitlines()[-1])


def run(engine, workers, m):
    """One engine over the manifest; start-up = until the first answer, less that job's own time."""
    import time
    from batch import engines
    first = []
    t0 = time.perf_counter()
    res = engines.run(m, engine=engine, workers=workers, retries=1,
                      progress=lambda a: first or first.append(time.perf_counter() - t0 - a["seconds"]))
    busy = sum(o.seconds for o in res.outcomes)
    c, n = res.counts(), len(res.outcomes)
    start = first[0] if first else 0.0
    return {"engine": engine, "workers": workers, "wall_s": res.wall_s, "jobs": n, "start_s": start,
            "jobs_per_s": n / res.wall_s, "steady_jobs_per_s": n / max(res.wall_s - start, 1e-9), "busy_s": busy,
            "utilisation": busy / (res.wall_s * workers), "ok": c["ok"], "failed": n - c["ok"]}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--engines", default="local,ray")
    ap.add_argument("--write", help="write the Markdown table to this file")
    args = ap.parse_args(argv)
    from batch import manifest, scenes
    with tempfile.TemporaryDirectory(prefix="ce_bench_batch_") as tmp:
        paths = scenes_dir(tmp)
        m = manifest.parse(scenes.manifest(paths, methods=("LM",), reports=((), ("--no-metrics",))))
        rows = [run(e, args.workers, m) for e in args.engines.split(",") if e]
    head = ["| engine | workers | jobs | ok / failed | wall (s) | start-up (s) | jobs/s | jobs/s after start-up | "
            "time in jobs (s) | worker utilisation |", "|---|---|---|---|---|---|---|---|---|---|"]
    body = [f"| {r['engine']} | {r['workers']} | {r['jobs']} | {r['ok']} / {r['failed']} | {r['wall_s']:.1f} | "
            f"{r['start_s']:.1f} | {r['jobs_per_s']:.2f} | {r['steady_jobs_per_s']:.2f} | {r['busy_s']:.1f} | "
            f"{100 * r['utilisation']:.0f} % |" for r in rows]
    text = "\n".join([
        f"{len(m)} jobs: `solve` (LM), `report` and `report --no-metrics` on each default object's paired .blend, "
        "a report of the unpaired default scene and one deliberately failing job (missing hand, exit 2, not "
        "retried).  Wall time from the call to the gathered results, worker start-up included (bpy imported once "
        "per worker; Ray: the local instance started too); start-up: until the first answer, less that job's "
        f"own time.  Load average {os.getloadavg()[0]:.1f} on this shared machine.", "", "\n".join(head + body)])
    print(text)
    if args.write:
        from _report import write_block
        from core import machine
        write_block(args.write, "bench/batch.py", f"## Batch driver (`make bench`, bench/batch.py)\n\n"
                    f"Machine: {machine()}.\n\n{text}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
