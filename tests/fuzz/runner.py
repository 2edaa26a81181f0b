# SPDX-License-Identifier: GPL-3.0-or-later
"""The fuzz harness: every case in a subprocess, with a per-case timeout.

A case is ``(class, seed)`` (see :mod:`.cases` and :mod:`.refused`).  The
parent (:func:`run`) starts a child (this file run as a script, with the
same Python) on a batch of cases; the child runs them one by one and writes
one JSON line when a case starts and one when it ends.  If the child dies
(a signal: a crash in potpourri3d / libigl) or a case runs past the timeout
(a hang; the child is killed), the parent records that outcome for the case
that started and did not end, and restarts a child from the next case - so
every case's outcome, crashes included, is proven on its own.

Outcomes: ok, refused (ContactEditError), raw (any other exception), crash,
hang, garbage (a returned output failing :mod:`.checks`), partial (an edit
that raised after changing its patch), accepted (an input from the refused
list, or an invalid mesh, that was not refused).  ``FAILURES`` are the
outcomes the issue requires to be zero.
"""
import json
import os
import pathlib
import signal
import subprocess
import sys
import tempfile
import time

HERE = pathlib.Path(__file__).resolve().parent
ROOT = HERE.parents[1]
FAILURES = ("raw", "crash", "hang", "garbage", "partial", "accepted")
OUTCOMES = ("ok", "refused") + FAILURES


def all_classes():
    """Every class name (fuzz classes, then the refused list)."""
    from . import cases, refused
    return list(cases.CLASSES) + [r.id for r in refused.REFUSED]


def run(cases, timeout=30.0, log=None):
    """Run ``cases`` [(class, seed), ...]; return one result dict per case
    (class, seed, outcome, detail, seconds), in order."""
    results = {}
    todo = list(cases)
    with tempfile.TemporaryDirectory(prefix="ce_fuzz_") as tmp:
        while todo:
            spec = pathlib.Path(tmp, "cases.json")
            out = pathlib.Path(tmp, "out.jsonl")
            spec.write_text(json.dumps(todo))
            out.write_text("")
            proc = subprocess.Popen([sys.executable, str(HERE / "runner.py"), str(spec), str(out)],
                                    cwd=str(ROOT), stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                                    start_new_session=True)
            current, started, seen = None, None, 0
            while True:
                lines = out.read_text().splitlines()
                for line in lines[seen:]:
                    if not line.endswith("}"):
                        break
                    rec = json.loads(line)
                    seen += 1
                    if rec["event"] == "start":
                        current, started = (rec["class"], rec["seed"]), time.monotonic()
                    else:
                        results[(rec["class"], rec["seed"])] = rec
                        current = None
                        if log:
                            log(rec)
                code = proc.poll()
                if code is not None:
                    break
                if current is not None and time.monotonic() - started > timeout:
                    os.killpg(proc.pid, signal.SIGKILL)
                    proc.wait()
                    code = "hang"
                    break
                time.sleep(0.02)
            stderr = proc.stderr.read().decode(errors="replace")[-2000:]
            proc.stderr.close()
            lines = out.read_text().splitlines()        # anything written before it ended
            for line in lines[seen:]:
                if line.endswith("}"):
                    rec = json.loads(line)
                    if rec["event"] == "start":
                        current = (rec["class"], rec["seed"])
                    else:
                        results[(rec["class"], rec["seed"])] = rec
                        current = None
            done = {tuple(k) for k in results}
            if current is not None and current not in done:
                if code == "hang":
                    rec = dict(event="end", outcome="hang", detail=f"no result after {timeout:g} s",
                               seconds=timeout)
                else:
                    sig = -code if isinstance(code, int) and code < 0 else None
                    name = signal.Signals(sig).name if sig else f"exit code {code}"
                    rec = dict(event="end", outcome="crash", detail=f"{name}: {stderr[-300:]}", seconds=None)
                rec.update({"class": current[0], "seed": current[1]})
                results[current] = rec
                done.add(current)
                if log:
                    log(rec)
            elif code not in (0, "hang") and current is None and len(done) < len(cases):
                # died between cases (start-up): record the next case as a crash to make progress
                nxt = next(tuple(c) for c in todo if tuple(c) not in done)
                results[nxt] = {"class": nxt[0], "seed": nxt[1], "outcome": "crash",
                                "detail": f"child exited {code} before the case: {stderr[-300:]}",
                                "seconds": None}
                done.add(nxt)
            todo = [c for c in todo if tuple(c) not in done]
    return [results[tuple(c)] for c in cases]


# ---------------------------------------------------------------- child
def _classify(fn, seed, must_refuse=False):
    from contact_edit_ext.contact_edit import ContactEditError
    from .cases import AcceptedBad, PartialWrite
    try:
        problems = fn(seed)
    except ContactEditError as e:
        return "refused", f"{e}"[:300]
    except PartialWrite as e:
        return "partial", str(e)[:300]
    except AcceptedBad as e:
        return "accepted", str(e)[:300]
    except BaseException as e:              # noqa: BLE001 - a raw exception is what we look for
        import traceback
        tb = traceback.extract_tb(e.__traceback__)
        where = "; ".join(f"{pathlib.Path(f.filename).name}:{f.lineno} {f.name}" for f in tb[-3:])
        return "raw", f"{type(e).__name__}: {e!s:.200} [{where}]"
    if must_refuse:
        return "accepted", f"the call returned {type(problems).__name__} instead of raising ContactEditError"
    if problems:
        return "garbage", "; ".join(problems)[:400]
    return "ok", ""


def _entry(name):
    from . import cases, refused
    if name in cases.CLASSES:
        return cases.CLASSES[name], False
    if name in cases.SELFTEST:
        return cases.SELFTEST[name], False
    return refused.BY_ID[name].call, True


def child(spec, out):
    sys.path[:0] = [str(ROOT / "scripts"), str(ROOT / "tests")]
    from extpath import load_extension
    load_extension()
    import warnings
    warnings.simplefilter("ignore")
    import numpy as np
    np.seterr(all="ignore")
    from fuzz import runner as me              # the package's copy of this module
    todo = json.loads(pathlib.Path(spec).read_text())
    with open(out, "a", buffering=1) as fh:
        for cls, seed in todo:
            fh.write(json.dumps({"event": "start", "class": cls, "seed": seed}) + "\n")
            fh.flush()
            t0 = time.perf_counter()
            fn, must_refuse = me._entry(cls)
            outcome, detail = me._classify(fn, seed, must_refuse)
            fh.write(json.dumps({"event": "end", "class": cls, "seed": seed, "outcome": outcome,
                                 "detail": detail, "seconds": round(time.perf_counter() - t0, 3)}) + "\n")
            fh.flush()


def table(results):
    """Markdown: one row per class, one column per outcome."""
    by = {}
    for r in results:
        row = by.setdefault(r["class"], dict.fromkeys(OUTCOMES, 0))
        row[r["outcome"]] += 1
    lines = ["| class | cases | " + " | ".join(OUTCOMES) + " |", "|---|" + "---|" * (len(OUTCOMES) + 1)]
    tot = dict.fromkeys(OUTCOMES, 0)
    for cls, row in by.items():
        lines.append(f"| {cls} | {sum(row.values())} | " + " | ".join(str(row[o] or "") for o in OUTCOMES) + " |")
        for o in OUTCOMES:
            tot[o] += row[o]
    lines.append(f"| **all** | {sum(tot.values())} | " + " | ".join(str(tot[o]) for o in OUTCOMES) + " |")
    return "\n".join(lines)


def failures(results):
    return [r for r in results if r["outcome"] in FAILURES]


def grouped(bad):
    """Failures grouped by class, outcome and message (numbers stripped):
    [(class, outcome, [results])]."""
    import re
    groups = {}
    for r in bad:
        key = (r["class"], r["outcome"], re.sub(r"\d+(\.\d+)?(e[-+]?\d+)?", "#", r["detail"])[:160])
        groups.setdefault(key, []).append(r)
    return [(c, o, rs) for (c, o, _), rs in sorted(groups.items(), key=lambda kv: kv[0][:2])]


def report(bad, width=300):
    """One line per distinct failure, with its seeds and a repro command."""
    lines = []
    for cls, outcome, rs in grouped(bad):
        seeds = ", ".join(str(r["seed"]) for r in rs[:12]) + (" ..." if len(rs) > 12 else "")
        lines += [f"- **{cls}** — {outcome} ({len(rs)}x, seeds {seeds}): {rs[0]['detail'][:width]}",
                  f"  repro: `.venv/bin/python tests/fuzz/runner.py --one '{cls}' {rs[0]['seed']}`"]
    return "\n".join(lines)


def one(cls, seed):
    """Run one case in this process without catching anything (a repro:
    ``python tests/fuzz/runner.py --one CLASS SEED`` prints the traceback)."""
    sys.path[:0] = [str(ROOT / "scripts"), str(ROOT / "tests")]
    from extpath import load_extension
    load_extension()
    from fuzz import runner as me
    fn, must_refuse = me._entry(cls)
    out = fn(int(seed))
    print("returned:", out if not must_refuse else type(out).__name__)


if __name__ == "__main__":
    if sys.argv[1] == "--one":
        one(sys.argv[2], sys.argv[3])
    else:
        child(sys.argv[1], sys.argv[2])
