#!/usr/bin/env python3
"""Ground-truth matches at farthest points of A, for `shapecorr bench --landmarks-dir`: how well
the dense stage does from a perfect sparse start.

Usage:
    bench/truth_landmarks.py --out LMDIR [--dataset ../shared/data/TOSCA_Isometric_5k]
                             [--pairs FILE] [--count 64]
    shapecorr bench --dataset DATASET [--pairs FILE] --landmarks-dir LMDIR --out RUN

For each pair A -> B (those of FILE, else those `shapecorr bench` takes on DATASET: see
bench/common.py `pairs_of`), LMDIR/A-B.txt gets COUNT lines "i j" (0-based, vertex i of A matched
to vertex j of B, A to B): the farthest point samples of A (`shapecorr sample`, fast marching,
from vertex 0), each replaced by the ground-truth row of A nearest to it in space (the row's
own vertex of A, so the match is exactly the truth's: A.vts[k] -> B.vts[k], 1-based in the
files), duplicates dropped. Plain Python; the release binary is built unless SHAPECORR_EXE
names one. Existing files in LMDIR are not overwritten (the run stops first).
"""
import argparse
import os
import subprocess
import sys
import tempfile

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from common import build, pairs_of, read_off  # noqa: E402


def read_vts(path, nv):
    """0-based rows of a 1-based .vts file, each checked against the vertex count `nv`."""
    try:
        rows = [int(l.split()[0]) - 1 for l in open(path) if l.strip()]
    except (OSError, ValueError) as e:
        sys.exit(f"{path}: {e}")
    bad = [k for k, r in enumerate(rows) if not 0 <= r < nv]
    if bad:
        sys.exit(f"{path}: line {bad[0] + 1}: vertex {rows[bad[0]] + 1} outside 1..{nv}")
    if not rows:
        sys.exit(f"{path}: no rows")
    return rows


def samples(exe, mesh, count, cache):
    """`count` farthest points of `mesh` (0-based, in sampling order), by `shapecorr sample`."""
    if mesh not in cache:
        with tempfile.TemporaryDirectory() as d:
            out = os.path.join(d, "s.txt")
            subprocess.run([exe, "sample", mesh, "-n", str(count), "--out", out], check=True, capture_output=True)
            cache[mesh] = [int(l) for l in open(out) if l.strip()]
    return cache[mesh]


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--dataset", default=os.path.join("..", "shared", "data", "TOSCA_Isometric_5k"))
    ap.add_argument("--pairs", help="two names per line (default: the pairs shapecorr bench takes)")
    ap.add_argument("--count", type=int, default=64)
    ap.add_argument("--out", required=True)
    a = ap.parse_args()
    if a.count < 1:
        sys.exit("--count must be at least 1")
    if not os.path.isdir(a.dataset):
        sys.exit(f"{a.dataset}: no such dataset folder (the benchmark data is not here; give --dataset)")
    vdir, pairs = pairs_of(a.dataset)
    if a.pairs:
        try:
            pairs = [l.split()[:2] for l in open(a.pairs) if l.strip() and not l.startswith("#")]
        except OSError as e:
            sys.exit(f"{a.pairs}: {e}")
    cdir = os.path.join(vdir, "corres")
    missing = [n for p in pairs for n in p if not os.path.isfile(os.path.join(vdir, n + ".off")) or not os.path.isfile(os.path.join(cdir, n + ".vts"))]
    if missing:
        sys.exit(f"{missing[0]}: no mesh {vdir}/{missing[0]}.off or ground truth {cdir}/{missing[0]}.vts")
    os.makedirs(a.out, exist_ok=True)
    clash = [f"{x}-{y}.txt" for x, y in pairs if os.path.exists(os.path.join(a.out, f"{x}-{y}.txt"))]
    if clash:
        sys.exit(f"{os.path.join(a.out, clash[0])}: exists (not overwritten; give an empty --out)")
    exe = build()
    cache, verts, vts = {}, {}, {}
    for x, y in pairs:
        for n in (x, y):
            if n not in verts:
                verts[n] = read_off(os.path.join(vdir, n + ".off"))[0]
                vts[n] = read_vts(os.path.join(cdir, n + ".vts"), len(verts[n]))
        ra, rb = vts[x], vts[y]
        if len(ra) != len(rb):
            sys.exit(f"{cdir}/{x}.vts and {y}.vts: {len(ra)} against {len(rb)} rows")
        pa = verts[x]
        lines, seen = [], set()
        for s in samples(exe, os.path.join(vdir, x + ".off"), a.count, cache):
            p = pa[s]
            k = min(range(len(ra)), key=lambda k: sum((pa[ra[k]][c] - p[c]) ** 2 for c in range(3)))
            m = (ra[k], rb[k])
            if m not in seen:
                seen.add(m)
                lines.append(f"{m[0]} {m[1]}\n")
        with open(os.path.join(a.out, f"{x}-{y}.txt"), "w") as f:
            f.writelines(lines)
    print(f"{len(pairs)} pairs: {a.out}/A-B.txt, up to {a.count} ground-truth matches each")


if __name__ == "__main__":
    main()
