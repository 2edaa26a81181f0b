# SPDX-License-Identifier: GPL-3.0-or-later
"""``python -m batch MANIFEST.json --out RESULTS.json``: run a manifest of
``contact_edit`` jobs on a local pool or Ray, gather the JSON.

Exit codes: 0 every job succeeded, 1 some jobs failed (each reported in the
results with its message; the others still ran), 2 a usage error (a bad
manifest or option: nothing ran)."""
import argparse
import sys

from . import BatchError, engines, manifest


def parser():
    p = argparse.ArgumentParser(prog="python -m batch", description=__doc__.splitlines()[0],
                                epilog="Manifest format, engines, Ray clusters and Flamenco: docs/batch.md")
    p.add_argument("manifest", metavar="MANIFEST.json")
    p.add_argument("--out", metavar="RESULTS.json", required=True, help="the gathered results (JSON)")
    p.add_argument("--npz", metavar="RESULTS.npz", default=None,
                   help="also write every numeric array of the results (poses, metrics) here")
    p.add_argument("--engine", choices=engines.ENGINES, default="local",
                   help="local: a process pool on this machine (default); ray: a Ray instance or cluster")
    p.add_argument("--workers", type=int, default=None,
                   help="worker processes / Ray actors (default: 2 locally, one per CPU of a Ray cluster)")
    p.add_argument("--ray-address", default=None, metavar="ADDR",
                   help="a running Ray cluster ('auto' or HOST:PORT); default: start a local Ray instance")
    p.add_argument("--retries", type=int, default=1,
                   help="tries again a job that timed out, crashed or failed with exit code 3 (default 1)")
    p.add_argument("--blender", default=None, metavar="PATH",
                   help="run each job in this Blender binary (the extension installed there) "
                        "instead of the bpy module")
    p.add_argument("--no-check-files", action="store_true",
                   help="do not require the .blend files to exist here (paths of the cluster's machines)")
    p.add_argument("--quiet", action="store_true", help="no per-job progress lines on stderr")
    return p


def main(argv=None):
    args = parser().parse_args(argv)
    try:
        m = manifest.load(args.manifest, check_files=not args.no_check_files)
        if args.engine == "local" and args.ray_address:
            raise BatchError("--ray-address needs --engine ray")

        def progress(a):
            if not args.quiet:
                tail = "" if a["status"] == "ok" else f": {a['error']}"
                print(f"batch: {a['job_id']}: {a['status']} ({a['seconds']:.1f} s){tail}", file=sys.stderr)

        res = engines.run(m, engine=args.engine, workers=args.workers, retries=args.retries,
                          blender=args.blender, ray_address=args.ray_address, progress=progress)
    except BatchError as e:
        print(f"batch: error: {' '.join(str(e).split())}", file=sys.stderr)
        return 2
    res.write_json(args.out)
    if args.npz:
        res.write_npz(args.npz)
    c = res.counts()
    print(f"batch: {len(res.outcomes)} jobs in {res.wall_s:.1f} s on {res.engine} x{res.workers}: "
          + ", ".join(f"{v} {k}" for k, v in c.items() if v) + f"; results in {args.out}", file=sys.stderr)
    return 0 if res.ok else 1


if __name__ == "__main__":
    sys.exit(main())
