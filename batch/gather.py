# SPDX-License-Identifier: GPL-3.0-or-later
"""Gather the per-job JSON envelopes that the Flamenco job type (or any
runner calling the command line with ``--out RESULTS_DIR/<id>.json``)
left in a folder into the batch driver's results format.

``python -m batch.gather MANIFEST.json RESULTS_DIR --out RESULTS.json [--npz RESULTS.npz]``

A job whose file is missing or unreadable is reported ``crashed`` ("no
result"); exit codes as ``python -m batch`` (0 all ok, 1 some failed,
2 usage)."""
import argparse
import json
import pathlib
import re
import sys

from . import BatchError, manifest
from .results import JobOutcome, Results


def result_name(job_id):
    """The file name a job's envelope gets (the Flamenco job type's rule)."""
    return re.sub(r"[^A-Za-z0-9._-]", "_", job_id) + ".json"


def gather(m, results_dir, engine="flamenco"):
    """A :class:`Results` from ``results_dir``/<id>.json for every job of ``m``."""
    d = pathlib.Path(results_dir)
    if not d.is_dir():
        raise BatchError(f"{results_dir}: no such folder")
    outcomes = []
    for job in m.jobs:
        p = d / result_name(job.id)
        try:
            env = json.loads(p.read_text())
            code = int(env["exit_code"])
        except (OSError, ValueError, KeyError, TypeError):
            env, code = None, None
        if env is None:
            att = {"status": "crashed", "exit_code": None, "error": f"no result ({p.name} missing or unreadable)"}
        else:
            att = {"status": "ok" if code == 0 else "failed", "exit_code": code,
                   "error": None if code == 0 else env.get("error") or f"exit code {code}"}
        att.update(job_id=job.id, seconds=0.0, worker=engine, envelope=env)
        outcomes.append(JobOutcome.from_attempts(job, [att]))
    return Results(engine=engine, workers=0, wall_s=0.0, outcomes=outcomes, manifest=m.source)


def main(argv=None):
    ap = argparse.ArgumentParser(prog="python -m batch.gather", description=__doc__.splitlines()[0])
    ap.add_argument("manifest", metavar="MANIFEST.json")
    ap.add_argument("results_dir", metavar="RESULTS_DIR")
    ap.add_argument("--out", required=True, metavar="RESULTS.json")
    ap.add_argument("--npz", default=None, metavar="RESULTS.npz")
    args = ap.parse_args(argv)
    try:
        res = gather(manifest.load(args.manifest, check_files=False), args.results_dir)
    except BatchError as e:
        print(f"batch.gather: error: {' '.join(str(e).split())}", file=sys.stderr)
        return 2
    res.write_json(args.out)
    if args.npz:
        res.write_npz(args.npz)
    return 0 if res.ok else 1


if __name__ == "__main__":
    sys.exit(main())
