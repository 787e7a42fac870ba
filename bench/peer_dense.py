#!/usr/bin/env python3
"""pyFM's quickstart pipeline (peer_fmap.pyfm_map) over every benchmark pair, in one process (pyFM
imported once), each pair timed from loading the meshes to the final map, scored by
`shapecorr eval` (the same protocol as `shapecorr bench`). Pairs: TOSCA_r test_pairs.txt, and
every pair of the FAUST_r shapes present (as `shapecorr bench` picks them).

Usage (any Python; re-executes under the peers' venv): bench/peer_dense.py [--data DIR]
       [--dataset tosca|faust|both] [--limit N] [--out DIR]
Writes OUT/pyfm-<dataset>.json: per pair {a, b, error (direct mean), sym_error, seconds}.
"""
import argparse
import json
import os
import subprocess
import sys
import time

from common import ROOT, build, dataset_roots, numpy_or_reexec, pairs_of, peers_python, spread


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--data", default=os.path.join(ROOT, "..", "shared", "data"))
    ap.add_argument("--python", default=None)
    ap.add_argument("--dataset", default="both")
    ap.add_argument("--limit", type=int, default=0)
    ap.add_argument("--out", default=os.path.join(ROOT, "target", "bench-dense"))
    a = ap.parse_args()
    numpy_or_reexec(peers_python(a.python), __file__)
    import numpy as np
    from peer_fmap import pyfm_map
    exe = build()
    os.makedirs(a.out, exist_ok=True)
    for name, root in dataset_roots(a.data, a.dataset):
        if not os.path.isdir(root):
            sys.exit(f"data absent: {root}")
        vdir, pairs = pairs_of(root)
        pairs = spread(pairs, a.limit)
        cdir = os.path.join(vdir, "corres")
        rows = []
        for x, y in pairs:
            t = time.perf_counter()
            p2p_21 = pyfm_map(os.path.join(vdir, f"{x}.off"), os.path.join(vdir, f"{y}.off"))
            secs = time.perf_counter() - t
            mp = os.path.join(a.out, f"pyfm-map-{x}-{y}.txt")
            np.savetxt(mp, p2p_21.astype(int), fmt="%d")
            ev = json.loads(subprocess.run([exe, "eval", "--map", mp, "--target", os.path.join(vdir, f"{y}.off"),
                                            "--source-vts", os.path.join(cdir, f"{x}.vts"), "--target-vts",
                                            os.path.join(cdir, f"{y}.vts"), "--target-sym", os.path.join(cdir, f"{y}.sym.vts")],
                                           check=True, capture_output=True, text=True).stdout)
            os.remove(mp)
            rows.append({"a": x, "b": y, "error": ev["direct"]["mean"], "sym_error": ev["symmetric"]["mean"], "seconds": secs})
            print(f"{name} {x} -> {y}: pyFM {100 * rows[-1]['error']:.2f} ({secs:.2f} s)", file=sys.stderr, flush=True)
            json.dump(rows, open(os.path.join(a.out, f"pyfm-{name}.json"), "w"), indent=1)


if __name__ == "__main__":
    main()
