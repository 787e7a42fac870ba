#!/usr/bin/env python3
"""Benchmark: `shapecorr spectrum -k K` against scipy eigsh on libigl's matrices.

Usage: bench/spectrum.py [--data DIR] [--k 200] [--runs 2] [--python VENV_PYTHON]
Meshes: a generated torus of 100,352 vertices, and DIR/TOSCA_cat_fullres/cat0.off
(27,894 vertices) when the data directory exists (default ../shared/data).
Each tool runs as a separate process; the best of --runs wall times is kept.
shapecorr's time is the whole process (read, build L and M, factor, solve, write);
scipy's is the eigsh call alone, so the ratio is conservative.
"""
import argparse
import json
import os
import subprocess
import sys
import tempfile
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def run_shapecorr(exe, mesh, k, out):
    t = time.perf_counter()
    subprocess.run([exe, "spectrum", mesh, "-k", str(k), "--out", out], check=True)
    wall = time.perf_counter() - t
    return wall, json.load(open(out))


def run_peer(py, mesh, k, out):
    subprocess.run([py, os.path.join(ROOT, "bench", "peer_spectrum.py"), mesh, str(k), out], check=True)
    d = json.load(open(out))
    return d["seconds_eigsh"], d


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--data", default=os.path.join(ROOT, "..", "shared", "data"))
    ap.add_argument("--k", type=int, default=200)
    ap.add_argument("--runs", type=int, default=2)
    ap.add_argument("--python", default=None, help="python of the peers' venv (default: bench/setup-peers.sh)")
    a = ap.parse_args()
    py = a.python or subprocess.run(["bash", os.path.join(ROOT, "bench", "setup-peers.sh")],
                                    check=True, capture_output=True, text=True).stdout.strip() + "/bin/python"
    subprocess.run(["cargo", "build", "--release", "-q"], cwd=ROOT, check=True)
    exe = os.path.join(ROOT, "target", "release", "shapecorr")
    tmp = tempfile.mkdtemp(prefix="shapecorr-bench-")
    meshes = []
    torus = os.path.join(tmp, "torus100k.off")
    subprocess.run([exe, "generate", "torus", "-r", "448", "--out", torus], check=True, capture_output=True)
    meshes.append(("generated torus", torus))
    cat = os.path.join(a.data, "TOSCA_cat_fullres", "cat0.off")
    if os.path.exists(cat):
        meshes.append(("TOSCA cat0", cat))
    else:
        print(f"note: {cat} is absent; benchmarking the generated mesh only", file=sys.stderr)
    rows = []
    for name, mesh in meshes:
        ours, theirs = [], []
        for _ in range(a.runs):
            w, d = run_shapecorr(exe, mesh, a.k, os.path.join(tmp, "ours.json"))
            ours.append(w)
            s, p = run_peer(py, mesh, a.k, os.path.join(tmp, "peer.json"))
            theirs.append(s)
        ev, pv = d["eigenvalues"], p["eigenvalues"]
        lmax = max(pv)
        rel = max(abs(x - y) / y for x, y in zip(ev, pv) if y > 1e-9 * lmax)
        rows.append({
            "mesh": name, "vertices": d["vertices"], "k": a.k,
            "shapecorr_s": min(ours), "scipy_eigsh_s": min(theirs), "ratio": min(ours) / min(theirs),
            "max_rel_eigenvalue_diff": rel, "shapecorr_max_residual": d["max_residual"],
            "scipy_max_residual": p["max_residual"],
        })
    print("| mesh | vertices | k | shapecorr (s, whole process) | scipy eigsh (s) | ratio | max rel. eigenvalue diff | residual ours / scipy |")
    print("|---|---|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['mesh']} | {r['vertices']} | {r['k']} | {r['shapecorr_s']:.2f} | {r['scipy_eigsh_s']:.2f} | "
              f"{r['ratio']:.2f} | {r['max_rel_eigenvalue_diff']:.1e} | {r['shapecorr_max_residual']:.1e} / {r['scipy_max_residual']:.1e} |")
    json.dump(rows, open(os.path.join(tmp, "spectrum-bench.json"), "w"), indent=1)
    print(f"(raw results: {tmp}/spectrum-bench.json)")


if __name__ == "__main__":
    main()
