#!/usr/bin/env python3
"""The whole pipeline on a pair of meshes of more than 100k vertices (issue: "meshes of 100k+
vertices must work"), with time, peak memory and error.

Usage: bench/large_mesh.py [--data DIR] [--out DIR] [--levels 1] [--every 28] [-- MATCH_OPTIONS...]

Takes TOSCA cat0 and cat6 at full resolution (DATA/TOSCA_cat_fullres, 27,894 vertices, the same
vertex order), splits every triangle into four at its edge midpoints `--levels` times (1:
111,500 vertices; the geometry is unchanged, the new vertices lie on the old faces), writes
them to OUT (never into the repository), runs `shapecorr match A B --out OUT/match` (default
options) under `/usr/bin/time -v` when it exists, and scores the map on every `--every`-th
original vertex, whose true image is the same vertex (`shapecorr eval`, fast-marching
geodesics on B over sqrt(area of B)); with `-- --sparse`, its sparse matches (every vertex's
true image is the same vertex, the subdivision being the same on both). Options after `--` go to `shapecorr match` (e.g.
`-- --exact-nn-max 18446744073709551615` for the exact nearest neighbours everywhere). Pure
Python; needs no numpy.
"""
import argparse
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time

from common import ROOT, build, read_off


def subdivide(v, f):
    """Each triangle into four at its edge midpoints; the old vertices keep their indices."""
    v = list(v)
    mid = {}

    def m(a, b):
        key = (min(a, b), max(a, b))
        if key not in mid:
            mid[key] = len(v)
            v.append(tuple((x + y) / 2 for x, y in zip(v[a], v[b])))
        return mid[key]

    out = []
    for a, b, c in f:
        ab, bc, ca = m(a, b), m(b, c), m(c, a)
        out += [(a, ab, ca), (ab, b, bc), (ca, bc, c), (ab, bc, ca)]
    return v, out


def write_off(path, v, f):
    with open(path, "w") as fh:
        fh.write(f"OFF\n{len(v)} {len(f)} 0\n")
        fh.writelines(f"{x:.8f} {y:.8f} {z:.8f}\n" for x, y, z in v)
        fh.writelines(f"3 {a} {b} {c}\n" for a, b, c in f)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data", default=os.path.join(ROOT, "..", "shared", "data"))
    ap.add_argument("--out", default=None, help="working folder (default: a new temporary one)")
    ap.add_argument("--levels", type=int, default=1)
    ap.add_argument("--every", type=int, default=28)
    argv = sys.argv[1:]
    extra = argv[argv.index("--") + 1:] if "--" in argv else []
    a = ap.parse_args(argv[:argv.index("--")] if "--" in argv else argv)
    src = os.path.join(a.data, "TOSCA_cat_fullres")
    names = ["cat0", "cat6"]
    if not all(os.path.isfile(os.path.join(src, n + ".off")) for n in names):
        sys.exit(f"{src}: dataset absent (expected cat0.off and cat6.off)")
    out = a.out or tempfile.mkdtemp(prefix="shapecorr-large-")
    os.makedirs(out, exist_ok=True)
    exe = build()
    paths = []
    for n in names:
        v, f = read_off(os.path.join(src, n + ".off"))
        n0 = len(v)
        for _ in range(a.levels):
            v, f = subdivide(v, f)
        p = os.path.join(out, f"{n}_x{4 ** a.levels}.off")
        write_off(p, v, f)
        paths.append(p)
        print(f"{n}: {n0} -> {len(v)} vertices, {len(f)} faces ({p})")
    match_dir = os.path.join(out, "match")
    cmd = [exe, "match", paths[0], paths[1], "--out", match_dir, "--force"] + extra
    timer = shutil.which("time") or ("/usr/bin/time" if os.path.exists("/usr/bin/time") else None)
    t0 = time.time()
    r = subprocess.run(([timer, "-v"] if timer else []) + cmd, capture_output=True, text=True)
    wall = time.time() - t0
    if r.returncode != 0:
        sys.exit(f"shapecorr match failed ({r.returncode}):\n{r.stderr[-3000:]}")
    peak = re.search(r"Maximum resident set size \(kbytes\): (\d+)", r.stderr)
    print(f"match: {wall:.1f} s wall" + (f", peak resident memory {int(peak.group(1)) / 1024 ** 2:.2f} GB" if peak else ""))
    for line in r.stderr.splitlines():
        if line.startswith("["):
            print("  " + line)
    # With `-- --sparse` there is no map.txt: the sparse matches are scored, against every
    # vertex (both meshes are subdivided alike, so each vertex's true image is the same vertex).
    dense = os.path.exists(os.path.join(match_dir, "map.txt"))
    vts = os.path.join(out, "original.vts" if dense else "all.vts")
    with open(vts, "w") as fh:
        rows = range(0, n0, a.every) if dense else range(len(v))
        fh.writelines(f"{i + 1}\n" for i in rows)
    ev = os.path.join(out, "eval.json")
    subprocess.run([exe, "eval", "--map", os.path.join(match_dir, "map.txt" if dense else "sparse.txt"), "--target", paths[1],
                    "--source-vts", vts, "--target-vts", vts, "--json", ev], check=True, capture_output=True)
    d = json.load(open(ev))["direct"]
    what = "original vertices" if dense else "sparse matches"
    print(f"error on {d['count']} {what} (true image: the same vertex): mean x100 {100 * d['mean']:.2f}, "
          f"median {100 * d['median']:.2f}, within 0.05 {100 * d['within_0.05']:.1f}%")


if __name__ == "__main__":
    main()
