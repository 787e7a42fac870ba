#!/usr/bin/env python3
"""Wall-clock time of whole `shapecorr match` processes, one pair after another: what a user
waits for a pair, from starting the process (reading the meshes, both spectra, computed side by
side) to its exit (every output written: map.txt, fmap.npy, pictures, report). `shapecorr
bench` instead computes each shape's spectrum once and charges a pair the spectra of both its
shapes one after the other, so its end-to-end seconds are an upper bound of these.

Pairs as `shapecorr bench` picks them: TOSCA_r test_pairs.txt, every pair of the FAUST_r
shapes present; or `--pairs FILE` ("A B" lines) for one dataset. Run on an idle machine.

Usage (any Python 3): bench/standalone.py [--data DIR] [--dataset tosca|faust|both]
       [--pairs FILE] [--limit N] [--out DIR] [-- MATCH ARGS...]
Writes OUT/standalone-<dataset>.json: per pair {a, b, seconds (the process's wall time),
match_seconds (summary.json's total), spectra_seconds}; prints the median, the largest and the
count above 2 s.
"""
import argparse
import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time

from common import ROOT, build, dataset_roots, pairs_of, spread


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--data", default=os.path.join(ROOT, "..", "shared", "data"))
    ap.add_argument("--dataset", default="both")
    ap.add_argument("--pairs", default=None)
    ap.add_argument("--limit", type=int, default=0)
    ap.add_argument("--out", default=os.path.join(ROOT, "target", "bench-standalone"))
    ap.add_argument("rest", nargs=argparse.REMAINDER)
    a = ap.parse_args()
    extra = a.rest[1:] if a.rest[:1] == ["--"] else a.rest
    exe = build()
    os.makedirs(a.out, exist_ok=True)
    sets = dataset_roots(a.data, a.dataset)
    if a.pairs and len(sets) != 1:
        sys.exit("--pairs needs --dataset tosca or faust")
    for name, root in sets:
        if not os.path.isdir(root):
            sys.exit(f"data absent: {root}")
        vdir, pairs = pairs_of(root)
        if a.pairs:
            pairs = [l.split() for l in open(a.pairs) if l.strip()]
        pairs = spread(pairs, a.limit)
        rows = []
        scratch = tempfile.mkdtemp(prefix="shapecorr-standalone-")
        try:
            for x, y in pairs:
                out = os.path.join(scratch, f"{x}-{y}")
                cmd = [exe, "match", os.path.join(vdir, f"{x}.off"), os.path.join(vdir, f"{y}.off"), "--out", out, "--quiet"] + extra
                t = time.perf_counter()
                subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)
                secs = time.perf_counter() - t
                s = json.load(open(os.path.join(out, "summary.json")))["seconds"]
                rows.append({"a": x, "b": y, "seconds": secs, "match_seconds": s.get("total"), "spectra_seconds": s.get("spectra")})
                shutil.rmtree(out)
                print(f"{name} {x} -> {y}: {secs:.2f} s", file=sys.stderr, flush=True)
                json.dump(rows, open(os.path.join(a.out, f"standalone-{name}.json"), "w"), indent=1)
        finally:
            shutil.rmtree(scratch, ignore_errors=True)
        t = [r["seconds"] for r in rows]
        if t:
            print(f"{name}: {len(t)} pairs, median {statistics.median(t):.2f} s, largest {max(t):.2f} s, above 2 s: {sum(x > 2 for x in t)}")


if __name__ == "__main__":
    main()
